"""Coasts on Kepler's solution: what the run in time (`cartesian.kepler_coast`) and the
energy system's perigee arcs (`escape_jax._engines.arcs`) share.

A coast keeps its osculating ellipse (`mu = 1`): from the true anomaly `nu0` it turns
to the anomaly `nu_on` where the next thrust arc begins, the next time it is reached.
The time of flight is Kepler's equation, the path `a int sqrt(1 - e^2 cos^2 E) dE` over
the eccentric anomaly an incomplete elliptic integral of the second kind, evaluated by
Carlson's symmetric integrals (`ellipeinc`); nothing is integrated or located.
"""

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
    # int sqrt(1 - e^2 cos^2 E) dE = int sqrt(1 - e^2 sin^2 phi) dphi, phi = E + pi/2.
    m = e * e
    path = semi * (ellipeinc(big1 + 0.5 * jnp.pi, m) - ellipeinc(big0 + 0.5 * jnp.pi, m))
    r1 = h * h / (1.0 + e * jnp.cos(nu1))
    return turn, nu1, r1, mean * semi**1.5, path


_DUPLICATIONS = 8


def _carlson_rf_rd(x, y, z):
    """Carlson's `R_F(x, y, z)` and `R_D(x, y, z)` (Carlson, Numer. Algorithms 10, 1995),
    both from one sequence of `_DUPLICATIONS` duplication steps and the series to third
    order. Each step divides the spread of the arguments by about four, and the
    series' error is of the order of the spread's fourth power: eight give the coast's
    integral to 3e-15 (relative, against SciPy's `ellipeinc`) for eccentricities up to
    0.999 and 2e-14 at 0.99999, seven 3e-13 and 5e-12."""
    rd_sum, scale = jnp.zeros_like(x), jnp.ones_like(x)
    # An argument of zero (the complete integral, or an angle of pi/2): the same value,
    # and a derivative that is not 0/0 (the square root's at zero).
    x = jnp.maximum(x, 1e-300)
    for _ in range(_DUPLICATIONS):
        sx, sy, sz = jnp.sqrt(x), jnp.sqrt(y), jnp.sqrt(z)
        lam = sx * (sy + sz) + sy * sz
        rd_sum = rd_sum + scale / (sz * (z + lam))
        scale = 0.25 * scale
        x, y, z = 0.25 * (x + lam), 0.25 * (y + lam), 0.25 * (z + lam)
    a = (x + y + z) / 3.0
    dx, dy = 1.0 - x / a, 1.0 - y / a
    dz = -(dx + dy)
    e2, e3 = dx * dy - dz * dz, dx * dy * dz
    rf = (1.0 - e2 / 10.0 + e3 / 14.0 + e2 * e2 / 24.0 - 3.0 * e2 * e3 / 44.0) / jnp.sqrt(a)
    a = (x + y + 3.0 * z) / 5.0
    dx, dy = (a - x) / a, (a - y) / a
    dz = -(dx + dy) / 3.0
    ea, eb = dx * dy, dz * dz
    ec, ed, ee = ea - eb, ea - 6.0 * eb, ea + eb + eb
    series = 1.0 + ed * (-3.0 / 14.0 + 9.0 / 88.0 * ed - 4.5 / 26.0 * dz * ee)
    series = series + dz * (ee / 6.0 + dz * (-9.0 / 22.0 * ec + dz * 3.0 / 26.0 * ea))
    rd = 3.0 * rd_sum + scale * series / (a * jnp.sqrt(a))
    return rf, rd


def ellipeinc(phi, m):
    """The incomplete elliptic integral of the second kind, `int_0^phi sqrt(1 - m
    sin^2 t) dt` for any real `phi` and `0 <= m < 1`: `phi` reduced to `[-pi/2, pi/2]`
    by whole half-periods (each adds the complete integral twice over), then Carlson's
    form `sin R_F(cos^2, 1 - m sin^2, 1) - (m/3) sin^3 R_D(cos^2, 1 - m sin^2, 1)`."""
    k = jnp.round(phi / jnp.pi)
    s, c = jnp.sin(phi - k * jnp.pi), jnp.cos(phi - k * jnp.pi)
    one = jnp.ones_like(s)
    # The reduced angle and the complete integral (phi = pi/2) in one evaluation.
    x = jnp.stack([c * c, jnp.zeros_like(c)])
    y = jnp.stack([1.0 - m * s * s, 1.0 - m * one])
    rf, rd = _carlson_rf_rd(x, y, jnp.stack([one, one]))
    sines = jnp.stack([s, one])
    parts = sines * rf - m / 3.0 * sines**3 * rd
    return parts[0] + 2.0 * k * parts[1]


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
