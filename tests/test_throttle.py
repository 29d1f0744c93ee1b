"""Throttle laws: thrust on arcs around periapsis, coasting elsewhere.

References: an independent integration of the same piecewise problem with SciPy's
DOP853 and its own event location; continuous thrust (to which `PerigeeArcs(pi)`
reduces); the continuity of the answer as the start orbit approaches a circle (where
the true anomaly is not defined); central differences for the derivative in the
half-width.
"""

import jax
import numpy as np
import pytest
from scipy.integrate import quad, solve_ivp

import escape_jax as ej
from escape_jax._physics.cartesian import kepler_coast


def perigee_arcs_reference(eps, e0, half_width, kappa=0.0, lam=0.0, max_step=np.inf):
    """Tangential thrust on `|nu| <= half_width`, from the periapsis of an orbit of
    eccentricity `e0` (`r = 1` there, `mu = 1`), to the energy `lam^2/2`: DOP853 at
    rtol = atol = 1e-12, arc by arc, each switch located by SciPy's event finder (which
    sees a sign change at step ends only: `max_step` below the shortest coast)."""

    def switching(y):
        x, yy, vx, vy = y[:4]
        r = np.hypot(x, yy)
        c = vx * vx + vy * vy - 1.0 / r
        rv = x * vx + yy * vy
        ex, ey = c * x - rv * vx, c * yy - rv * vy
        return (ex * x + ey * yy) / r - np.hypot(ex, ey) * np.cos(half_width)

    def energy(y):
        return 0.5 * (y[2] ** 2 + y[3] ** 2) - 1.0 / np.hypot(y[0], y[1])

    def field(on):
        def f(t, y):
            x, yy, vx, vy, _, _, tau = y
            r = np.hypot(x, yy)
            v = np.hypot(vx, vy)
            acc = on * eps / (1.0 - eps * kappa * tau)
            return [vx, vy, -x / r**3 + acc * vx / v, -yy / r**3 + acc * vy / v, v,
                    (x * vy - yy * vx) / r**2, on]  # fmt: skip

        return f

    y = np.array([1.0, 0.0, 0.0, np.sqrt(1.0 + e0), 0.0, 0.0, 0.0])
    t, on = 0.0, 1.0
    for _ in range(100_000):
        if on:
            ends = [lambda t, y: energy(y) - 0.5 * lam * lam, lambda t, y: switching(y)]
            ends[0].direction, ends[1].direction = 1, -1
        else:
            ends = [lambda t, y: -switching(y)]
            ends[0].direction = -1
        for e in ends:
            e.terminal = True
        # Skip the switch just located at the start of the arc.
        sol = solve_ivp(field(on), (t, t + 1e7), y, method="DOP853", rtol=1e-12, atol=1e-12,
                        events=ends, first_step=1e-6, max_step=max_step)  # fmt: skip
        t, y = sol.t[-1], sol.y[:, -1]
        if on and sol.t_events[0].size:
            x, yy, vx, vy, s, theta, tau = y
            r = np.hypot(x, yy)
            delta_v = eps * tau if kappa == 0 else -np.log1p(-eps * kappa * tau) / kappa
            gamma = np.arctan2(x * vx + yy * vy, x * vy - yy * vx)
            return {"path": s, "radius": r, "time": t, "delta_v": delta_v,
                    "revolutions": theta / (2 * np.pi), "flight_path_angle": gamma}  # fmt: skip
        on = 1.0 - on
    raise AssertionError("no escape")


class _ApoapsisArcs(ej.AbstractThrottle):
    """Thrust away from periapsis: a law of one's own, with no `on_at`."""

    def switching(self, x, y, vx, vy):
        return -ej.PerigeeArcs(2.0).switching(x, y, vx, vy)


def _columns(r):
    return {q: np.asarray(getattr(r, q)) for q in (*ej.QUANTITIES, "flight_path_angle")}


def test_perigee_arcs_against_an_independent_integration():
    eps, e0 = np.array([2e-2, 1e-2]), np.array([0.7, 0.5])
    hw = np.array([2.0, 1.0])
    kappa = np.array([0.0, 1.0])
    c = np.where(kappa > 0, 1.0 / np.where(kappa > 0, kappa, 1.0), np.inf)
    r = ej.solve(eps, 1.0, 1.0, eccentricity=e0, exhaust_velocity=c,
                 throttle=ej.PerigeeArcs(hw))  # fmt: skip
    assert np.all(np.asarray(r.status) == ej.Status.ok)
    got = _columns(r)
    for i in range(2):
        ref = perigee_arcs_reference(eps[i], e0[i], hw[i], kappa[i])
        for q, value in ref.items():
            tol = dict(rtol=0, atol=1e-8) if q == "flight_path_angle" else dict(rtol=1e-8)
            np.testing.assert_allclose(got[q][i], value, **tol, err_msg=q)
    # Coasting around apoapsis saves propellant: less delta-v than continuous thrust.
    continuous = ej.solve(eps, 1.0, 1.0, eccentricity=e0, exhaust_velocity=c)
    assert np.all(np.asarray(r.delta_v) < np.asarray(continuous.delta_v))
    assert np.all(np.asarray(r.time) > np.asarray(continuous.time))


def test_half_width_pi_is_continuous_thrust():
    kw = dict(eccentricity=0.6, exhaust_velocity=2.0)
    arcs = ej.solve(2e-2, 1.0, 1.0, throttle=ej.PerigeeArcs(np.pi), **kw)
    cont = ej.solve(2e-2, 1.0, 1.0, engine="diffrax", formulation=ej.Cartesian(), **kw)
    for q, x in _columns(arcs).items():
        np.testing.assert_allclose(x, _columns(cont)[q], rtol=1e-12, atol=1e-12, err_msg=q)


def test_well_posed_as_the_orbit_approaches_a_circle():
    # On a circle the true anomaly is not defined; the switching function is (zero:
    # the engine on). The answer from e0 = 1e-9 is that from e0 = 0, to first order.
    r = ej.solve(2e-2, 1.0, 1.0, eccentricity=[0.0, 1e-9], throttle=ej.PerigeeArcs(1.5))
    assert np.all(np.asarray(r.status) == ej.Status.ok)
    for q, x in _columns(r).items():
        np.testing.assert_allclose(x[1], x[0], rtol=1e-6, atol=1e-6, err_msg=q)


@pytest.mark.parametrize("eps, h, rtol", [(2e-2, 1e-4, 1e-6), (1e-3, 1e-5, 1e-4)])
def test_derivative_in_the_half_width(eps, h, rtol):
    # Smooth while escape stays on the same arc: against central differences, over a
    # few arcs and over 40 (the coasts on Kepler's solution; integrated, they gave a
    # derivative twice the true one there). The results' rounding, about 2e-13, is 1e-6
    # of a difference at h = 1e-6; at eps = 1e-3 the curvature limits h = 1e-5 to 1e-4.
    def delta_v(hw):
        return ej.solve(eps, 1.0, 1.0, eccentricity=0.7, throttle=ej.PerigeeArcs(hw)).delta_v

    g = jax.grad(delta_v)(2.0)
    np.testing.assert_allclose(g, (delta_v(2.0 + h) - delta_v(2.0 - h)) / (2 * h), rtol=rtol)


def test_statuses_and_refusals():
    r = ej.solve(2e-2, 1.0, 1.0, eccentricity=0.5, throttle=ej.PerigeeArcs([1.0, 0.0, np.nan]),
                 throw=False)  # fmt: skip
    assert list(np.asarray(r.status)) == [
        ej.Status.ok,
        ej.Status.no_escape,
        ej.Status.invalid_input,
    ]
    with pytest.raises(ValueError, match=r"throttle=PerigeeArcs\(half_width=-1.0\) never escapes"):
        ej.solve(2e-2, 1.0, 1.0, throttle=ej.PerigeeArcs(-1.0))
    with pytest.raises(ValueError, match=r"throttle must be a throttle law.*throttle=0.5"):
        ej.solve(2e-2, 1.0, 1.0, throttle=0.5)
    # A law that says nothing of where its coasts end has them integrated in time.
    with pytest.raises(ValueError, match="engine='fast'"):
        ej.solve(2e-2, 1.0, 1.0, throttle=_ApoapsisArcs(), engine="fast")
    # Continuous() is no law at all: the seed's case, bit for bit.
    seed, cont = ej.solve(5e-3, 7e6), ej.solve(5e-3, 7e6, throttle=ej.Continuous())
    assert np.array_equal(np.asarray(seed.delta_v), np.asarray(cont.delta_v))


def test_a_skipped_element_does_not_hold_up_its_bucket():
    # An element that is never solved (a half-width of 0 never fires) does not spoil its
    # neighbour: the valid element's steps and result are those it has alone. (Its
    # placeholder row in the bucket is the valid element's, not a half-width of 0.)
    alone = ej.solve(2e-2, 1.0, 1.0, eccentricity=0.5, throttle=ej.PerigeeArcs(1.0))
    both = ej.solve(2e-2, 1.0, 1.0, eccentricity=0.5, throttle=ej.PerigeeArcs([1.0, 0.0]),
                    throw=False)  # fmt: skip
    assert list(np.asarray(both.status)) == [ej.Status.ok, ej.Status.no_escape]
    assert int(both.num_steps[0]) == int(alone.num_steps)
    np.testing.assert_allclose(float(both.delta_v[0]), float(alone.delta_v), rtol=1e-13)
    # From an unbound start, perigee arcs are refused (their coasts are an ellipse's).
    with pytest.raises(ValueError, match="from an unbound start"):
        ej.solve(2e-2, 1.0, 1.0, eccentricity=1.2, v_inf=0.9, throttle=ej.PerigeeArcs(1.0))


def test_fast_engine_against_the_run_in_time():
    # The fast engine's arcs (the energy system, each coast a jump) against the diffrax
    # run in time at rtol = atol = 1e-13 (which shares only the coasts' Kepler formulas):
    # a start off the arcs (it coasts first), an apoapsis limit reached during the run
    # (then thrust on all round), and a hyperbolic target, whose last arcs the limit
    # keeps thrusting.
    kw = dict(eccentricity=[0.6, 0.3, 0.7], true_anomaly=[2.5, 0.0, -0.5], v_inf=[0.0, 0.3, 0.0],
              throttle=ej.PerigeeArcs([1.0, 2.0, 0.5], max_apoapsis=[4.0, 1e6, 6.0]))  # fmt: skip
    fast = ej.solve([2e-2, 3e-2, 2e-2], 1.0, 1.0, **kw)
    ref = ej.solve([2e-2, 3e-2, 2e-2], 1.0, 1.0, engine="diffrax", **kw)
    for q, x in _columns(fast).items():
        tol = dict(rtol=0, atol=1e-9) if q == "flight_path_angle" else dict(rtol=1e-9)
        np.testing.assert_allclose(x, _columns(ref)[q], **tol, err_msg=q)


@pytest.mark.parametrize("e", [0.7, 1.0 - 1e-4, 1.0 - 1e-6])
def test_kepler_coast_near_a_parabola(e):
    # The path of a coast from nu = 2 to nu = -2 (the arcs of PerigeeArcs(2)), against
    # SciPy's adaptive quadrature of a sqrt(sin^2 E + (1 - e^2) cos^2 E) over the
    # eccentric anomaly, split around apoapsis and the ends (where, as at periapsis, it is
    # sharp as e nears 1: 96 Gauss-Legendre nodes left 1.5e-4 at e = 1 - 1e-4); the time
    # against Kepler's equation. The elements are those of the start state as rounded
    # to float64, in long double; in float64, `a = 1/(2/r - v^2)` loses about 1e-16/(1 -
    # e) of itself (the conditioning of a Cartesian state, not the coast's).
    w, p = 2.0, 1.0 + e  # the half-width; the periapsis radius 1
    h = np.sqrt(p)
    r, c, s = p / (1.0 + e * np.cos(w)), np.cos(w), np.sin(w)
    vr, vt = e * s / h, h / r
    y0 = np.array([r * c, r * s, vr * c - vt * s, vr * s + vt * c, 0.0, 0.0, 0.0])
    coasted, dt = jax.jit(kepler_coast)(y0, -w)

    x, yy, vx, vy = y0[:4].astype(np.longdouble)
    r = np.sqrt(x * x + yy * yy)
    h, rv = x * vy - yy * vx, x * vx + yy * vy
    semi = 1 / (2 / r - (vx * vx + vy * vy))
    one_minus_e2 = h * h / semi
    e = np.sqrt(1 - one_minus_e2)
    ratio = np.sqrt(one_minus_e2) / (1 + e)  # sqrt((1 - e)/(1 + e))
    nu0 = np.arctan2(h * rv / r, h * h / r - 1)
    big0 = 2 * np.arctan(ratio * np.tan(nu0 / 2))
    big1 = 2 * np.pi - 2 * np.arctan(ratio * np.tan(np.longdouble(w) / 2))
    mean = (big1 - e * np.sin(big1)) - (big0 - e * np.sin(big0))
    e, one_minus_e2, semi = float(e), float(one_minus_e2), float(semi)

    def speed(big):
        return np.sqrt(np.sin(big) ** 2 + one_minus_e2 * np.cos(big) ** 2)

    # Split where the integrand turns, within sqrt(1 - e^2) of periapsis and apoapsis.
    turns = np.sqrt(one_minus_e2) * np.array([1.0, 10.0, 100.0])
    points = np.concatenate([float(big0) + turns, np.pi - turns, [np.pi], np.pi + turns])
    points = np.concatenate([points, float(big1) - turns])
    kw = dict(points=points[points < float(big1)], epsabs=0.0, epsrel=1e-13, limit=500)
    path = semi * quad(speed, float(big0), float(big1), **kw)[0]
    rtol = 1e-12 + 3e-16 / (1.0 - e)
    np.testing.assert_allclose(float(coasted[4]), path, rtol=rtol)
    np.testing.assert_allclose(float(dt), float(mean * np.longdouble(semi) ** 1.5), rtol=rtol)
    np.testing.assert_allclose(float(coasted[5]), 2.0 * np.pi - 2.0 * w, rtol=1e-14)


def test_a_short_coast_is_not_stepped_over():
    # Arcs of 3.13 rad leave coasts of 0.023 rad around apoapsis, shorter than a step:
    # from an arc, the fast engine's steps end before the apoapsis, so a step that passes
    # a switch ends on a coast, where the switch is seen (without that, 0.5805 of v0
    # instead of 0.5834). The reference takes steps shorter than the coasts.
    r = ej.solve(1e-3, 1.0, 1.0, eccentricity=0.5, throttle=ej.PerigeeArcs(3.13))
    ref = perigee_arcs_reference(1e-3, 0.5, 3.13, max_step=0.01)
    for q in ("delta_v", "time", "revolutions"):
        np.testing.assert_allclose(float(getattr(r, q)), ref[q], rtol=1e-8, err_msg=q)
