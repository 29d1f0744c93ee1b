"""The engine interface: how a bucket of dimensionless trajectories is integrated."""

import abc
from collections.abc import Callable
from typing import ClassVar

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .._core import x64 as _x64  # noqa: F401 (switches JAX to 64-bit floats; see _x64)
from .._core.problem import Problem
from .._physics.arclength import ArcLength
from .._physics.estimates import problem_steps
from .._physics.formulation import COL


class AbstractEngine(eqx.Module):
    """How a bucket of dimensionless trajectories is integrated: the engine interface.

    An engine is an equinox Module (a pytree, so it passes through `jax.jit`) with

    - `__call__(problem)`: for a `Problem` of one bucket (each active parameter a 1-D
      array, sorted and padded by the scheduler), a `[n, len(COLUMNS)]` array whose
      rows are the dimensionless results in the order of
      `escape_jax._physics.formulation.COLUMNS` (path, radius, time, delta-v,
      revolutions, flight-path angle, propellant fraction, steps taken, status code).
      It must be a pure JAX function of the problem's arrays, differentiable in forward
      mode (`jax.jvp`): `solve` puts one derivative rule above the scheduler that calls
      the engine on the tangents too.
    - `estimated_steps(problem)`: the steps each trajectory is expected to take, checked
      against `max_steps` before solving and used to sort the work; traced inside a
      compiled function (write it in `jax.numpy`).
    - `for_group(problem)`: the engine to run a group of concrete, sorted trajectories
      with (the scheduler asks before each group); by default itself.
    - `fusable`: whether its buckets may be compiled with XLA:CPU's multi-output fusion
      (`escape_jax._core.config.fused_compilation`); only engines written for it are.

    `solve(..., engine=...)` takes `"auto"`, `"multirev"`, `"fast"`, `"diffrax"` or an
    instance of a subclass (an engine of one's own).
    """

    fusable: ClassVar[bool] = False

    @abc.abstractmethod
    def __call__(self, problem: Problem) -> Float[Array, "bucket 9"]:
        """The dimensionless results of a bucket, a row per trajectory."""

    def estimated_steps(self, problem: Problem) -> Float[Array, " bucket"]:
        """The steps each trajectory of `problem` is expected to take; by default the
        estimate of the arc-length system (the energy system away from the seed's case)
        at the default tolerances."""
        return problem_steps(problem, ArcLength().for_problem(problem))

    def for_group(self, problem: Problem) -> "AbstractEngine":
        """The engine to run a group of concrete (NumPy) trajectories with."""
        del problem
        return self


def concrete_min(x) -> float:
    """The least value of a concrete array (for `for_group`), inf if empty."""
    x = np.asarray(x)
    return float(x.min()) if x.size else np.inf


class EpsEngine(AbstractEngine):
    """An engine written for the seed's case alone, in the interface of escape_jax 0.1:
    `inner(eps)` maps a bucket of eps to rows of seven columns (path, radius, time,
    revolutions, flight-path angle, steps, status code). This adapter gives it the
    engine interface (the delta-v is `eps t`, no propellant is spent); a problem with
    more parameters than eps is refused.

    `solve(a, r0, engine=EpsEngine(my_engine))`.
    """

    inner: Callable

    def __call__(self, problem):
        if not problem.is_seed:
            raise ValueError(
                f"EpsEngine runs the seed's case only (eps alone); this problem has "
                f"{', '.join(problem.active)}"
            )
        old = self.inner(problem.eps)
        path, radius, time, revolutions, angle, steps, code = (old[:, i] for i in range(7))
        columns = {
            "path": path,
            "radius": radius,
            "time": time,
            "delta_v": problem.eps * time,
            "revolutions": revolutions,
            "flight_path_angle": angle,
            "propellant_fraction": jnp.zeros_like(time),
            "num_steps": steps,
            "code": code,
        }
        return jnp.stack([columns[name] for name in COL], axis=1)
