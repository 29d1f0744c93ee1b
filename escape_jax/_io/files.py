"""Files: one CSV writer from the field table, and the file-system helpers every writer
uses (`atomic_write`, `check_output`, `check_regular`).

Every table escape_jax writes (sweeps, the study) goes through `write_csv`, and every
NetCDF file and `EscapeResult.to_xarray` through `escape_jax._core.tables.dataset`, so
that names, units and attributes are the same everywhere (see `_core/fields.py`).
"""

import os
import secrets
import stat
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
    """Write through `write(tmp)` in the same folder, flush it to disk, rename over `path`.

    Never renames over anything but a regular file: if `path` is (or has become) a
    folder, a device, a named pipe or a socket, `ValueError` (see `check_regular`). An
    `OSError` on the way (say, the disk is full) names `path`, and the temporary file is
    removed.
    """
    # Not mkstemp, which makes the file 0600: the result is an ordinary file (umask).
    tmp = path.parent / f".{path.name}.{secrets.token_hex(8)}.tmp"
    os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
    try:
        try:
            write(tmp)
            fd = os.open(tmp, os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)
        except OSError as exc:
            # A failed write() (ENOSPC, EIO, a quota) carries no file name, or the
            # temporary one: name the file being written.
            raise OSError(exc.errno, exc.strerror or str(exc), str(path)) from exc
        check_regular(path, "output")  # the last moment before the rename
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


_KINDS = (
    (stat.S_ISDIR, "a folder"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISFIFO, "a named pipe (FIFO)"),
    (stat.S_ISSOCK, "a socket"),
)


def check_regular(path: Path, what: str) -> None:
    """Refuse `path` if it exists and is not a regular file (a folder, a device such as
    /dev/null, a named pipe, a socket, or a link to one of these): an output is written
    to a temporary file and renamed over it, which would replace such a thing."""
    try:
        mode = os.stat(path).st_mode  # follows links: what the link names counts
    except (FileNotFoundError, NotADirectoryError):
        return  # nothing there yet (or a dangling link, which the rename replaces)
    except OSError as exc:
        raise ValueError(f"{what} {path}: cannot check it ({exc.strerror or exc})") from None
    if stat.S_ISREG(mode):
        return
    kind = next((k for test, k in _KINDS if test(mode)), "not a file")
    if os.path.islink(path):
        kind = f"a link to {os.path.realpath(path)}, {kind}"
    hint = "give a file name" if stat.S_ISDIR(mode) else "give a regular file's name"
    raise ValueError(f"{what} {path}: is {kind}, not a regular file; {hint}")


def check_output(path: Path, what: str) -> None:
    """Refuse an output that cannot be written, before any work; make missing folders.

    The output must be a regular file or not exist (`check_regular`), and its folder
    writable.
    """
    check_regular(path, what)
    folder = path.parent
    probe = folder / f".{path.name}.{secrets.token_hex(8)}.tmp"
    try:
        folder.mkdir(parents=True, exist_ok=True)
        os.close(os.open(probe, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
        probe.unlink()
    except OSError as exc:
        reason = "not a folder" if folder.exists() and not folder.is_dir() else exc.strerror
        raise ValueError(f"{what} {path}: cannot write in the folder {folder} ({reason})") from None
