"""What a trajectory costs and what tolerance it needs: estimates and tolerance laws.

All in `jax.numpy`, so that `solve` can trace them inside a compiled function.
"""

import jax.numpy as jnp
from jaxtyping import Array, ArrayLike

from .._core import x64 as _x64  # noqa: F401 (switches JAX to 64-bit floats; see _x64)
from .._core.problem import Problem
from .arclength import ArcLength
from .energy import Energy, initial_energy, steering_efficiency
from .formulation import AbstractFormulation


def estimated_revolutions(eps: ArrayLike) -> Array:
    """Revolutions to escape, from the exact solution's asymptote `1/(8 pi eps)`."""
    return 1.0 / (8.0 * jnp.pi * jnp.asarray(eps)) + 1.0


def estimated_steps(eps: ArrayLike, formulation: AbstractFormulation = ArcLength()) -> Array:
    """A conservative estimate of the integrator steps at the default tolerances."""
    return formulation.steps_per_revolution * estimated_revolutions(eps) + 100.0


# Steps per revolution grow with the eccentricity of the initial orbit (the periapsis
# passes are short and fast); measured with Energy and Dopri8 at rtol = atol = 1e-13
# and bounded in tests/test_general.py.
ECCENTRIC_STEPS = 4.0


def estimated_revolutions_general(eps, kappa, lam, e0, nu0) -> Array:
    """Revolutions to the target, a conservative estimate.

    A near-circular spiral under constant acceleration gains energy `eps v` per unit
    time and turns at `r^{-3/2}`, so `dtheta/dE = 1/(eps r) = -2E/eps` and the
    revolutions from `E0` to zero energy are `E0^2/(2 pi eps)` (`1/(8 pi eps)` from a
    circle). Mass flow only raises the acceleration, so it only shortens the spiral;
    the part beyond zero energy is less than a revolution (the `+ 1`).
    """
    del kappa, lam
    energy0, _ = initial_energy(jnp.asarray(e0), jnp.asarray(nu0))
    return energy0**2 / (2.0 * jnp.pi * jnp.asarray(eps)) + 1.0


def estimated_steps_general(
    eps, kappa, lam, e0, nu0, formulation: AbstractFormulation | None = None
) -> Array:
    """A conservative estimate of the integrator steps at the default tolerances."""
    per_rev = (Energy() if formulation is None else formulation).steps_per_revolution
    factor = 1.0 + ECCENTRIC_STEPS * jnp.asarray(e0) / (1.0 - jnp.minimum(jnp.asarray(e0), 0.99))
    revs = estimated_revolutions_general(eps, kappa, lam, e0, nu0)
    return per_rev * factor * revs + 200.0


def tolerance_for_accuracy_general(eps, kappa, lam, e0, nu0, accuracy, ceiling=1e-6) -> Array:
    """The tolerance (rtol = atol) at which a trajectory of the fast general engine meets
    `accuracy` (relative, for every output; rad for the flight-path angle).

    `tol = accuracy / (N (0.5 + e0^2 N^(1/4) (accuracy/1e-9)^0.3))`, clipped to
    [1e-15, `ceiling`], with `N` the estimated revolutions
    (`estimated_revolutions_general`). As for the seed (`tolerance_for_accuracy`)
    the global error grows with the revolutions flown, about `0.1-0.2 N tol` from a
    circle; from an eccentric orbit it grows faster, with the eccentricity and with the
    tolerance itself (near the start's eccentricity the radius and the angle at the
    target energy depend on the phase of the last periapsis pass): measured up to
    `2.9 N tol` at e0 = 0.8, N = 12,900 and 1e-9, `7.9 N tol` at 1e-8. Calibrated on the
    108 points of `benchmarks/accuracy_general.py` (eps in [1e-5, 1], kappa in [0, 3],
    lambda in [0, 1], e0 in [0, 0.8], any nu0) against the Energy formulation through
    diffrax at rtol = atol = 1e-15, from tolerances 1e-6 to 1e-15
    (`benchmarks/calibrate_general.py`); at accuracy 1e-10 one corner (eps = 1e-5,
    e0 = 0.8 from apoapsis, N = 12,900) misses by 1.3x in tolerance, at the floor that
    rounding sets there (about 1e-10 at any tolerance; benchmarks/README.md).
    """
    revs = estimated_revolutions_general(eps, kappa, lam, e0, nu0)
    e0 = jnp.asarray(e0)
    spread = 0.5 + e0 * e0 * revs**0.25 * (accuracy / 1e-9) ** 0.3
    return jnp.clip(accuracy / (revs * spread), 1e-15, ceiling)


def tolerance_for_accuracy(eps: ArrayLike, accuracy: float, revolutions=None) -> Array:
    """The tolerance (rtol = atol) at which a trajectory of `eps` meets `accuracy`.

    The global error of the fast engine grows with the revolutions flown. Calibrated
    against solves at rtol = atol = 1e-15 over eps from 1e-5 to 1e3 (the worst relative
    error of path, radius, time, delta-v and revolutions, and the absolute error of the
    flight-path angle), the error is below `tol * (0.5 (1 + N) + eps / 1000)` with
    `N = 1/(8 pi eps)` the revolutions (measured: about `0.075 N` at eps = 1e-5, `0.2 N`
    near eps = 1e-3; the `eps / 1000` term covers the large-thrust end, where the tiny
    angle and revolution count lose relative digits). The worst error over that range
    came out at 0.43-0.52 of the accuracy asked for, from 1e-10 to 1e-6. The tolerance
    is clipped to [1e-15, 1e-6], so below eps of about 1e-8 the accuracy is what
    float64 and 1e-15 allow.

    `revolutions` (default `1/(8 pi eps)`, from the start) are those the integration
    flies: the multi-revolution engine integrates directly only the last few hundred.
    """
    eps = jnp.asarray(eps)
    if revolutions is None:
        revolutions = 1.0 / (8.0 * jnp.pi * eps)
    return jnp.clip(accuracy / (0.5 * (1.0 + revolutions) + eps / 1000.0), 1e-15, 1e-6)


def problem_revolutions(problem: Problem) -> Array:
    """`estimated_revolutions` of each trajectory of `problem`, whatever is active."""
    if problem.is_seed:
        return estimated_revolutions(problem.eps)
    return estimated_revolutions_general(*_law(problem))


def problem_steps(problem: Problem, formulation: AbstractFormulation) -> Array:
    """The steps each trajectory of `problem` is expected to take with `formulation` at
    the default tolerances (checked against `max_steps` before solving)."""
    if problem.is_seed:
        return estimated_steps(problem.eps, formulation)
    return estimated_steps_general(*_law(problem), formulation)


def problem_tolerance(problem: Problem, accuracy, ceiling=1e-6) -> Array:
    """The tolerance of each trajectory of `problem` for `accuracy`: the seed's law
    (`tolerance_for_accuracy`) in the seed's case, else the generalised one (at most
    `ceiling`)."""
    if problem.is_seed:
        return tolerance_for_accuracy(problem.eps, accuracy)
    return tolerance_for_accuracy_general(*_law(problem), accuracy, ceiling)


def _law(problem: Problem) -> tuple:
    # The parameters the generalised laws are written in, in their order, with eps the
    # part of the thrust along the velocity (about) where a steering law turns it, and
    # of the time the engine is on where a throttle law coasts.
    eps, *rest = (problem.value(n) for n in Energy.parameters)
    if problem.steering is not None:
        eps = eps * steering_efficiency(problem.steering)
    if problem.throttle is not None:  # and the part of the time the engine is on
        eps = eps * problem.throttle.duty(problem.value("e0"))
    return eps, *rest
