"""Bad input gets a clear error naming the argument and its value; batches report status."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import escape_jax as ej


@pytest.mark.parametrize("value", [0.0, -1.0, float("nan"), float("inf")])
@pytest.mark.parametrize("name", ["a", "r0", "mu"])
def test_bad_scalar_names_argument_and_value(name, value):
    args = {"a": 0.01, "r0": 1.0, "mu": 1.0}
    args[name] = value
    pattern = rf"{name} must be positive and finite, got {name}={value!r}"
    with pytest.raises(ValueError, match=pattern.replace("(", r"\(").replace(")", r"\)")):
        ej.solve(**args)
    with pytest.raises(ValueError, match=name):
        ej.battin(**args)


def test_wrong_shapes():
    with pytest.raises(ValueError, match=r"must broadcast .* a\(2,\), r0\(3,\), mu\(\)"):
        ej.solve(np.ones(2), np.ones(3), 1.0)
    with pytest.raises(ValueError, match="a must be a number or an array, got a="):
        ej.solve([[1.0, 2.0], [3.0]], 1.0, 1.0)
    with pytest.raises(ValueError, match="r0 must be real numbers, got r0='far'"):
        ej.solve(0.01, "far", 1.0)


def test_batch_reports_status_and_keeps_good_elements():
    a = np.array([0.01, -1.0, np.nan, 0.2])
    r = ej.solve(a, 1.0, 1.0)
    status = np.asarray(r.status)
    assert list(status) == [
        ej.Status.ok,
        ej.Status.invalid_input,
        ej.Status.invalid_input,
        ej.Status.ok,
    ]
    assert np.all(np.isnan(np.asarray(r.radius)[1:3]))
    good = ej.solve(np.array([0.01, 0.2]), 1.0, 1.0)
    np.testing.assert_array_equal(np.asarray(r.radius)[[0, 3]], good.radius)
    assert list(r.messages())[1] == ej.Status.invalid_input.message


def test_batch_with_throw_raises_naming_element():
    with pytest.raises(
        ValueError,
        match=r"a must be positive and finite, got a\[1\]=-1.0 "
        r"\(1 of 3 elements invalid\)",
    ):
        ej.solve(np.array([0.01, -1.0, 0.2]), 1.0, 1.0, throw=True)


def test_step_budget_is_refused_with_revolutions_and_how_to_raise():
    # Direct integration of 40 million revolutions is over the default budget ...
    with pytest.raises(
        ValueError,
        match=r"eps=1e-09 needs about 39,788,737 revolutions.*"
        r"max_steps=16,777,216.*Pass max_steps=",
    ):
        ej.solve(1e-9, 1.0, 1.0, engine="fast")
    r = ej.solve(np.array([1e-9, 0.01]), 1.0, 1.0, engine="fast")
    assert list(np.asarray(r.status)) == [ej.Status.budget_exceeded, ej.Status.ok]
    # ... and the multi-revolution engine's own estimate (about 3e4 steps) is what it
    # checks: under a budget of 10^4 the same refusal, naming its estimate.
    with pytest.raises(ValueError, match=r"eps=1e-09 .* roughly [2-4][0-9],[0-9]{3} integrator"):
        ej.solve(1e-9, 1.0, 1.0, engine="multirev", max_steps=10_000)


def test_truncated_integration_is_never_returned():
    import diffrax as dfx

    # A controller forced to tiny steps hits max_steps: no number comes back.
    slow = dfx.PIDController(rtol=1e-13, atol=1e-13, dtmax=1e-4)
    with pytest.raises(ej.EscapeSolveError, match="max_steps"):
        ej.solve(1.0, 1.0, 1.0, controller=slow, max_steps=300)
    r = ej.solve(np.array([1.0]), 1.0, 1.0, controller=slow, max_steps=300)
    assert int(r.status[0]) == ej.Status.max_steps_reached
    assert np.isnan(float(r.radius[0]))


def test_bad_options():
    with pytest.raises(ValueError, match="max_steps must be a positive integer, got max_steps=0"):
        ej.solve(0.01, 1.0, 1.0, max_steps=0)
    with pytest.raises(ValueError, match="bucket_size must be a positive integer"):
        ej.solve(0.01, 1.0, 1.0, bucket_size=-2)
    with pytest.raises(ValueError, match="unknown body 'vulcan'; known bodies: "):
        ej.body_mu("vulcan")


@pytest.mark.parametrize(
    "name, value", [("atol", -1.0), ("rtol", 1.0), ("rtol", 0.0), ("atol", float("nan"))]
)
def test_bad_tolerance_is_refused_not_integrated(name, value):
    # A negative atol used to integrate and return a wrong radius (0.9% off).
    with pytest.raises(ValueError, match=f"{name} must be a number between 0 and 1.*{name}="):
        ej.solve(0.01, 1.0, 1.0, **{name: value})


def test_bad_fit_settings_are_refused_before_any_solve():
    with pytest.raises(ValueError, match="samples must be an integer of at least 21 .*samples=0"):
        ej.fit_corrections(samples=0)
    with pytest.raises(ValueError, match="holdout must be an integer >= 1, got holdout=0"):
        ej.fit_corrections(holdout=0)
    with pytest.raises(ValueError, match="eps_range must be .* got eps_range=\\(0.1, 0.01\\)"):
        ej.fit_corrections((0.1, 0.01))


def test_refuses_float32():
    jax.config.update("jax_enable_x64", False)
    try:
        with pytest.raises(RuntimeError, match="64-bit floats are disabled"):
            ej.solve(0.01, 1.0, 1.0)
    finally:
        jax.config.update("jax_enable_x64", True)


def test_jitted_solve_failure_names_the_status():
    import equinox as eqx

    # Under jit the status is known only at run time; the error still says which. At
    # rtol 1e-16, eps = 1e-3 takes 1,760 steps: over a budget of 1,000 that its estimate
    # (752) passes.
    f = eqx.filter_jit(
        lambda a: ej.solve(a, 1.0, 1.0, throw=True, rtol=1e-16, atol=1e-16, max_steps=1000).radius
    )
    assert np.isfinite(float(f(0.1)))
    with pytest.raises(eqx.EquinoxRuntimeError, match="reached max_steps before escape"):
        f(1e-3)
    with pytest.raises(eqx.EquinoxRuntimeError, match="positive, finite, normal float64"):
        f(-1.0)
    with pytest.raises(eqx.EquinoxRuntimeError, match="exceed the step budget"):
        f(1e-5)


def test_an_engine_of_ones_own():
    from escape_jax._engines.fast import FastEngine

    class Halved(ej.AbstractEngine):
        """The fast engine, with every radius halved: proves the engine is the one used."""

        inner: FastEngine

        def __call__(self, problem):
            return self.inner(problem).at[:, 1].multiply(0.5)

        def estimated_steps(self, problem):
            return self.inner.estimated_steps(problem)

    eps = np.array([0.01, 0.02])
    ours = ej.solve(eps, 1.0, 1.0, engine=Halved(FastEngine(1e-13, 1e-13, 2**24)))
    np.testing.assert_array_equal(2 * np.asarray(ours.radius), ej.solve(eps, 1.0, 1.0).radius)


def test_an_engine_in_the_seeds_interface_runs_through_its_adapter():
    # An engine written for eps alone (seven columns: path, radius, time, revolutions,
    # flight-path angle, steps, code), as before the one problem description: through
    # `EpsEngine` it gives the fast engine's results bit for bit.
    from escape_jax._engines.fast import fast_solve

    def old(eps):
        return fast_solve(eps, 1e-13, 1e-13, 2**24)[:, jnp.array([0, 1, 2, 4, 5, 7, 8])]

    eps = np.array([0.01, 0.02])
    ours = ej.solve(eps, 1.0, 1.0, engine=ej.EpsEngine(old))
    fast = ej.solve(eps, 1.0, 1.0, engine="fast")
    for name in (*ej.FIELDS, "propellant_fraction", "num_steps", "status"):
        np.testing.assert_array_equal(getattr(ours, name), getattr(fast, name), err_msg=name)
    with pytest.raises(ValueError, match="runs the seed's case only .* lam"):
        ej.solve(eps, 1.0, 1.0, v_inf=0.1, engine=ej.EpsEngine(old))


def test_an_exhaust_velocity_too_small_for_any_escape_is_refused_at_once():
    # Tangential thrust never lowers the perigee, so the delta-v is at least the
    # impulsive burn there: (sqrt(2) - 1) v0 = 3,125.7 m/s from 7000 km. The propellant
    # gives at most c ln(1/(1 - f)), and float64 leaves at least 2^-53 of the mass: c ln
    # 2^53 = 36.7 c. At 1 and 3 m/s the mass ratio leaves float64 (the integration used
    # to run its whole step budget and report max_steps_reached); each element gets its
    # status without spoiling the valid one beside it.
    v0 = np.sqrt(ej.MU_EARTH / 7e6)
    from escape_jax._core.inputs import impulsive_delta_v

    np.testing.assert_allclose(float(impulsive_delta_v(7e6, ej.MU_EARTH)), (2**0.5 - 1) * v0)
    c = np.array([1.0, 3.0, 3000.0, 100.0])
    bound = np.array([1.0, 1.0, 0.5, 1.0])  # 3000 m/s with half the mass: 2,079 m/s
    r = ej.solve(0.005, 7e6, exhaust_velocity=c, max_propellant_fraction=bound, throw=False)
    S = ej.Status
    assert np.asarray(r.status).tolist() == [S.propellant_exhausted] * 3 + [S.ok]
    alone = ej.solve(0.005, 7e6, exhaust_velocity=100.0)
    assert float(r.delta_v[3]) == float(alone.delta_v) >= (2**0.5 - 1) * v0
    with pytest.raises(ValueError, match=r"exhaust_velocity=3.0 m/s is too small .* 3,125.68 "):
        ej.solve(0.005, 7e6, exhaust_velocity=3.0)
    with pytest.raises(ValueError, match=r"max_propellant_fraction=0.5 allows m0/m = 2, a delta-v"):
        ej.solve(0.005, 7e6, exhaust_velocity=3000.0, max_propellant_fraction=0.5)


def test_the_impulsive_delta_v_bounds_every_spiral():
    # The bound against solves from eccentric starts, to v_inf > 0 (mu = r0 = 1), and its
    # limit: at large eps the spiral is nearly a burn at the start (a perigee here).
    from escape_jax._core.inputs import impulsive_delta_v

    e = np.array([0.0, 0.5, 0.5, 0.9, 0.0])
    nu = np.array([0.0, 0.0, 2.0, 3.0, 0.0])
    v = np.array([0.0, 0.3, 0.0, 0.5, 0.0])
    a = np.array([0.05, 0.05, 0.05, 0.01, 1e3])
    kw = dict(eccentricity=e, true_anomaly=nu, v_inf=v)
    r = ej.solve(a, 1.0, 1.0, exhaust_velocity=5.0, **kw)
    least = np.asarray(impulsive_delta_v(1.0, 1.0, e, nu, v))
    assert np.all(np.asarray(r.delta_v) > least), (r.delta_v, least)
    np.testing.assert_allclose(float(r.delta_v[-1]), 2**0.5 - 1, rtol=2e-3)


def test_the_macro_step_budget_rises_with_max_steps(monkeypatch):
    # Below eps of about 1e-11 the multi-revolution engine's macro steps grow like 1/eps
    # (about 6,700 at 3e-14): a fixed macro budget of 4096 failed there with "raise
    # max_steps", which changed nothing. Its budget now follows max_steps, a macro step
    # costing 13 evaluations of dX/dk of 32 micro steps. Cheaply: at eps = 1e-6 the macro
    # phase takes 12 steps; with the floor lowered to 4, max_steps = 4096 pays for 9 (the
    # run stops short, max_steps_reached) and 2^14 for 39 (it escapes, to the radius of
    # the solve at the default budget).
    from escape_jax._core.problem import Problem
    from escape_jax._engines import multirev
    from escape_jax._engines.fast import FastEngine
    from escape_jax._engines.multirev_engine import MultirevEngine
    from escape_jax._physics.formulation import COL

    monkeypatch.setenv("ESCAPE_JAX_NO_EXECUTABLE_CACHE", "1")  # (the patch is traced)
    monkeypatch.setattr(multirev, "MAX_MACRO_STEPS", 4)
    assert multirev.macro_budget(4096) == 9 and multirev.macro_budget(2**14) == 39
    assert multirev.macro_budget(2**24) == 2**24 // 416
    problem = Problem(eps=jnp.array([1e-6]))
    codes = []
    for max_steps in (4096, 2**14):
        out = MultirevEngine(FastEngine(1e-13, 1e-13, max_steps, "dopri8"))(problem)
        codes.append(int(out[0, COL["code"]]))
    assert codes == [ej.Status.max_steps_reached, ej.Status.ok]
    reference = ej.solve(1e-6, 1.0, 1.0, engine="multirev")
    np.testing.assert_allclose(float(out[0, COL["radius"]]), float(reference.radius), rtol=1e-12)
