"""The engine interface: how a bucket of dimensionless trajectories is integrated."""

import abc
from typing import ClassVar

import equinox as eqx
import numpy as np
from jaxtyping import Array, Float

from .._core import x64 as _x64  # noqa: F401 (switches JAX to 64-bit floats; see _x64)
from .._core.problem import Problem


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

    @abc.abstractmethod
    def estimated_steps(self, problem: Problem) -> Float[Array, " bucket"]:
        """The steps each trajectory of `problem` is expected to take."""

    def for_group(self, problem: Problem) -> "AbstractEngine":
        """The engine to run a group of concrete (NumPy) trajectories with."""
        del problem
        return self


def concrete_min(x) -> float:
    """The least value of a concrete array (for `for_group`), inf if empty."""
    x = np.asarray(x)
    return float(x.min()) if x.size else np.inf
