"""The multi-revolution engine against direct integration and heyoka, side by side.

Three parts, in one run, one core each (escape_jax on one JAX CPU device, heyoka on one
thread):

1. **Cost curve.** One trajectory at eps = 1e-3 ... 1e-8: `escape_jax.solve` with the
   multi-revolution engine (`engine="multirev"`, what `"auto"` picks below eps = 1e-5),
   with direct integration (`engine="fast"`), and heyoka's scalar Taylor integrator
   (float64, tol 1e-15, the tightest that float64 serves) on the seed's arc-length
   system. Wall time (median of `--repeats` warm runs) and the worst relative error of
   radius, time and revolutions (and the angle's absolute error) against the long-double
   reference of `reference_ld.py` (tol 1e-20; computed here for eps >= 1e-5, read from
   `results/reference_ld.json` below). Figure: `results/multirev_cost.png`.
2. **The electric-propulsion sweep**: 50 values of `a` log-spaced over [1e-5, 1e-3]
   m/s^2 times 50 of `r0` over [6.6e6, 4.2e7] m, Earth: eps from 1.1e-6 to 4.4e-3.
   escape_jax "auto" (multirev below 1e-5) against escape_jax direct ("fast") and
   heyoka's batch mode (SIMD width lanes, sorted eps, one thread) at tolerances that
   land near the same accuracy, judged against direct integration at rtol = atol = 1e-15.
3. **The 1% delta-v boundary** of Battin's forms over eps in [1e-8, 1/sqrt(20)]:
   `escape_jax.applicability("delta_v", 0.01, ...)` in a fresh process (compilation
   included, persistent cache warm) and warm in this one.

    python benchmarks/bench_multirev.py [--repeats 5] [--skip heyoka,direct_1e-8]

Writes benchmarks/results/bench_multirev.json and results/multirev_cost.png.
"""

import argparse
import json
import os
import statistics

import numpy as np
from _common import (  # this folder is on sys.path when run as a script
    boundary,
    errors_with_worst,
    heyoka_batch_timed,
    heyoka_scalar,
    ld_reference,
    machine,
    max_rel_error,
    median_time,
    QUANTITIES,
    RESULTS,
    sweep_eps,
    values_of,
    write_json,
)


COST_EPS = [1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8]


def cost_curve(repeats: int, skip: set) -> list[dict]:
    import escape_jax as ej

    rows = []
    for eps in COST_EPS:
        ref = ld_reference(eps)
        row = {"eps": eps}
        for engine in ("multirev", "fast"):
            if f"direct_{eps:g}" in skip and engine == "fast":
                continue
            n = repeats if (engine == "multirev" or eps >= 1e-6) else 1

            def solve(engine=engine):
                return ej.solve(eps, 1.0, 1.0, engine=engine, max_steps=2**27)

            seconds = median_time(lambda: solve().radius.block_until_ready(), n)
            r = solve()
            values = {q: float(getattr(r, q)) for q in (*QUANTITIES, "flight_path_angle")}
            row[engine] = {
                "seconds": seconds,
                "steps": int(r.num_steps),
                "error": errors_with_worst(values, ref),
            }
        if "heyoka" not in skip:
            values, seconds = heyoka_scalar(eps, 1e-15)
            row["heyoka"] = {"seconds": seconds, "error": errors_with_worst(values, ref)}
        rows.append(row)
        print(json.dumps(row), flush=True)
    return rows


def figure(rows: list[dict]) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.2), constrained_layout=True)
    labels = {
        "multirev": "escape_jax multi-revolution",
        "fast": "escape_jax direct",
        "heyoka": "heyoka (Taylor, tol 1e-15)",
    }
    for key, label in labels.items():
        pts = [(r["eps"], r[key]["seconds"]) for r in rows if key in r]
        if pts:
            x, y = zip(*pts)
            ax.loglog(x, y, "o-", label=label)
    ax.invert_xaxis()
    ax.set_xlabel(r"$\varepsilon = a r_0^2/\mu$ (revolutions $\approx 1/(8\pi\varepsilon)$)")
    ax.set_ylabel("seconds per trajectory (one core)")
    ax.set_title("Cost of one escape spiral")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    path = os.path.join(RESULTS, "multirev_cost.png")
    fig.savefig(path, dpi=120)
    return path


def sweep(repeats: int, skip: set) -> dict:
    import escape_jax as ej

    eps = sweep_eps(50, decades=(-5, -3))  # the electric-propulsion sweep
    ref = values_of(ej.solve(eps, 1.0, 1.0, engine="fast", rtol=1e-15, atol=1e-15))

    out = {"pairs": eps.size, "eps_range": [float(eps.min()), float(eps.max())]}
    for name, kwargs in (("auto", {}), ("direct", {"engine": "fast"})):

        def run(kwargs=kwargs):
            return values_of(ej.solve(eps, 1.0, 1.0, **kwargs))

        seconds = median_time(run, max(1, repeats // 2))
        out[name] = {"seconds": seconds, "worst_error": max_rel_error(run(), ref)}
        print(name, out[name], flush=True)
    if "heyoka" not in skip:
        for tol in (1e-14, 1e-15):
            values, _, warm, extra, _ = heyoka_batch_timed(eps, tol, max(1, repeats // 2))
            out[f"heyoka_tol{tol:g}"] = {
                "seconds": statistics.median(warm),
                "worst_error": max_rel_error(values, ref),
                **extra,
            }
            print(f"heyoka tol {tol:g}", out[f"heyoka_tol{tol:g}"], flush=True)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--skip", default="", help="comma-separated: heyoka, direct_1e-08")
    args = parser.parse_args()
    skip = set(filter(None, args.skip.split(",")))
    os.makedirs(RESULTS, exist_ok=True)
    report = {"machine": machine("platform", "cpu_count")}
    report["cost_curve"] = rows = cost_curve(args.repeats, skip)
    report["figure"] = figure(rows)
    report["ep_sweep"] = sweep(args.repeats, skip)
    report["boundary_delta_v_1pct"] = boundary()

    by_eps = {r["eps"]: r for r in rows}
    print("\n== cost curve (one trajectory; worst error vs the long-double reference)")
    print(f"{'eps':>8} {'multirev':>10} {'direct':>10} {'heyoka':>10} {'mr err':>9} {'dir err':>9}")
    for r in rows:
        cell = [r.get(k, {}).get("seconds", float("nan")) for k in ("multirev", "fast", "heyoka")]
        err = [r.get(k, {}).get("error", {}).get("worst", np.nan) for k in ("multirev", "fast")]
        print(f"{r['eps']:8.0e} {cell[0]:9.4f}s {cell[1]:9.4f}s {cell[2]:9.4f}s "
              f"{err[0]:9.1e} {err[1]:9.1e}")  # fmt: skip
    ratio = by_eps[1e-8]["multirev"]["seconds"] / by_eps[1e-5]["fast"]["seconds"]
    report["ratios"] = {"multirev_1e-8_over_direct_1e-5": ratio}
    print(f"multirev at eps 1e-8 / direct at 1e-5: {ratio:.2f}x (target <= 5x)")
    if "fast" in by_eps[1e-8]:
        r = by_eps[1e-8]["fast"]["seconds"] / by_eps[1e-8]["multirev"]["seconds"]
        report["ratios"]["direct_over_multirev_1e-8"] = r
        print(f"direct / multirev at eps 1e-8: {r:.0f}x")
    sw = report["ep_sweep"]
    r = sw["direct"]["seconds"] / sw["auto"]["seconds"]
    report["ratios"]["ep_sweep_direct_over_auto"] = r
    print(f"\n== EP sweep: auto {sw['auto']['seconds']:.2f}s (err {sw['auto']['worst_error']:.1e}),"
          f" direct {sw['direct']['seconds']:.2f}s (err {sw['direct']['worst_error']:.1e}):"
          f" {r:.1f}x (target >= 10x)")  # fmt: skip
    for key in [k for k in sw if k.startswith("heyoka")]:
        r = sw[key]["seconds"] / sw["auto"]["seconds"]
        report["ratios"][f"ep_sweep_{key}_over_auto"] = r
        print(f"   {key} {sw[key]['seconds']:.2f}s (err {sw[key]['worst_error']:.1e}): "
              f"heyoka/auto {r:.2f}x")  # fmt: skip
    b = report["boundary_delta_v_1pct"]
    print(f"\n== 1% delta-v boundary {b['intervals']}: fresh process {b['fresh_process_s']:.1f}s,"
          f" warm {b['warm_s']:.1f}s (target <= 10 s)")  # fmt: skip
    write_json("bench_multirev.json", report)


if __name__ == "__main__":
    main()
