"""The multi-revolution engine against direct integration, a long-double reference,
Richardson differences, and its own bookkeeping.

Sources of the expected numbers:
- direct integration: the fast engine at rtol = atol = 1e-14, itself checked against
  diffrax, scipy and the Cartesian formulation (tests/test_solve.py, benchmarks/);
- below eps = 1e-6, where float64 direct integration accumulates 1e-10..1e-9 of
  rounding: heyoka's Taylor integrator in 80-bit long double on the seed's arc-length
  system at tolerances 1e-19 and 1e-20 (benchmarks/reference_ld.py, whose two runs
  agree to 1.2e-11 on the radius at eps = 1e-7 and 1.6e-10 at eps = 1e-8);
- derivatives: central differences at 1/16 of the ripple period, Richardson-extrapolated.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import escape_jax as ej
from escape_jax._engines.fast import fast_solve
from escape_jax._engines.multirev import MACRO_BELOW, macro_integrate, multirev_solve


TIGHT = {"rtol": 1e-14, "atol": 1e-14}
SMALL = np.array([1e-6, 3e-6, 9e-6])

# benchmarks/results/reference_ld.json at tol = 1e-20 (dimensionless: mu = r0 = 1).
REFERENCE = {
    1e-7: {
        "radius": 2.77833725261106656035e03,
        "time": 9.85627633662260137498e06,
        "revolutions": 3.97887473264975764323e05,
        "flight_path_angle": 6.84327314880545101161e-01,
    },
    1e-8: {
        "radius": 8.78587384734380611917e03,
        "time": 9.91917824484872072935e07,
        "revolutions": 3.97887369283261056989e06,
        "flight_path_angle": 6.84327313411768001217e-01,
    },
}


def _rows(r):
    return {q: np.asarray(getattr(r, q)) for q in ("radius", "time", "revolutions")}


@pytest.fixture(scope="module")
def direct():
    return ej.solve(SMALL, 1.0, 1.0, engine="fast", **TIGHT)


def test_agrees_with_direct_integration(direct):
    r = ej.solve(SMALL, 1.0, 1.0, engine="multirev", **TIGHT)
    for q, ref in _rows(direct).items():
        np.testing.assert_allclose(getattr(r, q), ref, rtol=1e-10, atol=0, err_msg=q)
    np.testing.assert_allclose(r.flight_path_angle, direct.flight_path_angle, rtol=0, atol=1e-10)
    # The cost: fewer steps than direct integration (micro and direct steps counted).
    assert np.all(np.asarray(r.num_steps) < np.asarray(direct.num_steps))


@pytest.mark.parametrize("eps", [1e-7, 1e-8])
def test_small_eps_meets_the_long_double_reference(eps):
    r = ej.solve(eps, 1.0, 1.0)  # "auto" is the multi-revolution engine here
    ref = REFERENCE[eps]
    for q in ("radius", "time", "revolutions"):
        assert abs(float(getattr(r, q)) / ref[q] - 1) < 1e-9, q
    assert abs(float(r.flight_path_angle) - ref["flight_path_angle"]) < 1e-9
    # Cost that does not grow with the revolutions: 4 million of them in ~1e4 steps,
    # fewer than direct integration needs for the last 400 (about 5,000) and the first
    # 5,000 revolutions (4e4 steps at eps = 1e-5).
    assert int(r.num_steps) < 12_000


def test_no_macro_step_above_macro_below_gives_the_fast_engines_numbers():
    eps = np.array([MACRO_BELOW, 1e-3, 0.3, 5.0])
    a = multirev_solve(jnp.asarray(eps), 1e-13, 1e-13, 2**24)
    b = fast_solve(jnp.asarray(eps), 1e-13, 1e-13, 2**24)
    np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_accuracy_is_met(direct):
    # accuracy= sets the macro tolerance to accuracy / 10 and the direct part's
    # tolerance by the revolutions left after the hand-over.
    for accuracy in (1e-7, 1e-9):
        r = ej.solve(SMALL, 1.0, 1.0, accuracy=accuracy)
        for q, ref in _rows(direct).items():
            np.testing.assert_allclose(getattr(r, q), ref, rtol=accuracy, atol=0, err_msg=q)
        np.testing.assert_allclose(
            r.flight_path_angle, direct.flight_path_angle, rtol=0, atol=accuracy
        )
    loose = ej.solve(SMALL, 1.0, 1.0, accuracy=1e-7).num_steps
    assert np.all(np.asarray(loose) < np.asarray(ej.solve(SMALL, 1.0, 1.0).num_steps))


def test_ripple_survives(direct):
    # Across one ripple period (d eps = 8 pi eps^2) at eps = 5e-6 the radius oscillates
    # about its trend; the macro steps land on whole revolutions, so the phase of the
    # oscillation, and with it the ripple, is the direct integration's.
    eps = 5e-6 + 8 * np.pi * (5e-6) ** 2 * np.linspace(0.0, 1.0, 9)
    m = np.asarray(ej.solve(eps, 1.0, 1.0, engine="multirev", **TIGHT).radius)
    d = np.asarray(ej.solve(eps, 1.0, 1.0, engine="fast", **TIGHT).radius)
    trend = np.polyval(np.polyfit(eps, d, 1), eps)
    assert np.ptp(d / trend) > 1e-6  # the ripple is there to be reproduced
    np.testing.assert_allclose(m, d, rtol=1e-10)


def test_batch_lanes_equal_scalar_solves():
    eps = np.array([1e-8, 1e-6, 9e-6, 1e-3, 0.3])
    batch = ej.solve(eps, 1.0, 1.0)
    for i, e in enumerate(eps):
        one = ej.solve(e, 1.0, 1.0)
        np.testing.assert_allclose(float(one.radius), batch.radius[i], rtol=1e-13)


def richardson(f, eps):
    period = 8 * np.pi * eps**2
    h = period / 16
    steps = [h, h / 2, h / 4]
    shifted = np.concatenate([eps + s * k for k in steps for s in (-1, 1)])
    v = np.asarray(f(shifted)).reshape(len(steps), 2, -1)
    d = [(v[i, 1] - v[i, 0]) / (2 * k) for i, k in enumerate(steps)]
    d1 = [(4 * d[i + 1] - d[i]) / 3 for i in range(2)]
    return (16 * d1[1] - d1[0]) / 15


def test_derivatives_match_richardson_differences():
    # A shifted eps can end the macro steps one step later (a different hand-over
    # revolution) and moves the direct part's adaptive steps: the outputs jump by about
    # the tolerances (2e-11 relative at the defaults, at eps = 5e-6). Over difference
    # steps of 1/64 of the ripple period, 4e-6 relative, such jumps spoil the
    # differences; with accuracy = 1e-12 (macro tolerance 1e-13) the tangent and the
    # differences agreed to 2.1e-6 at eps = 1e-5 and 6e-7 at 2e-5 (1.5e-6 at 5e-6; at
    # 1e-6 1.2e-5, where the direct engine's own differences do no better).
    eps = np.array([1e-5, 2e-5])

    def f(e):
        return ej.solve(e, 1.0, 1.0, engine="multirev", accuracy=1e-12).delta_v

    _, tangent = jax.jvp(f, (jnp.asarray(eps),), (jnp.ones(eps.size),))
    rel = np.abs(np.asarray(tangent) / richardson(f, eps) - 1)
    assert np.all(rel < 3e-6), rel
    g = jax.grad(lambda e: f(e).sum())(jnp.asarray(eps))
    np.testing.assert_allclose(g, tangent, rtol=1e-12)
    # At the defaults, against direct integration's derivative (checked against its
    # differences to 2e-7 at 5e-6), to the accuracy of the tangents over 10^5 revolutions.
    small = jnp.array([1e-6, 5e-6])
    _, t_multirev = jax.jvp(
        lambda e: ej.solve(e, 1.0, 1.0, engine="multirev", **TIGHT).delta_v,
        (small,),
        (jnp.ones(2),),
    )
    _, t_direct = jax.jvp(
        lambda e: ej.solve(e, 1.0, 1.0, engine="fast", **TIGHT).delta_v, (small,), (jnp.ones(2),)
    )
    np.testing.assert_allclose(t_multirev, t_direct, rtol=2e-5)


def test_macro_budget_gives_a_status_not_a_number():
    # Three macro steps cannot reach the hand-over from eps = 1e-7 (it takes 14).
    out = multirev_solve(jnp.array([1e-7, 1e-3]), 1e-13, 1e-13, 2**24, max_macro_steps=3)
    assert [int(c) for c in np.asarray(out[:, -1])] == [
        ej.Status.max_steps_reached,
        ej.Status.ok,
    ]
    macro = macro_integrate(jnp.array([1e-7, 1e-3]), 1e-12, max_macro_steps=3)
    assert [bool(x) for x in np.asarray(macro.ok)] == [False, True]


def test_far_below_any_direct_integration_the_small_eps_scaling_holds():
    # As eps -> 0 the escape radius scales like eps^(-1/2) and the revolutions like
    # (1 + c eps)/(8 pi eps): the low-thrust limit. From the long-double reference at
    # eps = 1e-8, r sqrt(eps) = 0.878587384734 (the ripple, about 2e-10 relative there,
    # is all that is left of its eps dependence) and c = 2.9037. At 1e-9 and 1e-10,
    # 4e7 and 4e8 revolutions, out of reach of direct integration, the engine must
    # follow the same limit.
    eps = np.array([1e-9, 1e-10])
    r = ej.solve(eps, 1.0, 1.0)
    ref = REFERENCE[1e-8]
    limit = ref["radius"] * np.sqrt(1e-8)
    np.testing.assert_allclose(np.asarray(r.radius) * np.sqrt(eps), limit, rtol=1e-9)
    c = (ref["revolutions"] * 8 * np.pi * 1e-8 - 1) / 1e-8
    turns = np.asarray(r.revolutions) * 8 * np.pi * eps
    np.testing.assert_allclose(turns, 1 + c * eps, rtol=1e-10)
    assert np.all(np.asarray(r.num_steps) < 15_000)


def test_cli_engine_choice(capsys):
    import json

    from escape_jax.cli import main

    out = {}
    for engine in ("multirev", "fast"):
        assert (
            main(["solve", "--a", "1e-6", "--r0", "1", "--mu", "1", "--engine", engine, "--json"])
            == 0
        )
        out[engine] = json.loads(capsys.readouterr().out)
        assert out[engine]["settings"]["engine"] == engine
    for q in ("radius", "time", "revolutions"):
        # direct integration's own error at 40,000 revolutions is about 1e-10
        assert out["multirev"]["numeric"][q] == pytest.approx(out["fast"]["numeric"][q], rel=1e-9)


# The generalised problem from a circular start: a finite exhaust velocity (kappa =
# v0/c), a target excess speed (lam = v_inf/v0). Dimensionless: mu = r0 = 1.
GENERAL = {
    "a": np.array([1e-6, 1e-6, 5e-6, 1e-5]),
    "exhaust_velocity": np.array([np.inf, 0.5, 1.0, 1 / 3]),
    "v_inf": np.array([0.1, 0.0, 0.5, 1.0]),
}


def _general(engine, **kwargs):
    g = dict(GENERAL)
    return ej.solve(g.pop("a"), 1.0, 1.0, engine=engine, **g, **kwargs)


def test_generalised_problem_agrees_with_direct_integration():
    m = _general("auto")  # the multi-revolution engine for these circular starts
    d = _general("fast", **TIGHT)
    for q in ("radius", "time", "delta_v", "revolutions", "propellant_fraction"):
        # measured: 8e-11 at most (kappa = 0 has no propellant: both exactly 0)
        np.testing.assert_allclose(getattr(m, q), getattr(d, q), rtol=1e-9, atol=0, err_msg=q)
    np.testing.assert_allclose(m.flight_path_angle, d.flight_path_angle, rtol=0, atol=1e-9)
    assert np.all(np.asarray(m.num_steps) < np.asarray(d.num_steps) / 4)


def test_generalised_elliptic_start_is_integrated_directly():
    # An eccentric start of few revolutions (140 here), where direct integration is
    # cheaper than macro steps (`multirev_elliptic.takes_elliptic`; below about eps =
    # 2e-5 from this orbit they take over, tests/test_multirev_elliptic.py): the engine
    # integrates it directly, exactly as the fast general engine.
    kw = {"exhaust_velocity": 2.0, "eccentricity": 0.5, "true_anomaly": 1.0}
    m = ej.solve(np.array([1e-4, 1e-4]), 1.0, 1.0, engine="multirev", **kw)
    d = ej.solve(np.array([1e-4, 1e-4]), 1.0, 1.0, engine="fast", **kw)
    for q in ("radius", "time", "delta_v", "revolutions"):
        np.testing.assert_allclose(getattr(m, q), getattr(d, q), rtol=1e-13, err_msg=q)


def test_generalised_derivative_matches_direct_integration():
    # Against the fast general engine's derivative (validated against differences in
    # tests/test_general.py), to the tangents' accuracy over 10^4 revolutions.
    for wrt in ("a", "exhaust_velocity"):

        def f(x, engine):
            args = {"a": 5e-6, "c": 2.0} | {"a" if wrt == "a" else "c": x}
            r = ej.solve(
                args["a"], 1.0, 1.0, exhaust_velocity=args["c"], v_inf=0.3, engine=engine, **TIGHT
            )
            return r.delta_v

        x0 = 5e-6 if wrt == "a" else 2.0
        g_m = float(jax.grad(f)(x0, "multirev"))
        g_d = float(jax.grad(f)(x0, "fast"))
        assert g_m == pytest.approx(g_d, rel=1e-5), wrt


def test_generalised_jacobian_has_every_parameter_at_a_circular_start():
    # The macro phase starts from the initial state written in the inputs, so that a
    # circular start's derivatives with respect to e0 (and kappa, lam, eps) are those of
    # direct integration (the fast general engine, validated against differences in
    # tests/test_general.py): d(path)/d(e0) is about -0.5/eps here (dE0/de0 = 1/2).
    from escape_jax._core.problem import PARAMETERS
    from escape_jax._engines.derivative import OnRows, WithTangents
    from escape_jax._engines.fast import FastEngine
    from escape_jax._engines.multirev_engine import MultirevEngine

    rows = jnp.array([[2e-5, 0.5, 0.3, 0.0, 0.0]])
    fast = FastEngine(1e-13, 1e-13, 2**24)
    engines = {True: MultirevEngine(fast), False: fast}
    jac = {m: np.asarray(WithTangents(OnRows(e, PARAMETERS))(rows)) for m, e in engines.items()}
    width = 9  # outputs: path, radius, time, delta_v, revolutions, angle, propellant, ...
    for m in jac.values():
        assert m[0, width + 3 * 5 + 3] != 0.0  # d(delta_v)/d(e0)
    np.testing.assert_allclose(
        jac[True][0, width : width + 7 * 5], jac[False][0, width : width + 7 * 5], rtol=2e-5
    )
