"""The integrator of record: `diffrax.diffeqsolve` vmapped over a bucket."""

import diffrax as dfx
import equinox as eqx
import jax
from jaxtyping import Array, Float

from .._core import x64 as _x64  # noqa: F401 (switches JAX to 64-bit floats; see _x64)
from .._physics.estimates import problem_steps
from .._physics.formulation import AbstractFormulation
from .base import AbstractEngine


class DiffraxEngine(AbstractEngine):
    """`diffrax.diffeqsolve` of `formulation`, vmapped over the trajectories of a bucket."""

    formulation: AbstractFormulation
    solver: dfx.AbstractSolver
    controller: dfx.AbstractStepSizeController
    max_steps: int = eqx.field(static=True)

    def __call__(self, problem) -> Float[Array, "bucket 9"]:
        return jax.vmap(
            lambda p: self.formulation.solve_one(p, self.solver, self.controller, self.max_steps)
        )(problem)

    def estimated_steps(self, problem):
        return problem_steps(problem, self.formulation)
