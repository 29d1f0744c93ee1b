"""Coasts on Kepler's solution: what the run in time (`cartesian.kepler_coast`) and the
energy system's perigee arcs (`escape_jax._engines.arcs`) share.

A coast keeps its osculating ellipse (`mu = 1`): from the true anomaly `nu0` it turns
to the anomaly `nu_on` where the next thrust arc begins, the next time it is reached.
The time of flight is Kepler's equation, the path `a int sqrt(1 - e^2 cos^2 E) dE` over
the eccentric anomaly an incomplete elliptic integral of the second kind, evaluated by
Carlson's symmetric integrals (`ellipse_arc`), exact to rounding however close to a
parabola (a quadrature in `E` loses its accuracy there, where the integrand is sharp at
periapsis and apoapsis alike); nothing is integrated or located.
"""

import jax
import jax.numpy as jnp

from .._core import x64 as _x64  # noqa: F401 (switches JAX to 64-bit floats; see _x64)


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
    # sqrt(1 - e^2 cos^2 E) = sqrt(1 - e^2 sin^2 (E - pi/2)); 1 - e^2 = h^2/a, to every
    # digit however close to a parabola (where 1 - e * e is not).
    arcs = ellipse_arc(jnp.stack([big0, big1]) - 0.5 * jnp.pi, e * e, h * h / semi)
    path = semi * (arcs[1] - arcs[0])
    r1 = h * h / (1.0 + e * jnp.cos(nu1))
    return turn, nu1, r1, mean * semi**1.5, path


# Duplications of Carlson's integrals: each divides the spread of the arguments by 4, and
# the series after them is exact to rounding once it is below 1e-3 of their mean (the
# first omitted term is its sixth power): from any arguments of a coast's path, the
# spread is at most about 300 times their mean after the first (e = 1 - 1e-12), so 12
# leave 2e-5 of it.
_DUPLICATIONS = 12


def _carlson(x, y, z):
    # Carlson's R_F(x, y, z) and R_D(x, y, z) (Carlson 1995, "Numerical computation of
    # real or complex elliptic integrals", Numer. Algorithms 10), x, y >= 0, z > 0, by
    # a fixed number of duplications and the series to fifth order.
    x, y, z = jnp.broadcast_arrays(x, y, z)
    a_f0, a_d0 = (x + y + z) / 3.0, (x + y + 3.0 * z) / 5.0

    def duplicate(_, carry):
        x, y, z, a_f, a_d, total, scale = carry
        sx, sy, sz = jnp.sqrt(x), jnp.sqrt(y), jnp.sqrt(z)
        lam = sx * sy + sy * sz + sz * sx
        total = total + scale / (sz * (z + lam))
        x, y, z = 0.25 * (x + lam), 0.25 * (y + lam), 0.25 * (z + lam)
        return x, y, z, 0.25 * (a_f + lam), 0.25 * (a_d + lam), total, 0.25 * scale

    start = (x, y, z, a_f0, a_d0, jnp.zeros_like(x), jnp.ones_like(x))
    *_, a_f, a_d, total, scale = jax.lax.fori_loop(0, _DUPLICATIONS, duplicate, start)
    x0, y0 = x, y
    # R_F's series.
    big_x, big_y = scale * (a_f0 - x0) / a_f, scale * (a_f0 - y0) / a_f
    big_z = -(big_x + big_y)
    e2, e3 = big_x * big_y - big_z * big_z, big_x * big_y * big_z
    rf = (1.0 - e2 / 10.0 + e3 / 14.0 + e2 * e2 / 24.0 - 3.0 * e2 * e3 / 44.0) / jnp.sqrt(a_f)
    # R_D's.
    big_x, big_y = scale * (a_d0 - x0) / a_d, scale * (a_d0 - y0) / a_d
    big_z = -(big_x + big_y) / 3.0
    xy, z2 = big_x * big_y, big_z * big_z
    e2, e3 = xy - 6.0 * z2, (3.0 * xy - 8.0 * z2) * big_z
    e4, e5 = 3.0 * (xy - z2) * z2, xy * z2 * big_z
    series = (
        1.0 - 3.0 * e2 / 14.0 + e3 / 6.0 + 9.0 * e2 * e2 / 88.0 - 3.0 * e4 / 22.0
        - 9.0 * e2 * e3 / 52.0 + 3.0 * e5 / 26.0
    )  # fmt: skip
    rd = scale * series / (a_d * jnp.sqrt(a_d)) + 3.0 * total
    return rf, rd


def ellipse_arc(phi, e2, one_minus_e2):
    """`int_0^phi sqrt(1 - e^2 sin^2 t) dt` (the incomplete elliptic integral of the
    second kind, any real `phi`), with `1 - e^2` given as accurately as the caller
    knows it: Carlson's form `s R_F(c^2, 1 - e^2 s^2, 1) - e^2 s^3 R_D(...)/3` on
    `[-pi/2, pi/2]` and the integral's period, `pi`, beyond."""
    k = jnp.round(phi / jnp.pi)
    s, c = jnp.sin(phi - k * jnp.pi), jnp.cos(phi - k * jnp.pi)
    # Not zero: the square roots of the duplications have no derivative at 0.
    tiny = 1e-300
    c2 = jnp.maximum(c * c, tiny)
    ones = jnp.ones_like(c)
    rf, rd = _carlson(
        jnp.stack([c2, tiny * ones]),
        jnp.stack([c2 + one_minus_e2 * s * s, one_minus_e2 * ones]),
        ones,
    )
    part = s * rf[0] - e2 * s * s * s * rd[0] / 3.0
    complete = rf[1] - e2 * rd[1] / 3.0
    return part + 2.0 * k * complete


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
