"""The one derivative rule, above every engine, and the batched solve it wraps.

Every output of a trajectory depends on its own parameters alone, so forward mode is the
cheap derivative: one tangent solve per active parameter alongside the primal gives the
Jacobian of the whole bucket (one tangent in the seed's case, where `eps` is the only
parameter). The rule sits above the scheduler rather than on each bucket: under
`jax.jvp` or `jax.grad` of an eager call its primals are concrete, so the tangent solve
is deduplicated and cut into buckets by cost just as the solve is. It returns `J @ dP`,
linear in the tangent `dP`, so JAX transposes it for reverse mode.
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
    key = np.asarray(key_of(unique))
    order = np.argsort(key, kind="stable")
    desc = "solve" if run.width == WIDTH else "solve with derivatives"
    with progress_bar(progress, total=unique.shape[0], desc=desc, unit=" trajectories") as bar:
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
        both = solve_work(w, WithTangents(run), bucket_size, devices, key_of, progress)
        out, jac = both[:, :WIDTH], both[:, WIDTH:]
        if w.ndim == 1:
            return out, jac * dw[:, None]
        return out, jnp.einsum("nkj,nj->nk", jac.reshape(-1, WIDTH, w.shape[1]), dw)

    return outputs(work)
