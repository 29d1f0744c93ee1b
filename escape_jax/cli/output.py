"""What the commands print: numbers for JSON, the cells of the tables, one JSON object."""

import json
import math
import sys

from .._core.fields import field
from .._io.units import DURATION_UNITS


DAY = DURATION_UNITS["d"]  # s


def label(name: str) -> str:
    """A table's row label: the field's short label, e.g. `radius at escape`."""
    return field(name).label


def number(x) -> float | None:
    """A float for JSON; NaN (no value) becomes null."""
    import numpy as np

    x = float(np.asarray(x))
    return x if math.isfinite(x) else None


def fmt(quantity: str, x) -> str:
    x = float(x)
    if not math.isfinite(x):
        return "n/a"
    if quantity in ("path", "radius"):
        return f"{x / 1e3:,.4f} km" if x >= 1e4 else f"{x:.10g} m"
    if quantity == "time":
        return f"{x:.6e} s ({x / DAY:,.3f} d)" if x >= 3600 else f"{x:.10g} s"
    if quantity == "delta_v":
        return f"{x:,.4f} m/s" if x >= 1 else f"{x:.10g} m/s"
    if quantity == "revolutions":
        return f"{x:,.4f}"
    if quantity == "propellant_fraction":
        return f"{100 * x:.4f} %"
    return f"{x:.6f} rad ({math.degrees(x):.3f} deg)"


def pct(x) -> str:
    x = float(x)
    return f"{100 * x:+.4f} %" if math.isfinite(x) else "n/a"


def print_json(payload: dict) -> None:
    json.dump(payload, sys.stdout)
    sys.stdout.write("\n")
