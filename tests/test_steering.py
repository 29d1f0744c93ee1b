"""Steering laws: the thrust pointed otherwise than along the velocity.

References: the exact solution of constant radial thrust from a circular orbit (derived
below, by quadrature), the Cartesian integration in time through diffrax (which shares
no equations with the energy system the fast engine runs), tangential thrust (the laws
that reduce to it), and central differences for the derivatives.
"""

import astropy.units as u
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import quad

import escape_jax as ej


QUANTITIES = ("path", "radius", "time", "delta_v", "revolutions")


def _columns(r):
    return {q: np.asarray(getattr(r, q)) for q in (*QUANTITIES, "flight_path_angle")}


def _assert_close(actual, expected, rtol, angle_atol):
    for q in QUANTITIES:
        np.testing.assert_allclose(actual[q], expected[q], rtol=rtol, atol=0, err_msg=q)
    np.testing.assert_allclose(
        actual["flight_path_angle"], expected["flight_path_angle"], rtol=0, atol=angle_atol
    )


def radial_exact(eps: float, lam: float) -> dict:
    """Constant radial acceleration `eps` from the circular orbit `r = 1` (`mu = 1`) to
    the energy `lam^2/2`, exactly.

    The thrust has no torque, so `h = r v_theta = 1`; it has the potential `-eps r`, so
    `v^2/2 - 1/r - eps r = -1/2 - eps`. Then `v_r^2 = (r - 1)(2 eps r^2 - r + 1)/r^2`,
    positive beyond `r = 1` for every `r` iff `eps > 1/8` (Tsien 1953), and the Kepler
    energy `v^2/2 - 1/r = -1/2 - eps + eps r` reaches `lam^2/2` at `R = 1 + (1 +
    lam^2)/(2 eps)`. With `r = 1 + u^2` (which removes the square-root singularity at
    the start), `q = 2 eps r^2 - r + 1`:
    `t = int 2 r/sqrt(q) du`, `theta = int 2/(r sqrt(q)) du` (`dtheta = dt/r^2`),
    `s = int 2 sqrt(u^2 q + 1)/sqrt(q) du` (`v = sqrt((r - 1) q + 1)/r`), from 0 to
    `U = sqrt(R - 1)`; `tan(gamma) = v_r/v_theta = U sqrt(q(R))` at the end.
    """
    radius = 1.0 + (1.0 + lam * lam) / (2.0 * eps)
    top = np.sqrt(radius - 1.0)

    def q(u):
        r = 1.0 + u * u
        return 2.0 * eps * r * r - r + 1.0

    def integral(f):
        return quad(f, 0.0, top, epsabs=0.0, epsrel=2e-14, limit=200)[0]

    time = integral(lambda u: 2.0 * (1.0 + u * u) / np.sqrt(q(u)))
    theta = integral(lambda u: 2.0 / ((1.0 + u * u) * np.sqrt(q(u))))
    path = integral(lambda u: 2.0 * np.sqrt(u * u * q(u) + 1.0) / np.sqrt(q(u)))
    return {
        "path": path,
        "radius": radius,
        "time": time,
        "delta_v": eps * time,
        "revolutions": theta / (2.0 * np.pi),
        "flight_path_angle": np.arctan(top * np.sqrt(q(top))),
    }


def test_tangential_is_the_seed_bit_for_bit():
    a = np.array([2e-3, 5e-3, 1e-2])
    seed = ej.solve(a, 7e6)
    tangential = ej.solve(a, 7e6, steering=ej.Tangential())
    for name in (*QUANTITIES, "flight_path_angle", "num_steps", "status"):
        assert np.array_equal(
            np.asarray(getattr(seed, name)), np.asarray(getattr(tangential, name))
        )


def test_radial_thrust_against_its_exact_solution():
    eps = np.array([0.13, 0.2, 0.5, 2.0, 0.13, 0.5, 0.1, 0.124])
    lam = np.array([0.0, 0.0, 0.0, 0.0, 0.5, 1.0, 0.0, 0.0])
    r = ej.solve(eps, 1.0, 1.0, v_inf=lam, steering=ej.Radial(), throw=False)
    status = np.asarray(r.status)
    # Below the critical acceleration 1/8 the spacecraft swings out and back forever.
    assert list(status) == [ej.Status.ok] * 6 + [ej.Status.no_escape] * 2
    exact = [radial_exact(e, v) for e, v in zip(eps[:6], lam[:6])]
    expected = {q: np.array([x[q] for x in exact]) for q in exact[0]}
    got = {q: x[:6] for q, x in _columns(r).items()}
    _assert_close(got, expected, rtol=1e-9, angle_atol=1e-9)


def test_radial_below_its_critical_acceleration_raises_for_a_scalar():
    with pytest.raises(ej.EscapeSolveError, match="no result"):
        ej.solve(0.1, 1.0, 1.0, steering=ej.Radial())


# Each law through the fast engine (its energy system) against the Cartesian run in
# time through diffrax, with a finite exhaust velocity, a hyperbolic target and an
# elliptic start in the batch. At 1 rad from the velocity, from e0 = 0.4, the velocity
# ends turned past the vertical (gamma = 2.02 rad).
_EPS = np.array([0.02, 0.05, 0.01, 0.03])
_CASE = dict(
    exhaust_velocity=np.array([np.inf, 2.0, 1.0, 0.5]),
    v_inf=np.array([0.0, 0.3, 0.0, 0.5]),
    eccentricity=np.array([0.0, 0.0, 0.4, 0.2]),
    true_anomaly=np.array([0.0, 0.0, 1.0, np.pi]),
)


@pytest.mark.parametrize(
    "law",
    [ej.Circumferential(), ej.FixedAngle(np.array([0.3, -0.4, 1.0, 0.6]))],
    ids=["circumferential", "fixed-angle"],
)
def test_fast_engine_against_the_cartesian_run(law):
    fast = ej.solve(_EPS, 1.0, 1.0, steering=law, **_CASE)
    cart = ej.solve(
        _EPS, 1.0, 1.0, steering=law, engine="diffrax", formulation=ej.Cartesian(), **_CASE
    )
    assert np.all(np.asarray(fast.status) == ej.Status.ok)
    assert np.all(np.asarray(cart.status) == ej.Status.ok)
    _assert_close(_columns(fast), _columns(cart), rtol=1e-9, angle_atol=1e-9)


def test_fixed_angle_zero_is_tangential():
    case = {k: v[:2] for k, v in _CASE.items()}
    tangential = ej.solve(_EPS[:2], 1.0, 1.0, **case)
    zero = ej.solve(_EPS[:2], 1.0, 1.0, steering=ej.FixedAngle(0.0), **case)
    _assert_close(_columns(zero), _columns(tangential), rtol=1e-12, angle_atol=1e-12)


class Pitch(ej.AbstractSteering):
    """Thrust at `(1 - k) gamma` above the horizontal: tangential at `k = 0`,
    circumferential at `k = 1` (a law of one's own, with a parameter)."""

    k: float
    energy_rises = True

    def direction(self, r, theta, v_r, v_theta):
        beta = (1.0 - self.k) * jnp.arctan2(v_r, v_theta)
        return jnp.sin(beta), jnp.cos(beta)


class AlongVelocity(ej.AbstractSteering):
    """Tangential thrust written as a law of one's own, not declared energy-raising:
    run in time by the Cartesian formulation."""

    def direction(self, r, theta, v_r, v_theta):
        return 2.0 * v_r, 2.0 * v_theta  # not unit: only the direction counts


def test_a_law_of_ones_own():
    pitch = ej.solve(_EPS[:2], 1.0, 1.0, steering=Pitch(1.0), v_inf=_CASE["v_inf"][:2])
    circ = ej.solve(_EPS[:2], 1.0, 1.0, steering=ej.Circumferential(), v_inf=_CASE["v_inf"][:2])
    _assert_close(_columns(pitch), _columns(circ), rtol=1e-14, angle_atol=1e-14)
    along = ej.solve(_EPS[:2], 1.0, 1.0, steering=AlongVelocity(), v_inf=_CASE["v_inf"][:2])
    tangential = ej.solve(_EPS[:2], 1.0, 1.0, v_inf=_CASE["v_inf"][:2])
    _assert_close(_columns(along), _columns(tangential), rtol=1e-9, angle_atol=1e-9)


def test_derivatives_in_the_law_and_the_inputs():
    # d(delta-v)/d(alpha), d(time)/dk of one's own law, d(delta-v)/da: against central
    # differences (each output depends on its own element's parameters alone).
    alpha = jnp.array([0.2, -0.5, 0.9])
    a = jnp.array([0.02, 0.05, 0.03])
    case = dict(exhaust_velocity=2.0, eccentricity=0.3)

    def delta_v(alpha, a):
        return ej.solve(a, 1.0, 1.0, steering=ej.FixedAngle(alpha), **case).delta_v

    (dv_alpha, dv_a) = jax.jacfwd(lambda x, y: delta_v(x, y), argnums=(0, 1))(alpha, a)
    h = 1e-6
    fd_alpha = (delta_v(alpha + h, a) - delta_v(alpha - h, a)) / (2 * h)
    fd_a = (delta_v(alpha, a + h * a) - delta_v(alpha, a - h * a)) / (2 * h * a)
    np.testing.assert_allclose(np.diag(dv_alpha), fd_alpha, rtol=1e-6)
    np.testing.assert_allclose(np.diag(dv_a), fd_a, rtol=1e-6)
    assert np.count_nonzero(np.asarray(dv_alpha) - np.diag(np.diag(dv_alpha))) == 0

    def time(k):
        return ej.solve(0.05, 1.0, 1.0, steering=Pitch(k)).time

    g = jax.grad(time)(0.5)
    np.testing.assert_allclose(g, (time(0.5 + h) - time(0.5 - h)) / (2 * h), rtol=1e-6)


def test_statuses_and_refusals():
    law = ej.FixedAngle(np.array([0.2, np.nan, 2.0, -np.pi / 2]))
    r = ej.solve(0.05, 1.0, 1.0, steering=law, throw=False)
    assert list(np.asarray(r.status)) == [
        ej.Status.ok,
        ej.Status.invalid_input,
        ej.Status.no_escape,
        ej.Status.no_escape,
    ]
    assert np.isfinite(r.delta_v[0]) and np.all(np.isnan(np.asarray(r.delta_v)[1:]))
    with pytest.raises(ValueError, match=r"steering=FixedAngle\(alpha=2.0\) never escapes"):
        ej.solve(0.05, 1.0, 1.0, steering=ej.FixedAngle(2.0))
    with pytest.raises(ValueError, match=r"steering.alpha must be finite, got steering.alpha="):
        ej.solve(0.05, 1.0, 1.0, steering=ej.FixedAngle(np.inf))
    with pytest.raises(ValueError, match=r"steering must be a steering law.*steering='radial'"):
        ej.solve(0.05, 1.0, 1.0, steering="radial")
    with pytest.raises(ValueError, match="engine='fast'"):
        ej.solve(0.2, 1.0, 1.0, steering=ej.Radial(), engine="fast")
    with pytest.raises(ValueError, match="must broadcast"):
        ej.solve(np.ones(3) * 0.05, 1.0, 1.0, steering=ej.FixedAngle(np.zeros(2)))


def test_angle_quantity_and_broadcast():
    # An angle in degrees is converted; a law's parameter broadcasts against `a`.
    deg = ej.solve(0.05, 1.0, 1.0, steering=ej.FixedAngle(30.0 * u.deg))
    rad = ej.solve(np.array([0.05, 0.05]), 1.0, 1.0, steering=ej.FixedAngle(np.pi / 6))
    assert np.asarray(rad.delta_v).shape == (2,)
    np.testing.assert_allclose(float(deg.delta_v), np.asarray(rad.delta_v), rtol=1e-15)
    with pytest.raises(ValueError, match="steering.alpha has unit"):
        ej.solve(0.05, 1.0, 1.0, steering=ej.FixedAngle(3.0 * u.m))


def test_compare_and_trajectory_take_a_law():
    law = ej.FixedAngle(0.3)
    c = ej.compare(0.05, 1.0, 1.0, steering=law)
    # The closed forms describe thrust along the velocity: not applicable.
    assert int(c.battin.status) == int(c.corrected.status) == ej.Status.outside_validity
    assert np.isnan(float(c.battin.delta_v)) and np.isfinite(float(c.numeric.delta_v))
    # The dense spiral (in time, the Cartesian formulation) ends where solve's does.
    r = ej.solve(0.05, 7e6, steering=law)
    t = ej.trajectory(0.05, 7e6, steering=law)
    np.testing.assert_allclose(t["r"][-1], float(r.radius), rtol=1e-9)
    np.testing.assert_allclose(t["s"][-1], float(r.path), rtol=1e-9)
    np.testing.assert_allclose(t["theta"][-1] / (2 * np.pi), float(r.revolutions), rtol=1e-9)
    assert np.all(np.diff(t["t"]) > 0) and t["t"][0] == 0.0


def test_an_exhaust_velocity_too_small_for_any_law_is_refused_at_once():
    # Any law's delta-v is at least (E1 - E0)/sqrt(2 (E1 + mu/R)) (the energy rises at
    # most at a v; above the surface v^2 <= 2 (E + mu/R)): at c = 1 m/s no propellant
    # reaches it, refused before any integration; and the bound lies below real solves.
    from escape_jax._core.inputs import any_law_delta_v

    law = ej.FixedAngle(0.2)
    r = ej.solve(0.005, 7e6, exhaust_velocity=1.0, steering=law, throw=False)
    assert int(r.status) == ej.Status.propellant_exhausted
    with pytest.raises(ValueError, match=r"at least 2,545.25 m/s \(at the body's surface\)"):
        ej.solve(0.005, 7e6, exhaust_velocity=1.0, steering=law)
    solved = ej.solve(0.005, 7e6, exhaust_velocity=3e4, steering=law)
    assert float(any_law_delta_v(7e6, ej.MU_EARTH)) < float(solved.delta_v)
