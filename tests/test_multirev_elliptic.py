"""The multi-revolution engine for elliptic starts against direct integration and
central differences.

Sources of the expected numbers:
- direct integration: the fast general engine at rtol = atol = 1e-14 (checked against
  diffrax and differences in tests/test_general.py);
- derivatives: central differences of the same function, Richardson-extrapolated.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import escape_jax as ej
from escape_jax._engines import multirev_elliptic


# Eccentric starts at eps where direct integration is cheap (about 300 to 600
# revolutions); the macro path is forced on (its crossover lies near 1e-5 from GTO).
EPS = np.array([2e-5, 1e-5, 2e-5])
ORBIT = {
    "eccentricity": np.array([0.5, 0.5, 0.3]),
    "true_anomaly": np.array([0.0, 2.0, 4.0]),
    "exhaust_velocity": 2.5,
    "v_inf": 0.2,
}


def test_elliptic_starts_agree_with_direct_integration(monkeypatch):
    # A patched routing is traced into the program: keep it out of the executable
    # cache, which keys on the source, not on what a test patches.
    monkeypatch.setenv("ESCAPE_JAX_NO_EXECUTABLE_CACHE", "1")
    monkeypatch.setattr(multirev_elliptic, "takes_elliptic", lambda rows: rows[3] > 0.0)
    m = ej.solve(EPS, 1.0, 1.0, engine="multirev", **ORBIT)
    d = ej.solve(EPS, 1.0, 1.0, engine="fast", rtol=1e-14, atol=1e-14, **ORBIT)
    assert np.all(np.asarray(m.status) == 0)
    for q in ("path", "radius", "time", "delta_v", "revolutions", "propellant_fraction"):
        # every lane, not on average: the phasing of the last periapsis pass is kept
        # (measured: 6e-11 at most)
        np.testing.assert_allclose(getattr(m, q), getattr(d, q), rtol=1e-9, atol=0, err_msg=q)
    np.testing.assert_allclose(m.flight_path_angle, d.flight_path_angle, rtol=0, atol=1e-9)
    # The macro path ran: micro steps are counted in multiples of 240 per evaluation,
    # and the revolutions flown directly (the tail) are about 100 of 300 to 600.
    assert np.all(np.asarray(m.num_steps) != np.asarray(d.num_steps))


def test_rate_derivative_matches_central_differences():
    # d(dX/dk)/d(eps, kappa, state) by jax.jvp through the micro revolutions, against
    # central differences (Richardson-extrapolated) of the same function. The macro
    # loop and the direct tail differentiate as in the circular engine (their step
    # sizes are not differentiated); the whole solve's derivative is checked against
    # direct integration's in benchmarks/bench_gto.py.
    z = jnp.zeros(1)
    h, ex, ey = multirev_elliptic.initial_elements(jnp.full(1, 0.6), jnp.full(1, 1.0), z)
    x0 = jnp.stack([h, ex, ey, z + 0.1, z + 3.0])
    p0 = jnp.array([1e-5, 0.4])
    tangent_x = jnp.array([0.3, -0.2, 0.1, 0.5, 1.0])[:, None] * 1e-3
    tangent_p = jnp.array([1e-6, 0.05])

    def rate(t):  # along the direction (tangent_x, tangent_p), at distance t
        x, p = x0 + t * tangent_x, p0 + t * tangent_p
        return multirev_elliptic.revolution_rate(x, p[:1], p[1:], 24)[:, 0]

    f = jax.jit(lambda t: jax.jvp(rate, (t,), (jnp.ones_like(t),)))
    _, tangent = f(jnp.asarray(0.0))
    diffs = []
    for step in (0.02, 0.01):
        diffs.append(
            (np.asarray(f(jnp.asarray(step))[0]) - np.asarray(f(jnp.asarray(-step))[0]))
            / (2 * step)
        )
    fd = (4 * diffs[1] - diffs[0]) / 3
    np.testing.assert_allclose(np.asarray(tangent), fd, rtol=1e-7)


def test_routing_takes_the_macro_path_where_it_is_cheaper():
    # From GTO's perigee (e0 = 0.7265), macro steps below eps of about 1e-5 (measured
    # there: 25,900 steps against direct integration's 26,600); circular starts and
    # trajectories of few revolutions are integrated directly.
    eps = jnp.array([1e-6, 3e-6, 1e-4, 1e-6, 1e-6])
    e0 = jnp.array([0.7265, 0.7265, 0.7265, 0.0, 0.99])
    zero = jnp.zeros(5)
    takes = np.asarray(multirev_elliptic.takes_elliptic((eps, zero, zero, e0, zero)))
    np.testing.assert_array_equal(takes, [True, True, False, False, False])


@pytest.mark.parametrize("n", [40])
def test_micro_revolution_increments_converge(n):
    # One revolution's increments at e = 0.7265 with `n` steps against 128 steps: the
    # fixed steps in the polar angle resolve the periapsis pass (measured 1e-11 of the
    # increments at 40 steps, relative to each component's largest).
    eps, kappa, z = jnp.full(2, 1e-6), jnp.full(2, 0.3), jnp.zeros(2)
    h, ex, ey = multirev_elliptic.initial_elements(jnp.full(2, 0.7265), z, z)
    x = jnp.stack([h, ex, ey, z, z])
    sign = jnp.array([1.0, -1.0])
    ref = np.asarray(multirev_elliptic._revolutions(x, eps, kappa, sign, 128))
    got = np.asarray(multirev_elliptic._revolutions(x, eps, kappa, sign, n))
    # Each component against its own largest increment, the eccentricity vector's
    # against h's (its increments from perigee are small by symmetry, its rate is not).
    scale = np.abs(ref).max(axis=(0, 2))
    scale[1:3] = np.maximum(scale[1:3], scale[0])
    err = (np.abs(got - ref) / scale[None, :, None]).max(axis=(0, 2))
    assert np.all(err < 5e-10), err  # measured: 3.6e-11, 1.8e-11, 2.5e-10, 7.5e-14, 4.5e-13
