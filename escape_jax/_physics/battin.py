"""Battin's approximate closed forms for the escape spiral.

Battin, R. H., *An Introduction to the Mathematics and Methods of Astrodynamics*,
revised edition, AIAA, 1999 (the tangential-thrust escape spiral), in the form used by
the seed document (Okhitina, MIPT 2016). With $q = 20\\varepsilon^2$, dimensionless:

$$R = q^{-1/4},\\quad S = \\frac{1 - q^{1/4}}{2\\varepsilon},\\quad
T = \\frac{1 - q^{1/8}}{\\varepsilon},\\quad \\frac{\\Delta v}{v_0} = 1 - q^{1/8},\\quad
N = \\frac{1 - \\sqrt{20}\\,\\varepsilon}{8\\pi\\varepsilon}.$$
"""

import math

import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from .._core import x64 as _x64  # noqa: F401 (switches JAX to 64-bit floats; see _x64)
from .._core.bodies import MU_EARTH
from .._core.inputs import as_inputs, eps_of, seed_case
from .._core.result import closed_form_result, EscapeResult
from .._core.steering import AbstractSteering, is_tangential
from .._core.throttle import AbstractThrottle, is_continuous


EPS_BATTIN_MAX = 1.0 / jnp.sqrt(20.0).item()
"""Battin's forms give zero or negative values for `eps >= 1/sqrt(20)`."""


def battin_dimensionless(eps: Float[Array, "*batch"]) -> dict[str, Array]:
    """Battin's forms in units of `r0`, `sqrt(mu/r0)` and `sqrt(r0^3/mu)`."""
    q = 20.0 * eps**2
    q8 = q**0.125
    return {
        "path": (1.0 - q8**2) / (2.0 * eps),
        "radius": 1.0 / q8**2,
        "time": (1.0 - q8) / eps,
        "delta_v": 1.0 - q8,
        "revolutions": (1.0 - jnp.sqrt(20.0) * eps) / (8.0 * jnp.pi * eps),
    }


def battin(
    a: ArrayLike,
    r0: ArrayLike,
    mu: ArrayLike = MU_EARTH,
    *,
    exhaust_velocity: ArrayLike = math.inf,
    v_inf: ArrayLike = 0.0,
    eccentricity: ArrayLike = 0.0,
    true_anomaly: ArrayLike = 0.0,
    steering: AbstractSteering | None = None,
    throttle: AbstractThrottle | None = None,
) -> EscapeResult:
    """Battin's closed forms, as an `EscapeResult` in SI units.

    **Arguments:** as for `escape_jax.solve`.

    **Returns:** an `EscapeResult`. `flight_path_angle` is NaN (the forms assume a
    circular spiral). Where `eps >= 1/sqrt(20)` the forms stop making sense (zero or
    negative time): those elements are NaN with `status == Status.outside_validity`.
    Invalid inputs have `status == Status.invalid_input` (a scalar raises `ValueError`).
    The forms are not applicable away from the seed's case (a finite `exhaust_velocity`,
    `v_inf > 0`, `eccentricity > 0`, a `steering` law other than `Tangential()`, a
    `throttle` law other than `Continuous()`): NaN with `Status.outside_validity` there.
    """
    a, r0, mu, code = as_inputs(a, r0, mu, throw=None)
    a, r0, mu, code, seed, others = seed_case(
        a, r0, mu, code, exhaust_velocity, v_inf, eccentricity, true_anomaly
    )
    valid = (
        (eps_of(a, r0, mu) < EPS_BATTIN_MAX)
        & seed
        & is_tangential(steering)
        & is_continuous(throttle)
    )
    return closed_form_result(a, r0, mu, code, valid, battin_dimensionless, 0.1, others=others)
