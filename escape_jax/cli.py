"""The `escape-jax` command."""

import argparse
import json
import math
import re
import sys
from pathlib import Path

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
    name = "earth" if args.body is None else args.body
    return body_mu(name), name.strip().capitalize()


def _cmd_solve(args) -> int:
    from ._battin import battin, EPS_BATTIN_MAX
    from ._fit import corrected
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
    cor = corrected(a, r0, mu)
    rel_cor = relative_error(num, cor)
    eps = float(num.eps)
    battin_valid = eps < EPS_BATTIN_MAX
    if args.json:
        out = {
            "eps": eps,
            "numeric": {k: _number(getattr(num, k)) for k in FIELDS},
            "battin": {k: _number(getattr(bat, k)) for k in FIELDS},
            "relative_error": {k: _number(rel[k]) for k in QUANTITIES},
            "corrected": {k: _number(getattr(cor, k)) for k in FIELDS},
            "corrected_relative_error": {k: _number(rel_cor[k]) for k in QUANTITIES},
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
    print(
        f"{'quantity':<19}{'numeric':>30}{'Battin':>30}{'rel. error':>12}"
        f"{'corrected':>30}{'rel. error':>12}"
    )
    for k in FIELDS:
        err = rel[k] if k in rel else float("nan")
        err_c = rel_cor[k] if k in rel_cor else float("nan")
        print(
            f"{_LABELS[k]:<19}{_fmt(k, getattr(num, k)):>30}{_fmt(k, getattr(bat, k)):>30}"
            f"{_pct(err):>12}{_fmt(k, getattr(cor, k)):>30}{_pct(err_c):>12}"
        )
    print()
    print(
        "relative error = (numeric - approximation) / numeric; corrected = the fitted "
        "closed forms (escape_jax.corrected, valid for eps in [1e-6, 0.1])"
    )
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


def _read_pairs(path: str):
    import csv

    a, r0 = [], []
    if not Path(path).is_file():
        raise ValueError(f"--pairs {path}: no such file")
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        if not reader.fieldnames or not {"a", "r0"} <= set(reader.fieldnames):
            raise ValueError(f"--pairs {path}: needs a header with columns 'a' and 'r0'")
        for line, row in enumerate(reader, start=2):
            where = f"--pairs {path} line {line}"
            a.append(parse_quantity(row["a"], ACCELERATION_UNITS, "a", where))
            r0.append(parse_quantity(row["r0"], LENGTH_UNITS, "r0", where))
    if not a:
        raise ValueError(f"--pairs {path}: no pairs")
    return np.array(a), np.array(r0)


def _cmd_sweep(args) -> int:
    import time

    from ._sweep import run_sweep, Sweep

    if args.coordinator:
        import jax

        jax.distributed.initialize(args.coordinator, args.num_processes, args.process_id)
    mu, body = _mu_from_args(args)
    options = {
        "rtol": args.rtol,
        "atol": args.atol,
        "chunk_size": args.chunk_size,
        "meta": {"body": body},
    }
    if args.pairs:
        if args.a_log or args.a_lin or args.r0_log or args.r0_lin:
            raise ValueError("give either --pairs or grids for a and r0, not both")
        if Path(args.pairs).resolve() == Path(args.out).resolve():
            raise ValueError(f"--out {args.out} is the --pairs input; give another file")
        a, r0 = _read_pairs(args.pairs)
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
    netcdf = None
    if sweep.grid is not None and not args.no_netcdf:
        netcdf = args.nc or str(Path(args.out).with_suffix(".nc"))
    t0 = time.perf_counter()
    import jax

    writer = jax.process_index() == 0
    table = run_sweep(
        sweep,
        args.out if writer else args.out + f".p{jax.process_index()}",
        resume=args.resume,
        netcdf=netcdf if writer else None,
        progress=not args.no_progress and not args.json,
        solve_kwargs={"max_steps": args.max_steps},
    )
    status = table["status"]
    summary = {
        "pairs": int(status.size),
        "ok": int(np.sum(status == 0)),
        "failed": int(np.sum(status != 0)),
        "csv": str(args.out),
        "netcdf": netcdf,
        "seconds": time.perf_counter() - t0,
    }
    if args.json:
        json.dump(summary, sys.stdout)
        sys.stdout.write("\n")
    else:
        print(
            f"{summary['ok']:,} of {summary['pairs']:,} pairs solved in "
            f"{summary['seconds']:.1f} s; wrote {args.out}" + (f" and {netcdf}" if netcdf else "")
        )
        if summary["failed"]:
            print(f"{summary['failed']:,} pairs have no result: see the status column")
    return 0


def _cmd_boundary(args) -> int:
    from ._battin import EPS_BATTIN_MAX
    from ._boundary import applicability

    eps_range = (args.eps_min, args.eps_max if args.eps_max is not None else EPS_BATTIN_MAX)
    mu, body = _mu_from_args(args)  # read before the search, so bad input fails at once
    r0 = parse_quantity(args.r0, LENGTH_UNITS, "r0") if args.r0 else None
    result = applicability(
        args.quantity,
        args.tol,
        eps_range,
        rtol=args.rtol,
        atol=args.rtol,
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
        json.dump(out, sys.stdout)
        sys.stdout.write("\n")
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


def _cmd_figures(args) -> int:
    from ._study import run_study

    summary = run_study(args.out, fmt=args.format, tables=False, progress=not args.no_progress)
    figures = [f for f in summary["files"] if f.endswith(f".{args.format}")]
    print(f"Wrote {len(figures)} figures to {summary['out']}/: " + ", ".join(figures))
    return 0


def _cmd_study(args) -> int:
    from ._study import run_study

    summary = run_study(
        args.out,
        fmt=args.format,
        progress=not args.no_progress,
        a_points=args.a_points,
        grid_points=args.grid_points,
        boundary_eps_min=args.eps_min,
    )
    if args.json:
        json.dump(summary, sys.stdout)
        sys.stdout.write("\n")
        return 0
    seed = summary["seed_case"]
    print()
    print(
        f"The seed's case: a = {seed['a']} m/s^2 from r0 = {seed['r0'] / 1e3:,.0f} km (Earth),"
        f" eps = {seed['eps']:.4e}"
    )
    print(f"{'':<14}{'numeric':>28}{'Battin':>28}{'rel. error':>12}{'corrected':>28}")
    for k in ("path", "radius", "time", "delta_v", "revolutions"):
        print(
            f"{_LABELS[k]:<14}{_fmt(k, seed['numeric'][k]):>28}{_fmt(k, seed['battin'][k]):>28}"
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
    print()
    print(
        f"Wrote {len(summary['files'])} files to {summary['out']}/ in "
        f"{summary['seconds']:.0f} s: " + ", ".join(summary["files"])
    )
    return 0


def _cmd_fit(args) -> int:
    import optax

    from ._fit import fit_corrections

    optimizer = {"lbfgs": optax.lbfgs(), "adam": optax.adam(args.learning_rate)}[args.optimizer]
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
    payload = {
        "coefficients": res.corrections.to_json(),
        "holdout_error": res.holdout_error,
        "train_error": res.train_error,
        "asymptotics": {k: {"value": v, "error": e} for k, (v, e) in res.asymptotics.items()},
        "settings": {
            k: getattr(args, k)
            for k in (
                "eps_min",
                "eps_max",
                "degree",
                "ripple_degree",
                "samples",
                "holdout",
                "optimizer",
                "steps",
                "seed",
            )
        },
        "final_loss": float(res.history[-1]) if res.history.size else None,
    }
    targets = [args.out] if args.out else []
    if args.write_default:
        targets.append(str(Path(__file__).parent / "corrections.json"))
    for path in targets:
        Path(path).write_text(json.dumps(payload, indent=1) + "\n")
    if args.json:
        json.dump(payload, sys.stdout)
        sys.stdout.write("\n")
        return 0
    print(
        f"Fitted on {args.samples} log-uniform eps in [{args.eps_min:g}, {args.eps_max:g}] "
        f"in {res.seconds:.0f} s ({args.optimizer}, {args.steps} steps, final loss "
        f"{payload['final_loss']:.3e})"
    )
    print("worst |relative error| on", args.holdout, "held-out eps:")
    for q in ("radius", "time", "delta_v", "revolutions"):
        print(f"  {q:<12}{res.holdout_error[q]:.2e}")
    print("asymptotic constants of the exact solution as eps -> 0:")
    for name, (v, e) in res.asymptotics.items():
        print(f"  {name:<28}{v:.5f} +/- {e:.5f}")
    if targets:
        print("wrote " + ", ".join(targets))
    return 0


def _cmd_bodies(args) -> int:
    from ._bodies import BODIES, RADII

    if args.json:
        json.dump(BODIES, sys.stdout)
        sys.stdout.write("\n")
    else:
        print(f"{'body':<10}{'mu, m^3/s^2':>22}{'mean radius, km':>18}")
        for name, mu in BODIES.items():
            print(f"{name:<10}{mu:>22.12g}{RADII[name] / 1e3:>18,.4f}")
    return 0


def _add_max_steps(p: argparse.ArgumentParser) -> None:
    # The default is escape_jax.DEFAULT_MAX_STEPS, written out so that the parser does not
    # import JAX (tests check the two agree).
    p.add_argument(
        "--max-steps",
        type=int,
        default=2**24,
        dest="max_steps",
        help="integrator step budget per trajectory (default 2^24; small eps need more)",
    )


class _Parser(argparse.ArgumentParser):
    """argparse with its errors on one line (the usage is one `--help` away)."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="escape-jax",
        description="Escape from a circular orbit under constant tangential thrust: "
        "numeric solution against Battin's closed forms.",
    )
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("solve", help="one (a, r0) case: numeric, Battin, relative error")
    p.add_argument("--a", required=True, help="thrust acceleration, m/s^2 (or mm/s^2)")
    p.add_argument("--r0", required=True, help="initial orbit radius: m, km or au (7000km)")
    _add_body_options(p)
    p.add_argument("--formulation", choices=("arc-length", "cartesian"), default="arc-length")
    p.add_argument("--rtol", type=float, default=1e-13)
    p.add_argument("--atol", type=float, default=1e-13)
    _add_max_steps(p)
    p.add_argument("--json", action="store_true", help="print one JSON object, SI units")
    p.set_defaults(func=_cmd_solve)

    p = sub.add_parser("sweep", help="many (a, r0) pairs: CSV and NetCDF, resumable")
    g = p.add_argument_group("pairs: a grid for a and r0, or a CSV")
    g.add_argument("--a-log", nargs=3, metavar=("LO", "HI", "N"), help="log-spaced a grid")
    g.add_argument("--a-lin", nargs=3, metavar=("LO", "HI", "N"), help="linear a grid")
    g.add_argument("--r0-log", nargs=3, metavar=("LO", "HI", "N"), help="log-spaced r0 grid")
    g.add_argument("--r0-lin", nargs=3, metavar=("LO", "HI", "N"), help="linear r0 grid")
    g.add_argument("--pairs", help="CSV with columns a, r0 (units as in `solve`)")
    _add_body_options(p)
    p.add_argument("--out", default="escape-sweep.csv", help="CSV to write")
    p.add_argument("--nc", help="NetCDF to write for grids (default: --out with .nc)")
    p.add_argument("--no-netcdf", action="store_true")
    p.add_argument("--resume", action="store_true", help="finish an interrupted sweep")
    p.add_argument("--rtol", type=float, default=1e-13)
    p.add_argument("--atol", type=float, default=1e-13)
    p.add_argument(
        "--chunk-size",
        type=int,
        default=2048,
        dest="chunk_size",
        help="pairs per checkpoint",
    )
    _add_max_steps(p)
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--json", action="store_true", help="print a JSON summary")
    g = p.add_argument_group("several processes or machines (jax.distributed)")
    g.add_argument("--coordinator", help="HOST:PORT of process 0")
    g.add_argument("--num-processes", type=int)
    g.add_argument("--process-id", type=int)
    p.set_defaults(func=_cmd_sweep)

    p = sub.add_parser("boundary", help="where Battin's forms are within a tolerance")
    p.add_argument(
        "--quantity",
        required=True,
        choices=("path", "radius", "time", "delta_v", "revolutions", "all"),
    )
    p.add_argument("--tol", required=True, type=float, help="e.g. 0.01 for 1%%")
    p.add_argument("--eps-min", type=float, default=1e-7, dest="eps_min")
    p.add_argument("--eps-max", type=float, default=None, dest="eps_max", help="default 1/sqrt(20)")
    p.add_argument("--r0", help="also give the boundary as thrust a for this orbit radius")
    _add_body_options(p)
    p.add_argument("--rtol", type=float, default=1e-13)
    _add_max_steps(p)
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_cmd_boundary)

    p = sub.add_parser("study", help="the seed's study end to end: tables, boundaries, figures")
    p.add_argument("--out", default="escape-study", help="folder to write (default ./escape-study)")
    p.add_argument("--format", default="png", choices=("png", "svg", "pdf"))
    p.add_argument("--a-points", type=int, default=120, dest="a_points")
    p.add_argument("--grid-points", type=int, default=40, dest="grid_points")
    p.add_argument(
        "--eps-min",
        type=float,
        default=1e-7,
        dest="eps_min",
        help="lower end of the boundary search",
    )
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_cmd_study)

    p = sub.add_parser("figures", help="every figure of the study, into a folder")
    p.add_argument("--out", default="escape-figures", help="folder to write")
    p.add_argument("--format", default="png", choices=("png", "svg", "pdf"))
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=_cmd_figures)

    p = sub.add_parser("fit", help="fit the corrected closed forms (optax)")
    p.add_argument("--eps-min", type=float, default=1e-6, dest="eps_min")
    p.add_argument("--eps-max", type=float, default=0.1, dest="eps_max")
    p.add_argument("--degree", type=int, default=6)
    p.add_argument("--ripple-degree", type=int, default=8, dest="ripple_degree")
    p.add_argument("--samples", type=int, default=600)
    p.add_argument("--holdout", type=int, default=300)
    p.add_argument("--optimizer", choices=("lbfgs", "adam"), default="lbfgs")
    p.add_argument("--learning-rate", type=float, default=1e-4, dest="learning_rate")
    p.add_argument("--steps", type=int, default=200)
    p.add_argument("--seed", type=int, default=0)
    _add_max_steps(p)
    p.add_argument("--out", help="write the coefficients and errors as JSON here")
    p.add_argument(
        "--write-default",
        action="store_true",
        dest="write_default",
        help="replace the shipped coefficients (escape_jax/corrections.json)",
    )
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_cmd_fit)

    p = sub.add_parser("bodies", help="gravitational parameters known by name")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_cmd_bodies)
    return parser


def _enable_compilation_cache() -> None:
    """Reuse compiled solvers across invocations: the library's own setting (`_config`).

    `import escape_jax` has already enabled it; the call is kept so that the CLI states
    its intent, and is a no-op when the cache is on, the user's, or opted out of.
    """
    from ._config import enable_compilation_cache

    enable_compilation_cache()


_NEGATIVE = re.compile(r"^-(\d|\.\d|inf|nan)", re.IGNORECASE)


def _attach_negative_values(argv: list[str]) -> list[str]:
    """`--r0 -7000km` -> `--r0=-7000km`, so that argparse reads a value, not an option.

    argparse takes a token that starts with `-` for an option unless it is a plain
    negative number; a negative number with a unit would otherwise meet "expected one
    argument" instead of the check that names the value.
    """
    out: list[str] = []
    for token in argv:
        previous = out[-1] if out else ""
        if _NEGATIVE.match(token) and previous.startswith("--") and "=" not in previous:
            out[-1] = f"{previous}={token}"
        else:
            out.append(token)
    return out


def main(argv: list[str] | None = None) -> int:
    import warnings

    argv = _attach_negative_values(sys.argv[1:] if argv is None else list(argv))
    args = build_parser().parse_args(argv)
    _enable_compilation_cache()

    default_show = warnings.showwarning

    def show(message, category, *rest, **kwargs):
        from ._sweep import SweepWarning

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


if __name__ == "__main__":
    sys.exit(main())
