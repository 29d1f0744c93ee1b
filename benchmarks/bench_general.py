"""The generalised problem's cost: a finite-Isp sweep against the constant-acceleration one,
and the fast general engine against `diffrax.diffeqsolve`.

The standard sweep's grid (`a` log-spaced over [1e-4, 1e-1] m/s^2, `r0` log-spaced over
[6.6e6, 4.2e7] m, Earth), every `100 // --grid`-th value of each (`--grid 20`: 400
pairs, eps 1.1e-5 .. 0.44; `--grid 100`: the whole 10^4-pair sweep), solved in one
process on one device:

- `constant`: `escape_jax.solve(a, r0)`, the seed's case (arc-length system, fast
  engine, rtol = atol = 1e-13);
- `isp`: the same with `exhaust_velocity = Isp g0` (`--isp`, default 3000 s): the
  generalised Energy system through the fast general engine at its default tolerances;
- `isp_diffrax`: the same through `diffrax.diffeqsolve` (`engine="diffrax"`, rtol =
  atol = 1e-13), the integrator of record;
- `constant_1e-9`, `isp_1e-9`: both with `accuracy=1e-9` (each trajectory's own
  tolerance from its revolutions), a comparison at matched accuracy;
- with `--derivatives`: `jax.jvp` of every delta_v with respect to `a`, for `constant`
  and `isp`.

Times are medians of `--repeats` warm runs, interleaved round by round so that every case
sees the same machine (a shared one drifts), wall clock and process CPU time both; the
first (compiling) call is reported apart; each ratio also as the median of its ratios
within a round. Also reported: the total integrator steps and
the largest relative difference between the fast and diffrax general engines over the
sweep.

    python benchmarks/bench_general.py [--grid 20] [--repeats 5] [--isp 3000]
        [--skip isp_diffrax,...] [--derivatives]

Writes benchmarks/results/bench_general_<grid>.json.

With `--lane-step`, instead: the cost of a step of one 128-lane bucket (eps 1e-3 to
1.1e-3, kappa = 0.2, about Isp 3000 s at r0 = 1.2e7 m, circular starts) in process time
per step and lane (the bucket's time over its largest step count and its lanes): the
seed's arc-length system (`_engines.fast.fast_solve`) against the Energy system
(`_engines.fast.fast_general`), each compiled as escape_jax compiles its own bucket
solves (`_core.config.fused_compilation`, the tuple state layout) and as inside a user's
`jax.jit` (the stacked layout); the minimum and the median of `--repeats` interleaved runs (on a
shared machine whose load comes and goes, the minimum can catch a quiet moment that the
other systems did not get: the median is the steadier comparison). Writes
benchmarks/results/bench_general_lane_step.json.
"""

import argparse
import os
import statistics
import time

import jax
import numpy as np
from _common import (  # this folder is on sys.path when run as a script
    GENERAL_QUANTITIES,
    interleaved,
    machine,
    MU,
    sweep_axes,
    write_json,
)

import escape_jax as ej


G0 = 9.80665


def grid(points: int) -> tuple[np.ndarray, np.ndarray]:
    """Every `100 // points`-th value of each axis of the standard sweep."""
    step = 100 // points
    a, r0 = sweep_axes()
    a, r0 = np.broadcast_arrays(a[::step], r0[:, ::step])
    return a.ravel(), r0.ravel()


def cases(a, r0, c, derivatives):
    def solve(**kw):
        def f():
            r = ej.solve(a, r0, MU, **kw)
            jax.block_until_ready(r)
            return r

        return f

    def jvp(**kw):
        def f():
            def dv(x):
                return ej.solve(x, r0, MU, **kw).delta_v

            return jax.block_until_ready(jax.jvp(dv, (a,), (np.ones_like(a),))[1])

        return f

    out = {
        "constant": solve(),
        "isp": solve(exhaust_velocity=c),
        "isp_diffrax": solve(exhaust_velocity=c, engine="diffrax"),
        "constant_1e-9": solve(accuracy=1e-9),
        "isp_1e-9": solve(exhaust_velocity=c, accuracy=1e-9),
    }
    if derivatives:
        out["constant_jvp"] = jvp()
        out["isp_jvp"] = jvp(exhaust_velocity=c)
    return out


def lane_step(repeats: int) -> None:
    """Nanoseconds per step and lane of one 128-lane bucket, seed and Energy systems."""
    import jax.numpy as jnp

    from escape_jax._core.config import fused_compilation
    from escape_jax._core.problem import PARAMETERS, Problem
    from escape_jax._engines.fast import fast_general, fast_solve

    lanes, tol, max_steps = 128, 1e-13, 10**6
    rng = np.random.default_rng(0)
    eps = jnp.asarray(1e-3 * (1.0 + 0.1 * rng.random(lanes)))
    zero = jnp.zeros(lanes)
    rows = jnp.stack([eps, zero + 0.2, zero, zero, zero], axis=1)
    systems = {
        "seed (arc length, 4 states)": (lambda e: fast_solve(e, tol, tol, max_steps), eps, 7),
        "Energy (5 states)": (
            lambda p: fast_general(Problem.from_rows(p, PARAMETERS), tol, tol, max_steps),
            rows,
            7,
        ),
    }
    compiled = {}
    for layout in ("fused", "stacked"):
        for name, (f, x, col) in systems.items():
            g = jax.jit(lambda x, f=f: f(x))  # a function object of its own per layout
            if layout == "fused":
                with fused_compilation():
                    c = g.lower(x).compile()
            else:
                c = g.lower(x).compile()
            steps = int(np.max(np.asarray(c(x))[:, col]))
            compiled[(layout, name)] = (c, x, steps)
    _, times = interleaved(
        {k: lambda c=c, x=x: jax.block_until_ready(c(x)) for k, (c, x, _) in compiled.items()},
        repeats,
    )
    print(f"one bucket of {lanes} lanes, eps 1e-3 .. 1.1e-3, rtol = atol = {tol:g}")
    print(f"{'layout':<9}{'system':<30}{'steps':>7}{'ns/step/lane: min':>19}{'median':>8}")
    report = {}
    for (layout, name), (_, _, steps) in compiled.items():
        best, median = (
            f(times[(layout, name)]) / (steps * lanes) * 1e9 for f in (min, statistics.median)
        )
        report.setdefault(layout, {})[name] = {"steps": steps, "min_ns": best, "median_ns": median}
        print(f"{layout:<9}{name:<30}{steps:>7}{best:>19.1f}{median:>8.1f}")
    for layout, r in report.items():
        seed, energy = r.values()
        print(
            f"{layout}: Energy / seed per lane-step {energy['min_ns'] / seed['min_ns']:.2f}x "
            f"(min), {energy['median_ns'] / seed['median_ns']:.2f}x (median)"
        )
    write_json(
        "bench_general_lane_step.json",
        {
            "lanes": lanes,
            "repeats": repeats,
            "times_s": {f"{k[0]}: {k[1]}": v for k, v in times.items()},
            "report": report,
        },
    )


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--grid", type=int, default=20, help="points per axis (divides 100)")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--isp", type=float, default=3000.0, help="s")
    parser.add_argument("--skip", default="", help="comma-separated cases to skip")
    parser.add_argument("--derivatives", action="store_true")
    parser.add_argument("--lane-step", action="store_true", help="the cost of a step instead")
    args = parser.parse_args()
    if args.lane_step:
        lane_step(args.repeats)
        return
    a, r0 = grid(args.grid)
    c = args.isp * G0
    eps = a * r0**2 / MU
    todo = cases(a, r0, c, args.derivatives)
    for name in filter(None, args.skip.split(",")):
        todo.pop(name)
    print(
        f"{a.size} pairs (grid {args.grid} x {args.grid}), eps {eps.min():.3g} .. "
        f"{eps.max():.3g}; Isp {args.isp:g} s (kappa = v0/c "
        f"{np.sqrt(MU / r0).min() / c:.3f} .. {np.sqrt(MU / r0).max() / c:.3f}); "
        f"{os.cpu_count()} cores; jax {jax.__version__}"
    )

    first, results = {}, {}
    for name, f in todo.items():
        t0 = time.perf_counter()
        results[name] = f()
        first[name] = time.perf_counter() - t0
    wall, cpu = interleaved(todo, args.repeats)

    report = {}
    for name in todo:
        r = results[name]
        steps = int(np.sum(r.num_steps)) if isinstance(r, ej.EscapeResult) else None
        report[name] = {
            "first_s": first[name],
            "median_wall_s": statistics.median(wall[name]),
            "median_cpu_s": statistics.median(cpu[name]),
            "wall_s": wall[name],
            "cpu_s": cpu[name],
            "steps": steps,
        }
        if isinstance(r, ej.EscapeResult):
            report[name]["all_ok"] = bool(np.all(np.asarray(r.status) == 0))
    print(f"\n{'case':<16}{'wall s':>10}{'cpu s':>10}{'first s':>10}{'steps':>12}")
    for name, info in report.items():
        steps = "" if info["steps"] is None else f"{info['steps']:,}"
        print(
            f"{name:<16}{info['median_wall_s']:>10.3f}{info['median_cpu_s']:>10.3f}"
            f"{info['first_s']:>10.2f}{steps:>12}"
        )

    ratios = {}
    for label, num, den in (
        ("isp / constant (defaults)", "isp", "constant"),
        ("isp / constant (accuracy 1e-9)", "isp_1e-9", "constant_1e-9"),
        ("isp_diffrax / isp (diffrax vs fast general)", "isp_diffrax", "isp"),
        ("isp_jvp / constant_jvp", "isp_jvp", "constant_jvp"),
        ("isp_jvp / isp (derivative vs solve)", "isp_jvp", "isp"),
    ):
        if num in report and den in report:
            # Also the median of the ratios within a round: the two cases ran back to
            # back there, so a machine that drifts between rounds moves it less.
            ratios[label] = {
                "wall": report[num]["median_wall_s"] / report[den]["median_wall_s"],
                "cpu": report[num]["median_cpu_s"] / report[den]["median_cpu_s"],
                "wall_per_round": statistics.median(
                    x / y for x, y in zip(wall[num], wall[den], strict=True)
                ),
            }
    print()
    for label, r in ratios.items():
        print(
            f"{label:<46} {r['wall']:6.2f}x wall, {r['cpu']:6.2f}x cpu, "
            f"{r['wall_per_round']:6.2f}x per round"
        )
    if "isp / constant (defaults)" in ratios:
        print("target: isp / constant at most 1.3x")

    agreement = None
    if "isp" in results and "isp_diffrax" in results:
        fast, ref = results["isp"], results["isp_diffrax"]
        agreement = {}
        for q in GENERAL_QUANTITIES:
            x, y = np.asarray(getattr(fast, q)), np.asarray(getattr(ref, q))
            agreement[q] = float(np.max(np.abs(x - y) / np.abs(y)))
        agreement["flight_path_angle_rad"] = float(
            np.max(np.abs(np.asarray(fast.flight_path_angle) - np.asarray(ref.flight_path_angle)))
        )
        print(
            "fast vs diffrax general engine, max relative difference: "
            + ", ".join(f"{q} {v:.1e}" for q, v in agreement.items())
        )

    out = {
        "machine": machine("platform", "processor", "cpu_count", "python", "jax", "devices"),
        "grid": args.grid,
        "pairs": int(a.size),
        "isp_s": args.isp,
        "repeats": args.repeats,
        "cases": report,
        "ratios": ratios,
        "fast_vs_diffrax_general": agreement,
    }
    write_json(f"bench_general_{args.grid}.json", out)


if __name__ == "__main__":
    main()
