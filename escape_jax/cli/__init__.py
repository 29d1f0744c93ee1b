"""The `escape-jax` command."""

import argparse
import json
import math
import re
import sys
from pathlib import Path

from .. import __version__
from .._core import defaults
from .._io.units import (
    ACCELERATION_UNITS,
    ANGLE_UNITS,
    FORCE_UNITS,
    LENGTH_UNITS,
    MASS_UNITS,
    MU_UNITS,
    output_units,
    parse_quantity,
    SPEED_UNITS,
    TIME_UNITS,
)


_DAY = 86400.0


def _label(name: str) -> str:
    """A table's row label: the field's short label, e.g. `radius at escape`."""
    from .._core.fields import field

    return field(name).label


def _number(x) -> float | None:
    """A float for JSON; NaN (no value) becomes null."""
    import numpy as np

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
    if quantity == "propellant_fraction":
        return f"{100 * x:.4f} %"
    return f"{x:.6f} rad ({math.degrees(x):.3f} deg)"


def _pct(x) -> str:
    x = float(x)
    return f"{100 * x:+.4f} %" if math.isfinite(x) else "n/a"


def _mu_from_args(args) -> tuple[float, str]:
    from .._core.bodies import body_mu

    if args.mu is not None:
        return parse_quantity(args.mu, MU_UNITS, "mu"), "mu given"
    name = "earth" if args.body is None else args.body
    return body_mu(name), name.strip().capitalize()


class _Parser(argparse.ArgumentParser):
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


def _add_body_options(p: argparse.ArgumentParser) -> None:
    g = p.add_mutually_exclusive_group()
    g.add_argument("--mu", help="gravitational parameter, m^3/s^2 (or km^3/s^2)")
    g.add_argument("--body", help="body by name (default earth); see `escape-jax bodies`")


def _add_max_steps(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--max-steps",
        type=int,
        default=defaults.DEFAULT_MAX_STEPS,
        dest="max_steps",
        help="integrator step budget per trajectory (default 2^24; small eps need more)",
    )


def _add_solve_parser(sub) -> None:
    p = sub.add_parser("solve", help="one (a, r0) case: numeric, Battin, relative error")
    p.add_argument(
        "--a", help="(initial) thrust acceleration, m/s^2 (or mm/s^2); or --thrust and --mass"
    )
    p.add_argument("--thrust", help="thrust, N or mN (with --mass: a = thrust/mass)")
    p.add_argument("--mass", help="initial mass, kg (with --thrust)")
    p.add_argument("--r0", required=True, help="initial orbit radius: m, km or au (7000km)")
    _add_body_options(p)
    _add_problem_options(p)
    p.add_argument("--formulation", choices=("arc-length", "cartesian"), default="arc-length")
    p.add_argument("--rtol", type=float, default=defaults.DEFAULT_RTOL)
    p.add_argument("--atol", type=float, default=defaults.DEFAULT_ATOL)
    p.add_argument(
        "--accuracy",
        type=float,
        help="relative accuracy of every output (e.g. 1e-9) instead of --rtol/--atol: each "
        "trajectory gets the tolerance its revolutions need",
    )
    p.add_argument(
        "--engine",
        choices=("auto", "multirev", "fast", "diffrax"),
        default="auto",
        help="auto (default): multi-revolution below eps = 5e-5, where it pays; fast: "
        "direct integration of every revolution; diffrax: the integrator of record",
    )
    _add_max_steps(p)
    p.add_argument(
        "--sensitivities",
        action="store_true",
        help="also the elasticities d ln(output)/d ln(input) (forward-mode derivatives)",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object, SI units")
    p.set_defaults(func=_cmd_solve)


def _solve_settings(args) -> dict:
    return {
        "formulation": args.formulation,
        "rtol": args.rtol,
        "atol": args.atol,
        "accuracy": args.accuracy,
        "max_steps": args.max_steps,
        "engine": args.engine,
    }


_G0 = 9.80665  # standard gravity, m/s^2 (Isp in seconds -> exhaust velocity)


def _acceleration(args) -> float | None:
    """`--a`, or `--thrust`/`--mass`, in m/s^2; None when neither is given."""
    if args.a is not None and (args.thrust is not None or args.mass is not None):
        raise ValueError("give either --a or --thrust with --mass, not both")
    if args.a is not None:
        return parse_quantity(args.a, ACCELERATION_UNITS, "a")
    if args.thrust is not None and args.mass is not None:
        thrust = parse_quantity(args.thrust, FORCE_UNITS, "thrust")
        return thrust / parse_quantity(args.mass, MASS_UNITS, "mass")
    return None


def _thrust_args(args) -> dict:
    """The acceleration and the thrust/orbit parameters of `escape-jax solve`, in SI."""
    a = _acceleration(args)
    if a is None:
        raise ValueError("the thrust acceleration is needed: --a, or --thrust with --mass")
    return {"a": a, **_problem_args(args)}


def _cmd_solve(args) -> int:
    from .._core.cases import is_kappa_case, is_seed_case
    from .._core.fields import document, FIELDS, OUTPUTS, QUANTITIES
    from .._physics.battin import EPS_BATTIN_MAX
    from .._physics.seed import ArcLength, Cartesian
    from .._workflows.compare import compare
    from .._workflows.fit import default_corrections

    given = _thrust_args(args)
    a = given.pop("a")
    r0 = parse_quantity(args.r0, LENGTH_UNITS, "r0")
    mu, body = _mu_from_args(args)
    formulation = Cartesian() if args.formulation == "cartesian" else ArcLength()
    c = compare(
        a,
        r0,
        mu,
        formulation=formulation,
        rtol=args.rtol,
        atol=args.atol,
        accuracy=args.accuracy,
        max_steps=args.max_steps,
        engine=args.engine,
        **given,
    )
    num, bat, cor = c.numeric, c.battin, c.corrected
    rel, rel_cor = c.relative_error, c.corrected_relative_error
    eps = float(num.eps)
    case = {k: given[k] for k in ("exhaust_velocity", "v_inf", "eccentricity")}
    seed_case = is_seed_case(**case)
    battin_valid = eps < EPS_BATTIN_MAX and seed_case
    elasticities = None
    if getattr(args, "sensitivities", False):
        from .._workflows.sensitivity import sensitivities

        elasticities = sensitivities(
            a, r0, mu, rtol=args.rtol, atol=args.atol, max_steps=args.max_steps,
            formulation=formulation, **given,
        ).table()  # fmt: skip
    if args.json:
        inputs = {"a": a, "r0": r0, "mu": mu}
        # An infinite exhaust velocity (constant acceleration) is null in JSON.
        inputs.update({k: _number(v) for k, v in given.items()})
        out = {
            "eps": eps,
            "numeric": {k: _number(getattr(num, k)) for k in OUTPUTS},
            "battin": {k: _number(getattr(bat, k)) for k in FIELDS},
            "relative_error": {k: _number(rel[k]) for k in QUANTITIES},
            "corrected": {k: _number(getattr(cor, k)) for k in FIELDS},
            "corrected_relative_error": {k: _number(rel_cor[k]) for k in QUANTITIES},
            "inputs": inputs,
            "battin_valid": battin_valid,
            "num_steps": int(num.num_steps),
        }
        if elasticities is not None:
            out["elasticities"] = {
                o: {i: _number(v) for i, v in row.items()} for o, row in elasticities.items()
            }
        names = ("a", "r0", "mu", *given, "eps", *OUTPUTS, "num_steps")
        _print_json(document(out, names=names, settings=_solve_settings(args)))
        return 0
    v0 = math.sqrt(mu / r0)
    orbit = "a circular orbit" if given["eccentricity"] == 0 else "an elliptic orbit at"
    print(
        f"Tangential thrust a = {a:g} m/s^2 from {orbit} r0 = {r0 / 1e3:,.3f} km"
        f" ({body}, mu = {mu:.10g} m^3/s^2)"
    )
    if not seed_case or given["true_anomaly"] != 0:
        print(
            f"exhaust velocity = {given['exhaust_velocity']:g} m/s    v_inf = "
            f"{given['v_inf']:g} m/s    eccentricity = {given['eccentricity']:g}    "
            f"true anomaly = {given['true_anomaly']:g} rad"
        )
    print(
        f"eps = a r0^2/mu = {eps:.6e}    v0 = {v0:,.3f} m/s"
        f"    integrator steps: {int(num.num_steps):,}"
    )
    print()
    print(
        f"{'quantity':<22}{'numeric':>30}{'Battin':>30}{'rel. error':>12}"
        f"{'corrected':>30}{'rel. error':>12}"
    )
    for k in OUTPUTS:
        err = rel[k] if k in rel else float("nan")
        err_c = rel_cor[k] if k in rel_cor else float("nan")
        print(
            f"{_label(k):<22}{_fmt(k, getattr(num, k)):>30}{_fmt(k, getattr(bat, k)):>30}"
            f"{_pct(err):>12}{_fmt(k, getattr(cor, k)):>30}{_pct(err_c):>12}"
        )
    print()
    with_mass = is_kappa_case(**case)
    if with_mass:
        from .._workflows.fit_kappa import default_kappa_corrections

        k = default_kappa_corrections()
        (lo, hi), (klo, khi) = k.eps_range, k.kappa_range
        print(
            "relative error = (numeric - approximation) / numeric; corrected = the fitted "
            "closed forms for a finite exhaust velocity (escape_jax.corrected, valid for eps "
            f"in [{lo:g}, {hi:g}] and kappa = v0/c in [{klo:g}, {khi:g}]; kappa = "
            f"{v0 / given['exhaust_velocity']:.4g} here)"
        )
    else:
        lo, hi = default_corrections().eps_range
        print(
            "relative error = (numeric - approximation) / numeric; corrected = the fitted "
            f"closed forms (escape_jax.corrected, valid for eps in [{lo:g}, {hi:g}])"
        )
    if elasticities is not None:
        _print_elasticities(elasticities)
    if with_mass:
        print("Battin's forms are not applicable here: they describe constant acceleration.")
    elif not seed_case:
        print(
            "The closed forms are not applicable here: they describe constant acceleration "
            "from a circular orbit to zero energy."
        )
    elif not battin_valid:
        print(
            f"Battin's closed forms do not apply here: eps = {eps:.4g} >= 1/sqrt(20) = "
            f"{EPS_BATTIN_MAX:.4f} (they would give zero or negative values)."
        )
    return 0


def _print_elasticities(table: dict) -> None:
    inputs = list(next(iter(table.values())))
    print()
    print("elasticities d ln(output) / d ln(input):")
    print(f"{'output':<22}" + "".join(f"{i:>18}" for i in inputs))
    for o, row in table.items():
        cells = "".join(
            f"{row[i]:>18.6f}" if math.isfinite(row[i]) else f"{'n/a':>18}" for i in inputs
        )
        print(f"{_label(o):<22}{cells}")


def _print_json(payload: dict) -> None:
    json.dump(payload, sys.stdout)
    sys.stdout.write("\n")


def _grid(spec, units, what):
    lo, hi, n = spec
    lo, hi = parse_quantity(lo, units, what), parse_quantity(hi, units, what)
    try:
        count = int(n)
    except ValueError:
        count = 0
    if count < 1:
        raise ValueError(f"{what}: the number of grid points must be a positive integer, got {n!r}")
    return lo, hi, count


def _add_problem_options(p: argparse.ArgumentParser) -> None:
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


def _problem_args(args) -> dict:
    """`--exhaust-velocity`/`--isp`, `--v-inf`, `--ecc`, `--true-anomaly` in SI (as `solve`)."""
    c = math.inf
    if args.exhaust_velocity is not None:
        c = parse_quantity(args.exhaust_velocity, SPEED_UNITS, "exhaust_velocity")
    elif args.isp is not None:
        c = parse_quantity(args.isp, TIME_UNITS, "isp") * _G0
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


def _add_sweep_parser(sub) -> None:
    p = sub.add_parser("sweep", help="many (a, r0) pairs: CSV and NetCDF, resumable")
    g = p.add_argument_group("pairs: a grid for a and r0, or a CSV")
    g.add_argument("--a-log", nargs=3, metavar=("LO", "HI", "N"), help="log-spaced a grid")
    g.add_argument("--a-lin", nargs=3, metavar=("LO", "HI", "N"), help="linear a grid")
    g.add_argument("--r0-log", nargs=3, metavar=("LO", "HI", "N"), help="log-spaced r0 grid")
    g.add_argument("--r0-lin", nargs=3, metavar=("LO", "HI", "N"), help="linear r0 grid")
    g.add_argument(
        "--pairs",
        help="UTF-8 CSV with a header naming columns a and r0 (units as in `solve`); "
        "other named columns are ignored",
    )
    _add_body_options(p)
    _add_problem_options(p)
    p.add_argument(
        "--out",
        default="escape-sweep.csv",
        help="CSV to write (checkpoints in OUT.parts/, lock file OUT.lock)",
    )
    p.add_argument("--nc", help="NetCDF to write for grids (default: --out with .nc)")
    p.add_argument("--no-netcdf", action="store_true")
    p.add_argument("--resume", action="store_true", help="finish an interrupted sweep")
    p.add_argument("--rtol", type=float, default=defaults.DEFAULT_RTOL)
    p.add_argument("--atol", type=float, default=defaults.DEFAULT_ATOL)
    p.add_argument(
        "--accuracy",
        type=float,
        help="relative accuracy of every output (e.g. 1e-9) instead of --rtol/--atol: each "
        "trajectory gets the tolerance its revolutions need",
    )
    p.add_argument(
        "--chunk-size",
        type=int,
        default=defaults.DEFAULT_CHUNK_SIZE,
        dest="chunk_size",
        help=f"pairs per checkpoint, a positive integer (default {defaults.DEFAULT_CHUNK_SIZE})",
    )
    _add_max_steps(p)
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--json", action="store_true", help="print a JSON summary")
    g = p.add_argument_group("several processes or machines (jax.distributed)")
    g.add_argument("--coordinator", help="HOST:PORT of process 0")
    g.add_argument("--num-processes", type=int)
    g.add_argument("--process-id", type=int)
    p.set_defaults(func=_cmd_sweep)


def _cmd_sweep(args) -> int:
    import time

    import numpy as np

    from .._core.fields import document
    from .._core.result import failure_counts, Status
    from .._workflows.sweep import run_sweep, Sweep

    if args.coordinator:
        import jax

        jax.distributed.initialize(args.coordinator, args.num_processes, args.process_id)
    mu, body = _mu_from_args(args)
    problem = _problem_args(args)
    options = {
        "rtol": args.rtol,
        "atol": args.atol,
        "chunk_size": args.chunk_size,
        "meta": {"body": body},
        **problem,
    }
    if Path(args.out).is_dir():
        raise ValueError(f"--out {args.out}: is a folder; give a file name")
    out = Path(args.out).resolve()
    netcdf = None
    if not args.pairs and not args.no_netcdf:
        netcdf = args.nc or str(Path(args.out).with_suffix(".nc"))
        if Path(netcdf).resolve() == out:
            default = "" if args.nc else " (the default: --out with suffix .nc)"
            raise ValueError(
                f"--nc {netcdf}{default} is the --out file; give another --nc, or --no-netcdf"
            )
    if args.pairs and Path(args.pairs).resolve() == out:
        raise ValueError(f"--out {args.out} is the --pairs input; give another file")
    if args.pairs:
        if args.a_log or args.a_lin or args.r0_log or args.r0_lin:
            raise ValueError("give either --pairs or grids for a and r0, not both")
        from .._io.pairs import read_pairs

        a, r0 = read_pairs(args.pairs, f"--pairs {args.pairs}")
        sweep = Sweep(a, r0, mu, **options)
    else:
        axes = []
        for what, log, lin, units in (
            ("a", args.a_log, args.a_lin, ACCELERATION_UNITS),
            ("r0", args.r0_log, args.r0_lin, LENGTH_UNITS),
        ):
            if (log is None) == (lin is None):
                raise ValueError(f"give exactly one of --{what}-log and --{what}-lin (or --pairs)")
            lo, hi, n = _grid(log or lin, units, what)
            axes.append(np.geomspace(lo, hi, n) if log else np.linspace(lo, hi, n))
        sweep = Sweep.from_grid(*axes, mu, **options)
    t0 = time.perf_counter()
    import jax

    writer = jax.process_index() == 0
    table = run_sweep(
        sweep,
        args.out if writer else args.out + f".p{jax.process_index()}",
        resume=args.resume,
        netcdf=netcdf if writer else None,
        progress=not args.no_progress and not args.json,
        solve_kwargs={"max_steps": args.max_steps}
        | ({} if args.accuracy is None else {"accuracy": args.accuracy}),
    )
    status = table["status"]
    failures = failure_counts(status)
    summary = {
        "pairs": int(status.size),
        "ok": int(np.sum(status == 0)),
        "failed": int(np.sum(status != 0)),
        "failures": failures,
        "csv": str(args.out),
        "netcdf": netcdf,
        "seconds": time.perf_counter() - t0,
    }
    if args.json:
        settings = {"rtol": args.rtol, "atol": args.atol, "max_steps": args.max_steps}
        settings.update({"mu": mu, "body": body, "chunk_size": args.chunk_size})
        # An infinite exhaust velocity (constant acceleration) is null in JSON.
        settings.update({k: _number(v) for k, v in problem.items()})
        _print_json(document(summary, settings=settings))
    else:
        print(
            f"{summary['ok']:,} of {summary['pairs']:,} pairs solved in "
            f"{summary['seconds']:.1f} s; wrote {args.out}" + (f" and {netcdf}" if netcdf else "")
        )
    if not failures:
        return 0
    reasons = ", ".join(f"{n:,} x {k} ({Status[k].message})" for k, n in failures.items())
    print(
        f"escape-jax sweep: {summary['failed']:,} of {summary['pairs']:,} pairs failed: "
        f"{reasons}; see the status column of {args.out}",
        file=sys.stderr,
    )
    return 3


def _add_boundary_parser(sub) -> None:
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
    _add_body_options(p)
    p.add_argument("--rtol", type=float, default=defaults.DEFAULT_RTOL)
    p.add_argument("--atol", type=float, default=defaults.DEFAULT_ATOL)
    _add_max_steps(p)
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_cmd_boundary)


def _cmd_boundary(args) -> int:
    from .._core.fields import document
    from .._physics.battin import EPS_BATTIN_MAX
    from .._workflows.boundary import applicability

    eps_range = (args.eps_min, args.eps_max if args.eps_max is not None else EPS_BATTIN_MAX)
    mu, body = _mu_from_args(args)  # read before the search, so bad input fails at once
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
        _print_json(document(out, names=("eps", "r0", "mu"), settings=settings))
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


def _add_figures_parser(sub) -> None:
    p = sub.add_parser("figures", help="every figure of the study, into a folder")
    p.add_argument("--out", default="escape-figures", help="folder to write")
    p.add_argument("--format", default="png", choices=("png", "svg", "pdf"))
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=_cmd_figures)


def _cmd_figures(args) -> int:
    from .._workflows.study import run_study

    summary = run_study(args.out, fmt=args.format, tables=False, progress=not args.no_progress)
    figures = [f for f in summary["files"] if f.endswith(f".{args.format}")]
    print(f"Wrote {len(figures)} figures to {summary['out']}/: " + ", ".join(figures))
    return 0


def _add_study_parser(sub) -> None:
    p = sub.add_parser("study", help="the seed's study end to end: tables, boundaries, figures")
    p.add_argument("--out", default="escape-study", help="folder to write (default ./escape-study)")
    p.add_argument("--format", default="png", choices=("png", "svg", "pdf"))
    p.add_argument("--a-points", type=int, default=defaults.DEFAULT_STUDY_A_POINTS, dest="a_points")
    p.add_argument(
        "--grid-points", type=int, default=defaults.DEFAULT_STUDY_GRID_POINTS, dest="grid_points"
    )
    p.add_argument(
        "--eps-min",
        type=float,
        default=defaults.DEFAULT_EPS_MIN,
        dest="eps_min",
        help="lower end of the boundary search",
    )
    p.add_argument(
        "--real-points",
        type=int,
        default=defaults.DEFAULT_STUDY_REAL_POINTS,
        dest="real_points",
        help="thrust values of the real spacecraft stage (Isp, v_inf, GTO; default 40)",
    )
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_cmd_study)


def _cmd_study(args) -> int:
    from .._workflows.study import run_study

    summary = run_study(
        args.out,
        fmt=args.format,
        progress=not args.no_progress,
        a_points=args.a_points,
        grid_points=args.grid_points,
        boundary_eps_min=args.eps_min,
        real_points=args.real_points,
    )
    if args.json:
        _print_json(summary)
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
            f"{_label(k):<22}{_fmt(k, seed['numeric'][k]):>28}{_fmt(k, seed['battin'][k]):>28}"
            f"{_pct(seed['relative_error'][k]):>12}{_fmt(k, seed['corrected'][k]):>28}"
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
        f"  Isp 1600 s from r0 = {real['r0'] / 1e3:,.0f} km: {isp['time'] / _DAY:.2f} d, "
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
    print()
    print(
        f"Wrote {len(summary['files'])} files to {summary['out']}/ in "
        f"{summary['seconds']:.0f} s: " + ", ".join(summary["files"])
    )
    return 0


def _add_fit_parser(sub) -> None:
    p = sub.add_parser("fit", help="fit the corrected closed forms (optax)")
    p.add_argument(
        "--kappa",
        action="store_true",
        help="fit the forms for a finite exhaust velocity over (eps, kappa = v0/c) instead "
        "(the shipped escape_jax/corrections_kappa.json; defaults: eps in "
        f"[{defaults.DEFAULT_KAPPA_FIT_EPS_RANGE[0]:g}, "
        f"{defaults.DEFAULT_KAPPA_FIT_EPS_RANGE[1]:g}], --degree "
        f"{defaults.DEFAULT_KAPPA_FIT_DEGREE}, --samples {defaults.DEFAULT_KAPPA_FIT_SAMPLES}, "
        f"--holdout {defaults.DEFAULT_KAPPA_FIT_HOLDOUT})",
    )
    p.add_argument(
        "--eps-min", type=float, default=None, dest="eps_min"
    )
    p.add_argument(
        "--eps-max", type=float, default=None, dest="eps_max"
    )
    p.add_argument(
        "--kappa-min",
        type=float,
        default=defaults.DEFAULT_KAPPA_FIT_KAPPA_RANGE[0],
        dest="kappa_min",
        help="with --kappa: the smallest kappa = v0/c (default 0: constant acceleration)",
    )
    p.add_argument(
        "--kappa-max",
        type=float,
        default=defaults.DEFAULT_KAPPA_FIT_KAPPA_RANGE[1],
        dest="kappa_max",
        help="with --kappa: the largest kappa "
        f"(default {defaults.DEFAULT_KAPPA_FIT_KAPPA_RANGE[1]:g})",
    )
    p.add_argument("--degree", type=int, default=None)
    p.add_argument(
        "--ripple-degree",
        type=int,
        default=None,
        dest="ripple_degree",
    )
    p.add_argument(
        "--kappa-degree",
        type=int,
        default=defaults.DEFAULT_KAPPA_FIT_KAPPA_DEGREE,
        dest="kappa_degree",
        help="with --kappa: the degree in kappa of the smooth series and the phase",
    )
    p.add_argument(
        "--ripple-kappa-degree",
        type=int,
        default=defaults.DEFAULT_KAPPA_FIT_RIPPLE_KAPPA_DEGREE,
        dest="ripple_kappa_degree",
        help="with --kappa: the degree in kappa of the ripple amplitudes",
    )
    p.add_argument("--samples", type=int, default=None)
    p.add_argument("--holdout", type=int, default=None)
    p.add_argument("--optimizer", choices=("lbfgs", "adam"), default=defaults.DEFAULT_FIT_OPTIMIZER)
    p.add_argument(
        "--learning-rate",
        type=float,
        default=defaults.DEFAULT_FIT_LEARNING_RATE,
        dest="learning_rate",
    )
    p.add_argument("--steps", type=int, default=defaults.DEFAULT_FIT_STEPS)
    p.add_argument("--seed", type=int, default=defaults.DEFAULT_FIT_SEED)
    _add_max_steps(p)
    p.add_argument("--out", help="write the coefficients and errors as JSON here")
    p.add_argument(
        "--write-default",
        action="store_true",
        dest="write_default",
        help="write the coefficients where escape_jax.default_corrections() reads them: "
        "$ESCAPE_JAX_CORRECTIONS if set, else corrections.json in the user data folder "
        "(never the shipped escape_jax/corrections.json: refresh that with --out); with "
        "--kappa, where default_kappa_corrections() reads them: "
        "$ESCAPE_JAX_KAPPA_CORRECTIONS, else corrections_kappa.json there",
    )
    p.add_argument("--json", action="store_true")
    # --kappa has defaults of its own: the options left out are filled by _resolve_fit.
    p.set_defaults(func=_cmd_fit, resolve=_resolve_fit)


_FIT_DEFAULTS = {
    "eps_min": float(defaults.DEFAULT_FIT_RANGE[0]),
    "eps_max": float(defaults.DEFAULT_FIT_RANGE[1]),
    "degree": int(defaults.DEFAULT_FIT_DEGREE),
    "ripple_degree": int(defaults.DEFAULT_FIT_RIPPLE_DEGREE),
    "samples": int(defaults.DEFAULT_FIT_SAMPLES),
    "holdout": int(defaults.DEFAULT_FIT_HOLDOUT),
}

_KAPPA_FIT_DEFAULTS = {
    "eps_min": defaults.DEFAULT_KAPPA_FIT_EPS_RANGE[0],
    "eps_max": defaults.DEFAULT_KAPPA_FIT_EPS_RANGE[1],
    "degree": defaults.DEFAULT_KAPPA_FIT_DEGREE,
    "ripple_degree": defaults.DEFAULT_KAPPA_FIT_RIPPLE_DEGREE,
    "samples": defaults.DEFAULT_KAPPA_FIT_SAMPLES,
    "holdout": defaults.DEFAULT_KAPPA_FIT_HOLDOUT,
}


def _resolve_fit(args) -> None:
    """The options left out take the defaults of the fit asked for (`--kappa` or not)."""
    for name, value in (_KAPPA_FIT_DEFAULTS if args.kappa else _FIT_DEFAULTS).items():
        if getattr(args, name) is None:
            setattr(args, name, value)


def _cmd_fit(args) -> int:
    import optax

    from .._core.fields import document
    from .._io.files import atomic_write, check_output
    from .._workflows.fit import fit_corrections, save_user_corrections, user_corrections_path

    kappa = args.kappa
    # Before the fit (minutes): a file that cannot be written would lose it.
    if args.out:
        check_output(Path(args.out), "--out")
    if args.write_default:
        check_output(user_corrections_path(kappa), "--write-default")
    optimizer = {"lbfgs": optax.lbfgs(), "adam": optax.adam(args.learning_rate)}[args.optimizer]
    names = ["eps_min", "eps_max", "degree", "ripple_degree", "samples", "holdout"]
    names += ["optimizer", "steps", "seed"]
    if kappa:
        from .._workflows.fit_kappa import fit_kappa_corrections

        res = fit_kappa_corrections(
            (args.eps_min, args.eps_max),
            (args.kappa_min, args.kappa_max),
            degree=args.degree,
            kappa_degree=args.kappa_degree,
            ripple_degree=args.ripple_degree,
            ripple_kappa_degree=args.ripple_kappa_degree,
            samples=args.samples,
            holdout=args.holdout,
            optimizer=optimizer,
            steps=args.steps,
            seed=args.seed,
            max_steps=args.max_steps,
        )
        names[2:2] = ["kappa_min", "kappa_max"]
        names[6:6] = ["kappa_degree", "ripple_kappa_degree"]
        lo, hi = args.eps_min, args.eps_max
        edges = [
            lo,
            *(10.0**k for k in range(math.ceil(math.log10(lo)), 1) if lo < 10.0**k < hi),
            hi,
        ]
        table = res.fit.error_table(eps_edges=edges)
        extra = {
            "holdout_error_table": {
                k: [[None if math.isnan(x) else float(x) for x in row] for row in v]
                if v.ndim == 2
                else v.tolist()
                for k, v in table.items()
            },
            "seconds": {"fit": res.seconds, "solves": res.solve_seconds},
        }
        final_loss = float(res.history.min()) if res.history.size else None
    else:
        res = fit_corrections(
            (args.eps_min, args.eps_max),
            degree=args.degree,
            ripple_degree=args.ripple_degree,
            samples=args.samples,
            holdout=args.holdout,
            optimizer=optimizer,
            steps=args.steps,
            seed=args.seed,
            max_steps=args.max_steps,
        )
        extra = {
            "asymptotics": {k: {"value": v, "error": e} for k, (v, e) in res.asymptotics.items()},
        }
        final_loss = float(res.history[-1]) if res.history.size else None
    settings = {k: getattr(args, k) for k in names}
    if kappa:
        settings["overshoot"] = defaults.DEFAULT_KAPPA_FIT_OVERSHOOT
    payload = document(
        {
            "coefficients": res.corrections.to_json(),
            "holdout_error": res.holdout_error,
            "train_error": res.train_error,
            **extra,
            "settings": settings,
            "final_loss": final_loss,
        }
    )
    targets = [args.out] if args.out else []
    for path in targets:
        atomic_write(Path(path), lambda tmp: tmp.write_text(json.dumps(payload, indent=1) + "\n"))
    if args.write_default:
        targets.append(str(save_user_corrections(payload, kappa)))
    if args.json:
        _print_json(payload)
        return 0
    over = f" and kappa in [{args.kappa_min:g}, {args.kappa_max:g}]" if kappa else ""
    print(
        f"Fitted on {args.samples} log-uniform eps in [{args.eps_min:g}, {args.eps_max:g}]"
        f"{over} in {res.seconds:.0f} s ({args.optimizer}, {args.steps} steps, final loss "
        f"{payload['final_loss']:.3e})"
    )
    print("worst |relative error| on", args.holdout, "held-out", "pairs:" if kappa else "eps:")
    for q in ("radius", "time", "delta_v", "revolutions", *(("path",) if kappa else ())):
        print(f"  {q:<12}{res.holdout_error[q]:.2e}")
    if not kappa:
        print("asymptotic constants of the exact solution as eps -> 0:")
        for name, (v, e) in res.asymptotics.items():
            print(f"  {name:<28}{v:.5f} +/- {e:.5f}")
    if targets:
        print("wrote " + ", ".join(targets))
    return 0


# `design`'s DESIGN_QUANTITIES (escape_jax._workflows.design loads JAX, which the parser
# must not), in the order of the help; test_cli checks that they are the same.
_DESIGN_QUANTITIES = ("time", "delta_v", "radius", "path", "revolutions", "propellant_fraction")


def _add_design_parser(sub) -> None:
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
        choices=("a", "r0", "exhaust-velocity"),
        default="a",
        help="the input to find (default a; r0 needs --a, exhaust-velocity --a and --r0)",
    )
    p.add_argument("--a", help="thrust acceleration, m/s^2 (or mm/s^2), when not solved for")
    p.add_argument("--thrust", help="thrust, N or mN (with --mass: a = thrust/mass)")
    p.add_argument("--mass", help="initial mass, kg (with --thrust)")
    p.add_argument("--r0", help="initial orbit radius: m, km or au (7000km)")
    _add_body_options(p)
    _add_problem_options(p)
    p.add_argument(
        "--root-rtol",
        type=float,
        default=1e-12,
        dest="root_rtol",
        help="relative tolerance of the found input (default 1e-12)",
    )
    p.add_argument("--rtol", type=float, default=defaults.DEFAULT_RTOL)
    p.add_argument("--atol", type=float, default=defaults.DEFAULT_ATOL)
    _add_max_steps(p)
    p.add_argument("--json", action="store_true", help="print one JSON object, SI units")
    p.set_defaults(func=_cmd_design)


def _design_target(quantity: str, text: str) -> float:
    units = output_units(quantity)
    if quantity == "propellant_fraction":
        value = parse_quantity(text, units, "target")
        if not value < 1:
            raise ValueError(f"a propellant fraction must be below 1 (or 100%), got {text!r}")
        return value
    return parse_quantity(text, units, "target")


def _cmd_design(args) -> int:
    from .._core.fields import document, OUTPUTS, Status

    solve_for = args.solve_for.replace("-", "_")
    target = _design_target(args.quantity, args.target)
    mu, body = _mu_from_args(args)
    a = _acceleration(args)
    r0 = None if args.r0 is None else parse_quantity(args.r0, LENGTH_UNITS, "r0")
    if solve_for == "a" and a is not None:
        raise ValueError("--solve-for a finds the acceleration: leave out --a/--thrust/--mass")
    if solve_for == "r0" and r0 is not None:
        raise ValueError("--solve-for r0 finds the radius: leave out --r0")
    if solve_for != "a" and a is None:
        raise ValueError("the thrust acceleration is needed: --a, or --thrust with --mass")
    if solve_for != "r0" and r0 is None:
        raise ValueError("the initial orbit radius is needed: --r0")
    extra = _problem_args(args)
    c = extra.pop("exhaust_velocity")
    if solve_for == "exhaust_velocity" and math.isfinite(c):
        raise ValueError(
            "--solve-for exhaust-velocity finds it: leave out --exhaust-velocity/--isp"
        )
    res = _run_design(args, solve_for, target, a, r0, mu, c, extra)
    status = Status(int(res.status))
    value = _number(res.value)
    num = res.solution
    found = {"a": a, "r0": r0, "exhaust_velocity": None if math.isinf(c) else c}
    found[solve_for] = value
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
            "eps": _number(num.eps),
            "numeric": {k: _number(getattr(num, k)) for k in OUTPUTS},
            "inputs": {**found, "mu": mu, **extra},
        }
        names = ("a", "r0", "mu", "exhaust_velocity", *extra, "eps", *OUTPUTS)
        settings = {**_solve_settings_design(args), "root_rtol": args.root_rtol}
        _print_json(document(out, names=names, settings=settings))
        return 0 if status == Status.ok else 3
    if status != Status.ok:
        print(f"escape-jax design: no {solve_for} found: {status.message}", file=sys.stderr)
        return 3
    shown = {"a": f"{value:.10g} m/s^2", "r0": f"{value / 1e3:,.6f} km", "exhaust_velocity": (
        f"{value:,.6f} m/s (Isp {value / _G0:,.3f} s)")}[solve_for]  # fmt: skip
    print(f"{args.quantity} = {args.target} ({body}, mu = {mu:.10g} m^3/s^2) needs")
    print(f"  {solve_for} = {shown}    (found in {int(res.iterations)} solves)")
    if bool(res.multiple):
        print("  (the ripple gives several solutions; this is the smallest found)")
    print(f"eps = a r0^2/mu = {float(num.eps):.6e}")
    print()
    print(f"{'quantity':<22}{'numeric':>30}")
    for k in OUTPUTS:
        print(f"{_label(k):<22}{_fmt(k, getattr(num, k)):>30}")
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


def _add_bodies_parser(sub) -> None:
    p = sub.add_parser("bodies", help="gravitational parameters known by name")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_cmd_bodies)


def _cmd_bodies(args) -> int:
    from .._core.bodies import BODIES, RADII
    from .._core.fields import document

    if args.json:
        bodies = {name: {"mu": mu, "radius": RADII[name]} for name, mu in BODIES.items()}
        _print_json(
            document({"bodies": bodies}, names=("mu",))
            | {"units": {"mu": "m^3/s^2", "radius": "m"}}
        )
    else:
        print(f"{'body':<10}{'mu, m^3/s^2':>22}{'mean radius, km':>18}")
        for name, mu in BODIES.items():
            print(f"{name:<10}{mu:>22.12g}{RADII[name] / 1e3:>18,.4f}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="escape-jax",
        description="Escape from a circular orbit under constant tangential thrust: "
        "numeric solution against Battin's closed forms.",
    )
    parser.add_argument("--version", action="version", version=f"escape-jax {__version__}")
    parser.add_argument(
        "-v",
        "--verbose",
        action="store_true",
        help="also print what escape_jax logs (stages, resumed chunks, caches) to stderr",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    _add_solve_parser(sub)
    _add_sweep_parser(sub)
    _add_boundary_parser(sub)
    _add_study_parser(sub)
    _add_figures_parser(sub)
    _add_fit_parser(sub)
    _add_design_parser(sub)
    _add_bodies_parser(sub)
    return parser


_NEGATIVE = re.compile(r"^-(\d|\.\d|inf|nan)", re.IGNORECASE)


_GRID_OPTIONS = ("--a-log", "--a-lin", "--r0-log", "--r0-lin")


def _is_plain_number(token: str) -> bool:
    """A plain number, such as `-1` or `-2.5e3`, which argparse reads as a value."""
    try:
        float(token)
    except ValueError:
        return False
    return True


def _attach_negative_values(argv: list[str]) -> list[str]:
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


def main(argv: list[str] | None = None) -> int:
    import warnings

    argv = _attach_negative_values(sys.argv[1:] if argv is None else list(argv))
    args = build_parser().parse_args(argv)
    if args.verbose:
        import logging

        handler = logging.StreamHandler(sys.stderr)
        handler.setFormatter(logging.Formatter(f"escape-jax {args.command}: %(message)s"))
        logging.getLogger("escape_jax").addHandler(handler)
        logging.getLogger("escape_jax").setLevel(logging.INFO)

    default_show = warnings.showwarning

    def show(message, category, *rest, **kwargs):
        from .._workflows.sweep import SweepWarning

        if not issubclass(category, SweepWarning):
            return default_show(message, category, *rest, **kwargs)
        print(f"escape-jax {args.command}: warning: {message}", file=sys.stderr)

    try:
        with warnings.catch_warnings():
            warnings.showwarning = show
            return args.func(args)
    except (ValueError, RuntimeError) as exc:
        print(f"escape-jax {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # output piped into `head` and the like
        return 0
    except OSError as exc:  # a file or folder that cannot be read or written
        print(
            f"escape-jax {args.command}: error: {exc.strerror or exc}: {exc.filename}",
            file=sys.stderr,
        )
        return 2
    except KeyboardInterrupt as exc:
        print(f"escape-jax {args.command}: {exc or 'interrupted'}", file=sys.stderr)
        return 130

