"""Dopri8 against Vern9 on a 20 x 20 subsample of the standard sweep, by tolerance.

For each rtol = atol in `--tols` and each method (the fast engine with `solver=Dopri8()`
or `solver=Vern9()`): the total steps over the subsample (accepted and rejected, a
deterministic measure), the median time of `--repeats` warm runs, interleaved across
methods and tolerances so that both see the same machine, and the worst relative error
of radius, time and revolutions against a reference. The reference is Vern9 at
rtol = atol = 1e-15; Dopri8 at 1e-15 is reported against it (measured 1.3e-13; at 1e-16
the two differ by 5.5e-13: rounding over the 10^5 steps of the smallest eps then
outweighs truncation, so 1e-15 is the better reference and errors below about 2e-13
are not resolved).

`matched` compares at equal accuracy: for each Vern9 point, the Dopri8 time (log-log
interpolation between its measured points) at Vern9's error.

    python benchmarks/bench_order.py [--repeats 5] [--tols 1e-10,1e-12,1e-13,1e-14]

Writes benchmarks/results/bench_order.json.
"""

import argparse
import statistics

import diffrax as dfx
import jax
import numpy as np
from _common import (  # this folder is on sys.path when run as a script
    interleaved,
    machine,
    max_rel_error,
    sweep_eps,
    values_of,
    write_json,
)

import escape_jax as ej


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--tols", default="1e-10,1e-12,1e-13,1e-14")
    parser.add_argument("--grid", type=int, default=20)
    args = parser.parse_args()
    tols = [float(t) for t in args.tols.split(",")]
    eps = sweep_eps(args.grid)
    solvers = {"dopri8": dfx.Dopri8(), "vern9": ej.Vern9()}

    def solve(name, tol):
        return ej.solve(eps, 1.0, 1.0, rtol=tol, atol=tol, solver=solvers[name], engine="fast")

    ref = values_of(solve("vern9", 1e-15))
    ref_dopri8 = values_of(solve("dopri8", 1e-15))
    print(
        f"{eps.size} pairs, eps {eps.min():.3g} .. {eps.max():.3g}; references at 1e-15: "
        f"Dopri8 vs Vern9 {max_rel_error(ref_dopri8, ref):.1e}"
    )
    rows = {}
    for tol in tols:
        for name in solvers:
            r = solve(name, tol)  # compiles
            rows[(name, tol)] = {
                "method": name,
                "tol": tol,
                "steps": int(np.sum(r.num_steps)),
                "max_steps_one": int(np.max(r.num_steps)),
                "max_rel_error": max_rel_error(values_of(r), ref),
                "times": [],
            }
    times, _ = interleaved(
        {key: lambda key=key: jax.block_until_ready(solve(*key).radius) for key in rows},
        args.repeats,
    )
    for key, row in rows.items():
        row["times"] = times[key]
        row["median_s"] = statistics.median(row["times"])

    def dopri8_time_at(error):
        pts = sorted(
            (rows[("dopri8", t)]["max_rel_error"], rows[("dopri8", t)]["median_s"]) for t in tols
        )
        e, s = np.log([p[0] for p in pts]), np.log([p[1] for p in pts])
        if not e[0] <= np.log(error) <= e[-1]:
            return None
        return float(np.exp(np.interp(np.log(error), e, s)))

    print(
        f"\n{'tol':>7} {'method':>7} {'steps':>10} {'median s':>9} {'worst err':>10}"
        f" {'V9/D8 steps':>12} {'V9/D8 time':>11} {'matched D8 s':>13}"
    )
    for tol in tols:
        for name in solvers:
            row = rows[(name, tol)]
            extra = ""
            if name == "vern9":
                d = rows[("dopri8", tol)]
                row["steps_ratio"] = row["steps"] / d["steps"]
                row["time_ratio"] = row["median_s"] / d["median_s"]
                row["matched_dopri8_s"] = dopri8_time_at(row["max_rel_error"])
                matched = row["matched_dopri8_s"]
                extra = (
                    f" {row['steps_ratio']:>12.3f} {row['time_ratio']:>11.3f}"
                    f" {matched if matched is not None else float('nan'):>13.4f}"
                )
            print(
                f"{tol:>7.0e} {name:>7} {row['steps']:>10,} {row['median_s']:>9.4f}"
                f" {row['max_rel_error']:>10.1e}{extra}"
            )
    report = {
        "machine": machine("platform", "cpu_count", "jax", "devices"),
        "pairs": int(eps.size),
        "repeats": args.repeats,
        "reference": "Vern9 at rtol = atol = 1e-15",
        "dopri8_1e-15_vs_reference": max_rel_error(ref_dopri8, ref),
        "rows": list(rows.values()),
    }
    write_json("bench_order.json", report)


if __name__ == "__main__":
    main()
