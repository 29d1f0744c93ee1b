"""`escape-jax sweep`: many (a, r0) pairs, a grid or a CSV, into CSV and NetCDF, resumable."""

import sys
from pathlib import Path

from .._core import defaults
from .._core.fields import document
from .._io.units import ACCELERATION_UNITS, LENGTH_UNITS
from .args import (
    add_body_options,
    add_max_steps,
    add_problem_options,
    add_tolerances,
    grid,
    mu_from_args,
    problem_args,
)
from .output import number, print_json


def add_parser(sub) -> None:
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
    add_body_options(p)
    add_problem_options(p)
    p.add_argument(
        "--out",
        default="escape-sweep.csv",
        help="CSV to write (checkpoints in OUT.parts/, lock file OUT.lock)",
    )
    p.add_argument("--nc", help="NetCDF to write for grids (default: --out with .nc)")
    p.add_argument("--no-netcdf", action="store_true")
    p.add_argument("--resume", action="store_true", help="finish an interrupted sweep")
    add_tolerances(p, accuracy=True)
    p.add_argument(
        "--chunk-size",
        type=int,
        default=defaults.DEFAULT_CHUNK_SIZE,
        dest="chunk_size",
        help=f"pairs per checkpoint, a positive integer (default {defaults.DEFAULT_CHUNK_SIZE})",
    )
    add_max_steps(p)
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--json", action="store_true", help="print a JSON summary")
    g = p.add_argument_group("several processes or machines (jax.distributed)")
    g.add_argument("--coordinator", help="HOST:PORT of process 0")
    g.add_argument("--num-processes", type=int)
    g.add_argument("--process-id", type=int)
    p.set_defaults(func=run)


def run(args) -> int:
    import time

    import numpy as np

    from .._core.result import failure_counts, Status
    from .._io.files import check_regular
    from .._workflows.sweep import run_sweep, Sweep

    if args.coordinator:
        import jax

        jax.distributed.initialize(args.coordinator, args.num_processes, args.process_id)
    mu, body = mu_from_args(args)
    problem = problem_args(args)
    options = {
        "rtol": args.rtol,
        "atol": args.atol,
        "chunk_size": args.chunk_size,
        "meta": {"body": body},
        **problem,
    }
    check_regular(Path(args.out), "--out")
    out = Path(args.out).resolve()
    netcdf = None
    if not args.pairs and not args.no_netcdf:
        netcdf = args.nc or str(Path(args.out).with_suffix(".nc"))
        check_regular(Path(netcdf), "--nc" if args.nc else "--nc (the default: --out with .nc)")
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
            lo, hi, n = grid(log or lin, units, what)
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
        settings.update({k: number(v) for k, v in problem.items()})
        print_json(document(summary, settings=settings))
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
