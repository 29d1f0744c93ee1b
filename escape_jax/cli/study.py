"""`escape-jax study`: the seed's study end to end (tables, boundaries, figures)."""

import argparse
import math

from .._core import defaults
from .output import DAY, fmt, label, pct, print_json


def add_parser(sub) -> None:
    p = sub.add_parser("study", help="the seed's study end to end: tables, boundaries, figures")
    p.add_argument("--out", default="escape-study", help="folder to write (default ./escape-study)")
    p.add_argument("--format", default="png", choices=("png", "svg", "pdf"))
    p.add_argument(
        "--a-points", type=_points, default=defaults.DEFAULT_STUDY_A_POINTS, dest="a_points"
    )
    p.add_argument(
        "--grid-points",
        type=_points,
        default=defaults.DEFAULT_STUDY_GRID_POINTS,
        dest="grid_points",
    )
    p.add_argument(
        "--eps-min",
        type=_positive,
        default=defaults.DEFAULT_EPS_MIN,
        dest="eps_min",
        help="lower end of the boundary search",
    )
    p.add_argument(
        "--real-points",
        type=_points,
        default=defaults.DEFAULT_STUDY_REAL_POINTS,
        dest="real_points",
        help="thrust values of the real spacecraft stage (Isp, v_inf, GTO; default 40)",
    )
    p.add_argument(
        "--strategy-points",
        type=_points,
        default=defaults.DEFAULT_STUDY_STRATEGY_POINTS,
        dest="strategy_points",
        help="eps values of the steering laws' comparison (default 24)",
    )
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=run)


def _points(text: str) -> int:
    """A count of points: an integer of at least 2 (read before anything runs)."""
    try:
        value = int(text)
    except ValueError:
        value = None
    if value is None or value < 2:
        raise argparse.ArgumentTypeError(
            f"must be an integer of at least 2 (a curve needs two points), got {text!r}"
        )
    return value


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a positive finite number, got {text!r}")
    return value


def run(args) -> int:
    from .._workflows.study import run_study

    summary = run_study(
        args.out,
        fmt=args.format,
        progress=not args.no_progress,
        a_points=args.a_points,
        grid_points=args.grid_points,
        boundary_eps_min=args.eps_min,
        real_points=args.real_points,
        strategy_points=args.strategy_points,
    )
    if args.json:
        print_json(summary)
        return 0
    seed = summary["seed_case"]
    print()
    print(
        f"The seed's case: a = {seed['a']} m/s^2 from r0 = {seed['r0'] / 1e3:,.0f} km (Earth),"
        f" eps = {seed['eps']:.4e}"
    )
    print(f"{'':<22}{'numeric':>28}{'Battin':>28}{'rel. error':>12}{'corrected':>28}")
    for k in ("path", "radius", "time", "delta_v", "revolutions"):
        print(
            f"{label(k):<22}{fmt(k, seed['numeric'][k]):>28}{fmt(k, seed['battin'][k]):>28}"
            f"{pct(seed['relative_error'][k]):>12}{fmt(k, seed['corrected'][k]):>28}"
        )
    print()
    print(
        "Where Battin's forms are within 1% / 5% / 10% (eps intervals, searched down to "
        f"{args.eps_min:g}):"
    )
    for key, intervals in summary["boundaries"].items():
        text = ", ".join(f"[{lo:.4g}, {hi:.4g}]" for lo, hi in intervals) or "nowhere"
        print(f"  {key:<18}{text}")
    real = summary["real_spacecraft"]
    isp, v_inf, gto = real["isp"]["1600"], real["v_inf"], real["gto"]
    print()
    print(f"A real spacecraft at a = {real['a']} m/s^2 (initial thrust over mass):")
    print(
        f"  Isp 1600 s from r0 = {real['r0'] / 1e3:,.0f} km: {isp['time'] / DAY:.2f} d, "
        f"delta-v {isp['delta_v']:,.1f} m/s, propellant {isp['propellant_fraction']:.1%} of "
        f"the initial mass (constant acceleration: {real['isp']['inf']['delta_v']:,.1f} m/s)"
    )
    print(
        f"  to v_inf = 1 km/s (C3 = 1 km^2/s^2): delta-v {v_inf['1000']['delta_v']:,.1f} m/s "
        f"(to escape: {v_inf['0']['delta_v']:,.1f} m/s)"
    )
    print(
        f"  from a GTO {gto['perigee'] / 1e3:,.0f} x {gto['apogee'] / 1e3:,.0f} km at perigee: "
        f"delta-v {gto['GTO']['delta_v']:,.1f} m/s (circular at {gto['perigee'] / 1e3:,.0f} km: "
        f"{gto['circular']['delta_v']:,.1f} m/s)"
    )
    trade = summary["tradeoff"]
    print()
    print(
        f"Perigee arcs from the GTO at a = {trade['a']:g} m/s^2, within "
        f"{trade['time_limit'] / DAY:.0f} days (coasting while the apoapsis is below "
        f"{trade['max_apoapsis'] / 1e3:,.0f} km):"
    )
    for isp, x in trade.items():
        if not isinstance(x, dict):  # the settings beside the results
            continue
        if x["status"] != 0:
            print(f"  Isp {isp} s: no half-width escapes within the limit")
            continue
        print(
            f"  Isp {isp} s: half-width {math.degrees(x['half_width']):.1f} deg, "
            f"{x['time'] / DAY:.0f} d, propellant {x['propellant_fraction']:.1%} "
            f"(continuous thrust: {x['continuous']['time'] / DAY:.0f} d, "
            f"{x['continuous']['propellant_fraction']:.1%})"
        )
    print()
    print(
        f"Wrote {len(summary['files'])} files to {summary['out']}/ in "
        f"{summary['seconds']:.0f} s: " + ", ".join(summary["files"])
    )
    return 0
