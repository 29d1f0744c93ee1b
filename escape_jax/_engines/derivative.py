"""The one derivative rule, above every engine, and the batched solve it wraps.

Every output of a trajectory depends on its own parameters alone, so forward mode is the
cheap derivative: a tangent solve alongside the primal, one pass (`jax.jvp` of the
engine: its loops carry state and tangent together, and each Runge-Kutta stage of the
tangent is the field's derivative at the primal's stage, with the primal's step sizes),
gives the derivatives of a whole bucket. The rule sits above the scheduler rather than
on each bucket: under `jax.jvp` or `jax.grad` of an eager call its primals are concrete,
so the tangent solve is deduplicated and cut into buckets by cost just as the solve is.

How many tangents a trajectory carries:

- where the tangent `dP` is concrete (an eager `jax.jvp`), one: the derivative along
  its own row of `dP` (`AlongTangent`), whatever the number of parameters;
- otherwise (`jax.grad`, `jax.jacfwd`, under `jit`) one per active parameter: the
  Jacobian `J` (`WithTangents`), and the rule returns `J @ dP`, linear in `dP`, so that
  JAX transposes it for reverse mode. In the seed's case, where `eps` is the only
  parameter, that is one tangent too.

On CPU a solve with tangents runs in buckets of half the lanes (`tangent_bucket_size`).
"""

from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .._core import x64 as _x64  # noqa: F401 (switches JAX to 64-bit floats; see _x64)
from .._core.problem import Layout, Problem
from .._io.progress import progress_bar
from .._physics.formulation import WIDTH
from .base import AbstractEngine
from .schedule import run_sorted


def tangent_bucket_size(bucket_size: int, devices) -> int:
    """The bucket size of a solve with tangents: on CPU half of `bucket_size`.

    The tangent doubles the state each stage writes and the next ones read: a step
    with one tangent cost 1.8-2.7x one without at 128 lanes, 1.8-2.4x at 64, each
    engine 10-19% less per lane at 64 (while the solve alone is as fast at 64 lanes as
    at 128; measured on this project's 2-core machine, benchmarks/README.md,
    Derivatives). Elsewhere (GPU, TPU, not measured) `bucket_size` as it is.
    """
    devices = jax.local_devices() if devices is None else devices
    if devices[0].platform == "cpu":
        return max(1, bucket_size // 2)
    return bucket_size


class OnRows(eqx.Module):
    """An engine on the scheduler's arrays: a `[n]` eps in the seed's case, else a
    `[n, p]` matrix of the active parameters and the laws' (`Problem.rows`)."""

    engine: AbstractEngine
    layout: Layout = eqx.field(static=True)

    @property
    def width(self) -> int:
        return WIDTH

    @property
    def fusable(self) -> bool:
        return self.engine.fusable

    def problem(self, work) -> Problem:
        if work.ndim == 1:
            return Problem(eps=work)
        return Problem.from_rows(work, self.layout)

    def for_group(self, chunk: np.ndarray) -> "OnRows":
        return OnRows(self.engine.for_group(self.problem(chunk)), self.layout)

    def __call__(self, work) -> Float[Array, "bucket 9"]:
        return self.engine(self.problem(work))


class WithTangents(eqx.Module):
    """An engine's outputs and their derivatives along each column of the rows.

    Columns: the outputs, then the Jacobian row-major (`WIDTH` outputs by `p`
    parameters; in the seed's case, one tangent column per output).
    """

    run: OnRows

    @property
    def width(self) -> int:
        return WIDTH * (1 + self.run.layout.width)

    @property
    def fusable(self) -> bool:
        return self.run.fusable

    def for_group(self, chunk: np.ndarray) -> "WithTangents":
        return WithTangents(self.run.for_group(chunk))

    def __call__(self, work):
        if work.ndim == 1:
            out, tangent = jax.jvp(self.run, (work,), (jnp.ones_like(work),))
            return jnp.concatenate([out, tangent], axis=1)
        # A tangent direction per parameter, the same for every row (each row's outputs
        # depend on its own parameters alone), alongside one primal solve.
        p = work.shape[1]
        basis = jnp.broadcast_to(jnp.eye(p)[:, None, :], (p, *work.shape))
        out, jac = jax.vmap(lambda t: jax.jvp(self.run, (work,), (t,)), out_axes=(None, 0))(basis)
        return jnp.concatenate([out, jac.transpose(1, 2, 0).reshape(work.shape[0], -1)], axis=1)


class AlongTangent(eqx.Module):
    """An engine's outputs and their derivative along a direction per row.

    Its work is `[rows, directions]` (`2 p` columns: each row's parameters, then the
    direction of its tangent); columns: the outputs, then their derivatives along the
    direction. One tangent per trajectory for any number of parameters, where
    `WithTangents` carries one per parameter.
    """

    run: OnRows

    @property
    def width(self) -> int:
        return 2 * WIDTH

    @property
    def fusable(self) -> bool:
        return self.run.fusable

    def for_group(self, chunk: np.ndarray) -> "AlongTangent":
        return AlongTangent(self.run.for_group(chunk[:, : chunk.shape[1] // 2]))

    def __call__(self, work):
        p = work.shape[1] // 2
        out, tangent = jax.jvp(self.run, (work[:, :p],), (work[:, p:],))
        return jnp.concatenate([out, tangent], axis=1)


def solve_work(work, run, bucket_size, devices, key_of: Callable, progress=False):
    """Every element of `work` through `run`, deduplicated and in sorted buckets.

    `key_of(work)` is what the work is sorted and cut into groups by (ascending, the
    steps growing like `1/key`).
    """
    if isinstance(work, jax.core.Tracer):  # jit, vmap: sort, keep every element
        order = jnp.argsort(key_of(work))
        return run_sorted(work[order], run, bucket_size, devices)[jnp.argsort(order)]
    # Concrete: each distinct element once. The work stays a NumPy array: under reverse
    # mode this runs inside JAX's partial evaluation, where `jnp.asarray` of a constant
    # would hand the scheduler a tracer.
    unique, inverse = np.unique(np.asarray(work), axis=0, return_inverse=True)
    desc = "solve" if isinstance(run, OnRows) else "solve with derivatives"
    # Evaluated as at the top level (`eval_context`): there, under `jax.grad`, each
    # compiled call (a group's bucket, the sort key) is dispatched directly instead of
    # through the partial evaluation's trace, whose per-call overhead cost the standard
    # sweep's gradient about 6% of its time (80 groups).
    with jax.core.eval_context():
        key = np.asarray(key_of(unique))
        order = np.argsort(key, kind="stable")
        total = unique.shape[0]
        with progress_bar(progress, total=total, desc=desc, unit=" trajectories") as bar:
            on_group = bar.update if progress else None
            out = run_sorted(
                unique[order], run, bucket_size, devices, key=key[order], on_group=on_group
            )
    return jnp.asarray(out[np.argsort(order)][inverse.reshape(-1)])


def dimensionless(
    work, run: OnRows, bucket_size: int, devices, key_of: Callable, progress: bool = False
) -> Float[Array, "n 9"]:
    """The dimensionless outputs of every element of `work`, with the derivative rule."""

    @jax.custom_jvp
    def outputs(w):
        return solve_work(w, run, bucket_size, devices, key_of, progress)

    @outputs.defjvp
    def outputs_jvp(primals, tangents):
        (w,), (dw,) = primals, tangents
        size = tangent_bucket_size(bucket_size, devices)
        concrete = not isinstance(w, jax.core.Tracer) and not isinstance(dw, jax.core.Tracer)
        if concrete and w.ndim == 2 and w.shape[1] > 1:
            # One tangent along each row's own direction, solved once per distinct
            # (row, direction); sorted and cut into groups by the row's cost.
            p = w.shape[1]
            along = np.concatenate([np.asarray(w), np.asarray(dw, dtype=np.float64)], axis=1)
            both = solve_work(
                along, AlongTangent(run), size, devices, lambda x: key_of(x[:, :p]), progress
            )
            return both[:, :WIDTH], both[:, WIDTH:]
        both = solve_work(w, WithTangents(run), size, devices, key_of, progress)
        out, jac = both[:, :WIDTH], both[:, WIDTH:]
        if w.ndim == 1:
            return out, jac * dw[:, None]
        return out, jnp.einsum("nkj,nj->nk", jac.reshape(-1, WIDTH, w.shape[1]), dw)

    return outputs(work)
