"""The options several commands share, and the reading of what was typed: the argparse
parser with one-line errors, the body, thrust and orbit options, quantities with units."""

import argparse
import math
import re

from .._core import defaults
from .._core.bodies import body_mu, body_of_mu, G0
from .._io.units import (
    ACCELERATION_UNITS,
    ANGLE_UNITS,
    FORCE_UNITS,
    LENGTH_UNITS,
    MASS_UNITS,
    MU_UNITS,
    parse_quantity,
    SPEED_UNITS,
    TIME_UNITS,
)


class Parser(argparse.ArgumentParser):
    """argparse with its errors on one line (the usage is one `--help` away)."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")

    def parse_known_args(self, args=None, namespace=None):
        """As argparse's, then the command's `resolve(args)` (set by `set_defaults`), which
        fills the options left at None whose default depends on other options."""
        namespace, extras = super().parse_known_args(args, namespace)
        resolve = getattr(namespace, "resolve", None)
        if resolve is not None:
            resolve(namespace)
        return namespace, extras


def add_body_options(p: argparse.ArgumentParser) -> None:
    g = p.add_mutually_exclusive_group()
    g.add_argument("--mu", help="gravitational parameter, m^3/s^2 (or km^3/s^2)")
    g.add_argument("--body", help="body by name (default earth); see `escape-jax bodies`")


def add_max_steps(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--max-steps",
        type=int,
        default=defaults.DEFAULT_MAX_STEPS,
        dest="max_steps",
        help="integrator step budget per trajectory (default 2^24; small eps need more)",
    )


def add_tolerances(p: argparse.ArgumentParser, accuracy: bool = False) -> None:
    """`--rtol` and `--atol`, and with `accuracy` the `--accuracy` that replaces them."""
    p.add_argument("--rtol", type=float, default=defaults.DEFAULT_RTOL)
    p.add_argument("--atol", type=float, default=defaults.DEFAULT_ATOL)
    if accuracy:
        p.add_argument(
            "--accuracy",
            type=float,
            help="relative accuracy of every output (e.g. 1e-9) instead of --rtol/--atol: "
            "each trajectory gets the tolerance its revolutions need",
        )


# A characteristic energy C3 (a speed squared), as typed after `--c3`.
SPECIFIC_ENERGY_UNITS = {"m^2/s^2": 1.0, "m2/s2": 1.0, "km^2/s^2": 1e6, "km2/s2": 1e6}

_INFINITE = re.compile(r"^\s*\+?inf(inity)?\s*(?P<unit>\S*)\s*$", re.IGNORECASE)


def add_problem_options(p: argparse.ArgumentParser) -> None:
    """The flags of the problem's scalar settings, spelt as on `solve`."""
    g = p.add_mutually_exclusive_group()
    g.add_argument(
        "--exhaust-velocity",
        dest="exhaust_velocity",
        help="exhaust velocity, m/s or km/s (default: inf, infinite: constant acceleration)",
    )
    g.add_argument("--isp", help="specific impulse, s (exhaust velocity = isp * 9.80665 m/s)")
    g = p.add_mutually_exclusive_group()
    g.add_argument(
        "--v-inf", dest="v_inf", help="target hyperbolic excess speed, m/s or km/s (default 0)"
    )
    g.add_argument(
        "--c3",
        help="target characteristic energy C3 = v_inf^2 instead of --v-inf: m^2/s^2 or "
        "km^2/s^2 (1km^2/s^2)",
    )
    p.add_argument("--ecc", help="eccentricity of the initial orbit (default 0)")
    p.add_argument(
        "--true-anomaly",
        dest="true_anomaly",
        help="true anomaly at the start, rad (or deg: 90deg); r0 is the radius there",
    )


STEERING_NAMES = ("tangential", "circumferential", "radial", "angle")


def add_strategy_options(p: argparse.ArgumentParser) -> None:
    """How the thrust is pointed and when it is on."""
    g = p.add_argument_group("thrust strategy")
    g.add_argument(
        "--steering",
        choices=STEERING_NAMES,
        help="how the thrust is pointed: along the velocity (tangential, the default), "
        "the local horizontal (circumferential), outward along the radius (radial), or at "
        "--thrust-angle from the velocity (angle)",
    )
    g.add_argument(
        "--thrust-angle",
        help="the thrust's angle from the velocity, toward its outward normal: rad, or deg "
        "(10deg); implies --steering angle",
    )
    g.add_argument(
        "--perigee-arcs",
        help="thrust only within this true anomaly of periapsis (the half-width of the "
        "arcs: rad, or deg, 90deg), coasting elsewhere",
    )
    g.add_argument(
        "--max-apoapsis",
        dest="max_apoapsis",
        help="with perigee arcs: coast only while the apoapsis radius is below this (m, km, "
        "384400km), thrust all round beyond it",
    )


def strategy_args(args) -> dict:
    """The thrust strategy of `add_strategy_options`: `steering` (a name of
    `STEERING_NAMES`), `thrust_angle` and `perigee_arcs` (rad, or None)."""
    steering = getattr(args, "steering", None)
    angle = getattr(args, "thrust_angle", None)
    if angle is not None:
        if steering not in (None, "angle"):
            raise ValueError(
                f"--thrust-angle goes with --steering angle, not --steering {steering}"
            )
        angle, steering = parse_quantity(angle, ANGLE_UNITS, "thrust_angle", sign="finite"), "angle"
    elif steering == "angle":
        raise ValueError("--steering angle needs --thrust-angle (10deg, or rad)")
    arcs = getattr(args, "perigee_arcs", None)
    if arcs is not None:
        arcs = parse_quantity(arcs, ANGLE_UNITS, "perigee_arcs", sign="positive")
    out = {"steering": steering or "tangential", "thrust_angle": angle, "perigee_arcs": arcs}
    apo = getattr(args, "max_apoapsis", None)
    if apo is not None:
        if arcs is None and not getattr(args, "arcs_implied", False):
            raise ValueError("--max-apoapsis goes with --perigee-arcs (it limits their coasts)")
        out["max_apoapsis"] = parse_quantity(apo, LENGTH_UNITS, "max_apoapsis", sign="positive")
    return out


def strategy_laws(strategy: dict) -> dict:
    """The `steering` and `throttle` keywords of `solve` for `strategy_args`' values
    (loads JAX)."""
    from .._core.steering import STEERING
    from .._core.throttle import PerigeeArcs

    name = strategy["steering"]
    law = STEERING[name](strategy["thrust_angle"]) if name == "angle" else STEERING[name]()
    arcs = strategy["perigee_arcs"]
    throttle = None if arcs is None else PerigeeArcs(arcs, strategy.get("max_apoapsis"))
    return {"steering": law, "throttle": throttle}


def strategy_text(strategy: dict) -> str:
    """How the thrust is pointed and when it is on, in words."""
    name = strategy["steering"]
    text = {
        "tangential": "Tangential thrust",
        "circumferential": "Circumferential thrust (along the local horizontal)",
        "radial": "Radial thrust (outward)",
    }.get(name)
    if text is None:
        text = f"Thrust at {math.degrees(strategy['thrust_angle']):.6g} deg from the velocity"
    arcs = strategy["perigee_arcs"]
    if arcs is not None:
        text += f" on arcs within {math.degrees(arcs):.6g} deg of periapsis (coasting elsewhere"
        apo = strategy.get("max_apoapsis")
        text += ")" if apo is None else f" while the apoapsis is below {apo / 1e3:,.0f} km)"
    return text


def mu_from_args(args) -> tuple[float, str]:
    if args.mu is not None:
        return parse_quantity(args.mu, MU_UNITS, "mu"), "mu given"
    name = "earth" if args.body is None else args.body
    return body_mu(name), name.strip().capitalize()


def add_orbit_options(p: argparse.ArgumentParser, r0_help: str) -> None:
    """`--r0` and the initial orbit by its apsides: radii or altitudes, and the start."""
    p.add_argument("--r0", help=r0_help)
    g = p.add_mutually_exclusive_group()
    g.add_argument(
        "--perigee", help="perigee radius from the body's centre, instead of --r0/--ecc (6678km)"
    )
    g.add_argument(
        "--perigee-altitude",
        dest="perigee_altitude",
        help="perigee altitude above the body's mean radius, instead of --perigee (300km)",
    )
    g = p.add_mutually_exclusive_group()
    g.add_argument("--apogee", help="apogee radius from the body's centre (42164km)")
    g.add_argument(
        "--apogee-altitude",
        dest="apogee_altitude",
        help="apogee altitude above the body's mean radius, instead of --apogee",
    )
    p.add_argument(
        "--start",
        choices=("perigee", "apogee"),
        help="with --perigee/--apogee: where the spiral starts (default perigee; "
        "--true-anomaly for any other point)",
    )


_APSIDES = ("perigee", "perigee_altitude", "apogee", "apogee_altitude")


def _flag(name: str) -> str:
    return "--" + name.replace("_", "-")


def start_args(args, mu: float, required: bool = True) -> dict:
    """The initial orbit in `solve`'s terms, `{"r0", "eccentricity", "true_anomaly"}`:
    `--r0` with `--ecc` and `--true-anomaly`, or the apsides converted once (`Orbit`).

    Without `required`, no `--r0` and no apsides give `{}` (design's `--solve-for r0`).
    """
    apsides = [n for n in _APSIDES if getattr(args, n) is not None]
    start = getattr(args, "start", None)
    if not apsides:
        if start is not None:
            raise ValueError(f"--start {start} needs the orbit's --perigee and --apogee")
        if args.r0 is None:
            if required:
                raise ValueError(
                    "the initial orbit is needed: --r0 (with --ecc), or --perigee and --apogee"
                )
            return {}
        out = {"r0": parse_quantity(args.r0, LENGTH_UNITS, "r0")}
        return {**out, **_orbit_shape(args)}
    for other in ("r0", "ecc"):
        if getattr(args, other) is not None:
            raise ValueError(
                f"give --r0/--ecc or the apsides, not both: {_flag(other)} with "
                f"{_flag(apsides[0])} (the apsides fix the "
                f"{'start radius' if other == 'r0' else 'eccentricity'})"
            )
    for which in ("perigee", "apogee"):
        if getattr(args, which) is None and getattr(args, f"{which}_altitude") is None:
            raise ValueError(
                f"the orbit needs its {which} too: --{which} (a radius) or --{which}-altitude"
            )
    if start is not None and args.true_anomaly is not None:
        raise ValueError(
            f"give --start or --true-anomaly, not both (--start {start} is the true anomaly "
            f"{'0' if start == 'perigee' else 'pi'})"
        )
    if any(n.endswith("_altitude") for n in apsides):
        body = _body_of(args, mu)
    else:  # for the check that the perigee is above the surface
        body = args.body if args.body is not None else body_of_mu(mu)
    kw = {n: parse_quantity(getattr(args, n), LENGTH_UNITS, n, sign=_SIGN[n]) for n in apsides}
    if args.true_anomaly is not None:
        kw["true_anomaly"] = parse_quantity(
            args.true_anomaly, ANGLE_UNITS, "true_anomaly", sign="finite"
        )
    from .._core.inputs import Orbit

    orbit = Orbit(**kw, body=body, start=start, throw=True)
    return {k: float(orbit[k]) for k in ("r0", "eccentricity", "true_anomaly")}


_SIGN = {
    "perigee": "positive",
    "apogee": "positive",
    "perigee_altitude": "finite",
    "apogee_altitude": "finite",
}


def _body_of(args, mu: float) -> str:
    """The body whose mean radius the altitudes are above: `--body`, or the body whose
    `--mu` it is."""
    if args.body is not None:
        return args.body
    if args.mu is None:
        return "earth"
    name = body_of_mu(mu)
    if name is None:
        raise ValueError(
            f"--perigee-altitude/--apogee-altitude are above a body's mean radius, and --mu "
            f"{args.mu} is no known body's: give --body, or the radii (--perigee, --apogee)"
        )
    return name


def _orbit_shape(args) -> dict:
    out = {"eccentricity": 0.0, "true_anomaly": 0.0}
    if args.ecc is not None:
        out["eccentricity"] = _pure_number(args.ecc, "eccentricity", "--ecc")
    if args.true_anomaly is not None:
        out["true_anomaly"] = parse_quantity(
            args.true_anomaly, ANGLE_UNITS, "true_anomaly", sign="finite"
        )
    return out


def _pure_number(text: str, what: str, flag: str) -> float:
    try:
        return parse_quantity(text, {}, what, sign="non-negative")
    except ValueError as exc:
        if "unknown unit" not in str(exc):
            raise
        raise ValueError(
            f"{what} is a pure number and takes no unit, got {flag} {text!r} (30% is 0.3)"
        ) from None


def acceleration(args, unknown: str | None = None) -> float | None:
    """`--a`, or `--thrust` with `--mass`, in m/s^2; None when neither is given.

    Half a spacecraft is refused: `--thrust` without `--mass` or the other way round,
    unless the missing one is the `unknown` that `design` finds.
    """
    spacecraft = [n for n in ("thrust", "mass") if getattr(args, n) is not None]
    if args.a is not None and spacecraft:
        raise ValueError(
            f"give either --a or --thrust with --mass, not both (got --{spacecraft[0]})"
        )
    if args.a is not None:
        return parse_quantity(args.a, ACCELERATION_UNITS, "a")
    if len(spacecraft) == 1 and unknown not in ("thrust", "mass"):
        given, missing = spacecraft[0], {"thrust": "mass", "mass": "thrust"}[spacecraft[0]]
        raise ValueError(
            f"--{given} needs --{missing} too: the thrust acceleration is thrust/mass (or give --a)"
        )
    if len(spacecraft) == 2:
        thrust = parse_quantity(args.thrust, FORCE_UNITS, "thrust")
        return thrust / parse_quantity(args.mass, MASS_UNITS, "mass")
    return None


def spacecraft_args(args) -> dict:
    """`--thrust` and `--mass` in SI, those given."""
    out = {}
    if args.thrust is not None:
        out["thrust"] = parse_quantity(args.thrust, FORCE_UNITS, "thrust")
    if args.mass is not None:
        out["mass"] = parse_quantity(args.mass, MASS_UNITS, "mass")
    return out


def problem_args(args) -> dict:
    """`--exhaust-velocity`/`--isp`, `--v-inf`/`--c3`, `--ecc`, `--true-anomaly` in SI (as
    `solve`; a C3 becomes its `v_inf = sqrt(C3)`)."""
    c = math.inf
    if args.exhaust_velocity is not None:
        c = _or_infinite(args.exhaust_velocity, SPEED_UNITS, "exhaust_velocity")
    elif args.isp is not None:
        c = _or_infinite(args.isp, TIME_UNITS, "isp") * G0
    out = {"exhaust_velocity": c, "v_inf": 0.0, **_orbit_shape(args)}
    if args.v_inf is not None:
        out["v_inf"] = parse_quantity(args.v_inf, SPEED_UNITS, "v_inf", sign="non-negative")
    elif getattr(args, "c3", None) is not None:
        out["v_inf"] = math.sqrt(c3_of(args))
    return out


def c3_of(args) -> float | None:
    """`--c3` in m^2/s^2 (None when not given)."""
    if getattr(args, "c3", None) is None:
        return None
    return parse_quantity(args.c3, SPECIFIC_ENERGY_UNITS, "c3", sign="non-negative")


def _or_infinite(text: str, units: dict[str, float], what: str) -> float:
    """A positive quantity, or `inf` (the default of an exhaust velocity: constant
    acceleration), with or without a unit of `units`."""
    match = _INFINITE.match(text)
    if match and (not match["unit"] or match["unit"] in units):
        return math.inf
    return parse_quantity(text, units, what)


def grid(spec, units, what):
    lo, hi, n = spec
    lo, hi = parse_quantity(lo, units, what), parse_quantity(hi, units, what)
    try:
        count = int(n)
    except ValueError:
        count = 0
    if count < 1:
        raise ValueError(f"{what}: the number of grid points must be a positive integer, got {n!r}")
    return lo, hi, count


_NEGATIVE = re.compile(r"^-(\d|\.\d|inf|nan)", re.IGNORECASE)


_GRID_OPTIONS = ("--a-log", "--a-lin", "--r0-log", "--r0-lin")


def _is_plain_number(token: str) -> bool:
    """A plain number, such as `-1` or `-2.5e3`, which argparse reads as a value."""
    try:
        float(token)
    except ValueError:
        return False
    return True


def attach_negative_values(argv: list[str]) -> list[str]:
    """`--r0 -7000km` -> `--r0=-7000km`, so that argparse reads a value, not an option.

    argparse takes a token that starts with `-` for an option unless it is a plain
    negative number; a negative number with a unit would otherwise meet "expected one
    argument" instead of the check that names the value.
    """
    out: list[str] = []
    for token in argv:
        previous = out[-1] if out else ""
        takes_one = previous.startswith("--") and "=" not in previous
        takes_one = takes_one and previous not in _GRID_OPTIONS  # those take three values
        if _NEGATIVE.match(token) and not _is_plain_number(token) and takes_one:
            out[-1] = f"{previous}={token}"
        else:
            out.append(token)
    return out
