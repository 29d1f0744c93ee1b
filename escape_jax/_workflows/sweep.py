"""Sweeps that never lose work: checkpointed chunks, checksums, a lock, atomic files.

A sweep is a set of `(a, r0)` pairs (a grid or a list) about one body. The pairs are
sorted by eps and cut into chunks; each chunk goes through `solve` (which deduplicates,
buckets and spreads it over the devices) and is saved at once, atomically, under
`<out>.parts/`, followed by a checksum file; a chunk counts as done only when its
checksum matches. An interrupted sweep (Ctrl-C, SIGTERM, a crash, even SIGKILL) keeps
every finished chunk; `resume=True` solves only the rest, after checking that the saved
chunks were made with the same settings and that none is damaged (a damaged one is
solved again). One process at a time writes a sweep: `<out>.lock` is locked for the
whole run. The final CSV (and, for grids, the NetCDF file) are written to a temporary
name and renamed into place when complete, so a file at the final name is always a
complete sweep.
"""

import hashlib
import inspect
import io
import json
import math
import os
import re
import secrets
import shutil
import signal
import threading
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from filelock import FileLock, Timeout

from .._core import x64 as _x64  # noqa: F401 (switches JAX to 64-bit floats; see _x64)
from .._core.defaults import DEFAULT_ATOL, DEFAULT_CHUNK_SIZE, DEFAULT_MAX_STEPS, DEFAULT_RTOL
from .._core.fields import VERSION
from .._core.inputs import as_si
from .._core.result import EscapeResult, OUTPUTS
from .._core.tables import dataset
from .._io.files import atomic_write, check_output, check_regular, write_csv
from .._io.progress import logger, progress_bar
from .._solve import estimated_cost, solve
from .compare import compare


class SweepExistsError(RuntimeError):
    """A partial sweep is on disk for this output and `resume` was not asked for, or it
    is not the sweep asked for."""


class SweepLockedError(RuntimeError):
    """Another process is writing the same sweep (its lock file is held)."""


class SweepWarning(UserWarning):
    """Something about a sweep the user should know, that does not stop it."""


_CHUNK_KEYS = ("idx", "eps", *OUTPUTS, "status", "num_steps")
# The problem's scalar settings beyond (a, r0, mu): the same for every pair of a sweep.
PROBLEM = ("exhaust_velocity", "v_inf", "eccentricity", "true_anomaly")
# Options of `solve` that a sweep sets itself, and where they come from.
_SET_BY_SWEEP = {
    "a": "the sweep's pairs",
    "r0": "the sweep's pairs",
    "mu": "Sweep(mu=...)",
    "rtol": "Sweep(rtol=...)",
    "atol": "Sweep(atol=...)",
    **{k: f"Sweep({k}=...)" for k in PROBLEM},
    "throw": "run_sweep (always throw=False: failed pairs get a status)",
}
_SOLVE_OPTIONS = frozenset(inspect.signature(solve).parameters)


@dataclass
class Sweep:
    """`(a, r0)` pairs about one body. For a grid, `grid_shape = (len(a), len(r0))`.

    **Fields:**

    - `a`, `r0`: the pairs, two 1-D arrays of the same length (SI units).
    - `mu`: gravitational parameter, m^3/s^2.
    - `grid`: for a grid, its two axes `(a_values, r0_values)` (see `from_grid`).
    - `rtol`, `atol`: tolerances passed to `solve`.
    - `chunk_size`: pairs per checkpoint, a positive integer.
    - `meta`: extra attributes for the NetCDF file.
    - `exhaust_velocity` (m/s; infinite: constant acceleration), `v_inf` (m/s),
      `eccentricity`, `true_anomaly` (rad): the problem's further settings, as for
      `solve`, the same for every pair (default: the seed's case).
    """

    a: np.ndarray
    r0: np.ndarray
    mu: float
    grid: tuple[np.ndarray, np.ndarray] | None = None
    rtol: float = DEFAULT_RTOL
    atol: float = DEFAULT_ATOL
    chunk_size: int = DEFAULT_CHUNK_SIZE
    meta: dict = field(default_factory=dict)
    exhaust_velocity: float = math.inf
    v_inf: float = 0.0
    eccentricity: float = 0.0
    true_anomaly: float = 0.0

    def __post_init__(self):
        self.a, self.r0 = _pairs("a", self.a), _pairs("r0", self.r0)
        self.mu = float(as_si("mu", self.mu))
        for k in PROBLEM:
            value = as_si(k, getattr(self, k))
            if np.ndim(value) != 0:
                raise ValueError(f"{k} must be a scalar (the same for every pair), got {value!r}")
            setattr(self, k, float(value))
        size = self.chunk_size
        if isinstance(size, bool) or not isinstance(size, (int, np.integer)) or size < 1:
            raise ValueError(f"chunk_size must be a positive integer, got chunk_size={size!r}")
        if np.ndim(self.a) != 1 or np.shape(self.a) != np.shape(self.r0):
            raise ValueError(
                "a and r0 must be 1-D arrays of the same length, got shapes "
                f"{np.shape(self.a)} and {np.shape(self.r0)}"
            )

    @classmethod
    def from_grid(cls, a_values, r0_values, mu, **kwargs) -> "Sweep":
        a_values, r0_values = _pairs("a", a_values), _pairs("r0", r0_values)
        a, r0 = np.meshgrid(a_values, r0_values, indexing="ij")
        return cls(a.ravel(), r0.ravel(), float(mu), grid=(a_values, r0_values), **kwargs)

    def settings(self, solve_kwargs: dict | None = None) -> dict:
        """Everything that decides a sweep's results, as JSON values.

        **Arguments:**

        - `solve_kwargs`: the further options of `solve` (as given to `run_sweep`); a
          value that is not a JSON number, string or None is recorded by its `repr`.

        **Returns:** the package version, the pairs (count and sha256), `mu`,
        `exhaust_velocity` (`"inf"` for constant acceleration), `v_inf`,
        `eccentricity`, `true_anomaly`, `rtol`, `atol`, `chunk_size`, `max_steps` (the
        default if not given) and every option in `solve_kwargs`.
        """
        pairs = hashlib.sha256()
        for x in (self.a, self.r0):
            pairs.update(np.ascontiguousarray(x, dtype=np.float64).tobytes())
        settings = {
            "version": VERSION,
            "pairs": int(np.size(self.a)),
            "pairs_sha256": pairs.hexdigest(),
            "mu": float(self.mu),
            **{k: _json_value(getattr(self, k)) for k in PROBLEM},
            "rtol": float(self.rtol),
            "atol": float(self.atol),
            "chunk_size": int(self.chunk_size),
            "max_steps": DEFAULT_MAX_STEPS,
        }
        for k, v in (solve_kwargs or {}).items():
            settings[k] = _json_value(v)
        return settings

    def fingerprint(self, solve_kwargs: dict | None = None) -> str:
        """A short hash of `settings(solve_kwargs)`: equal for sweeps with equal results."""
        return _fingerprint(self.settings(solve_kwargs))


def _pairs(name: str, values) -> np.ndarray:
    """SI float64 values of a sweep's inputs (quantities converted; masked -> NaN)."""
    values = as_si(name, values)
    if isinstance(values, np.ma.MaskedArray):
        values = values.astype(np.float64).filled(np.nan)
    return np.asarray(values, dtype=np.float64)


def _fingerprint(settings: dict) -> str:
    text = json.dumps(settings, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _json_value(v):
    if isinstance(v, np.generic):
        v = v.item()
    if isinstance(v, float) and not math.isfinite(v):
        return repr(v)  # "inf": JSON has no infinity
    return v if v is None or isinstance(v, (bool, int, float, str)) else repr(v)


def _solve_options(sweep: Sweep, solve_kwargs: dict | None) -> dict:
    """The keyword arguments of every chunk's `solve`; refuses options it cannot take."""
    for k in solve_kwargs or {}:
        if k in _SET_BY_SWEEP:
            raise ValueError(f"solve_kwargs: {k} is set by {_SET_BY_SWEEP[k]}, not here")
        if k not in _SOLVE_OPTIONS:
            raise ValueError(f"solve_kwargs: solve has no option {k!r}")
    problem = {k: getattr(sweep, k) for k in PROBLEM}
    return {"rtol": sweep.rtol, "atol": sweep.atol, **problem, **(solve_kwargs or {})}


def _chunk_file(parts: Path, i: int) -> Path:
    return parts / f"chunk_{i:06d}.npz"


def _checksum_file(parts: Path, i: int) -> Path:
    return parts / f"chunk_{i:06d}.sha256"


def _save_chunk(parts: Path, i: int, arrays: dict[str, np.ndarray]) -> None:
    """The chunk, then its checksum file (`sha256sum` format): the chunk counts from then."""
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    data = buffer.getvalue()
    chunk = _chunk_file(parts, i)
    atomic_write(chunk, lambda p: p.write_bytes(data))
    line = f"{hashlib.sha256(data).hexdigest()}  {chunk.name}\n"
    atomic_write(_checksum_file(parts, i), lambda p: p.write_text(line))


class _BadChunk(Exception):
    pass


def _load_chunk(parts: Path, i: int, idx: np.ndarray) -> dict[str, np.ndarray] | None:
    """The saved arrays of chunk `i` (pairs `idx`), or None if it was never saved.

    Raises `_BadChunk` with the reason when the chunk or its checksum is missing,
    unreadable, does not match, or holds other pairs.
    """
    chunk, checksum = _chunk_file(parts, i), _checksum_file(parts, i)
    if not chunk.exists() and not checksum.exists():
        return None
    if not checksum.exists():
        raise _BadChunk(f"has no checksum file {checksum.name} (stopped while saving?)")
    if not chunk.exists():
        raise _BadChunk(f"is missing, though its checksum file {checksum.name} is there")
    try:
        data = chunk.read_bytes()
        expected = checksum.read_bytes().split()
    except OSError as exc:
        raise _BadChunk(f"cannot be read ({exc})") from None
    if not expected or hashlib.sha256(data).hexdigest().encode() != expected[0]:
        raise _BadChunk(f"does not match its checksum in {checksum.name}")
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as z:
            arrays = {k: z[k] for k in _CHUNK_KEYS}
    except Exception as exc:  # whatever a damaged archive raises
        raise _BadChunk(f"cannot be read ({type(exc).__name__}: {exc})") from None
    if not np.array_equal(arrays["idx"], idx) or any(v.shape != idx.shape for v in arrays.values()):
        raise _BadChunk("holds other pairs than its place in the sweep")
    return arrays


class _Terminated(BaseException):
    pass


def _raise_terminated(signum, frame):
    raise _Terminated()


def _interrupted(exc: BaseException | None) -> bool:
    """Whether `exc` is, or was caused by, Ctrl-C or SIGTERM.

    A signal's exception can surface inside C code that called back into Python (NumPy
    hashing a dtype, say), which then reports a `SystemError` caused by it.
    """
    for _ in range(16):
        if exc is None:
            return False
        if isinstance(exc, (KeyboardInterrupt, _Terminated)):
            return True
        exc = exc.__cause__ or exc.__context__
    return False


def _check_distinct(netcdf: Path | None, others: dict[str, Path]) -> None:
    if netcdf is None:
        return
    for what, path in others.items():
        if netcdf.resolve() == path.resolve():
            raise ValueError(f"netcdf {netcdf} is the same file as {what} {path}; give another")


def _lock(path: Path) -> FileLock:
    lock = FileLock(path, timeout=0)
    try:
        lock.acquire()
    except Timeout:
        raise SweepLockedError(
            f"another process is writing this sweep: its lock file {path} is held; "
            "wait for that process to finish, or stop it"
        ) from None
    except OSError as exc:
        raise ValueError(f"cannot lock {path} ({exc.strerror or exc})") from None
    return lock


def _remove_tree(folder: Path) -> None:
    """Rename the folder away at once, then delete it: never a half-deleted checkpoint."""
    trash = folder.with_name(f".{folder.name}.{secrets.token_hex(8)}.trash")
    os.rename(folder, trash)
    shutil.rmtree(trash)


def _remove_leftovers(out: Path, parts: Path) -> None:
    """Temporary files and folders of this output left by a killed run (we hold the lock)."""
    names = rf"\.({re.escape(out.name)}|{re.escape(parts.name)})\.[0-9a-f]{{16}}\.(tmp|trash)"
    for p in out.parent.iterdir():
        if not re.fullmatch(names, p.name):
            continue
        if p.is_dir() and not p.is_symlink():
            shutil.rmtree(p)
        else:
            p.unlink()


def run_sweep(
    sweep: Sweep,
    out: str | os.PathLike,
    *,
    resume: bool = False,
    netcdf: str | os.PathLike | None = None,
    progress: bool = True,
    solve_kwargs: dict | None = None,
) -> dict[str, np.ndarray]:
    """Solve a sweep chunk by chunk with checkpoints; write the CSV (and NetCDF) at the end.

    Before any work, the outputs are checked (their folders are made if missing and must
    be writable; `out`, `netcdf` and the lock must be regular files or not exist, never
    a folder, a device such as /dev/null, a named pipe or a socket, which the final
    rename would replace; `out` and `netcdf` must be different) and `<out>.lock` is
    locked for the whole run.

    **Arguments:**

    - `sweep`: the pairs.
    - `out`: the CSV to write. Checkpoints live in `<out>.parts/` until it is complete.
    - `resume`: finish a partial sweep found in `<out>.parts/`. It must have been
      started with the same settings (`Sweep.settings`: pairs, mu, tolerances,
      chunk size, every solve option, package version), or `SweepExistsError` says
      which differ. Every saved chunk is checked against its checksum; a damaged one is
      solved again, with a `SweepWarning` naming it. Without `resume`, a partial sweep
      there is an error, never silently reused.
    - `netcdf`: also write an xarray Dataset here (grids only: dimensions `a`, `r0`).
    - `progress`: show a progress bar (tqdm) with rate and ETA.
    - `solve_kwargs`: further options of `solve` for every chunk (`max_steps`,
      `bucket_size`, `engine`, ...); they are part of the sweep's settings.

    **Returns:** the table as a dict of columns (the CSV's contents).

    **Raises:** `ValueError` for bad settings or outputs that cannot be written,
    `SweepLockedError` if another process is writing the same sweep,
    `SweepExistsError` for a partial sweep that cannot be resumed,
    `KeyboardInterrupt` (with how many chunks are saved) on Ctrl-C or SIGTERM, and
    `OSError` for a file that cannot be written (say, the disk is full), naming it, with
    a note of how many chunks are saved.
    """
    out = Path(out)
    netcdf = None if netcdf is None else Path(netcdf)
    if netcdf is not None and sweep.grid is None:
        raise ValueError("netcdf output needs a grid sweep (dimensions a and r0)")
    options = _solve_options(sweep, solve_kwargs)
    settings = sweep.settings(solve_kwargs)
    parts = out.with_name(out.name + ".parts")
    lock_file = out.with_name(out.name + ".lock")
    _check_distinct(netcdf, {"out": out, "the checkpoint folder": parts, "the lock": lock_file})
    check_output(out, "out")
    if netcdf is not None:
        check_output(netcdf, "netcdf")
    check_regular(lock_file, "the lock")

    chunks = -(-int(np.size(sweep.a)) // sweep.chunk_size)
    in_main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, _raise_terminated) if in_main_thread else None
    lock = None
    try:
        lock = _lock(lock_file)
        return _run_locked(sweep, out, parts, netcdf, settings, options, resume, progress)
    except BaseException as exc:
        saved = sum(_checksum_file(parts, i).exists() for i in range(chunks))
        if isinstance(exc, OSError) and saved and not _interrupted(exc):
            # A file that could not be written (the disk is full, say): the work is kept.
            exc.add_note(
                f"{saved} of {chunks} chunks are saved in {parts}; rerun with resume=True "
                "(CLI: --resume) to finish"
            )
        if not _interrupted(exc):
            raise
        raise KeyboardInterrupt(
            f"sweep interrupted: {saved} of {chunks} chunks are saved in {parts}; "
            "rerun with resume=True (CLI: --resume) to finish"
        ) from None
    finally:
        if lock is not None:
            lock.release()
        if in_main_thread:
            signal.signal(signal.SIGTERM, previous)


def _run_locked(sweep, out, parts, netcdf, settings, options, resume, progress):
    """`run_sweep` once the lock is held."""
    _remove_leftovers(out, parts)
    manifest = parts / "sweep.json"
    fingerprint = _fingerprint(settings)
    created = not parts.exists()
    if not created:
        if not resume:
            raise SweepExistsError(
                f"a partial sweep is saved in {parts}: pass resume=True (CLI: --resume) "
                "to finish it, or delete that folder to start again"
            )
        _check_manifest(manifest, settings, fingerprint)
    else:
        if resume:
            warnings.warn(
                f"nothing to resume: no partial sweep in {parts}"
                + (f" ({out} is a finished one)" if out.exists() else "")
                + "; solving the whole sweep",
                SweepWarning,
                stacklevel=3,
            )
        record = json.dumps({"fingerprint": fingerprint, "settings": settings}, indent=1)
        new = parts.with_name(f".{parts.name}.{secrets.token_hex(8)}.tmp")
        new.mkdir()
        atomic_write(new / manifest.name, lambda p: p.write_text(record + "\n"))
        os.rename(new, parts)

    eps = sweep.a * sweep.r0**2 / sweep.mu
    order = np.argsort(eps, kind="stable")
    bounds = list(range(0, order.size, sweep.chunk_size))
    pairs = [order[s : s + sweep.chunk_size] for s in bounds]
    try:  # the progress weights: each pair's steps, as the engine expects them
        cost = estimated_cost(sweep.a, sweep.r0, sweep.mu, **options).reshape(-1)
    except Exception:
        if created:  # bad options: leave nothing behind that would ask for a resume
            _remove_tree(parts)
        raise
    chunk_cost = [float(cost[idx].sum()) for idx in pairs]
    results = {}
    for i, idx in enumerate(pairs):
        try:
            arrays = _load_chunk(parts, i, idx)
        except _BadChunk as exc:
            warnings.warn(
                f"checkpoint {_chunk_file(parts, i)} {exc}; solving it again",
                SweepWarning,
                stacklevel=3,
            )
            _chunk_file(parts, i).unlink(missing_ok=True)
            _checksum_file(parts, i).unlink(missing_ok=True)
            continue
        if arrays is not None:
            results[i] = arrays
    missing = np.array([i not in results for i in range(len(pairs))], bool)
    missing = _missing_on_any_process(missing)

    todo = np.flatnonzero(missing).tolist()
    logger.info(
        "sweep %s: %d of %d chunks verified on disk, %d to solve",
        out,
        len(pairs) - len(todo),
        len(pairs),
        len(todo),
    )
    with progress_bar(
        progress,
        total=sum(chunk_cost),
        initial=sum(c for c, m in zip(chunk_cost, missing) if not m),
        unit=" steps",
        unit_scale=True,
        desc=f"sweep {sweep.a.size:,} pairs",
    ) as bar:
        try:
            for i in todo:
                idx = pairs[i]
                r = solve(sweep.a[idx], sweep.r0[idx], sweep.mu, throw=False, **options)
                arrays = {"idx": idx, **r.to_dict()}
                _save_chunk(parts, i, arrays)
                results[i] = arrays
                bar.update(chunk_cost[i])
                logger.debug("sweep %s: chunk %d saved", out, i)
        except Exception:
            # Bad options (say max_steps=0) fail on the first chunk: leave nothing behind
            # that would ask for a resume.
            if created and not results:
                _remove_tree(parts)
            raise

    # From the chunks verified above and those solved since, not read back again.
    table = _assemble(sweep, results)
    atomic_write(out, lambda p: write_csv(p, table))
    if netcdf is not None:
        atomic_write(netcdf, lambda p: _write_netcdf(p, sweep, table, settings))
    _remove_tree(parts)
    return table


def _check_manifest(manifest: Path, settings: dict, fingerprint: str) -> None:
    """Refuse to resume a partial sweep made with other settings, naming them."""
    parts = manifest.parent
    try:
        saved = json.loads(manifest.read_text())
    except (OSError, ValueError) as exc:
        raise SweepExistsError(
            f"the partial sweep in {parts} cannot be checked: its manifest {manifest.name} "
            f"is unreadable ({exc}); delete that folder to start again"
        ) from None
    old = saved.get("settings") if isinstance(saved, dict) else None
    if not isinstance(old, dict):
        raise SweepExistsError(
            f"the partial sweep in {parts} does not record its settings (an older "
            "escape_jax made it); delete that folder to start again"
        )
    if saved.get("fingerprint") == fingerprint:
        return

    def show(d, k):
        return f"{k}={d[k]}" if k in d else f"no {k}"

    differ = [
        k for k in {**old, **settings} if json.dumps(old.get(k)) != json.dumps(settings.get(k))
    ]
    if not differ:
        raise SweepExistsError(
            f"the partial sweep in {parts} cannot be checked: its manifest {manifest.name} "
            "does not match its own settings; delete that folder to start again"
        )
    raise SweepExistsError(
        f"the partial sweep in {parts} is a different sweep: it was started with "
        + ", ".join(show(old, k) for k in differ)
        + ", now "
        + ", ".join(show(settings, k) for k in differ)
        + "; resume it with those settings, or delete that folder to start again"
    )


def _missing_on_any_process(missing: np.ndarray) -> np.ndarray:
    """The chunks to solve: under `jax.distributed`, those missing on any process.

    `solve` splits each chunk's buckets between processes, so every process must solve
    the same chunks in the same order, even when they were interrupted at different
    points; a process redoes a chunk it has when another lacks it.
    """
    if jax.process_count() == 1:
        return missing
    from jax.experimental import multihost_utils

    gathered = multihost_utils.process_allgather(missing.astype(np.int32))
    return np.asarray(gathered).reshape(-1, missing.size).any(axis=0)


def _assemble(sweep: Sweep, chunks: dict[int, dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    """The table from every chunk's arrays (each with the pairs' indices `idx`)."""
    n = sweep.a.size
    numeric = {k: np.full(n, np.nan) for k in ("eps", *OUTPUTS)}
    numeric["status"] = np.full(n, -1, np.int32)
    numeric["num_steps"] = np.zeros(n, np.int32)
    for data in chunks.values():
        for k in numeric:
            numeric[k][data["idx"]] = data[k]
    assert np.all(numeric["status"] >= 0), "a chunk is missing"
    result = EscapeResult(**{k: jnp.asarray(v) for k, v in numeric.items()})
    problem = {k: getattr(sweep, k) for k in PROBLEM}
    columns = compare(sweep.a, sweep.r0, sweep.mu, numeric=result, **problem).columns()
    table = {}
    for k, v in columns.items():  # the problem's settings beside the inputs, after mu
        table[k] = v
        if k == "mu":
            table.update({p: np.full(n, value) for p, value in problem.items()})
    return table


def _write_netcdf(path: Path, sweep: Sweep, table: dict[str, np.ndarray], settings: dict) -> None:
    a_values, r0_values = sweep.grid
    shape = (a_values.size, r0_values.size)
    # mu and the problem's settings are scalar coordinates (CF: units, long_name).
    scalars = {"mu": sweep.mu, **{k: getattr(sweep, k) for k in PROBLEM}}
    variables = {k: v.reshape(shape) for k, v in table.items() if k not in ("a", "r0", *scalars)}
    coords = {"a": a_values, "r0": r0_values, **scalars}
    ds = dataset(variables, ("a", "r0"), coords, settings)
    ds.attrs["title"] = _title(sweep, settings)
    # The solver's settings as attributes (the problem's are the coordinates above).
    for k, v in settings.items():
        if k not in scalars:
            ds.attrs[k] = (
                v if isinstance(v, (int, float, str)) and not isinstance(v, bool) else repr(v)
            )
    ds.attrs.update({k: v for k, v in sweep.meta.items()})
    ds.to_netcdf(path, engine="h5netcdf")


def _title(sweep: Sweep, settings: dict | None = None) -> str:
    """What a sweep solves, in words (the NetCDF `title`): the seed's case is "Escape
    from a circular orbit under tangential thrust"; a finite exhaust velocity, a target
    v_inf, an elliptic start and a steering or throttle law (from `settings`) are named
    with their values (SI)."""
    target = "Escape" if sweep.v_inf == 0 else f"Escape to v_inf = {sweep.v_inf:.10g} m/s"
    start = "a circular orbit"
    if sweep.eccentricity != 0:
        start = (
            f"an orbit of eccentricity {sweep.eccentricity:.10g} at true anomaly "
            f"{sweep.true_anomaly:.10g} rad"
        )
    settings = settings or {}
    steering, throttle = settings.get("steering"), settings.get("throttle")
    thrust = "tangential thrust"
    if steering not in (None, "None", "Tangential()"):
        thrust = f"thrust steered by {steering}"
    if throttle not in (None, "None", "Continuous()"):
        thrust += f" on {throttle}"
    if math.isfinite(sweep.exhaust_velocity):
        thrust += f" with exhaust velocity {sweep.exhaust_velocity:.10g} m/s"
    return f"{target} from {start} under {thrust} (escape_jax)"
