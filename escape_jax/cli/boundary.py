"""`escape-jax boundary`: where Battin's forms are within a tolerance of the numeric solution."""

from .._core import defaults
from .._core.fields import document
from .._io.units import LENGTH_UNITS, parse_quantity
from .args import add_body_options, add_max_steps, add_tolerances, mu_from_args
from .output import print_json


def add_parser(sub) -> None:
    p = sub.add_parser("boundary", help="where Battin's forms are within a tolerance")
    p.add_argument(
        "--quantity",
        required=True,
        choices=("path", "radius", "time", "delta_v", "revolutions", "all"),
    )
    p.add_argument("--tol", required=True, type=float, help="e.g. 0.01 for 1%%")
    p.add_argument("--eps-min", type=float, default=defaults.DEFAULT_EPS_MIN, dest="eps_min")
    p.add_argument("--eps-max", type=float, default=None, dest="eps_max", help="default 1/sqrt(20)")
    p.add_argument("--r0", help="also give the boundary as thrust a for this orbit radius")
    add_body_options(p)
    add_tolerances(p)
    add_max_steps(p)
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=run)


def run(args) -> int:
    from .._physics.battin import EPS_BATTIN_MAX
    from .._workflows.boundary import applicability

    eps_range = (args.eps_min, args.eps_max if args.eps_max is not None else EPS_BATTIN_MAX)
    mu, body = mu_from_args(args)  # read before the search, so bad input fails at once
    r0 = parse_quantity(args.r0, LENGTH_UNITS, "r0") if args.r0 else None
    result = applicability(
        args.quantity,
        args.tol,
        eps_range,
        rtol=args.rtol,
        atol=args.atol,
        max_steps=args.max_steps,
    )
    if args.json:
        out = {
            "quantity": result.quantity,
            "tol": result.tol,
            "intervals": [list(iv) for iv in result.intervals],
            "eps_range": list(result.eps_range),
            "crossings": [
                {
                    "eps": c.eps,
                    "quantity": c.quantity,
                    "iterations": c.iterations,
                    "newton_steps": c.newton_steps,
                }
                for c in result.crossings
            ],
        }
        if r0 is not None:
            out["r0"], out["mu"] = r0, mu
            out["acceleration_intervals"] = [list(iv) for iv in result.acceleration(r0, mu)]
        settings = {"rtol": args.rtol, "atol": args.atol, "max_steps": args.max_steps}
        print_json(document(out, names=("eps", "r0", "mu"), settings=settings))
        return 0
    what = "every quantity" if args.quantity == "all" else args.quantity
    print(
        f"Where Battin's {what} is within {args.tol:g} of the numeric solution, "
        f"|(numeric - Battin)/numeric| <= {args.tol:g},"
    )
    print(
        f"searched over eps in [{eps_range[0]:.4g}, {eps_range[1]:.4g}]"
        + (f"; as thrust for r0 = {r0 / 1e3:,.1f} km about {body}:" if r0 else ":")
    )
    if not result.intervals:
        print("  nowhere in the range (empty set)")
    for lo, hi in result.intervals:
        line = f"  eps in [{lo:.10g}, {hi:.10g}]"
        if r0:
            k = mu / r0**2
            line += f"    a in [{lo * k:.6g}, {hi * k:.6g}] m/s^2"
        print(line)
    for c in result.crossings:
        print(
            f"  crossing of {c.quantity} at eps = {c.eps:.12g} "
            f"({c.iterations} iterations, {c.newton_steps} Newton steps)"
        )
    return 0
