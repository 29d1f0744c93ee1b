"""Coasts on Kepler's solution: what the run in time (`cartesian.kepler_coast`) and the
energy system's perigee arcs (`escape_jax._engines.arcs`) share.

A coast keeps its osculating ellipse (`mu = 1`): from the true anomaly `nu0` it turns
to the anomaly `nu_on` where the next thrust arc begins, the next time it is reached.
The time of flight is Kepler's equation, the path `a int sqrt(1 - e^2 cos^2 E) dE` over
the eccentric anomaly by Gauss-Legendre quadrature on each side of the apoapsis;
nothing is integrated or located.
"""

import jax.numpy as jnp
import numpy as np

from .._core import x64 as _x64  # noqa: F401 (switches JAX to 64-bit floats; see _x64)


# Gauss-Legendre nodes for a coast's path length, on each side of the apoapsis. The
# integrand sqrt(1 - e^2 cos^2 E) is analytic, with branch points at a distance
# acosh(1/e) from the real axis at the apsides; a coast keeps clear of periapsis, and
# split at the apoapsis the nearest branch point is at an end of each part, where the
# rule converges faster: 48 nodes a side give the path to 4e-15 (relative) up to e =
# 0.99 and 1e-11 at 0.999, against 2e-10 and 4e-5 for 96 nodes over the whole coast
# (against SciPy's quad, coasts from nu = 0.3, 1.5 and 3 to minus those).
_NODES, _WEIGHTS = (jnp.asarray(x) for x in np.polynomial.legendre.leggauss(48))


def coast(h, e, semi, nu0, nu_on):
    """`(turn, nu1, r1, time, path)` of a coast on the ellipse of angular momentum `h`,
    eccentricity `e` and semi-major axis `semi`, from the true anomaly `nu0` to `nu_on`
    the next time it is reached (`nu1 = nu0 + turn`, `0 <= turn < 2 pi`), at the radius
    `r1` there. Broadcasts over arrays of trajectories.

    `E(nu) = nu - 2 atan(b sin nu/(1 + b cos nu))`, `b = e/(1 + sqrt(1 - e^2))`, is
    continuous in `nu`, so the anomalies need no unwrapping.
    """
    turn = jnp.mod(nu_on - nu0, 2.0 * jnp.pi)
    nu1 = nu0 + turn
    b = e / (1.0 + jnp.sqrt(1.0 - e * e))

    def anomaly(nu):
        return nu - 2.0 * jnp.arctan(b * jnp.sin(nu) / (1.0 + b * jnp.cos(nu)))

    big0, big1 = anomaly(nu0), anomaly(nu1)
    mean = (big1 - e * jnp.sin(big1)) - (big0 - e * jnp.sin(big0))
    # The apoapsis (an odd multiple of pi) within the coast, else its middle.
    apo = jnp.pi * (2.0 * jnp.ceil(0.5 * (big0 / jnp.pi - 1.0)) + 1.0)
    split = jnp.where(apo < big1, apo, 0.5 * (big0 + big1))
    path = semi * (_legendre(e, big0, split) + _legendre(e, split, big1))
    r1 = h * h / (1.0 + e * jnp.cos(nu1))
    return turn, nu1, r1, mean * semi**1.5, path


def _legendre(e, lo, hi):
    # int_lo^hi sqrt(1 - e^2 cos^2 E) dE by the Gauss-Legendre rule.
    half, mid = 0.5 * (hi - lo), 0.5 * (hi + lo)
    cos_e = jnp.cos(mid[..., None] + half[..., None] * _NODES)
    root = jnp.sqrt(1.0 - (e * e)[..., None] * cos_e * cos_e)
    return half * jnp.sum(_WEIGHTS * root, axis=-1)


def polar_coast(r, gamma, energy, nu_on):
    """A coast from the polar state `(r, gamma)` at the specific energy `energy` (below
    zero, prograde: `cos(gamma) > 0`) to the true anomaly `nu_on`: `(r1, gamma1, turn,
    time, path)`, the radius and flight-path angle there, the polar angle swept, the
    time of flight and the path. From `nu0 = w` to `nu_on = -w`, `r1 = r` and `gamma1 =
    -gamma` (to rounding).

    With `h = r v cos(gamma)`: `e cos(nu) = h^2/r - 1`, `e sin(nu) = h v_r`, and at the
    end `tan(gamma1) = e sin(nu1)/(1 + e cos(nu1))`.
    """
    v = jnp.sqrt(2.0 * (energy + 1.0 / r))
    h = r * v * jnp.cos(gamma)
    e_cos, e_sin = h * h / r - 1.0, h * v * jnp.sin(gamma)
    e = jnp.sqrt(e_cos * e_cos + e_sin * e_sin)
    turn, nu1, r1, time, path = coast(h, e, -0.5 / energy, jnp.arctan2(e_sin, e_cos), nu_on)
    gamma1 = jnp.arctan2(e * jnp.sin(nu1), 1.0 + e * jnp.cos(nu1))
    return r1, gamma1, turn, time, path
