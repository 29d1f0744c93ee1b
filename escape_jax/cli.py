"""The `escape-jax` command."""

import argparse
import json
import math
import sys

import numpy as np

from ._units import ACCELERATION_UNITS, LENGTH_UNITS, MU_UNITS, parse_quantity


_LABELS = {
    "path": "path S",
    "radius": "radius r",
    "time": "time t",
    "delta_v": "delta-v",
    "revolutions": "revolutions N",
    "flight_path_angle": "flight-path angle",
}
_DAY = 86400.0


def _number(x) -> float | None:
    """A float for JSON; NaN (no value) becomes null."""
    x = float(np.asarray(x))
    return x if math.isfinite(x) else None


def _fmt(quantity: str, x) -> str:
    x = float(x)
    if not math.isfinite(x):
        return "n/a"
    if quantity in ("path", "radius"):
        return f"{x / 1e3:,.4f} km" if x >= 1e4 else f"{x:.10g} m"
    if quantity == "time":
        return f"{x:.6e} s ({x / _DAY:,.3f} d)" if x >= 3600 else f"{x:.10g} s"
    if quantity == "delta_v":
        return f"{x:,.4f} m/s" if x >= 1 else f"{x:.10g} m/s"
    if quantity == "revolutions":
        return f"{x:,.4f}"
    return f"{x:.6f} rad ({math.degrees(x):.3f} deg)"


def _pct(x) -> str:
    x = float(x)
    return f"{100 * x:+.4f} %" if math.isfinite(x) else "n/a"


def _mu_from_args(args) -> tuple[float, str]:
    from ._bodies import body_mu

    if args.mu is not None:
        return parse_quantity(args.mu, MU_UNITS, "mu"), "mu given"
    name = args.body or "earth"
    return body_mu(name), name.capitalize()


def _cmd_solve(args) -> int:
    from ._battin import battin, EPS_BATTIN_MAX
    from ._model import ArcLength, Cartesian
    from ._result import FIELDS, QUANTITIES, relative_error
    from ._solve import solve

    a = parse_quantity(args.a, ACCELERATION_UNITS, "a")
    r0 = parse_quantity(args.r0, LENGTH_UNITS, "r0")
    mu, body = _mu_from_args(args)
    formulation = Cartesian() if args.formulation == "cartesian" else ArcLength()
    num = solve(
        a,
        r0,
        mu,
        formulation=formulation,
        rtol=args.rtol,
        atol=args.atol,
        max_steps=args.max_steps,
    )
    bat = battin(a, r0, mu)
    rel = relative_error(num, bat)
    eps = float(num.eps)
    battin_valid = eps < EPS_BATTIN_MAX
    if args.json:
        out = {
            "eps": eps,
            "numeric": {k: _number(getattr(num, k)) for k in FIELDS},
            "battin": {k: _number(getattr(bat, k)) for k in FIELDS},
            "relative_error": {k: _number(rel[k]) for k in QUANTITIES},
            "inputs": {"a": a, "r0": r0, "mu": mu},
            "battin_valid": battin_valid,
            "num_steps": int(num.num_steps),
        }
        json.dump(out, sys.stdout)
        sys.stdout.write("\n")
        return 0
    v0 = math.sqrt(mu / r0)
    print(
        f"Tangential thrust a = {a:g} m/s^2 from a circular orbit r0 = {r0 / 1e3:,.3f} km"
        f" ({body}, mu = {mu:.10g} m^3/s^2)"
    )
    print(
        f"eps = a r0^2/mu = {eps:.6e}    v0 = {v0:,.3f} m/s"
        f"    integrator steps: {int(num.num_steps):,}"
    )
    print()
    print(f"{'quantity':<19}{'numeric':>34}{'Battin':>34}{'rel. error':>14}")
    for k in FIELDS:
        err = rel[k] if k in rel else float("nan")
        print(
            f"{_LABELS[k]:<19}{_fmt(k, getattr(num, k)):>34}{_fmt(k, getattr(bat, k)):>34}"
            f"{_pct(err):>14}"
        )
    print()
    print("relative error = (numeric - Battin) / numeric")
    if not battin_valid:
        print(
            f"Battin's closed forms do not apply here: eps = {eps:.4g} >= 1/sqrt(20) = "
            f"{EPS_BATTIN_MAX:.4f} (they would give zero or negative values)."
        )
    return 0


def _add_body_options(p: argparse.ArgumentParser) -> None:
    g = p.add_mutually_exclusive_group()
    g.add_argument("--mu", help="gravitational parameter, m^3/s^2 (or km^3/s^2)")
    g.add_argument("--body", help="body by name (default earth); see `escape-jax bodies`")


def _cmd_bodies(args) -> int:
    from ._bodies import BODIES

    if args.json:
        json.dump(BODIES, sys.stdout)
        sys.stdout.write("\n")
    else:
        for name, mu in BODIES.items():
            print(f"{name:<10}{mu:.12g} m^3/s^2")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="escape-jax",
        description="Escape from a circular orbit under constant tangential thrust: "
        "numeric solution against Battin's closed forms.",
    )
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("solve", help="one (a, r0) case: numeric, Battin, relative error")
    p.add_argument("--a", required=True, help="thrust acceleration, m/s^2 (or mm/s^2)")
    p.add_argument("--r0", required=True, help="initial orbit radius: m, km or au (7000km)")
    _add_body_options(p)
    p.add_argument(
        "--formulation", choices=("arc-length", "cartesian"), default="arc-length"
    )
    p.add_argument("--rtol", type=float, default=1e-13)
    p.add_argument("--atol", type=float, default=1e-13)
    p.add_argument("--max-steps", type=int, default=2**24, dest="max_steps")
    p.add_argument("--json", action="store_true", help="print one JSON object, SI units")
    p.set_defaults(func=_cmd_solve)

    p = sub.add_parser("bodies", help="gravitational parameters known by name")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_cmd_bodies)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (ValueError, RuntimeError) as exc:
        print(f"escape-jax {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # output piped into `head` and the like
        return 0
    except KeyboardInterrupt:
        print(f"escape-jax {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
