"""Sensitivities: the derivatives and elasticities of every output to every input.

`sensitivities(a, r0)` linearises `solve` once (`jax.linearize`: the primal and one
tangent solve per distinct trajectory, forward mode through the integrator) and applies
the linear map to a unit tangent per input, so every input costs only a multiplication
once the tangent solve is done. The elasticity `d ln(output) / d ln(input)` is the
derivative times `input / output`: a pure number, e.g. `-1` for the escape time against
`a` when `t ~ v0/a`.

For the seed's case (constant acceleration, circular start, zero target energy) every
output is a scale times a function of `eps = a r0^2/mu` alone, which fixes the
elasticities against `r0` and `mu` from the one against `a`: for the radius (scale
`r0`), `E_r0 = 1 + 2 E_a` and `E_mu = -E_a`; for the revolutions (no scale),
`E_r0 = 2 E_a`; for the time (scale `sqrt(r0^3/mu)`), `E_r0 = 3/2 + 2 E_a`,
`E_mu = -1/2 - E_a`; for delta-v (scale `sqrt(mu/r0)`), `E_r0 = -1/2 + 2 E_a`,
`E_mu = 1/2 - E_a`.
"""

import math
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from .._core import x64 as _x64  # noqa: F401 (switches JAX to 64-bit floats; see _x64)
from .._core.bodies import MU_EARTH
from .._core.inputs import as_si
from .._core.result import EscapeResult, OUTPUTS
from .._solve import solve


INPUTS = ("a", "r0", "mu", "exhaust_velocity")
"""The inputs a sensitivity can be taken against, named as the CLI flags."""


@dataclass
class Sensitivities:
    """What `sensitivities` returns; every array has the broadcast shape of the inputs.

    - `result`: the `EscapeResult` at the inputs.
    - `derivatives[output][input]`: `d output / d input`, SI units.
    - `elasticities[output][input]`: `d ln(output) / d ln(input)`, a pure number.
    - `outputs`, `inputs`: the names, in order.
    """

    result: EscapeResult
    derivatives: dict[str, dict[str, jax.Array]]
    elasticities: dict[str, dict[str, jax.Array]]
    outputs: tuple[str, ...]
    inputs: tuple[str, ...]

    def table(self) -> dict[str, dict[str, float]]:
        """The elasticities of a scalar case as plain floats (NaN where no result)."""
        return {
            o: {i: float(np.asarray(self.elasticities[o][i])) for i in self.inputs}
            for o in self.outputs
        }


def sensitivities(
    a,
    r0,
    mu=MU_EARTH,
    *,
    exhaust_velocity=math.inf,
    v_inf=0.0,
    eccentricity=0.0,
    true_anomaly=0.0,
    **solve_kwargs,
) -> Sensitivities:
    """Derivatives and elasticities of every output of `solve` to `a`, `r0`, `mu` and
    (where it is finite) `exhaust_velocity`, batched.

    Arguments as in `escape_jax.solve` (astropy and pint quantities are converted;
    `solve_kwargs` are passed through). The outputs are `path, radius, time, delta_v,
    revolutions, flight_path_angle`, and `propellant_fraction` when the exhaust
    velocity is finite (with constant acceleration it is 0, and so are its derivatives).
    Elements that fail to solve hold NaN.

    **Returns:** a `Sensitivities`.
    """
    values = {
        "a": a,
        "r0": r0,
        "mu": mu,
        "exhaust_velocity": exhaust_velocity,
    }
    arrays = {k: jnp.asarray(as_si(k, v), dtype=jnp.float64) for k, v in values.items()}
    shape = jnp.broadcast_shapes(*(x.shape for x in arrays.values()))
    arrays = {k: jnp.broadcast_to(x, shape) for k, x in arrays.items()}
    finite_c = bool(np.any(np.isfinite(np.asarray(arrays["exhaust_velocity"]))))
    inputs = INPUTS if finite_c else INPUTS[:3]
    outputs = OUTPUTS if finite_c else tuple(o for o in OUTPUTS if o != "propellant_fraction")
    c_given = arrays["exhaust_velocity"]
    c_inf = jnp.isinf(c_given)
    # An infinite c is not a point to differentiate at: it is held at inf there (the
    # derivatives to c are 0, its limit).
    primal_c = jnp.where(c_inf, 1.0, c_given)

    def run(*xs):
        kw = dict(zip(inputs, xs))
        c = jnp.where(c_inf, jnp.inf, kw["exhaust_velocity"]) if finite_c else c_given
        r = solve(
            kw["a"], kw["r0"], kw["mu"], exhaust_velocity=c, v_inf=v_inf,
            eccentricity=eccentricity, true_anomaly=true_anomaly, throw=False,
            **solve_kwargs,
        )  # fmt: skip
        return {o: getattr(r, o) for o in outputs}, r

    primals = [arrays[k] if k != "exhaust_velocity" else primal_c for k in inputs]
    (values_out, result), linear = jax.linearize(run, *primals)
    zeros = [jnp.zeros(shape) for _ in inputs]
    derivatives = {o: {} for o in outputs}
    elasticities = {o: {} for o in outputs}
    for j, name in enumerate(inputs):
        tangent = list(zeros)
        tangent[j] = jnp.ones(shape)
        d, _ = linear(*tangent)
        for o in outputs:
            dj = d[o]
            x = primals[j]
            if name == "exhaust_velocity":
                dj = jnp.where(c_inf, 0.0, dj)
            y = values_out[o]
            e = jnp.where(y == 0, jnp.where(dj == 0, 0.0, jnp.nan), dj * x / y)
            derivatives[o][name] = dj
            elasticities[o][name] = e
    return Sensitivities(result, derivatives, elasticities, outputs, inputs)
