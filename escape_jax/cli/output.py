"""What the commands print: numbers for JSON, the cells of the tables, one JSON object."""

import json
import math
import sys

from .._core.fields import field
from .._io.units import DURATION_UNITS


DAY = DURATION_UNITS["d"]  # s


def label(name: str, target: str | None = None) -> str:
    """A table's row label: the field's short label, e.g. `radius at escape`; with a
    `target` other than zero energy, what the spiral ends at instead (`time to C3 =
    1 km^2/s^2`)."""
    text = field(name).label
    if target is not None and text.endswith(" escape"):
        text = text[: -len("escape")] + target
    return text


def c3_text(c3: float) -> str:
    """`C3 = 1 km^2/s^2` (in m^2/s^2 below 1e3 m^2/s^2)."""
    if c3 >= 1e3:
        return f"C3 = {c3 / 1e6:.6g} km^2/s^2"
    return f"C3 = {c3:.6g} m^2/s^2"


def km(x: float) -> str:
    """A length in km with thousands separators, up to 8 significant digits."""
    return f"{x / 1e3:,.8g} km"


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
