"""The options several commands share, and the reading of what was typed: the argparse
parser with one-line errors, the body, thrust and orbit options, quantities with units."""

import argparse
import math
import re

from .._core import defaults
from .._core.bodies import body_mu, G0
from .._io.units import (
    ACCELERATION_UNITS,
    ANGLE_UNITS,
    FORCE_UNITS,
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


def add_problem_options(p: argparse.ArgumentParser) -> None:
    """The flags of the problem's scalar settings, spelt as on `solve`."""
    g = p.add_mutually_exclusive_group()
    g.add_argument(
        "--exhaust-velocity",
        dest="exhaust_velocity",
        help="exhaust velocity, m/s or km/s (default: infinite, constant acceleration)",
    )
    g.add_argument("--isp", help="specific impulse, s (exhaust velocity = isp * 9.80665 m/s)")
    p.add_argument(
        "--v-inf", dest="v_inf", help="target hyperbolic excess speed, m/s or km/s (default 0)"
    )
    p.add_argument("--ecc", help="eccentricity of the initial orbit (default 0)")
    p.add_argument(
        "--true-anomaly",
        dest="true_anomaly",
        help="true anomaly at the start, rad (or deg: 90deg); r0 is the radius there",
    )


def mu_from_args(args) -> tuple[float, str]:
    if args.mu is not None:
        return parse_quantity(args.mu, MU_UNITS, "mu"), "mu given"
    name = "earth" if args.body is None else args.body
    return body_mu(name), name.strip().capitalize()


def acceleration(args) -> float | None:
    """`--a`, or `--thrust`/`--mass`, in m/s^2; None when neither is given."""
    if args.a is not None and (args.thrust is not None or args.mass is not None):
        raise ValueError("give either --a or --thrust with --mass, not both")
    if args.a is not None:
        return parse_quantity(args.a, ACCELERATION_UNITS, "a")
    if args.thrust is not None and args.mass is not None:
        thrust = parse_quantity(args.thrust, FORCE_UNITS, "thrust")
        return thrust / parse_quantity(args.mass, MASS_UNITS, "mass")
    return None


def thrust_args(args) -> dict:
    """The acceleration and the thrust/orbit parameters of `escape-jax solve`, in SI."""
    a = acceleration(args)
    if a is None:
        raise ValueError("the thrust acceleration is needed: --a, or --thrust with --mass")
    return {"a": a, **problem_args(args)}


def problem_args(args) -> dict:
    """`--exhaust-velocity`/`--isp`, `--v-inf`, `--ecc`, `--true-anomaly` in SI (as `solve`)."""
    c = math.inf
    if args.exhaust_velocity is not None:
        c = parse_quantity(args.exhaust_velocity, SPEED_UNITS, "exhaust_velocity")
    elif args.isp is not None:
        c = parse_quantity(args.isp, TIME_UNITS, "isp") * G0
    out = {"exhaust_velocity": c, "v_inf": 0.0, "eccentricity": 0.0, "true_anomaly": 0.0}
    if args.v_inf is not None:
        out["v_inf"] = parse_quantity(args.v_inf, SPEED_UNITS, "v_inf", sign="non-negative")
    if args.ecc is not None:
        out["eccentricity"] = parse_quantity(args.ecc, {}, "eccentricity", sign="non-negative")
    if args.true_anomaly is not None:
        out["true_anomaly"] = parse_quantity(
            args.true_anomaly, ANGLE_UNITS, "true_anomaly", sign="finite"
        )
    return out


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
