"""The multi-revolution engine as `solve` runs it: macro steps from circular starts
(`multirev`) and from eccentric ones (`multirev_elliptic`, which builds on `multirev`),
each trajectory routed to them or to direct integration by their costs."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._core import x64 as _x64  # noqa: F401 (switches JAX to 64-bit floats; see _x64)
from .._physics.energy import Energy
from .._physics.estimates import tolerance_for_accuracy
from . import multirev_elliptic as elliptic  # by module: tests patch its routing
from .base import AbstractEngine, concrete_min
from .fast import check_known, FastEngine
from .multirev import (
    DEFAULT_MACRO_TOL,
    estimated_steps_multirev,
    MACRO_BELOW,
    macro_budget,
    multirev_general,
    multirev_solve,
)


class MultirevEngine(AbstractEngine):
    """The multi-revolution engine: macro steps of many revolutions while the local
    thrust ratio `a r^2` is below `HANDOVER`, then the `direct` engine's stepper to the
    target.

    Macro steps are taken from circular starts with eps below `MACRO_BELOW`, and from
    eccentric starts where `multirev_elliptic.takes_elliptic` finds them cheaper
    (`elliptic`, `circular`: whether a bucket's program has either macro phase,
    `for_group`); every other trajectory is integrated directly from the start, exactly
    as by `direct` (a group with no macro step is handed to it, `for_group`). `direct`'s tolerances
    govern the direct part and `macro_tol` the macro steps. With `direct.accuracy`: in
    the seed's case the tolerance law on the revolutions left at the hand-over,
    otherwise the problem's law from the start; the macro tolerance is `accuracy / 10`.
    """

    direct: FastEngine
    macro_tol: float = eqx.field(static=True, default=DEFAULT_MACRO_TOL)
    elliptic: bool = eqx.field(static=True, default=True)
    circular: bool = eqx.field(static=True, default=True)
    fusable = True

    def __call__(self, problem):
        check_known(problem)
        d = self.direct
        if problem.laws:  # macro steps average continuous tangential thrust only
            return d(problem)
        if problem.is_seed:
            eps = problem.eps
            budget = macro_budget(d.max_steps)
            if d.accuracy is None:
                return multirev_solve(
                    eps, d.rtol, d.atol, d.max_steps, self.macro_tol, d.method, budget
                )
            accuracy = d.accuracy

            def tol(eps, radius):  # the law on the revolutions left after the hand-over
                left = 1.0 / (8.0 * jnp.pi * eps * radius * radius)
                return jax.lax.stop_gradient(tolerance_for_accuracy(eps, accuracy, left))

            return multirev_solve(eps, tol, tol, d.max_steps, accuracy / 10.0, d.method, budget)
        rtol, atol = d.tolerances(problem)
        macro_tol = self.macro_tol if d.accuracy is None else d.accuracy / 10.0
        rows = _rows(problem)
        if problem.e0 is not None and self.elliptic:
            return elliptic.multirev_eccentric(
                rows, _takes_elliptic(problem), rtol, atol, d.max_steps,
                jax.lax.stop_gradient(macro_tol), d.method, macro_budget(d.max_steps),
                d.accuracy, d.ceiling, self.circular,
            )  # fmt: skip
        return multirev_general(
            rows, rtol, atol, d.max_steps, jax.lax.stop_gradient(macro_tol), d.method,
            macro_budget(d.max_steps),
        )  # fmt: skip

    def estimated_steps(self, problem):
        if problem.is_seed:
            return estimated_steps_multirev(problem.eps)
        direct = self.direct.estimated_steps(problem)
        if problem.laws:
            return direct
        if problem.e0 is not None:
            direct = jnp.where(
                _takes_elliptic(problem), elliptic.estimated_steps_elliptic(_rows(problem)), direct
            )
        return jnp.where(_takes_macro(problem), 2.0 * estimated_steps_multirev(problem.eps), direct)

    def for_group(self, problem):
        # No macro step in the group: the direct engine gives the same results, and is a
        # smaller function to trace and compile; no eccentric one: the circular engine.
        # A steering or throttle law runs on the direct engine.
        d = self.direct
        if problem.laws:
            return self.direct
        if problem.e0 is None:
            return self.direct if concrete_min(problem.eps) >= MACRO_BELOW else self
        takes = np.asarray(_takes_macro(problem))
        eccentric = bool(np.asarray(_takes_elliptic(problem)).any())
        if not (takes.any() or eccentric):
            return self.direct
        circular = bool(takes.any())
        return MultirevEngine(d, self.macro_tol, eccentric, circular or not eccentric)


def _takes_macro(problem):
    """Which trajectories take macro steps: circular starts below `MACRO_BELOW`."""
    return (problem.value("e0") == 0.0) & (problem.eps < MACRO_BELOW)


def _rows(problem):
    return tuple(problem.full(n) for n in Energy.parameters)


def _takes_elliptic(problem):
    """Which trajectories take `multirev_elliptic`'s macro steps: eccentric starts
    where its estimate is below direct integration's (`takes_elliptic`)."""
    return elliptic.takes_elliptic(_rows(problem))
