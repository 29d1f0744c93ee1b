"""The spiral with the polar angle as the independent variable.

The multi-revolution engine (`escape_jax._engines.multirev`) integrates it over whole
revolutions, which each span exactly `2 pi` of `theta`.
"""

import jax.numpy as jnp

from .._core import x64 as _x64  # noqa: F401 (switches JAX to 64-bit floats; see _x64)


def theta_field(state, eps, kappa=None):
    """`dX/dtheta` for `X = (r, y, t, q)`, or `(r, y, t, q, w, s)` with `kappa`.

    The state is a tuple of `[B]` components, or stacked `[n, B]`; the rates come back
    as a tuple.

    `y = sin(gamma)`, `q = r v^2 - 1`. With `v^2 = (q + 1)/r`, `c = cos(gamma) =
    sqrt(1 - y^2)` and `a = eps exp(kappa w)` (`eps` without `kappa`): `ds = r/c`,
    `dr = y ds`, `dy = c q/(q + 1)`, `dt = ds/v`, `dq = d(r v^2) = (q - 1) y/c + 2 a r ds`
    (from `dE/dtheta = a ds` and `q = 1 + 2 r E`), `dw = a dt`. Two square roots and two
    divisions, as the seed's arc-length field. The seed's case needs neither `w`
    (`= eps t`) nor `s` (escape is at the exact path `1/(2 eps)`).
    """
    r, y, q = state[0], state[1], state[3]
    a = eps if kappa is None else eps * jnp.exp(kappa * state[4])
    c = jnp.sqrt(jnp.maximum(1.0 - y * y, 0.0))
    inv_c = 1.0 / c
    inv_p1 = 1.0 / (q + 1.0)
    ds = r * inv_c
    dt = ds * jnp.sqrt(r * inv_p1)
    rates = [y * ds, c * q * inv_p1, dt, (q - 1.0) * y * inv_c + 2.0 * a * r * ds]
    if kappa is not None:
        rates += [a * dt, ds]
    return tuple(rates)
