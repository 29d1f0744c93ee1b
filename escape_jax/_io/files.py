"""Writers: one CSV writer and one xarray Dataset builder, both from the field table, and
the file-system helpers every writer uses (`atomic_write`, `check_output`).

Every table escape_jax writes (sweeps, the study) goes through `write_csv`, every
NetCDF file and `EscapeResult.to_xarray` through `dataset`, so that names, units and
attributes are the same everywhere (see `_fields`).
"""

import os
import secrets
from collections.abc import Callable
from pathlib import Path

import numpy as np

from .._core.fields import CONVENTIONS, field, FIELD_TABLE, history, Status, status_attrs


def with_status_names(columns: dict) -> dict:
    """`columns` with a `status_name` column after `status` (if there is one)."""
    if "status" not in columns or "status_name" in columns:
        return dict(columns)
    out = {}
    for k, v in columns.items():
        out[k] = v
        if k == "status":
            out["status_name"] = [Status(int(s)).name for s in np.asarray(v).reshape(-1)]
    return out


def write_csv(path: str | os.PathLike, columns: dict) -> None:
    """Write equal-length columns as CSV, headers with units (`radius [m]`).

    Floats are written to their last digit (they read back to the same float64), NaN as
    an empty cell; a `status` column gains a `status_name` beside it.
    """
    import pandas as pd

    columns = with_status_names(columns)
    frame = pd.DataFrame({field(k).header: np.asarray(v).reshape(-1) for k, v in columns.items()})
    frame.to_csv(Path(path), index=False, na_rep="", lineterminator="\n")


def variable_attrs(name: str) -> dict:
    """CF attributes of one variable: `long_name` and `units` (flags for the status)."""
    if name == "status":
        return status_attrs()
    f = field(name)
    return {"long_name": f.long_name, **({"units": f.unit} if f.unit else {})}


def dataset(variables: dict, dims: tuple[str, ...], coords: dict | None = None, settings=None):
    """An xarray Dataset of `variables` (arrays of one shape over `dims`), CF-labelled.

    `coords` maps a dimension (or any name) to its values; known names (`a`, `r0`, ...)
    get their units. `settings` (a dict) goes into the `history` attribute.
    """
    import xarray as xr

    data = {k: (dims, np.asarray(v), variable_attrs(k)) for k, v in variables.items()}
    coords = {
        k: (k if np.ndim(v) == 1 and k in dims else (), np.asarray(v), _coord_attrs(k))
        for k, v in (coords or {}).items()
    }
    return xr.Dataset(
        data,
        coords=coords,
        attrs={
            "Conventions": CONVENTIONS,
            "title": "Escape from a circular orbit under tangential thrust (escape_jax)",
            "history": history(settings or {}),
            "relative_error": "(numeric - approximation) / numeric",
        },
    )


def _coord_attrs(name: str) -> dict:
    return variable_attrs(name) if name in FIELD_TABLE else {}


def atomic_write(path: Path, write: Callable[[Path], None]) -> None:
    """Write through `write(tmp)` in the same folder, flush it to disk, rename over `path`."""
    # Not mkstemp, which makes the file 0600: the result is an ordinary file (umask).
    tmp = path.parent / f".{path.name}.{secrets.token_hex(8)}.tmp"
    os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
    try:
        write(tmp)
        fd = os.open(tmp, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def check_output(path: Path, what: str) -> None:
    """Refuse an output that cannot be written, before any work; make missing folders."""
    if path.is_dir():
        raise ValueError(f"{what} {path}: is a folder; give a file name")
    folder = path.parent
    probe = folder / f".{path.name}.{secrets.token_hex(8)}.tmp"
    try:
        folder.mkdir(parents=True, exist_ok=True)
        os.close(os.open(probe, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
        probe.unlink()
    except OSError as exc:
        reason = "not a folder" if folder.exists() and not folder.is_dir() else exc.strerror
        raise ValueError(f"{what} {path}: cannot write in the folder {folder} ({reason})") from None
