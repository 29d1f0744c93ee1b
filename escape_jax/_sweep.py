"""Sweeps that never lose work: checkpointed chunks, atomic files, resume.

A sweep is a set of `(a, r0)` pairs (a grid or a list) about one body. The pairs are
sorted by eps and cut into chunks; each chunk goes through `solve` (which deduplicates,
buckets and spreads it over the devices) and is saved at once, atomically, under
`<out>.parts/`. An interrupted sweep (Ctrl-C, SIGTERM, a crash, even SIGKILL) keeps
every finished chunk; `resume=True` solves only the rest. The final CSV (and, for grids,
the NetCDF file) are written to a temporary name and renamed into place when complete,
so a file at the final name is always a complete sweep.
"""

import csv
import hashlib
import json
import os
import secrets
import shutil
import signal
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from types import SimpleNamespace

import jax
import numpy as np

from ._battin import battin
from ._fit import corrected
from ._result import FIELDS, QUANTITIES, relative_error, Status
from ._solve import DEFAULT_ATOL, DEFAULT_RTOL, estimated_steps, solve


class SweepExistsError(RuntimeError):
    """A partial sweep is on disk for this output and `resume` was not asked for."""


class SweepWarning(UserWarning):
    """Something about a sweep the user should know, that does not stop it."""


@dataclass
class Sweep:
    """`(a, r0)` pairs about one body. For a grid, `grid_shape = (len(a), len(r0))`."""

    a: np.ndarray
    r0: np.ndarray
    mu: float
    grid: tuple[np.ndarray, np.ndarray] | None = None
    rtol: float = DEFAULT_RTOL
    atol: float = DEFAULT_ATOL
    chunk_size: int = 2048
    meta: dict = field(default_factory=dict)

    @classmethod
    def from_grid(cls, a_values, r0_values, mu, **kwargs) -> "Sweep":
        a_values, r0_values = np.asarray(a_values, float), np.asarray(r0_values, float)
        a, r0 = np.meshgrid(a_values, r0_values, indexing="ij")
        return cls(a.ravel(), r0.ravel(), float(mu), grid=(a_values, r0_values), **kwargs)

    def fingerprint(self) -> str:
        h = hashlib.sha256()
        for x in (
            self.a,
            self.r0,
            np.array([self.mu, self.rtol, self.atol, self.chunk_size]),
        ):
            h.update(np.ascontiguousarray(x, dtype=np.float64).tobytes())
        return h.hexdigest()[:16]


def _atomic_write(path: Path, write: Callable[[Path], None]) -> None:
    """Write through `write(tmp)` in the same folder, then rename over `path`."""
    path.parent.mkdir(parents=True, exist_ok=True)
    # Not mkstemp, which makes the file 0600: the result is an ordinary file (umask).
    tmp = path.parent / f".{path.name}.{secrets.token_hex(8)}.tmp"
    os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
    try:
        write(tmp)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def _save_npz(file: Path, /, **arrays) -> None:
    with file.open("wb") as f:
        np.savez(f, **arrays)


def _chunk_file(parts: Path, i: int) -> Path:
    return parts / f"chunk_{i:06d}.npz"


class _Terminated(Exception):
    pass


def _raise_terminated(signum, frame):
    raise _Terminated()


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

    **Arguments:**

    - `sweep`: the pairs.
    - `out`: the CSV to write. Checkpoints live in `<out>.parts/` until it is complete.
    - `resume`: finish a partial sweep found in `<out>.parts/` (it must be the same
      sweep); without it, a partial sweep there is an error, never silently reused.
    - `netcdf`: also write an xarray Dataset here (grids only: dimensions `a`, `r0`).
    - `progress`: show a progress bar (tqdm) with rate and ETA.

    **Returns:** the table as a dict of columns (the CSV's contents).
    """
    out = Path(out)
    parts = out.with_name(out.name + ".parts")
    fingerprint = sweep.fingerprint()
    manifest = parts / "sweep.json"
    if parts.exists():
        if not resume:
            raise SweepExistsError(
                f"a partial sweep is saved in {parts}: pass resume=True (CLI: --resume) "
                "to finish it, or delete that folder to start again"
            )
        saved = json.loads(manifest.read_text()) if manifest.exists() else {}
        if saved.get("fingerprint") != fingerprint:
            raise SweepExistsError(
                f"the partial sweep in {parts} is a different sweep (other pairs, body or "
                "tolerances); delete that folder to start again"
            )
    else:
        if resume:
            warnings.warn(
                f"nothing to resume: no partial sweep in {parts}"
                + (f" ({out} is a finished one)" if out.exists() else "")
                + "; solving the whole sweep",
                SweepWarning,
                stacklevel=2,
            )
        parts.mkdir(parents=True)
        _atomic_write(
            manifest,
            lambda p: p.write_text(
                json.dumps({"fingerprint": fingerprint, "pairs": int(sweep.a.size)})
            ),
        )

    eps = sweep.a * sweep.r0**2 / sweep.mu
    order = np.argsort(eps, kind="stable")
    bounds = list(range(0, order.size, sweep.chunk_size))
    cost = np.where(np.isfinite(eps) & (eps > 0), estimated_steps(np.abs(eps) + 1e-300), 0)
    cost = np.asarray(cost, float)
    chunk_cost = [float(cost[order[s : s + sweep.chunk_size]].sum()) for s in bounds]
    missing = np.array([not _chunk_file(parts, i).exists() for i in range(len(bounds))], bool)
    missing = _missing_on_any_process(missing)
    todo = np.flatnonzero(missing).tolist()
    kwargs = {"rtol": sweep.rtol, "atol": sweep.atol, **(solve_kwargs or {})}

    bar = None
    if progress:
        from tqdm.auto import tqdm

        done_cost = sum(c for c, m in zip(chunk_cost, missing) if not m)
        bar = tqdm(
            total=sum(chunk_cost),
            initial=done_cost,
            unit=" steps",
            unit_scale=True,
            desc=f"sweep {sweep.a.size:,} pairs",
            dynamic_ncols=True,
        )
    previous = signal.signal(signal.SIGTERM, _raise_terminated)
    try:
        for i in todo:
            idx = order[bounds[i] : bounds[i] + sweep.chunk_size]
            r = solve(sweep.a[idx], sweep.r0[idx], sweep.mu, throw=False, **kwargs)
            values = r.to_dict()
            _atomic_write(_chunk_file(parts, i), lambda p: _save_npz(p, idx=idx, **values))
            if bar is not None:
                bar.update(chunk_cost[i])
    except (KeyboardInterrupt, _Terminated):
        saved = sum(_chunk_file(parts, i).exists() for i in range(len(bounds)))
        raise KeyboardInterrupt(
            f"sweep interrupted: {saved} of {len(bounds)} chunks are saved in {parts}; "
            "rerun with resume=True (CLI: --resume) to finish"
        ) from None
    finally:
        signal.signal(signal.SIGTERM, previous)
        if bar is not None:
            bar.close()

    table = _assemble(sweep, parts, len(bounds))
    _atomic_write(out, lambda p: _write_csv(p, table))
    if netcdf is not None:
        if sweep.grid is None:
            raise ValueError("netcdf output needs a grid sweep (dimensions a and r0)")
        _atomic_write(Path(netcdf), lambda p: _write_netcdf(p, sweep, table))
    shutil.rmtree(parts)
    return table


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


def _assemble(sweep: Sweep, parts: Path, chunks: int) -> dict[str, np.ndarray]:
    n = sweep.a.size
    numeric = {k: np.full(n, np.nan) for k in ("eps", *FIELDS)}
    numeric["status"] = np.full(n, -1, np.int32)
    numeric["num_steps"] = np.zeros(n, np.int64)
    for i in range(chunks):
        with np.load(_chunk_file(parts, i)) as data:
            idx = data["idx"]
            for k in numeric:
                numeric[k][idx] = data[k]
    assert np.all(numeric["status"] >= 0), "a chunk is missing"
    mu = np.full(n, sweep.mu)
    bat = battin(sweep.a, sweep.r0, sweep.mu)
    bat_d = bat.to_dict()
    cor_d = corrected(sweep.a, sweep.r0, sweep.mu).to_dict()
    rel = relative_error(SimpleNamespace(**numeric), bat)
    table = {
        "a": sweep.a,
        "r0": sweep.r0,
        "mu": mu,
        "eps": numeric["eps"],
        "status": numeric["status"],
    }
    table.update({k: numeric[k] for k in FIELDS})
    table["num_steps"] = numeric["num_steps"]
    table.update({f"battin_{k}": bat_d[k] for k in QUANTITIES})
    table.update({f"relative_error_{k}": np.asarray(rel[k]) for k in QUANTITIES})
    table.update({f"corrected_{k}": cor_d[k] for k in QUANTITIES})
    return table


def _write_csv(path: Path, table: dict[str, np.ndarray]) -> None:
    names = list(table)
    status_text = [Status(int(s)).name for s in table["status"]]
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow([*names, "status_name"])
        for i in range(len(table["a"])):
            w.writerow([_cell(table[k][i]) for k in names] + [status_text[i]])


def _cell(x):
    if isinstance(x, (np.integer, int)):
        return int(x)
    x = float(x)
    return repr(x) if np.isfinite(x) else ""


def _write_netcdf(path: Path, sweep: Sweep, table: dict[str, np.ndarray]) -> None:
    import xarray as xr

    a_values, r0_values = sweep.grid
    shape = (a_values.size, r0_values.size)
    units = {
        "path": "m",
        "radius": "m",
        "time": "s",
        "delta_v": "m/s",
        "revolutions": "1",
        "flight_path_angle": "rad",
        "eps": "1",
    }
    data = {}
    for k, v in table.items():
        if k in ("a", "r0", "mu"):
            continue
        base = k.removeprefix("battin_").removeprefix("relative_error_")
        attrs = {"units": "1" if k.startswith("relative_error_") else units.get(base, "1")}
        data[k] = (("a", "r0"), np.asarray(v).reshape(shape), attrs)
    ds = xr.Dataset(
        data,
        coords={
            "a": ("a", a_values, {"units": "m/s^2"}),
            "r0": ("r0", r0_values, {"units": "m"}),
        },
        attrs={
            "mu": sweep.mu,
            "mu_units": "m^3/s^2",
            "rtol": sweep.rtol,
            "atol": sweep.atol,
            "relative_error": "(numeric - battin) / numeric",
            "status": "; ".join(f"{s.value}={s.name}" for s in Status),
            **sweep.meta,
        },
    )
    ds.to_netcdf(path, engine="h5netcdf")
