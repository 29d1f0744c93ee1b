"""The numeric solution: invariants, limits, scaling, and two independent cross-checks."""

import math

import diffrax as dfx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import assert_close, dimensionless
from hypothesis import given, strategies as st

import escape_jax as ej
from escape_jax._physics.cartesian import specific_energy
from escape_jax._physics.reference import scipy_escape


# One batch, solved once and shared: compiled functions are reused across tests.
EPS = np.array([1e-4, 1e-2, 1.0, 1e3])


@pytest.fixture(scope="module")
def arc():
    return ej.solve(EPS, 1.0, 1.0)


@pytest.fixture(scope="module")
def cartesian():
    return ej.solve(EPS, 1.0, 1.0, formulation=ej.Cartesian())


def test_exact_path_invariant(arc, cartesian):
    # Thrust along the velocity adds energy a per unit path: S = mu / (2 a r0) exactly.
    np.testing.assert_array_equal(arc.path, 0.5 / EPS)
    # The Cartesian run integrates the path and stops on the energy event instead.
    np.testing.assert_allclose(cartesian.path, 0.5 / EPS, rtol=1e-10)


def test_zero_energy_at_end_of_cartesian_run():
    controller = dfx.PIDController(rtol=1e-13, atol=1e-13)
    for eps in (1e-2, 1.0):
        problem = ej.Problem(jnp.asarray(eps))
        sol = ej.Cartesian().integrate(problem, dfx.Dopri8(), controller, 10_000)
        assert bool(sol.event_mask)
        energy = specific_energy(None, sol.ys[-1], (eps, 0.0, 0.0))
        assert abs(float(energy)) < 1e-12  # started at -1/2


def test_formulations_agree(arc, cartesian):
    assert np.all(np.asarray(arc.status) == ej.Status.ok)
    assert np.all(np.asarray(cartesian.status) == ej.Status.ok)
    assert_close(
        dimensionless(arc, EPS, 1.0, 1.0),
        dimensionless(cartesian, EPS, 1.0, 1.0),
        rtol=1e-9,
        angle_atol=1e-9,
    )


@pytest.mark.parametrize("i", range(len(EPS)))
def test_agrees_with_scipy_dop853(arc, i):
    ref = scipy_escape(float(EPS[i]), rtol=1e-13, atol=1e-13)
    ours = {k: v[i] for k, v in dimensionless(arc, EPS, 1.0, 1.0).items()}
    assert_close(ours, ref, rtol=1e-9, angle_atol=1e-9)


def test_seed_case_against_cartesian():
    # The seed's case: a = 0.005 m/s^2 from 7000 km about Earth, about 65 revolutions.
    a, r0 = 0.005, 7.0e6
    num = ej.solve(a, r0)
    ref = ej.solve(a, r0, formulation=ej.Cartesian(), rtol=1e-14, atol=1e-14)
    assert 64 < float(num.revolutions) < 66
    assert_close(
        dimensionless(num, a, r0, ej.MU_EARTH),
        dimensionless(ref, a, r0, ej.MU_EARTH),
        rtol=1e-10,
        angle_atol=1e-10,
    )


def test_scaling_law():
    # Same eps = a r0^2 / mu from three different bodies and orbits: same answer.
    eps = 3.0e-3
    cases = [(7.0e6, ej.MU_EARTH), (2.5e7, ej.BODIES["mars"]), (1.5e11, ej.BODIES["sun"])]
    results = []
    for r0, mu in cases:
        a = eps * mu / r0**2
        results.append(dimensionless(ej.solve(a, r0, mu), a, r0, mu))
    for other in results[1:]:
        assert_close(other, results[0], rtol=1e-12, angle_atol=1e-12)


def test_impulsive_limit():
    # eps -> infinity: the burn is instantaneous, delta_v -> (sqrt 2 - 1) v0 from above.
    r = ej.solve(np.array([10.0, 100.0, 1000.0]), 1.0, 1.0)
    gap = np.asarray(r.delta_v) - (math.sqrt(2.0) - 1.0)
    assert np.all(gap > 0)
    assert np.all(np.diff(gap) < 0)
    assert gap[-1] < 1e-8


def test_small_eps_limit():
    # eps -> 0: delta_v -> v0, revolutions -> 1/(8 pi eps), radius ~ c / sqrt(eps).
    r = ej.solve(np.array([1e-5, 1e-4]), 1.0, 1.0)
    assert np.all(np.asarray(r.delta_v) < 1.0)
    assert np.all(np.diff(np.asarray(r.delta_v)) < 0)  # approaches v0 as eps decreases
    np.testing.assert_allclose(r.revolutions, 1 / (8 * np.pi * np.array([1e-5, 1e-4])), rtol=2e-3)


def test_batch_equals_loop_of_single_solves():
    eps = np.array([[2e-3, 0.05], [0.5, 7.0]])
    batch = ej.solve(eps, 1.0, 1.0)
    assert batch.radius.shape == (2, 2)
    for idx in np.ndindex(eps.shape):
        single = ej.solve(float(eps[idx]), 1.0, 1.0)
        for name in ("radius", "time", "revolutions", "flight_path_angle"):
            np.testing.assert_allclose(
                getattr(batch, name)[idx], getattr(single, name), rtol=1e-12, atol=0
            )


def test_duplicates_and_broadcasting():
    a = np.array([0.01, 0.02, 0.01])
    r = ej.solve(a[:, None], np.array([1.0, 2.0]), 1.0)
    assert r.radius.shape == (3, 2)
    np.testing.assert_array_equal(r.radius[0], r.radius[2])


def test_float64_results(arc):
    for name, value in arc.to_dict().items():
        if name not in ("status", "num_steps"):
            assert value.dtype == np.float64, name


def test_derivatives_run_and_agree():
    # Full finite-difference validation is the gradient module's; here: grad, jvp and
    # jacfwd agree with each other and with a central difference at eps = 0.1.
    r0 = 7.0e6
    a = 0.1 * ej.MU_EARTH / r0**2

    def dv(a):
        return ej.solve(a, r0).delta_v

    g = jax.grad(dv)(a)
    _, t = jax.jvp(dv, (a,), (1.0,))
    jf = jax.jacfwd(dv)(a)
    h = a * 1e-5
    fd = (dv(a + h) - dv(a - h)) / (2 * h)
    np.testing.assert_allclose(g, t, rtol=1e-12)
    np.testing.assert_allclose(jf, t, rtol=1e-12)
    np.testing.assert_allclose(g, fd, rtol=1e-6)


def test_grad_under_jit_with_respect_to_r0_and_mu():
    def radius(r0, mu):
        return ej.solve(1e-3 * mu / r0**2 * 1.0, r0, mu).radius

    g_r0, g_mu = jax.jit(jax.grad(radius, argnums=(0, 1)))(7.0e6, ej.MU_EARTH)
    # eps is held fixed here, so radius = r0 R(eps(r0, mu)) with a chosen to keep eps:
    # d/dr0 radius = R, d/dmu radius = 0.
    R = float(ej.solve(1e-3, 1.0, 1.0).radius)
    np.testing.assert_allclose(g_r0, R, rtol=1e-9)
    assert abs(float(g_mu)) < 1e-9 * R * 7.0e6 / ej.MU_EARTH


@given(st.floats(-3.0, 2.0), st.floats(0.01, 1.0))
def test_delta_v_monotone_and_bounded(log_eps, gap):
    # delta_v/v0 decreases from 1 (eps -> 0) to sqrt(2) - 1 (eps -> infinity).
    eps = np.array([10.0**log_eps, 10.0 ** (log_eps + gap)])
    dv = np.asarray(ej.solve(eps, 1.0, 1.0).delta_v)
    assert np.all((math.sqrt(2) - 1 < dv) & (dv < 1))
    assert dv[0] > dv[1]


def test_fast_engine_matches_diffrax():
    # The lean batched stepper against diffrax.diffeqsolve, the integrator of record.
    eps = np.logspace(-4.5, 3, 12)
    fast = ej.solve(eps, 1.0, 1.0, engine="fast")
    ref = ej.solve(eps, 1.0, 1.0, engine="diffrax")
    assert_close(
        dimensionless(fast, eps, 1.0, 1.0),
        dimensionless(ref, eps, 1.0, 1.0),
        rtol=1e-12,
        angle_atol=1e-12,
    )
    # Same method, same error control: the same number of steps, up to a few.
    np.testing.assert_allclose(fast.num_steps, ref.num_steps, rtol=0.02, atol=3)


def test_fast_engine_derivatives_match_diffrax():
    eps = np.array([3e-3, 0.2])

    def dv(e, engine):
        return ej.solve(e, 1.0, 1.0, engine=engine).delta_v

    _, t_fast = jax.jvp(lambda e: dv(e, "fast"), (eps,), (np.ones(2),))
    _, t_ref = jax.jvp(lambda e: dv(e, "diffrax"), (eps,), (np.ones(2),))
    np.testing.assert_allclose(t_fast, t_ref, rtol=1e-7)
    g = jax.grad(lambda e: dv(e, "fast").sum())(eps)
    np.testing.assert_allclose(g, t_fast, rtol=1e-12)


def test_engine_choice_errors():
    with pytest.raises(
        ValueError,
        match="engine must be one of 'auto', 'multirev', 'fast', 'diffrax', got engine='rk4'",
    ):
        ej.solve(0.1, 1.0, 1.0, engine="rk4")
    for engine in ("fast", "multirev"):
        with pytest.raises(ValueError, match=f"engine='{engine}' integrates the arc-length"):
            ej.solve(0.1, 1.0, 1.0, engine=engine, formulation=ej.Cartesian())


def test_compiled_kernel_is_reused_across_buckets_and_calls(caplog, monkeypatch, tmp_path):
    import logging

    from escape_jax._core import executables

    # 48 distinct eps within a factor 1.5: two buckets of 24 lanes (a size no other test
    # uses, so that this test's compilation is its own), one compiled kernel. An empty
    # executable cache (escape_jax._core.executables), so that it is compiled here.
    monkeypatch.setenv("ESCAPE_JAX_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(executables, "_MEMORY", {})
    eps = np.geomspace(0.1, 0.15, 48)
    with jax.log_compiles(), caplog.at_level(logging.WARNING):
        ej.solve(eps, 1.0, 1.0, bucket_size=24)
        first = [r.getMessage() for r in caplog.records if "XLA compilation" in r.getMessage()]
        caplog.clear()
        ej.solve(eps * 1.01, 1.0, 1.0, bucket_size=24)  # no compilation at all
        # The tolerances are arrays of the engine, not constants of its compilation.
        ej.solve(eps, 1.0, 1.0, bucket_size=24, rtol=1.25e-12, atol=1e-12)
        second = [r.getMessage() for r in caplog.records if "XLA compilation" in r.getMessage()]
    # An eager solve compiles its buckets itself, through the executable cache (with
    # multi-output fusion: test_config, test_executables).
    assert sum("jit(run_bucket)" in m for m in first) == 1, first
    assert not any("solve_bucket" in m for m in first), first
    assert not any("bucket" in m for m in second), second


def test_accuracy_is_met_from_small_to_large_thrust():
    # accuracy= maps each eps to its own tolerance; checked against rtol = atol = 1e-15
    # solves, on every output (the angle absolutely).
    eps = np.geomspace(1e-4, 1e3, 15)
    ref = ej.solve(eps, 1.0, 1.0, rtol=1e-15, atol=1e-15)
    for accuracy in (1e-7, 1e-9):
        r = ej.solve(eps, 1.0, 1.0, accuracy=accuracy)
        for q in ej.QUANTITIES:
            np.testing.assert_allclose(getattr(r, q), getattr(ref, q), rtol=accuracy, atol=0)
        np.testing.assert_allclose(r.flight_path_angle, ref.flight_path_angle, atol=accuracy)
    # Looser where the revolutions are few: fewer steps than the default tolerance.
    assert int(ej.solve(1.0, 1.0, 1.0, accuracy=1e-9).num_steps) < int(
        ej.solve(1.0, 1.0, 1.0).num_steps
    )
    with pytest.raises(ValueError, match="accuracy must be a relative accuracy"):
        ej.solve(0.01, 1.0, 1.0, accuracy=0.5)
    with pytest.raises(ValueError, match="give accuracy or rtol/atol, not both"):
        ej.solve(0.01, 1.0, 1.0, accuracy=1e-9, rtol=1e-10)
    with pytest.raises(ValueError, match="calibrated for the fast and multi-revolution engines"):
        ej.solve(0.01, 1.0, 1.0, accuracy=1e-9, engine="diffrax")
