"""The one output layout and the formulation interface.

A formulation is a way of integrating one dimensionless trajectory with
`diffrax.diffeqsolve`; it says which problems it supports (`supports`) and what it
gives for one it does not (`for_problem`). Every formulation and every engine returns
its results in the columns of `COLUMNS`.
"""

import abc

import diffrax as dfx
import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float, Scalar

from .._core import x64 as _x64  # noqa: F401 (switches JAX to 64-bit floats; see _x64)
from .._core.problem import Problem
from .._core.result import Status


COLUMNS = (
    "path",
    "radius",
    "time",
    "delta_v",
    "revolutions",
    "flight_path_angle",
    "propellant_fraction",
    "num_steps",
    "code",
)
"""Columns of every engine's output: dimensionless results, then bookkeeping."""

COL = {name: i for i, name in enumerate(COLUMNS)}
WIDTH = len(COLUMNS)

# Status codes a formulation can report, carried as floats in the output.
CODE_OK = float(Status.ok)
CODE_MAX_STEPS = float(Status.max_steps_reached)
CODE_FAILED = float(Status.solver_failed)
CODE_NO_ESCAPE = float(Status.no_escape)
CODE_PROPELLANT = float(Status.propellant_exhausted)


def pack(path, radius, time, delta_v, theta, gamma, propellant, num_steps, code, axis=0) -> Array:
    """Dimensionless results in the order of `COLUMNS`, stacked along `axis`; `theta`
    the polar angle swept (rad), `gamma` the flight-path angle (rad)."""
    return jnp.stack(
        [
            path,
            radius,
            time,
            delta_v,
            theta / (2.0 * jnp.pi),
            gamma,
            propellant,
            jnp.asarray(num_steps).astype(jnp.float64),
            code,
        ],
        axis=axis,
    )


def code_of(result: dfx.RESULTS) -> Scalar:
    """The status code of a diffrax result (a terminating event is a success)."""
    return jnp.where(
        (result == dfx.RESULTS.successful) | (result == dfx.RESULTS.event_occurred),
        CODE_OK,
        jnp.where(result == dfx.RESULTS.max_steps_reached, CODE_MAX_STEPS, CODE_FAILED),
    )


def integrate_from_zero(field, y0, args, t1, solver, controller, max_steps, saveat, event=None):
    """`diffrax.diffeqsolve` of `field` from 0 to `t1` as every formulation runs it:
    forward-mode differentiable, its failures reported in the result rather than raised."""
    return dfx.diffeqsolve(
        dfx.ODETerm(field),
        solver,
        t0=0.0,
        t1=t1,
        dt0=None,
        y0=y0,
        args=args,
        saveat=saveat,
        stepsize_controller=controller,
        event=event,
        max_steps=max_steps,
        adjoint=dfx.ForwardMode(),
        throw=False,
    )


class AbstractFormulation(eqx.Module):
    """A way of integrating one dimensionless trajectory with diffrax.

    `steps_per_revolution` is what the budget check expects at the default tolerances.
    `integrate` and `outputs` take a `Problem` of scalars (one trajectory).
    """

    steps_per_revolution: eqx.AbstractClassVar[float]
    parameters: eqx.AbstractClassVar[tuple[str, ...]]

    def supports(self, problem: Problem) -> bool:
        """Whether this formulation integrates `problem`: whether it knows every active
        parameter (`parameters`) and its steering law (`steers`)."""
        known = set(problem.active) <= set(self.parameters)
        return known and self.steers(problem.steering) and self.throttles(problem.throttle)

    def steers(self, steering) -> bool:
        """Whether this formulation integrates the steering law `steering` (`None`:
        thrust along the velocity); by default that law alone."""
        return steering is None

    def throttles(self, throttle) -> bool:
        """Whether this formulation integrates the throttle law `throttle` (`None`: the
        engine always on); by default that law alone."""
        return throttle is None

    def for_problem(self, problem: Problem) -> "AbstractFormulation":
        """The formulation to run `problem` with: this one where it is supported."""
        if not self.supports(problem):
            law = "".join(f" and {n}={x!r}" for n, x in problem.laws.items())
            raise ValueError(
                f"formulation={self!r} does not integrate a problem with the parameters "
                f"{', '.join(problem.active)}{law}"
            )
        return self

    def with_propellant_bound(self, bound: float) -> "AbstractFormulation":
        """This formulation for a batch whose largest `max_propellant_fraction` is
        `bound`: by default itself (the bound is checked on the results)."""
        del bound
        return self

    @abc.abstractmethod
    def integrate(
        self,
        problem: Problem,
        solver: dfx.AbstractSolver,
        controller: dfx.AbstractStepSizeController,
        max_steps: int,
        saveat: dfx.SaveAt = dfx.SaveAt(t1=True),
    ) -> dfx.Solution:
        """The diffrax solution of one dimensionless trajectory up to the target."""

    @abc.abstractmethod
    def outputs(self, problem: Problem, sol: dfx.Solution) -> Float[Array, " 9"]:
        """Dimensionless results at the target in the order of `COLUMNS`."""

    def solve_one(self, problem, solver, controller, max_steps) -> Float[Array, " 9"]:
        return self.outputs(problem, self.integrate(problem, solver, controller, max_steps))


class AbstractBatchedFormulation(AbstractFormulation):
    """A capability marker: a formulation whose system the fast and multi-revolution
    engines also run, on a struct-of-arrays batch with a hand-written tangent
    (`ArcLength`, `Energy`)."""
