"""Parsing of quantities with units on the command line (`7000km`, `0.005`, `5 mm/s^2`).

Units are case-sensitive, as SI symbols are: `mN` is a millinewton, and `MN` (a
meganewton, 1e9 times more) is not in the tables, so it is refused, never read as `mN`.
"""

import math
import re

from .._core.fields import field


LENGTH_UNITS = {"m": 1.0, "km": 1e3, "au": 1.495978707e11}  # IAU 2012 astronomical unit
ACCELERATION_UNITS = {"m/s^2": 1.0, "m/s2": 1.0, "mm/s^2": 1e-3, "mm/s2": 1e-3}
MU_UNITS = {"m^3/s^2": 1.0, "m3/s2": 1.0, "km^3/s^2": 1e9, "km3/s2": 1e9}
FORCE_UNITS = {"N": 1.0, "mN": 1e-3}
MASS_UNITS = {"kg": 1.0}
SPEED_UNITS = {"m/s": 1.0, "km/s": 1e3}
TIME_UNITS = {"s": 1.0}
ANGLE_UNITS = {"rad": 1.0, "deg": math.pi / 180.0}
DURATION_UNITS = {"s": 1.0, "min": 60.0, "h": 3600.0, "d": 86400.0}
PERCENT_UNITS = {"%": 0.01}

# The units typed for a value whose SI unit (in the fields table) is the key.
_BY_SI_UNIT = {"s": DURATION_UNITS, "m/s": SPEED_UNITS, "m": LENGTH_UNITS, "1": {}}

_NUMBER = re.compile(
    r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?|[-+]?(?:inf|nan))\s*(.*?)\s*$"
)


def parse_quantity(
    text: str, units: dict[str, float], what: str, where: str = "", *, sign: str = "positive"
) -> float:
    """`"7000km"` -> `7e6`. A bare number is in SI units. Raises `ValueError`.

    `what` names the quantity in messages; `where`, if given, says where it was read;
    `sign` is what the value must be: `"positive"` (and finite, the default),
    `"non-negative"` (and finite) or `"finite"`.
    """
    at = f" ({where})" if where else ""
    match = _NUMBER.match(text)
    if not match:
        raise ValueError(f"{what}{at}: cannot read {text!r} as a number")
    number, unit = float(match.group(1)), match.group(2)
    if unit and unit not in units:
        raise ValueError(f"{what}{at}: unknown unit {unit!r} in {text!r}; " + _known(unit, units))
    value = number * units.get(unit, 1.0)
    low = {"positive": value > 0, "non-negative": value >= 0, "finite": True}[sign]
    if not math.isfinite(value) or not low:
        shown = "finite" if sign == "finite" else f"{sign} and finite"
        raise ValueError(f"{what} must be {shown}, got {what}={text!r}{at}")
    return value


def _known(unit: str, units: dict[str, float]) -> str:
    """What to type instead of `unit`: the units of the table, and a word on case."""
    if not units:
        return "it takes no unit (a pure number)"
    hint = ""
    if any(k.lower() == unit.lower() for k in units):
        hint = " (units are case-sensitive: M is mega, m is milli, k is kilo)"
    return f"use one of {', '.join(units)}{hint}"


def output_units(name: str) -> dict[str, float]:
    """The units in which a value of the output `name` may be typed (`design`'s target:
    `30d`, `6.5km/s`, `100000km`, `40%`): those of its SI unit in the fields table, and
    percent for a fraction. A bare number is in SI."""
    units = dict(_BY_SI_UNIT[field(name).unit])
    if name.endswith("_fraction"):
        units.update(PERCENT_UNITS)
    return units
