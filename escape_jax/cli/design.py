"""`escape-jax design`: the input (a, r0 or the exhaust velocity) that reaches a target."""

import math
import sys

from .._core.fields import document, OUTPUTS, Status
from .._io.units import output_units, parse_quantity
from .args import (
    acceleration,
    add_body_options,
    add_max_steps,
    add_orbit_options,
    add_problem_options,
    add_tolerances,
    G0,
    mu_from_args,
    problem_args,
    spacecraft_args,
    start_args,
)
from .output import c3_text, fmt, label, number, print_json


# `design`'s DESIGN_QUANTITIES (escape_jax._workflows.design loads JAX, which the parser
# must not), in the order of the help; test_cli checks that they are the same.
_DESIGN_QUANTITIES = ("time", "delta_v", "radius", "path", "revolutions", "propellant_fraction")


def add_parser(sub) -> None:
    p = sub.add_parser("design", help="the input that reaches a target time, delta-v, ...")
    p.add_argument(
        "--quantity",
        required=True,
        choices=_DESIGN_QUANTITIES,
        help="the output to aim at",
    )
    p.add_argument(
        "--target",
        required=True,
        help="the target: 30d, 12h, 90min, 1e6s; 6.5km/s; 100000km, 1au; 40%% or 0.4; "
        "revolutions plain",
    )
    p.add_argument(
        "--solve-for",
        dest="solve_for",
        choices=("a", "r0", "exhaust-velocity", "thrust", "mass", "isp"),
        default="a",
        help="the input to find (default a; r0 needs --a, exhaust-velocity and isp --a "
        "and --r0; thrust needs --mass, mass --thrust)",
    )
    p.add_argument("--a", help="thrust acceleration, m/s^2 (or mm/s^2), when not solved for")
    p.add_argument("--thrust", help="thrust, N or mN (with --mass: a = thrust/mass)")
    p.add_argument("--mass", help="initial mass, kg (with --thrust)")
    add_orbit_options(p, "initial orbit radius: m, km or au (7000km); or --perigee/--apogee")
    add_body_options(p)
    add_problem_options(p)
    p.add_argument(
        "--root-rtol",
        type=float,
        default=1e-12,
        dest="root_rtol",
        help="relative tolerance of the found input (default 1e-12)",
    )
    add_tolerances(p)
    add_max_steps(p)
    p.add_argument("--json", action="store_true", help="print one JSON object, SI units")
    p.set_defaults(func=run)


def _design_target(quantity: str, text: str) -> float:
    units = output_units(quantity)
    if quantity == "propellant_fraction":
        value = parse_quantity(text, units, "target")
        if not value < 1:
            raise ValueError(f"a propellant fraction must be below 1 (or 100%), got {text!r}")
        return value
    return parse_quantity(text, units, "target")


def run(args) -> int:
    solve_for = args.solve_for.replace("-", "_")
    target = _design_target(args.quantity, args.target)
    mu, body = mu_from_args(args)
    a = acceleration(args, unknown=solve_for)
    spacecraft = spacecraft_args(args)
    if solve_for == "a" and a is not None:
        raise ValueError("--solve-for a finds the acceleration: leave out --a/--thrust/--mass")
    if solve_for in ("thrust", "mass"):
        if args.a is not None:
            raise ValueError(
                f"--solve-for {solve_for} finds it from a = thrust/mass: leave out --a"
            )
        other = "mass" if solve_for == "thrust" else "thrust"
        if solve_for in spacecraft:
            raise ValueError(
                f"--solve-for {solve_for} finds the {solve_for}: leave out --{solve_for}"
            )
        if other not in spacecraft:
            raise ValueError(f"--solve-for {solve_for} needs --{other}")
    elif solve_for != "a" and a is None:
        raise ValueError("the thrust acceleration is needed: --a, or --thrust with --mass")
    if solve_for == "r0":
        if args.r0 is not None:
            raise ValueError("--solve-for r0 finds the radius: leave out --r0")
        if any(getattr(args, n) is not None for n in ("perigee", "apogee", "start")):
            raise ValueError("--solve-for r0 finds a circular or --ecc orbit's radius: "
                             "leave out --perigee/--apogee/--start")  # fmt: skip
    orbit = start_args(args, mu, required=solve_for != "r0")
    r0 = orbit.pop("r0", None)
    extra = {**problem_args(args), **orbit}
    c = extra.pop("exhaust_velocity")
    if solve_for in ("exhaust_velocity", "isp") and math.isfinite(c):
        raise ValueError(
            f"--solve-for {args.solve_for} finds it: leave out --exhaust-velocity/--isp"
        )
    if solve_for in ("thrust", "mass"):
        res = _run_design(args, solve_for, target, None, r0, mu, c, {**extra, **spacecraft})
    else:
        res = _run_design(args, solve_for, target, a, r0, mu, c, extra)
    status = Status(int(res.status))
    value = number(res.value)
    num = res.solution
    found = {"a": a, "r0": r0, "exhaust_velocity": None if math.isinf(c) else c}
    found.update(spacecraft)
    found[solve_for] = value
    if solve_for in ("thrust", "mass"):
        found["a"] = None if value is None else found["thrust"] / found["mass"]
    if solve_for == "isp":
        found["exhaust_velocity"] = None if value is None else value * G0
    if args.json:
        out = {
            "quantity": args.quantity,
            "target": target,
            "solve_for": solve_for,
            solve_for: value,
            "status": int(status),
            "status_name": status.name,
            "multiple": bool(res.multiple),
            "iterations": int(res.iterations),
            "eps": number(num.eps),
            "numeric": {k: number(getattr(num, k)) for k in OUTPUTS},
            "inputs": {**found, "mu": mu, **extra},
        }
        names = ("a", "r0", "mu", "exhaust_velocity", *extra, *spacecraft, "eps", *OUTPUTS)
        names += (solve_for,)
        settings = {**_solve_settings_design(args), "root_rtol": args.root_rtol}
        print_json(document(out, names=names, settings=settings))
        return 0 if status == Status.ok else 3
    if status != Status.ok:
        print(f"escape-jax design: no {solve_for} found: {status.message}", file=sys.stderr)
        return 3
    shown = {"a": f"{value:.10g} m/s^2", "r0": f"{value / 1e3:,.6f} km", "exhaust_velocity": (
        f"{value:,.6f} m/s (Isp {value / G0:,.3f} s)"), "thrust": f"{value:.10g} N",
        "mass": f"{value:,.6f} kg", "isp": f"{value:,.6f} s (exhaust velocity "
        f"{value * G0:,.6f} m/s)"}[solve_for]  # fmt: skip
    print(f"{args.quantity} = {args.target} ({body}, mu = {mu:.10g} m^3/s^2) needs")
    print(f"  {solve_for} = {shown}    (found in {int(res.iterations)} solves)")
    if bool(res.multiple):
        print("  (the ripple gives several solutions; this is the smallest found)")
    print(f"eps = a r0^2/mu = {float(num.eps):.6e}")
    print()
    end = None if extra["v_inf"] == 0 else c3_text(extra["v_inf"] ** 2)
    width = max(len("quantity"), *(len(label(k, end)) for k in OUTPUTS)) + 2
    print(f"{'quantity':<{width}}{'numeric':>30}")
    for k in OUTPUTS:
        print(f"{label(k, end):<{width}}{fmt(k, getattr(num, k)):>30}")
    return 0


def _solve_settings_design(args) -> dict:
    return {"rtol": args.rtol, "atol": args.atol, "max_steps": args.max_steps}


def _run_design(args, solve_for, target, a, r0, mu, c, extra):
    from .._workflows.design import design

    return design(
        args.quantity, target, solve_for=solve_for, a=a, r0=r0, mu=mu, exhaust_velocity=c,
        rtol=args.root_rtol, solve_rtol=args.rtol, atol=args.atol, max_steps=args.max_steps,
        **extra,
    )  # fmt: skip
