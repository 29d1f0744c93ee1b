"""The fast engine: the lean batched stepper (`rk.integrate`) on a bucket.

The seed's case runs the arc-length system (four components); every other problem the
energy system's batched field (five components, `energy_field_batched`). Both take the
tableau of a diffrax solver (Dopri8 or Vern9) and diffrax's error control, with one
step size per trajectory.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from .._core import x64 as _x64  # noqa: F401 (switches JAX to 64-bit floats; see _x64)
from .._core.problem import Problem
from .._physics.arclength import arc_length_outputs, arc_length_parts, ArcLength
from .._physics.energy import (
    Energy,
    energy_field_batched,
    energy_outputs,
    initial_energy,
    steered_field_batched,
)
from .._physics.estimates import problem_steps, problem_tolerance
from .._physics.formulation import CODE_FAILED, CODE_MAX_STEPS, CODE_OK
from .arcs import fast_arcs
from .base import AbstractEngine
from .rk import integrate


def fast_solve(
    eps: Float[Array, " batch"], rtol, atol, max_steps: int, method: str = "dopri8"
) -> Float[Array, "batch 9"]:
    """The seed's arc-length system for a batch of eps, in the order of `COLUMNS`."""
    zero = jnp.zeros(eps.shape[0])
    y, done, steps = integrate(
        arc_length_parts, zero, (zero + 1.0, zero, zero, zero), eps, rtol, atol, max_steps, method
    )
    radius, yy, time, theta = y
    finite = jnp.all(jnp.isfinite(jnp.stack(y)), axis=0)
    code = jnp.where(done & finite, CODE_OK, jnp.where(finite, CODE_MAX_STEPS, CODE_FAILED))
    return arc_length_outputs(eps, radius, yy, time, theta, steps, code, axis=1)


def fast_general(
    problem: Problem, rtol, atol, max_steps: int, method: str = "dopri8"
) -> Float[Array, "batch 9"]:
    """The energy system of a bucket through `rk.integrate`, in the order of `COLUMNS`.

    `rtol`, `atol` scalars or one per trajectory. The state is `energy_field_batched`'s,
    five components (the delta-v, the time and the propellant from its `x` at the end):
    the error norm is over those five. A steering law (whose energy rises) runs
    `steered_field_batched` on the same state.
    """
    eps = problem.eps
    kappa, lam, e0, nu0 = (problem.full(n) for n in ("kappa", "lam", "e0", "nu0"))
    energy0, gamma0 = initial_energy(e0, nu0)
    span = 0.5 * lam * lam - energy0
    zero = jnp.zeros_like(eps)
    y0 = (zero + 1.0, zero, gamma0, zero, zero)
    args = (eps, kappa, energy0, span)
    field = energy_field_batched
    if problem.steering is not None:
        args, field = (*args, problem.steering), steered_field_batched
    if problem.throttle is not None:  # thrust arcs and coasts
        return fast_arcs(problem, field, y0, args, rtol, atol, max_steps, method)
    y, done, steps = integrate(field, zero, y0, args, rtol, atol, max_steps, method)
    return energy_outputs(eps, kappa, y, done, steps)


def check_known(problem: Problem) -> None:
    """Refuse a problem with a parameter or a law the arc-length and energy systems do
    not know (one that only another formulation integrates, through the diffrax engine:
    radial thrust, a throttle)."""
    Energy().for_problem(problem)


def as_float64(x) -> Array:
    return jnp.asarray(x, dtype=jnp.float64)


def _as_float64_or_none(x) -> Array | None:
    return None if x is None else as_float64(x)


class FastEngine(AbstractEngine):
    """The lean batched stepper with the PID controller on `rtol`/`atol`.

    With `accuracy` set, each trajectory gets its own tolerance from the tolerance law
    of its problem (`problem_tolerance`; at most `ceiling` away from the seed's case).
    The tolerances are arrays, not compile-time constants: one compiled bucket serves
    every tolerance and accuracy.
    """

    rtol: Array = eqx.field(converter=as_float64)
    atol: Array = eqx.field(converter=as_float64)
    max_steps: int = eqx.field(static=True)
    method: str = eqx.field(static=True, default="dopri8")
    accuracy: Array | None = eqx.field(default=None, converter=_as_float64_or_none)
    ceiling: Array = eqx.field(default=1e-6, converter=as_float64)
    fusable = True

    def tolerances(self, problem: Problem):
        """`(rtol, atol)`: scalars, or one per trajectory from the tolerance law."""
        if self.accuracy is None:
            return self.rtol, self.atol
        tol = jax.lax.stop_gradient(problem_tolerance(problem, self.accuracy, self.ceiling))
        return tol, tol

    def __call__(self, problem):
        check_known(problem)
        rtol, atol = self.tolerances(problem)
        if problem.is_seed:
            return fast_solve(problem.eps, rtol, atol, self.max_steps, self.method)
        return fast_general(problem, rtol, atol, self.max_steps, self.method)

    def estimated_steps(self, problem):
        return problem_steps(problem, ArcLength().for_problem(problem))
