"""The generalised spiral: mass flow, target excess speed, elliptic starts.

The energy formulation (`escape_jax.Energy`, through the fast general engine by
default) against the independent Cartesian integration in time (`CartesianGeneral`,
Newton's equations with `a = eps/(1 - eps kappa t)` and an event at the target energy)
and against `diffrax.diffeqsolve` (the integrator of record), limits derived by hand, the
planning check at Isp 1600 s, the default tolerance law, derivatives against Richardson
differences, statuses and the seed's path.
"""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import escape_jax as ej
from escape_jax import _solve
from escape_jax._core.problem import PARAMETERS
from escape_jax._engines import derivative
from escape_jax._engines.diffrax import DiffraxEngine
from escape_jax._engines.fast import FastEngine
from escape_jax._physics import estimates as _estimates
from escape_jax._physics.formulation import COLUMNS


Q = ("path", "radius", "time", "delta_v", "revolutions", "propellant_fraction")


def general(p, **kw):
    """A dimensionless solve (mu = r0 = 1) of parameter rows `(eps, kappa, lam, e0, nu0)`."""
    p = np.asarray(p, dtype=float)
    with np.errstate(divide="ignore"):
        c = 1.0 / p[..., 1]  # kappa = 0: inf, constant acceleration
    return ej.solve(
        p[..., 0],
        1.0,
        1.0,
        exhaust_velocity=c,
        v_inf=p[..., 2],
        eccentricity=p[..., 3],
        true_anomaly=p[..., 4],
        **kw,
    )


def sample(n, seed=0):
    rng = np.random.default_rng(seed)
    return np.stack(
        [
            10 ** rng.uniform(-3, 0, n),
            rng.uniform(0, 3, n),
            rng.uniform(0, 1, n),
            rng.uniform(0, 0.8, n),
            rng.uniform(0, 2 * np.pi, n),
        ],
        axis=1,
    )


SAMPLE = sample(24)
SAMPLE[0, 1] = 0.0  # constant acceleration inside the sample
SAMPLE[1, 3] = 0.0  # a circular start


@pytest.fixture(scope="module")
def energy():
    return general(SAMPLE)  # the fast general engine at its default tolerances


@pytest.fixture(scope="module")
def energy_diffrax():
    return general(SAMPLE, engine="diffrax")  # diffrax at rtol = atol = 1e-13


@pytest.fixture(scope="module")
def cartesian():
    return general(SAMPLE, formulation=ej.Cartesian(), rtol=1e-14, atol=1e-14)


def test_energy_formulation_agrees_with_cartesian(energy, cartesian):
    # The fast general engine at its defaults against the Cartesian run at 1e-14.
    # Measured: 1.2e-12 relative at worst (radius, delta_v), 2.6e-12 rad on the angle.
    assert np.all(np.asarray(energy.status) == ej.Status.ok)
    assert np.all(np.asarray(cartesian.status) == ej.Status.ok)
    for q in Q:
        x, y = np.asarray(getattr(energy, q)), np.asarray(getattr(cartesian, q))
        np.testing.assert_allclose(x, y, rtol=1e-9, atol=0)
    np.testing.assert_allclose(energy.flight_path_angle, cartesian.flight_path_angle, atol=1e-9)
    assert np.all(np.asarray(energy.propellant_fraction)[SAMPLE[:, 1] == 0] == 0)


def test_fast_engine_agrees_with_diffrax(energy, energy_diffrax):
    # The same method (Dopri8's tableau, diffrax's error norm and I-controller) at the
    # same tolerance: the default law gives the ceiling 1e-13 on the whole sample
    # (eps >= 1e-3; the law is at least 5e-11 there), diffrax's default. Measured:
    # 2.9e-15 relative at worst, 1.3e-14 rad on the angle; steps differ by up to 3 of
    # 622 (7 of 418 with an earlier form of the field): diffrax 0.7.2 tries dt = 0.01
    # first (its initial-step rule is skipped for its wrapped terms), the fast engine
    # the Hairer-Norsett-Wanner step, and a step's acceptance can flip on rounding.
    assert np.all(np.asarray(_estimates.tolerance_for_accuracy_general(*SAMPLE.T, 1e-9)) > 1e-13)
    assert np.all(np.asarray(energy_diffrax.status) == ej.Status.ok)
    for q in Q:
        x, y = np.asarray(getattr(energy, q)), np.asarray(getattr(energy_diffrax, q))
        np.testing.assert_allclose(x, y, rtol=1e-12, atol=0, err_msg=q)
    np.testing.assert_allclose(
        energy.flight_path_angle, energy_diffrax.flight_path_angle, rtol=0, atol=1e-12
    )
    fast, ref = np.asarray(energy.num_steps), np.asarray(energy_diffrax.num_steps)
    assert np.all(np.abs(fast - ref) <= 2 + 0.02 * ref), fast - ref


def test_rocket_equation_holds(energy, cartesian):
    # delta_v = c ln(1/(1 - propellant_fraction)), c = 1/kappa in units of v0. The energy
    # run integrates delta_v and the Cartesian run time: both must satisfy it.
    kappa = SAMPLE[:, 1]
    m = kappa > 0
    for r in (energy, cartesian):
        dv = np.asarray(r.delta_v)[m]
        pf = np.asarray(r.propellant_fraction)[m]
        np.testing.assert_allclose(dv, -np.log1p(-pf) / kappa[m], rtol=1e-9)


def test_delta_v_near_propellant_exhaustion():
    # Low exhaust velocities (kappa = v0/c 10 to 30) that burn all but 3e-5 to 8e-11 of
    # the mass: the fast engine's state x = (m0/m - 1)/kappa keeps the delta-v as
    # accurate as diffrax's integrated delta-v (through T = eps t, delta_v = -log(1 -
    # kappa T)/kappa would lose up to a factor m0/m, 1e10 here). Measured: within 3.4e-14
    # of diffrax at its default 1e-13, every output.
    p = [(1e-2, 30.0, 1.0, 0.0, 0.0), (1e-3, 10.0, 1.0, 0.5, 1.0), (3e-3, 20.0, 0.5, 0.3, 2.0)]
    fast, ref = general(p), general(p, engine="diffrax")
    assert np.all(1.0 - np.asarray(ref.propellant_fraction) < 1e-4)
    for q in Q:
        x, y = np.asarray(getattr(fast, q)), np.asarray(getattr(ref, q))
        np.testing.assert_allclose(x, y, rtol=1e-12, atol=0, err_msg=q)


def test_step_estimate_bounds_the_measured_steps(energy):
    # The scheduler sorts by this estimate and the budget check refuses by it: it must
    # not fall below what the integrator takes (measured: at most 0.84 of it here).
    est = np.asarray(_estimates.estimated_steps_general(*SAMPLE.T))
    assert np.all(np.asarray(energy.num_steps) <= est)


def test_revolution_estimate_near_circular_constant_acceleration():
    # E0^2/(2 pi eps) + 1 from a circle is 1/(8 pi eps) + 1, the seed's asymptote; the
    # numeric revolutions stay below it (Battin: (1 - sqrt(20) eps)/(8 pi eps)).
    eps = np.array([1e-3, 1e-2])
    est = _estimates.estimated_revolutions_general(eps, 0.0, 0.0, 0.0, 0.0)
    np.testing.assert_allclose(est, 1 / (8 * np.pi * eps) + 1, rtol=1e-15)
    assert np.all(np.asarray(ej.solve(eps, 1.0, 1.0).revolutions) < est)


def test_isp_1600_regression():
    # An independent check made while planning (heyoka, a Taylor integrator at tol
    # 2.2e-16, Cartesian with the mass flow and an energy event): a = 0.005 m/s^2 from
    # 7000 km about Earth with Isp 1600 s (kappa = 0.4809) escapes at 29.014 r0 after
    # 59.09 revolutions with 33.9 % of the mass spent, against 35.445 r0 and 64.85
    # revolutions for constant acceleration.
    a, r0, mu = 0.005, 7.0e6, 3.986004418e14
    c = 1600 * 9.80665
    r = ej.solve(a, r0, mu, exhaust_velocity=c)
    assert math.sqrt(mu / r0) / c == pytest.approx(0.4809, abs=5e-5)
    assert float(r.radius) / r0 == pytest.approx(29.014, abs=5e-4)
    assert float(r.revolutions) == pytest.approx(59.09, abs=5e-3)
    assert float(r.propellant_fraction) == pytest.approx(0.339, abs=5e-4)
    seed = ej.solve(a, r0, mu)
    assert float(seed.radius) / r0 == pytest.approx(35.445, abs=5e-4)
    assert float(seed.revolutions) == pytest.approx(64.85, abs=5e-3)
    assert float(seed.propellant_fraction) == 0.0
    # The same case through the generalised Cartesian run: 1e-12 measured.
    tight = {"rtol": 1e-14, "atol": 1e-14}
    ref = ej.solve(a, r0, mu, exhaust_velocity=c, formulation=ej.Cartesian(), **tight)
    for q in Q:
        np.testing.assert_allclose(getattr(r, q), getattr(ref, q), rtol=1e-10, err_msg=q)


def test_defaults_take_the_seed_path_bit_for_bit(monkeypatch):
    from escape_jax._engines import fast, multirev

    eps = np.array([1e-3, 0.05, 2.0])
    before = ej.solve(eps, 1.0, 1.0)

    def refuse(*args, **kwargs):
        raise AssertionError("the energy system ran with every new parameter at its default")

    # A cached executable would skip the trace, and the patch with it.
    monkeypatch.setenv("ESCAPE_JAX_NO_EXECUTABLE_CACHE", "1")
    monkeypatch.setattr(fast, "fast_general", refuse)
    monkeypatch.setattr(multirev, "multirev_general", refuse)
    after = ej.solve(
        eps,
        1.0,
        1.0,
        exhaust_velocity=math.inf,
        v_inf=0.0,
        eccentricity=0.0,
        true_anomaly=0.0,
        max_propellant_fraction=1.0,
    )
    for name in (*ej.FIELDS, "num_steps", "status", "propellant_fraction"):
        np.testing.assert_array_equal(getattr(after, name), getattr(before, name))
    assert np.all(np.asarray(after.propellant_fraction) == 0.0)
    # And the seed's case itself is unchanged to the last bit: the values the solver gave
    # before the generalised problem existed (the README's seed table, session 1).
    seed = ej.solve(0.005, 7.0e6)
    assert float(seed.radius) == 248118295.37157148
    assert float(seed.time) == 1317161.9916531174
    assert float(seed.revolutions) == 64.84948313501611
    assert int(seed.num_steps) == 1082


def test_default_elements_of_a_mixed_batch_agree_with_the_seed():
    # Elements at the defaults go through the energy formulation with the others;
    # measured 1.5e-13 relative against the arc-length system.
    eps = np.array([1e-3, 0.05, 2.0])
    mixed = ej.solve(eps, 1.0, 1.0, exhaust_velocity=np.array([np.inf, np.inf, 3.0]))
    seed = ej.solve(eps, 1.0, 1.0)
    for q in ej.FIELDS:
        np.testing.assert_allclose(
            np.asarray(getattr(mixed, q))[:2], np.asarray(getattr(seed, q))[:2], rtol=1e-10
        )
    assert float(mixed.propellant_fraction[2]) > 0


@pytest.mark.parametrize("which", ["kappa", "e0"])
def test_small_parameter_limits_are_first_order(which):
    # kappa -> 0 tends to constant acceleration, e0 -> 0 to the circular start: the
    # difference from the seed's path is linear in the parameter (measured: relative
    # differences 3e-7 (kappa) and 2e-6 (e0) at 1e-6, ten times less at 1e-7).
    eps = np.array([1e-2, 0.1, 1.0])
    seed = ej.solve(eps, 1.0, 1.0)
    j = {"kappa": 1, "e0": 3}[which]
    diffs = []
    for x in (1e-6, 1e-7):
        p = np.zeros((3, 5))
        p[:, 0], p[:, j] = eps, x
        p[:, 4] = 1.0  # the start point's true anomaly (irrelevant on a circle)
        r = general(p)
        diffs.append(
            np.array([np.asarray(getattr(r, q)) / np.asarray(getattr(seed, q)) - 1 for q in Q[:5]])
        )
    assert np.max(np.abs(diffs[0])) < 5e-6
    np.testing.assert_allclose(diffs[0], 10 * diffs[1], rtol=1e-3, atol=1e-13)


@pytest.mark.parametrize("lam, kappa", [(0.0, 0.0), (0.5, 0.0), (1.0, 1.0)])
def test_impulsive_limit(lam, kappa):
    # Very large eps is an impulsive tangential burn at r = 1 from the circular speed 1
    # to the speed sqrt(lam^2 + 2) of energy lam^2/2: delta_v -> sqrt(lam^2 + 2) - 1, and
    # the rocket equation gives the propellant. The finite burn's loss falls like
    # 1/eps^2 (measured 1.6e-7 .. 1.2e-6 at eps = 100).
    exact = math.sqrt(lam**2 + 2) - 1
    eps = np.array([1e2, 1e3, 1e4])
    p = np.stack([eps, np.full(3, kappa), np.full(3, lam + 1e-300), np.zeros(3), np.zeros(3)], 1)
    r = general(p)
    err = np.asarray(r.delta_v) - exact
    assert np.all(err > 0) and err[-1] < 2e-10
    np.testing.assert_allclose(err[:-1] / err[1:], 100.0, rtol=1e-3)
    np.testing.assert_allclose(
        r.propellant_fraction[-1], -math.expm1(-kappa * exact), rtol=1e-9, atol=1e-15
    )


def test_statuses():
    p = np.array(
        [
            [0.05, 0.5, 0.0, 1.0, 0.0],  # parabolic start, target energy 0: none needed
            [0.05, 0.5, 0.3, 1.5, 0.0],  # hyperbolic start
            [0.05, 0.5, 0.3, 0.2, 0.0],  # fine
            [0.05, -1.0, 0.3, 0.2, 0.0],  # negative exhaust velocity
            [0.05, 0.5, -0.1, 0.2, 0.0],  # negative v_inf
        ]
    )
    r = general(p)
    assert np.asarray(r.status).tolist() == [9, 9, 0, 2, 2]
    assert np.all(np.isnan(np.asarray(r.radius)[[0, 1, 3, 4]]))
    assert np.all(np.isnan(np.asarray(r.propellant_fraction)[[0, 1, 3, 4]]))
    assert "already has the target energy" in ej.Status.no_escape_needed.message
    masked = np.ma.masked_array([0.05, 0.05], mask=[True, False])
    r = ej.solve(masked, 1.0, 1.0, exhaust_velocity=2.0)
    assert np.asarray(r.status).tolist() == [int(ej.Status.masked_input), 0]
    with pytest.raises(ValueError, match="eccentricity=1.5"):
        ej.solve(0.05, 1.0, 1.0, eccentricity=1.5)
    match = r"exhaust_velocity must be positive .*got exhaust_velocity=-2.0"
    with pytest.raises(ValueError, match=match):
        ej.solve(0.05, 1.0, 1.0, exhaust_velocity=-2.0)
    with pytest.raises(ValueError, match=r"v_inf\[1\]=-1.0"):
        ej.solve(0.05, 1.0, 1.0, v_inf=np.array([0.0, -1.0]), throw=True)


@pytest.mark.parametrize("engine", ["auto", "diffrax"])
def test_statuses_per_element_in_a_mixed_batch(engine):
    # One batch through either engine: each element keeps its own status, and the
    # returned ones agree between the engines (measured 3e-15 relative).
    p = np.array(
        [
            [0.05, 0.5, 0.3, 0.2, 1.0],  # fine
            [6.15e-4, 0.4809, 0.0, 0.0, 0.0],  # Isp 1600 s from 7000 km: 33.9 % spent
            [0.05, 0.5, 0.3, 1.2, 0.0],  # hyperbolic start: no escape needed
            [0.05, -1.0, 0.3, 0.2, 0.0],  # negative exhaust velocity
            [1e-8, 0.5, 0.0, 0.5, 0.0],  # elliptic, 4e6 revolutions (see below)
            [0.01, 1.5, 0.7, 0.5, 4.0],  # fine
        ]
    )
    bound = np.array([1.0, 0.3, 1.0, 1.0, 1.0, 1.0])
    r = general(p, engine=engine, max_propellant_fraction=bound, throw=False)
    S = ej.Status
    expected = [S.ok, S.propellant_exhausted, S.no_escape_needed, S.invalid_input]
    # Integrated directly (diffrax), the elliptic start at eps 1e-8 is over the budget;
    # the multi-revolution engine's macro steps for elliptic starts solve it.
    expected += [S.ok if engine == "auto" else S.budget_exceeded, S.ok]
    assert np.asarray(r.status).tolist() == [int(x) for x in expected]
    ok = np.asarray(r.status) == 0
    for q in (*Q, "flight_path_angle"):
        values = np.asarray(getattr(r, q))
        assert np.all(np.isfinite(values[ok])) and np.all(np.isnan(values[~ok])), q
    both = ok & (np.arange(len(p)) != 4)
    alone = general(p[both], engine="diffrax")
    for q in Q:
        np.testing.assert_allclose(getattr(r, q)[both], getattr(alone, q), rtol=1e-12, err_msg=q)


def test_engines_report_the_step_budget_alike():
    # Below `solve`'s budget check, at the engine: a trajectory that needs more than
    # `max_steps` (and one whose field is NaN, whose steps are all rejected) stops there
    # with `max_steps_reached` in both engines; no engine reports `solver_failed` for a
    # NaN field (diffrax and the fast engine both reject a step with a non-finite error).
    import diffrax as dfx
    import equinox as eqx

    rows = jnp.array(
        [[0.5, 0.5, 0.3, 0.2, 1.0], [1e-3, 0.5, 0.3, 0.2, 1.0], [np.nan, 0.5, 0.3, 0.2, 1.0]]
    )
    controller = dfx.PIDController(rtol=1e-13, atol=1e-13)
    runs = [
        DiffraxEngine(ej.Energy(), dfx.Dopri8(), controller, 60),
        FastEngine(1e-13, 1e-13, 60),
    ]
    problem = ej.Problem.from_rows(rows, PARAMETERS)
    out = [np.asarray(eqx.filter_jit(lambda run, x: run(x))(run, problem)) for run in runs]
    col = COLUMNS.index
    budget = int(ej.Status.max_steps_reached)
    for o in out:
        assert o[:, col("code")].tolist() == [0, budget, budget]
        assert o[:, col("num_steps")].tolist()[1:] == [60, 60]
    np.testing.assert_allclose(out[0][0], out[1][0], rtol=1e-13)


def test_default_tolerance_meets_the_target_from_an_eccentric_apoapsis():
    # The box's worst start (e0 = 0.8 at apoapsis; accuracy_general.py) at eps = 3e-5,
    # N = 4,300 revolutions: at uniform 1e-13 (the diffrax engine's default) the radius
    # is 2.1e-9 off, the angle 1.8e-9 rad (measured with this engine); the default law
    # tightens the tolerance to 4.1e-14 there, and the error falls to 3.1e-10 (radius)
    # and 2.6e-10 rad. Reference: the same engine at 1e-15 (within 6.9e-11 of diffrax at 1e-15 over
    # the box: benchmarks/calibrate_general.py).
    p = np.array([[3e-5, 0.0, 0.0, 0.8, np.pi], [3e-5, 3.0, 0.0, 0.8, np.pi]])
    law = np.asarray(_estimates.tolerance_for_accuracy_general(*p.T, 1e-9, 1e-13))
    np.testing.assert_allclose(law, 4.095e-14, rtol=1e-3)
    r = general(p)
    ref = general(p, rtol=1e-15, atol=1e-15, max_steps=2**26)
    for q in Q[:5]:
        np.testing.assert_allclose(getattr(r, q), getattr(ref, q), rtol=1e-9, atol=0, err_msg=q)
    np.testing.assert_allclose(r.flight_path_angle, ref.flight_path_angle, rtol=0, atol=1e-9)


def test_tolerance_law():
    law = _estimates.tolerance_for_accuracy_general
    # From a circle the law tracks the revolutions alone: accuracy / (0.5 N).
    eps = np.array([1e-5, 1e-3, 1e-1])
    n = np.asarray(_estimates.estimated_revolutions_general(eps, 0.0, 0.0, 0.0, 0.0))
    np.testing.assert_allclose(law(eps, 0.0, 0.0, 0.0, 0.0, 1e-9), 1e-9 / (0.5 * n), rtol=1e-14)
    # Tighter with eccentricity, never outside [1e-15, ceiling].
    tol = np.asarray(law(1e-4, 0.0, 0.0, np.array([0.0, 0.4, 0.8]), np.pi, 1e-9))
    assert np.all(np.diff(tol) < 0)
    assert float(law(1e-9, 0.0, 0.0, 0.8, np.pi, 1e-9)) == 1e-15
    assert float(law(1.0, 0.0, 0.0, 0.0, 0.0, 1e-3, 1e-6)) == 1e-6
    # The default (ceiling 1e-13): the standard sweep's circular starts (eps >= 1.1e-5)
    # all run at 1e-13, the seed's default.
    assert float(law(1.1e-5, 0.0, 0.0, 0.0, 0.0, _solve.DEFAULT_ACCURACY, 1e-13)) == 1e-13


def test_propellant_bound():
    # Isp 1600 s spends 33.9 % at the seed's case: a 30 % tank runs dry first; at
    # a = 0.5 m/s^2 the spiral costs 24.0 % (measured). Both formulations say so;
    # neither returns a truncated result.
    a, r0, c = 0.005, 7.0e6, 1600 * 9.80665
    for form in (ej.ArcLength(), ej.Cartesian()):
        r = ej.solve(
            np.array([a, 100 * a]),
            r0,
            exhaust_velocity=c,
            max_propellant_fraction=0.3,
            formulation=form,
        )
        assert np.asarray(r.status).tolist() == [int(ej.Status.propellant_exhausted), 0]
        assert np.isnan(float(r.radius[0])) and float(r.propellant_fraction[1]) < 0.3
    # Per-element bounds: the Cartesian run goes to the largest, each element is checked
    # against its own.
    for form in (ej.ArcLength(), ej.Cartesian()):
        bounds = np.array([0.3, 1.0])
        r = ej.solve(a, r0, exhaust_velocity=c, max_propellant_fraction=bounds, formulation=form)
        assert np.asarray(r.status).tolist() == [int(ej.Status.propellant_exhausted), 0]
        assert float(r.propellant_fraction[1]) == pytest.approx(0.3388438, abs=1e-7)
    with pytest.raises(ej.EscapeSolveError, match="propellant runs out"):
        ej.solve(a, r0, exhaust_velocity=c, max_propellant_fraction=0.3)
    with pytest.raises(ValueError, match=r"max_propellant_fraction must be in \(0, 1\]"):
        ej.solve(a, r0, exhaust_velocity=c, max_propellant_fraction=1.5)


def test_units_are_converted():
    import pint

    u = pint.UnitRegistry()
    plain = ej.solve(0.005, 7.0e6, exhaust_velocity=15690.64, v_inf=500.0, eccentricity=0.1)
    with_units = ej.solve(
        0.005,
        7.0e6,
        exhaust_velocity=15.69064 * u.km / u.s,
        v_inf=0.5 * u.km / u.s,
        eccentricity=0.1 * u.dimensionless,
        true_anomaly=0.0 * u.deg,
    )
    for q in Q:
        np.testing.assert_allclose(getattr(with_units, q), getattr(plain, q), rtol=1e-13)
    with pytest.raises(ValueError, match="exhaust_velocity has unit"):
        ej.solve(0.005, 7.0e6, exhaust_velocity=1.0 * u.s)


# --- derivatives ------------------------------------------------------------------------

TIGHT = {"rtol": 1e-14, "atol": 1e-14}
GRAD_P = np.array([[0.05, 0.5, 0.3, 0.2, 1.0], [0.01, 1.5, 0.7, 0.5, 4.0]])
GRAD_NAMES = ("delta_v", "radius", "revolutions", "time", "propellant_fraction")


def _outputs(p):
    r = ej.solve(
        p[:, 0],
        1.0,
        1.0,
        exhaust_velocity=1 / p[:, 1],
        v_inf=p[:, 2],
        eccentricity=p[:, 3],
        true_anomaly=p[:, 4],
        **TIGHT,
    )
    return jnp.stack([getattr(r, q) for q in GRAD_NAMES])


def test_jacobian_matches_richardson_differences():
    # With respect to every parameter (eps, kappa, lam, e0, nu0); central differences at
    # h, h/2, h/4 with two Richardson levels. The eps step is 1/16 of the ripple period
    # 8 pi eps^2; the others are 1e-3, a small fraction of the change that turns the
    # final phase by a revolution (about 8 pi eps in kappa). Measured: 8e-11 at worst.
    p = GRAD_P
    n = len(p)
    jac = np.asarray(jax.jacfwd(_outputs)(jnp.asarray(p)))
    jac = np.stack([jac[:, i, i, :] for i in range(n)], 1)  # (outputs, n, params)
    h = np.full(p.shape, 1e-3)
    h[:, 0] = np.minimum(8 * np.pi * p[:, 0] ** 2 / 16, p[:, 0] * 1e-3)
    steps = (1.0, 0.5, 0.25)
    rows = []
    for j in range(5):
        for k in steps:
            for s in (-1, 1):
                shifted = p.copy()
                shifted[:, j] += s * k * h[:, j]
                rows.append(shifted)
    f = np.asarray(_outputs(jnp.asarray(np.concatenate(rows))))
    f = f.reshape(len(GRAD_NAMES), 5, len(steps), 2, n)
    d = [(f[:, :, i, 1] - f[:, :, i, 0]) / (2 * k * h.T[None]) for i, k in enumerate(steps)]
    d1 = [(4 * d[i + 1] - d[i]) / 3 for i in range(2)]
    fd = ((16 * d1[1] - d1[0]) / 15).transpose(0, 2, 1)
    rel = np.abs(jac / fd - 1)
    assert np.all(rel <= 1e-6), rel.max(axis=1)


def test_grad_equals_jacfwd_and_each_distinct_row_is_solved_once(monkeypatch):
    seen = []
    real = derivative.run_sorted

    def spy(work, run, *args, **kwargs):
        inner = type(run.run.engine).__name__
        seen.append((type(run).__name__, inner, isinstance(work, jax.core.Tracer), work.shape))
        return real(work, run, *args, **kwargs)

    p = jnp.asarray(np.concatenate([GRAD_P, GRAD_P[:1]]))  # a repeated row
    monkeypatch.setattr(derivative, "run_sorted", spy)
    g = jax.grad(lambda p: _outputs(p)[1].sum())(p)
    # The rule ran on the concrete rows, each distinct one once, through the fast engine.
    assert seen == [("WithTangents", "MultirevEngine", False, (2, 5))]
    jf = jax.jacfwd(lambda p: _outputs(p)[1])(p)
    np.testing.assert_allclose(g, jnp.einsum("nmj->mj", jf), rtol=1e-12)
    np.testing.assert_array_equal(g[0], g[2])


def test_eager_jvp_carries_one_tangent_along_each_rows_direction(monkeypatch):
    # An eager jax.jvp hands the rule concrete tangents: each trajectory then carries one
    # tangent, along its own row of the direction (the work holds the rows and the
    # directions, 2 x 5 columns), not one per parameter; the same derivative as the
    # Jacobian's (jacfwd, one tangent per parameter) times the direction.
    seen = []
    real = derivative.run_sorted

    def spy(work, run, *args, **kwargs):
        inner = type(run.run.engine).__name__
        seen.append((type(run).__name__, inner, isinstance(work, jax.core.Tracer), work.shape))
        return real(work, run, *args, **kwargs)

    p = jnp.asarray(GRAD_P)
    dp = jnp.asarray([[1e-3, 0.1, 0.2, 0.05, 0.3], [2e-4, -0.2, 0.1, 0.1, -0.5]])
    plain, jf = _outputs(p), jax.jacfwd(_outputs)(p)
    monkeypatch.setattr(derivative, "run_sorted", spy)
    out, t = jax.jvp(_outputs, (p,), (dp,))
    assert seen == [("AlongTangent", "MultirevEngine", False, (2, 10))]
    # The primal, compiled with its tangent (rounded otherwise than the solve's).
    np.testing.assert_allclose(out, plain, rtol=1e-12)
    n = np.arange(len(GRAD_P))
    np.testing.assert_allclose(t, jnp.einsum("mnj,nj->mn", jf[:, n, n], dp), rtol=1e-11)


def test_jit_matches_eager():
    p = jnp.asarray(GRAD_P)
    np.testing.assert_allclose(jax.jit(_outputs)(p), _outputs(p), rtol=1e-13)


# --- closed forms, compare ---------------------------------------------------------------


def test_closed_forms_are_not_applicable_away_from_the_seed():
    kw = {"exhaust_velocity": np.array([np.inf, 2.0, np.inf, np.inf])}
    kw["v_inf"] = np.array([0.0, 0.0, 0.3, 0.0])
    kw["eccentricity"] = np.array([0.0, 0.0, 0.0, 0.2])
    r = ej.battin(0.01, 1.0, 1.0, **kw)
    assert np.asarray(r.status).tolist() == [0, 6, 6, 6]
    assert np.isfinite(float(r.radius[0])) and np.all(np.isnan(np.asarray(r.radius)[1:]))
    assert float(r.propellant_fraction[0]) == 0.0
    # The corrected forms cover a finite exhaust velocity from a circular start too
    # (kappa = 0.5 here; escape_jax._workflows.fit_kappa), not v_inf > 0 or an elliptic start.
    r = ej.corrected(0.01, 1.0, 1.0, **kw)
    assert np.asarray(r.status).tolist() == [0, 0, 6, 6]
    assert np.all(np.isfinite(np.asarray(r.radius)[:2])) and np.all(np.isnan(r.radius[2:]))
    assert float(r.propellant_fraction[0]) == 0.0 and float(r.propellant_fraction[1]) > 0
    assert "not applicable" in ej.Status.outside_validity.message
    c = ej.compare(0.01, 1.0, 1.0, **kw)
    assert np.asarray(c.numeric.status).tolist() == [0, 0, 0, 0]
    assert np.asarray(c.battin.status).tolist() == [0, 6, 6, 6]
    assert float(c.numeric.propellant_fraction[1]) > 0
    assert np.all(np.isnan(np.asarray(c.relative_error["radius"])[1:]))
    assert abs(float(c.corrected_relative_error["delta_v"][1])) < 1e-3
    assert np.all(np.isnan(np.asarray(c.corrected_relative_error["radius"])[2:]))


# --- the command line -------------------------------------------------------------------


def _cli_json(capsys, *argv):
    import json

    from escape_jax.cli import main

    assert main(["solve", *argv, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def test_cli_dimensionless_flags_are_the_parameters(capsys):
    # With --mu 1 --r0 1: --a is eps, --exhaust-velocity 1/kappa, --v-inf lambda.
    out = _cli_json(
        capsys,
        *("--a", "0.05", "--r0", "1", "--mu", "1", "--exhaust-velocity", "2", "--v-inf", "0.5"),
        *("--ecc", "0.3", "--true-anomaly", "1.2"),
    )
    r = general([0.05, 0.5, 0.5, 0.3, 1.2])
    for q in (*ej.FIELDS, "propellant_fraction"):
        assert out["numeric"][q] == float(getattr(r, q)), q
    assert out["inputs"] == {
        "a": 0.05,
        "r0": 1.0,
        "mu": 1.0,
        "exhaust_velocity": 2.0,
        "v_inf": 0.5,
        "eccentricity": 0.3,
        "true_anomaly": 1.2,
    }
    assert out["battin_valid"] is False
    for block in ("battin", "corrected", "relative_error", "corrected_relative_error"):
        assert all(v is None for v in out[block].values()), block
    assert out["units"]["propellant_fraction"] == "1"
    assert out["units"]["exhaust_velocity"] == "m/s"


def test_cli_thrust_mass_and_isp_give_the_regression_case(capsys):
    # 5 mN on 1 kg is a = 0.005 m/s^2; Isp 1600 s is c = 1600 * 9.80665 m/s: the
    # planning check's 29.014 r0, 59.09 revolutions, 33.9 % of the mass.
    out = _cli_json(capsys, "--thrust", "5mN", "--mass", "1kg", "--r0", "7000km", "--isp", "1600")
    assert out["inputs"]["a"] == pytest.approx(0.005, rel=1e-15)
    assert out["inputs"]["exhaust_velocity"] == pytest.approx(1600 * 9.80665, rel=1e-15)
    assert out["numeric"]["radius"] / 7e6 == pytest.approx(29.014, abs=5e-4)
    assert out["numeric"]["revolutions"] == pytest.approx(59.09, abs=5e-3)
    assert out["numeric"]["propellant_fraction"] == pytest.approx(0.339, abs=5e-4)
    same = _cli_json(
        capsys,
        *("--a", "5mm/s^2", "--r0", "7000km", "--exhaust-velocity", f"{1.6 * 9.80665}km/s"),
    )
    assert same["numeric"]["radius"] == pytest.approx(out["numeric"]["radius"], rel=1e-12)


def test_cli_v_inf_and_angle_units(capsys):
    base = ("--a", "0.05", "--r0", "1", "--mu", "1", "--ecc", "0.2")
    deg = _cli_json(capsys, *base, "--true-anomaly", "90deg", "--v-inf", "0.4")
    rad = _cli_json(capsys, *base, "--true-anomaly", f"{math.pi / 2}", "--v-inf", "0.4")
    assert deg["inputs"]["true_anomaly"] == pytest.approx(math.pi / 2, rel=1e-15)
    assert deg["numeric"] == pytest.approx(rad["numeric"], rel=1e-12)
    km = _cli_json(capsys, "--a", "0.005", "--r0", "7000km", "--v-inf", "1km/s")
    m = _cli_json(capsys, "--a", "0.005", "--r0", "7000km", "--v-inf", "1000")
    assert km["numeric"] == m["numeric"] and km["inputs"]["v_inf"] == 1000.0
    # A positive target speed costs more than zero energy.
    zero = _cli_json(capsys, "--a", "0.005", "--r0", "7000km")
    assert km["numeric"]["delta_v"] > zero["numeric"]["delta_v"]


def test_cli_table_and_errors(capsys):
    from escape_jax.cli import main

    assert main(["solve", "--a", "0.05", "--r0", "1", "--mu", "1", "--isp", "1"]) == 0
    text = capsys.readouterr().out
    assert "propellant fraction" in text and "not applicable" in text
    for argv, message in [
        (["--r0", "1", "--mu", "1"], "--a, or --thrust with --mass"),
        (["--a", "1", "--thrust", "1N", "--mass", "1", "--r0", "1"], "not both"),
        (["--thrust", "1 lbf", "--mass", "1", "--r0", "7000km"], "thrust: unknown unit 'lbf'"),
        (["--a", "0.01", "--r0", "1", "--mu", "1", "--ecc", "-0.1"], "eccentricity must be"),
        (["--a", "0.01", "--r0", "1", "--mu", "1", "--ecc", "1.2"], "eccentricity=1.2"),
        (["--a", "0.01", "--r0", "1", "--mu", "1", "--isp", "0"], "isp must be positive"),
        (["--a", "0.01", "--r0", "1", "--mu", "1", "--v-inf", "-1"], "v_inf must be"),
    ]:
        assert main(["solve", *argv]) == 2, argv
        err = capsys.readouterr().err
        assert message in err and err.count("\n") == 1, (argv, err)


def test_rows_are_deduplicated_and_sorted_by_estimated_cost(monkeypatch):
    seen = []
    real = derivative.run_sorted

    def spy(work, run, bucket_size, devices, key=None, **kwargs):
        seen.append((np.asarray(work), key))
        return real(work, run, bucket_size, devices, key, **kwargs)

    monkeypatch.setattr(derivative, "run_sorted", spy)
    p = np.array(
        [
            [0.2, 0.5, 0.0, 0.0, 0.0],
            [0.01, 0.5, 0.0, 0.5, 3.0],
            [0.2, 0.5, 0.0, 0.0, 0.0],
            [0.05, 0.5, 0.3, 0.1, 0.0],
        ]
    )
    r = general(p)
    ((work, key),) = seen
    assert work.shape == (3, 5)  # three distinct rows
    cost = np.asarray(_estimates.estimated_steps_general(*work.T))
    assert np.all(np.diff(cost) <= 0) and np.all(np.diff(key) >= 0)
    np.testing.assert_allclose(key, 1 / cost, rtol=1e-15)
    np.testing.assert_array_equal(r.radius[0], r.radius[2])


def test_one_bad_propellant_bound_does_not_spoil_the_batch():
    # The Cartesian run's time bound comes from the valid elements only.
    kwargs = dict(formulation=ej.Cartesian(), exhaust_velocity=3e4, throw=False)
    batch = ej.solve([0.3, 0.3], 7e6, max_propellant_fraction=[0.9, np.nan], **kwargs)
    alone = ej.solve(0.3, 7e6, max_propellant_fraction=0.9, **kwargs)
    assert list(np.asarray(batch.status)) == [0, ej.Status.invalid_input]
    np.testing.assert_allclose(np.asarray(batch.radius)[0], float(alone.radius), rtol=1e-12)
