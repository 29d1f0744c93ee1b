"""Files: one CSV writer from the field table, and the file-system helpers every writer
uses (`atomic_write`, `check_output`).

Every table escape_jax writes (sweeps, the study) goes through `write_csv`, and every
NetCDF file and `EscapeResult.to_xarray` through `escape_jax._core.tables.dataset`, so
that names, units and attributes are the same everywhere (see `_core/fields.py`).
"""

import os
import secrets
from collections.abc import Callable
from pathlib import Path

import numpy as np

from .._core.fields import field
from .._core.tables import with_status_names


def write_csv(path: str | os.PathLike, columns: dict) -> None:
    """Write equal-length columns as CSV, headers with units (`radius [m]`).

    Floats are written to their last digit (they read back to the same float64), NaN as
    an empty cell; a `status` column gains a `status_name` beside it.
    """
    import pandas as pd

    columns = with_status_names(columns)
    frame = pd.DataFrame({field(k).header: np.asarray(v).reshape(-1) for k, v in columns.items()})
    frame.to_csv(Path(path), index=False, na_rep="", lineterminator="\n")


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
