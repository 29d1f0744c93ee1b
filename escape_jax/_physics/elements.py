"""The spiral from an eccentric orbit in osculating elements, the polar angle as the clock.

The multi-revolution engine for elliptic starts (`escape_jax._engines.multirev_elliptic`)
integrates it over whole revolutions, which each span exactly `2 pi` of `theta`.

Dimensionless (`mu = 1`, lengths in units of the start radius), the polar angle
`theta` measured from the start point. The state is `X = (h, ex, ey, x, s)`: the angular
momentum `h`, the eccentricity vector `(ex, ey) = e (cos w, sin w)` (`w` the argument of
periapsis from the start direction), the rocket's growth variable
`x = (exp(kappa W) - 1)/kappa` of the energy system (`W` the characteristic velocity;
`x = W` at `kappa = 0`) and the path `s`. The time is not a state: it is a function of
`x` (`energy.from_growth`). Unlike `(r, v_r)`, which swing by O(1) every revolution,
`h`, `ex` and `ey` move by O(thrust) per revolution, so that their rounding is not
multiplied by the thousands of revolutions that a macro step spans.
"""

import jax.numpy as jnp

from .._core import x64 as _x64  # noqa: F401 (switches JAX to 64-bit floats; see _x64)


def elements_field(state, cos_t, sin_t, eps, kappa):
    """`dX/dtheta` at the polar angle with cosine `cos_t` and sine `sin_t`.

    `state` a tuple (or a stacked `[5, B]`) of `(h, ex, ey, x, s)`; the rates come back
    as a tuple. Thrust `a = eps (1 + kappa x)` along the velocity. With
    `w = 1 + ex cos + ey sin` (`= p/r`), `u = ex sin - ey cos` (`= h v_r`) and
    `N = sqrt(w^2 + u^2)` (`= h v`): `dt/dtheta = h^3/w^2`, and the Gauss equations
    `dh/dt = r a_t`, `d(e)/dt = 2 h a_t r_hat + (h a_r + r v_r a_t) theta_hat` with
    `a_r = a u/N`, `a_t = a w/N` give `dh = G h`, `dex = 2 G (w cos + u sin)`,
    `dey = 2 G (w sin - u cos)` with `G = a h^4/(w^2 N)`; `dx = (1 + kappa x) a dt`
    (the rocket equation) and `ds = v dt = N h^2/w^2`. One division and one reciprocal
    square root.
    """
    h, ex, ey, x = state[0], state[1], state[2], state[3]
    grow = 1.0 + kappa * x
    a = eps * grow
    w = 1.0 + ex * cos_t + ey * sin_t
    u = ex * sin_t - ey * cos_t
    n2 = w * w + u * u
    inv_n = 1.0 / jnp.sqrt(n2)
    h2 = h * h
    q = h2 / (w * w)  # h^2/w^2
    g = a * h2 * q * inv_n
    return (g * h, 2.0 * g * (w * cos_t + u * sin_t), 2.0 * g * (w * sin_t - u * cos_t),
            grow * a * h * q, n2 * inv_n * q)  # fmt: skip


def initial_elements(e0, nu0, zero):
    """`(h, ex, ey)` of the start at `r = 1`, true anomaly `nu0`, `theta = 0`: the
    periapsis lies at `theta = -nu0`, and `h = sqrt(1 + e0 cos(nu0))` (`p = r (1 + e
    cos(nu))`)."""
    return (
        jnp.sqrt(1.0 + e0 * jnp.cos(nu0)) + zero,
        e0 * jnp.cos(nu0) + zero,
        -e0 * jnp.sin(nu0) + zero,
    )


def polar_state(h, ex, ey):
    """`(r, gamma, E)` at `theta = 0` (mod `2 pi`) from the elements: the radius
    `h^2/(1 + ex)`, the flight-path angle `atan2(-ey, 1 + ex)` and the energy
    `(e^2 - 1)/(2 h^2)`."""
    w = 1.0 + ex
    return h * h / w, jnp.arctan2(-ey, w), (ex * ex + ey * ey - 1.0) / (2.0 * h * h)


def semi_major_axis(h, ex, ey):
    """`a = p/(1 - e^2)` of the osculating ellipse."""
    return h * h / (1.0 - (ex * ex + ey * ey))
