"""The `(a, r0)` pairs of a CSV file (`escape-jax sweep --pairs`)."""

import csv
import os
import re
from pathlib import Path

import numpy as np

from .._core.fields import header_name
from .units import ACCELERATION_UNITS, LENGTH_UNITS, parse_quantity


_BARE_NUMBER = re.compile(r"^[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$")


def read_pairs(path: str | os.PathLike, source: str | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The `(a, r0)` pairs of a CSV file with a header, in SI; other named columns are ignored.

    A cell is a number in SI or a number with a unit (`7000km`, `1 mm/s^2`, as on the
    command line); a unit in brackets in the header (`r0 [km]`, as escape_jax writes its
    CSV headers) is the unit of that column's bare numbers.

    Strict: a duplicated or empty column name, a row with more or fewer cells than the
    header, an empty `a` or `r0` cell, or text that is not UTF-8 (a byte-order mark is
    fine) is a `ValueError` naming the file and line. Blank lines are skipped.

    `source` names the file in messages (default: the path).
    """
    source = str(path) if source is None else source
    if not Path(path).is_file():
        raise ValueError(f"{source}: no such file")
    a, r0 = [], []
    header = None
    try:
        with open(path, newline="", encoding="utf-8-sig") as f:
            reader = csv.reader(f, strict=True)
            for row in reader:
                where = f"{source} line {reader.line_num}"
                if not row or (len(row) == 1 and not row[0].strip()):
                    continue
                if header is None:
                    header, header_units = _header(row, where)
                    continue
                if len(row) != len(header):
                    hint = (
                        "a decimal comma? write 1.5, not 1,5"
                        if len(row) > len(header)
                        else "a missing cell?"
                    )
                    cells = "1 cell" if len(row) == 1 else f"{len(row)} cells"
                    raise ValueError(
                        f"{where}: {cells}, but the header has {len(header)} columns ({hint})"
                    )
                cells = dict(zip(header, row))
                for name, values, units in (
                    ("a", a, ACCELERATION_UNITS),
                    ("r0", r0, LENGTH_UNITS),
                ):
                    text = cells[name].strip()
                    if not text:
                        raise ValueError(f"{where}: the {name} cell is empty")
                    if name in header_units and _BARE_NUMBER.match(text):
                        text += header_units[name]
                    values.append(parse_quantity(text, units, name, where))
    except UnicodeDecodeError as exc:
        raise ValueError(f"{source}: not UTF-8 text ({exc.reason}); save it as UTF-8") from None
    except csv.Error as exc:
        raise ValueError(f"{source} line {reader.line_num}: {exc}") from None
    except OSError as exc:
        raise ValueError(f"{source}: cannot read it ({exc.strerror or exc})") from None
    if not a:
        raise ValueError(f"{source}: no pairs")
    return np.array(a), np.array(r0)


def _header(row: list[str], where: str) -> tuple[list[str], dict[str, str]]:
    """The column names, and the unit given in brackets for a column (`r0 [km]`, as
    escape_jax writes its CSV headers): the unit of that column's bare numbers."""
    parsed = [header_name(name) for name in row]
    names = [name for name, _ in parsed]
    for k, name in enumerate(names, start=1):
        if not name:
            raise ValueError(f"{where}: column {k} of the header has no name")
        if names.count(name) > 1:
            raise ValueError(f"{where}: the header names column {name!r} more than once")
    if not {"a", "r0"} <= set(names):
        raise ValueError(
            f"{where}: needs a header with columns 'a' and 'r0', got " + ", ".join(map(repr, names))
        )
    return names, {name: unit for name, unit in parsed if unit}
