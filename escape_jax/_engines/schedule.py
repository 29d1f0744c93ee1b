"""Scheduling a batch: sorted buckets, spread over local devices and processes.

A vmapped adaptive solve runs in lockstep: a bucket takes as many iterations as its
slowest trajectory, and the step count grows like 1/eps. So the work is deduplicated and
sorted by cost (`escape_jax._engines.derivative`), cut into buckets of similar cost, and
each group of buckets runs as one `shard_map` over the local devices, each device
solving its own bucket with no communication. Buckets are padded to a few sizes (powers of two up to
`bucket_size`), so one compiled function serves every bucket of a call and every call of
the same size. Under `jax.distributed`, processes take alternate groups and the results
are gathered.
"""

from collections.abc import Callable, Sequence
from functools import cache

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, PartitionSpec
from jaxtyping import Array, Float

from .._core import executables, x64 as _x64  # noqa: F401 (_x64: JAX to 64-bit floats)
from .._core.config import fused_compilation


@eqx.filter_jit
def solve_bucket(eps: Float[Array, " bucket"], run: eqx.Module) -> Float[Array, "bucket k"]:
    """One bucket through an engine, compiled once per engine and bucket size.

    `run` maps a bucket of eps to a row per trajectory (`run.width` columns).
    """
    return run(eps)


@eqx.filter_jit
def _solve_bucket_fused(eps, run):
    # `solve_bucket` for `fused_compilation`: a function of its own, so that its traces
    # (tuple layout) and the plain one's (stacked) never share a cache entry.
    return run(eps)


@cache
def _sharded(devices: tuple[jax.Device, ...], fused: bool = False):
    mesh = Mesh(np.array(devices), ("batch",))
    bucket = _solve_bucket_fused if fused else solve_bucket

    @eqx.filter_jit
    def sharded(eps, run):
        # check_vma=False: the bucket solve has no collectives, and diffrax's internals
        # are not annotated for varying-manual-axes checking.
        return jax.shard_map(
            lambda e: bucket(e, run),
            mesh=mesh,
            in_specs=PartitionSpec("batch"),
            out_specs=PartitionSpec("batch"),
            check_vma=False,
        )(eps)

    return sharded


# A bucket has at least two lanes: XLA:CPU compiles a one-lane bucket to other
# instructions, whose results differ from a wider bucket's in the last bit (found by the
# property tests: a scalar solve did not equal the same eps inside a batch).
MIN_LANES = 2

# A group never spans more than this ratio of eps, so that no trajectory waits for one
# that needs more than twice its steps (steps grow like 1/eps).
MAX_SPREAD = 2.0


def groups(
    eps: np.ndarray | None, n: int, bucket_size: int, num_devices: int
) -> list[tuple[int, int, int]]:
    """Cut `n` sorted items into `(start, count, per_device)` groups of buckets.

    A group is one bucket per device; `per_device` is a power of two up to `bucket_size`.
    With the sorted `eps` known (not under tracing), a group also ends before eps has
    grown by `MAX_SPREAD`: a sparse spread of eps then costs what its trajectories need,
    not `bucket_size` times its slowest one. Such a cut keeps a size that fills its
    buckets exactly (a power of two per device), so that no lane is padding.
    """
    out = []
    step = bucket_size * num_devices
    start = 0
    while start < n:
        count = min(step, n - start)
        if eps is not None:
            within = int(np.searchsorted(eps, eps[start] * MAX_SPREAD, "right")) - start
            if within < count:
                full = within // num_devices
                count = (1 << (full.bit_length() - 1)) * num_devices if full else within
        per_device = -(-count // num_devices)
        size = max(MIN_LANES, 1 << (per_device - 1).bit_length())
        out.append((start, count, min(bucket_size, size)))
        start += count
    return out


def run_group(
    chunk: Float[Array, " count"], run: eqx.Module, per_device: int, devices
) -> Float[Array, "count k"]:
    """Solve one sorted group, dealt round-robin so that devices get similar eps.

    An engine that is `fusable` is compiled with `config.fused_compilation` when this
    compiles it (concrete `chunk`); inside a user's transformation it is compiled with
    the user's computation, as written for plain compilation.
    """
    if isinstance(chunk, np.ndarray):
        run = run.for_group(chunk)
    if run.fusable and not isinstance(chunk, jax.core.Tracer):
        with fused_compilation() as fused:
            return _run_group(chunk, run, per_device, devices, fused)
    return _run_group(chunk, run, per_device, devices, False)


def run_bucket(eps, run):
    """One bucket through an engine, for the executable cache (`_core.executables`):
    keyed by this function's name, it is the same for either compile context."""
    return run(eps)


def _run_group(chunk, run, per_device, devices, fused):
    # Concrete work is dealt and gathered back in NumPy: as JAX operations these would
    # be a dispatch each, most of the time of a small solve.
    xp = np if isinstance(chunk, np.ndarray) else jnp
    num = len(devices)
    count = chunk.shape[0]
    size = per_device * num
    rest = chunk.shape[1:]  # () for eps; a parameter row per item for the general solve
    padded = xp.concatenate([chunk, xp.broadcast_to(chunk[-1], (size - count, *rest))])
    # device d: items d, d+num, ...
    dealt = padded.reshape(per_device, num, *rest).swapaxes(0, 1).reshape(size, *rest)
    if num == 1:
        # Concrete work: compiled once and kept on disk between processes, where it can be.
        out = executables.call(run_bucket, dealt, run) if xp is np else None
        if out is None:
            out = (_solve_bucket_fused if fused else solve_bucket)(dealt, run)
    else:
        out = _sharded(tuple(devices), fused)(dealt, run)
    if xp is np:
        out = np.asarray(out)
    return out.reshape(num, per_device, -1).transpose(1, 0, 2).reshape(size, -1)[:count]


def _no_transformation_active() -> bool:
    """Whether JAX traces nothing now: an eager solve or the rule of an eager `jax.jvp`
    or `jax.grad` (which solves at the top level, `jax.core.eval_context`).

    Gathering between processes needs it. Under `jax.jacfwd` the derivative rule runs
    inside JAX's batching with concrete eps; then every process solves the whole batch
    itself (same results, no split). JAX has no public test for this; it is the one
    `jax.set_mesh` makes.
    """
    try:
        from jax._src.core import trace_state_clean
    except ImportError:
        return False
    return trace_state_clean()


def run_sorted(
    work: Float[Array, " n"] | np.ndarray,
    run: eqx.Module,
    bucket_size: int,
    devices: Sequence[jax.Device] | None = None,
    key: np.ndarray | None = None,
    on_group: Callable[[int], None] | None = None,
) -> Float[Array, "n k"]:
    """Solve every element of sorted `work`: groups over devices, then over processes.

    `work` is 1-D (eps) or has a row per item; `key`, if given, is what the groups are
    cut by instead of `work` (sorted ascending, steps growing like `1/key`).
    `on_group(count)`, if given, is called as each group of `count` items is done (for
    progress bars; concrete `work` only). NumPy `work` gives a NumPy result.
    """
    devices = list(jax.local_devices() if devices is None else devices)
    n = work.shape[0]
    width = run.width  # columns per trajectory
    if n == 0:
        return jnp.zeros((0, width))
    concrete = not isinstance(work, jax.core.Tracer)
    spread = np.asarray(work if key is None else key) if concrete else None
    plan = groups(spread, n, bucket_size, len(devices))
    procs, me = jax.process_count(), jax.process_index()
    if procs > 1 and concrete and _no_transformation_active():
        from jax.experimental import multihost_utils

        mine = np.zeros((n, width))
        for g, (start, count, per_device) in enumerate(plan):
            if g % procs == me:
                chunk = work[start : start + count]
                mine[start : start + count] = np.asarray(run_group(chunk, run, per_device, devices))
        # Each element was solved by exactly one process; the others hold zeros.
        return jnp.asarray(np.asarray(multihost_utils.process_allgather(mine)).sum(axis=0))
    parts = []
    for start, count, per_device in plan:
        parts.append(run_group(work[start : start + count], run, per_device, devices))
        if on_group is not None and concrete:
            jax.block_until_ready(parts[-1])
            on_group(count)
    return (np if isinstance(work, np.ndarray) else jnp).concatenate(parts)
