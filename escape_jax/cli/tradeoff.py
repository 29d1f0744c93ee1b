"""`escape-jax tradeoff`: the propellant-time trade of thrusting on arcs around perigee."""

import math
import sys

from .._core.fields import document, OUTPUTS, Status
from .._io.units import ANGLE_UNITS, DURATION_UNITS, parse_quantity, SPEED_UNITS
from .args import (
    acceleration,
    add_body_options,
    add_max_steps,
    add_orbit_options,
    add_problem_options,
    add_strategy_options,
    add_tolerances,
    G0,
    mu_from_args,
    problem_args,
    start_args,
    strategy_args,
    strategy_laws,
    strategy_text,
)
from .output import fmt, label, number, print_json


def add_parser(sub) -> None:
    p = sub.add_parser(
        "tradeoff",
        help="propellant against time for thrust arcs around perigee: the front, and the "
        "least propellant within a time limit (or the reverse)",
    )
    p.add_argument("--a", help="thrust acceleration, m/s^2 (or mm/s^2)")
    p.add_argument("--thrust", help="thrust, N or mN (with --mass: a = thrust/mass)")
    p.add_argument("--mass", help="initial mass, kg (with --thrust)")
    add_orbit_options(p, "initial orbit radius: m, km or au; or --perigee/--apogee")
    add_body_options(p)
    add_problem_options(p)
    add_strategy_options(p)
    g = p.add_mutually_exclusive_group()
    g.add_argument("--time-limit", help="find the least propellant within it: 365d, 8760h")
    g.add_argument(
        "--propellant-limit", help="find the shortest time within it: 15%% or 0.15 of the mass"
    )
    g.add_argument("--delta-v-limit", help="find the shortest time within it: 2km/s")
    p.add_argument(
        "--half-width-range",
        default="0.2,pi",
        help="the half-widths searched, low,high: rad or deg (default 0.2,pi; 20deg,180deg)",
    )
    p.add_argument(
        "--samples", type=int, default=16, help="half-widths sampled for the front (default 16)"
    )
    add_tolerances(p)
    add_max_steps(p)
    p.add_argument("--progress", action="store_true", help="progress bars on stderr")
    p.add_argument("--json", action="store_true", help="print one JSON object, SI units")
    p.set_defaults(func=run, arcs_implied=True)


def _angle(text: str) -> float:
    text = text.strip()
    if text.lower() == "pi":
        return math.pi
    return parse_quantity(text, ANGLE_UNITS, "half_width_range", sign="positive")


def _limit(args) -> dict:
    if args.time_limit is not None:
        return {"time_limit": parse_quantity(args.time_limit, DURATION_UNITS, "time_limit")}
    if args.propellant_limit is not None:
        value = parse_quantity(args.propellant_limit, {"%": 0.01, "": 1.0}, "propellant_limit")
        return {"propellant_limit": value}
    if args.delta_v_limit is not None:
        return {"delta_v_limit": parse_quantity(args.delta_v_limit, SPEED_UNITS, "delta_v_limit")}
    return {}


def run(args) -> int:
    mu, body = mu_from_args(args)
    a = acceleration(args)
    if a is None:
        raise ValueError("the thrust acceleration is needed: --a, or --thrust with --mass")
    if args.perigee_arcs is not None:
        raise ValueError("tradeoff searches the arcs' half-width: give --half-width-range")
    ends = args.half_width_range.split(",")
    if len(ends) != 2:
        raise ValueError(
            "--half-width-range is low,high (0.2,pi or 20deg,180deg), got "
            f"{args.half_width_range!r}"
        )
    half_width = tuple(_angle(x) for x in ends)
    orbit = start_args(args, mu)
    given = {**problem_args(args), **orbit}
    strategy = strategy_args(args)
    limit = _limit(args)
    from .._workflows.tradeoff import tradeoff

    res = tradeoff(
        a, mu=mu, **given, **limit, half_width=half_width, samples=args.samples,
        max_apoapsis=strategy.get("max_apoapsis"), steering=strategy_laws(strategy)["steering"],
        progress=args.progress, rtol=args.rtol, atol=args.atol, max_steps=args.max_steps,
    )  # fmt: skip
    front = res.front
    status = Status(int(res.status))
    if args.json:
        out = {
            "objective": res.objective,
            **limit,
            "status": int(status),
            "status_name": status.name,
            "half_width": number(res.half_width),
            "at_bound": bool(res.at_bound),
            "evaluations": int(res.evaluations),
            "numeric": None
            if res.solution is None
            else {k: number(getattr(res.solution, k)) for k in OUTPUTS},
            "front": {
                "half_width": [float(x) for x in front.half_width],
                **{
                    k: [number(x) for x in getattr(front, k)]
                    for k in ("delta_v", "propellant_fraction", "time", "revolutions")
                },
                "status": [int(x) for x in front.status],
                "pareto": [bool(x) for x in front.pareto],
            },
            "inputs": {"a": a, "mu": mu, **given},
        }
        names = ("a", "mu", *given, *limit, "half_width", *OUTPUTS)
        settings = {
            "rtol": args.rtol,
            "atol": args.atol,
            "max_steps": args.max_steps,
            "samples": args.samples,
            "half_width_range": list(half_width),
            **strategy,
        }
        print_json(document(out, names=names, settings=settings))
        return 0 if status == Status.ok else 3
    c = given["exhaust_velocity"]
    engine = "constant acceleration" if math.isinf(c) else f"Isp {c / G0:,.6g} s"
    print(f"{strategy_text(strategy)} on perigee arcs: a = {a:g} m/s^2, {engine} ({body})")
    print(f"\n{'half-width':>12}{'delta-v':>14}{'propellant':>12}{'time':>14}{'revs':>10}")
    for i, w in enumerate(front.half_width):
        st = Status(int(front.status[i]))
        mark = " *" if front.pareto[i] else ""
        if st != Status.ok:
            print(f"{math.degrees(w):>10.2f} deg  {st.name}")
            continue
        dv, spent, t = front.delta_v[i], front.propellant_fraction[i], front.time[i] / 86400
        print(
            f"{math.degrees(w):>8.2f} deg{dv:>10.1f} m/s{spent:>11.2%}{t:>11.2f} d"
            f"{front.revolutions[i]:>10.1f}{mark}"
        )
    print("  (* on the Pareto front: no other sample needs less propellant and less time)")
    if res.objective == "front":
        return 0 if status == Status.ok else 3
    if status != Status.ok:
        print(f"escape-jax tradeoff: no half-width meets the limit: {status.message}",
              file=sys.stderr)  # fmt: skip
        return 3
    what = "least propellant" if res.objective == "propellant" else "shortest time"
    bound = " (an end of the range: the limit is not active)" if res.at_bound else ""
    w = math.degrees(float(res.half_width))
    print(f"\n{what} within {_limit_text(limit)}: half-width {w:.4f} deg{bound}")
    num = res.solution
    width = max(len(label(k)) for k in OUTPUTS) + 2
    for k in OUTPUTS:
        print(f"  {label(k):<{width}}{fmt(k, getattr(num, k)):>28}")
    return 0


def _limit_text(limit: dict) -> str:
    ((name, value),) = limit.items()
    if name == "time_limit":
        return f"{value / 86400:,.6g} days"
    if name == "propellant_limit":
        return f"{value:.4%} of the mass"
    return f"a delta-v of {value:,.6g} m/s"
