"""One comparison: the numeric solution against the closed forms, with named columns.

The command line, the study, sweeps and the boundary search all compare the same way:
solve, evaluate Battin's and the corrected closed forms at the same inputs, and take
the seed's relative error `(numeric - approximation) / numeric` per quantity.
"""

import math

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike

from .._core.bodies import MU_EARTH
from .._core.fields import OUTPUTS, QUANTITIES
from .._core.inputs import as_si
from .._core.result import EscapeResult, relative_error
from .._core.steering import AbstractSteering
from .._core.tables import dataset
from .._core.throttle import AbstractThrottle
from .._physics.battin import battin
from .._solve import solve
from .fit import corrected


class Comparison(eqx.Module):
    """A numeric solution beside the closed forms at the same inputs.

    **Fields:** `a`, `r0`, `mu` (SI, broadcast), `numeric`, `battin`, `corrected`
    (`EscapeResult`s; `corrected` is None when not asked for), `relative_error` and
    `corrected_relative_error` (dicts quantity -> array, `(numeric - approx.) / numeric`).
    """

    a: Array
    r0: Array
    mu: Array
    numeric: EscapeResult
    battin: EscapeResult
    corrected: EscapeResult | None
    relative_error: dict[str, Array]
    corrected_relative_error: dict[str, Array] | None

    def columns(self) -> dict[str, np.ndarray]:
        """Every value as a flat NumPy column, named as in the field table.

        `a, r0, mu, eps, status`, the physical fields (`propellant_fraction` last),
        `num_steps`, then per quantity `battin_<q>`, `relative_error_<q>` and, with the
        corrected forms, `corrected_<q>` and `corrected_relative_error_<q>`.
        """
        flat = {"a": self.a, "r0": self.r0, "mu": self.mu, "eps": self.numeric.eps}
        flat["status"] = self.numeric.status
        flat.update({k: getattr(self.numeric, k) for k in OUTPUTS})
        flat["num_steps"] = self.numeric.num_steps
        flat.update({f"battin_{q}": getattr(self.battin, q) for q in QUANTITIES})
        flat.update({f"relative_error_{q}": self.relative_error[q] for q in QUANTITIES})
        if self.corrected is not None:
            flat.update({f"corrected_{q}": getattr(self.corrected, q) for q in QUANTITIES})
            flat.update(
                {
                    f"corrected_relative_error_{q}": self.corrected_relative_error[q]
                    for q in QUANTITIES
                }
            )
        shape = jnp.shape(self.numeric.eps)
        return {k: np.broadcast_to(np.asarray(v), shape).reshape(-1) for k, v in flat.items()}

    def to_xarray(self, dims: tuple[str, ...] | None = None, coords: dict | None = None):
        """Every column as an `xarray.Dataset` over `dims`, CF-labelled (units, names).

        As `EscapeResult.to_xarray`; the inputs `a`, `r0`, `mu` become variables unless
        `coords` gives them.
        """
        shape = jnp.shape(self.numeric.eps)
        dims = tuple(f"dim_{i}" for i in range(len(shape))) if dims is None else tuple(dims)
        if len(dims) != len(shape):
            raise ValueError(f"dims must name each of the {len(shape)} axes, got dims={dims!r}")
        coords = coords or {}
        variables = {k: v.reshape(shape) for k, v in self.columns().items() if k not in coords}
        return dataset(variables, dims, coords)


def compare(
    a: ArrayLike,
    r0: ArrayLike,
    mu: ArrayLike = MU_EARTH,
    *,
    numeric: EscapeResult | None = None,
    with_corrected: bool = True,
    exhaust_velocity: ArrayLike = math.inf,
    v_inf: ArrayLike = 0.0,
    eccentricity: ArrayLike = 0.0,
    true_anomaly: ArrayLike = 0.0,
    steering: AbstractSteering | None = None,
    throttle: AbstractThrottle | None = None,
    **solve_kwargs,
) -> Comparison:
    """Solve (unless `numeric` is given) and compare with the closed forms.

    **Arguments:**

    - `a`, `r0`, `mu`: as for `escape_jax.solve` (quantities with units are converted).
    - `numeric`: an `EscapeResult` already solved at these inputs (a sweep's chunks).
    - `with_corrected`: also evaluate the corrected closed forms (`escape_jax.corrected`).
    - `exhaust_velocity`, `v_inf`, `eccentricity`, `true_anomaly`, `steering`,
      `throttle`: as for `solve`;
      passed to the solve and to the closed forms (which give NaN with
      `Status.outside_validity` away from the seed's case: not applicable there).
    - `solve_kwargs`: passed to `escape_jax.solve`.

    Differentiable like `solve`: `jax.grad` of a relative error works.
    """
    a, r0, mu = as_si("a", a), as_si("r0", r0), as_si("mu", mu)
    new = {
        "exhaust_velocity": exhaust_velocity,
        "v_inf": v_inf,
        "eccentricity": eccentricity,
        "true_anomaly": true_anomaly,
        "steering": steering,
        "throttle": throttle,
    }
    num = solve(a, r0, mu, **new, **solve_kwargs) if numeric is None else numeric
    bat = battin(a, r0, mu, **new)
    cor = corrected(a, r0, mu, **new) if with_corrected else None
    shape = jnp.shape(num.eps)
    a, r0, mu = (jnp.broadcast_to(jnp.asarray(x, jnp.float64), shape) for x in (a, r0, mu))
    return Comparison(
        a=a,
        r0=r0,
        mu=mu,
        numeric=num,
        battin=bat,
        corrected=cor,
        relative_error=relative_error(num, bat),
        corrected_relative_error=None if cor is None else relative_error(num, cor),
    )
