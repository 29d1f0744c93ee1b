"""Which problem a set of scalar settings is: the seed's, or the finite-exhaust-velocity one.

The closed forms (Battin's, the corrected ones) describe constant acceleration from a
circular orbit to zero energy, the seed's case; the corrected forms for a finite exhaust
velocity (`default_kappa_corrections`) the same start and end with a finite one. These
are the tests on plain numbers (the command line's); `escape_jax._core.inputs.seed_case`
is the seed's on arrays. The true anomaly does not matter on a circle.

This module imports nothing heavy, so the command line can use it before JAX loads.
"""

import math


def is_circular_escape(v_inf: float = 0.0, eccentricity: float = 0.0) -> bool:
    """Whether the spiral starts on a circle and ends at zero energy (escape, no excess speed)."""
    return v_inf == 0 and eccentricity == 0


def is_seed_case(
    exhaust_velocity: float = math.inf, v_inf: float = 0.0, eccentricity: float = 0.0
) -> bool:
    """Whether the settings are the seed's case: constant acceleration (an infinite exhaust
    velocity) from a circular orbit to zero energy, where Battin's forms apply."""
    return exhaust_velocity == math.inf and is_circular_escape(v_inf, eccentricity)


def is_kappa_case(exhaust_velocity: float, v_inf: float = 0.0, eccentricity: float = 0.0) -> bool:
    """Whether the settings are a finite exhaust velocity from a circular orbit to zero
    energy: the case of the corrected forms over (eps, kappa = v0/c)."""
    return exhaust_velocity != math.inf and is_circular_escape(v_inf, eccentricity)
