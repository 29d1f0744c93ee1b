"""Cost of the applicability boundaries (5% delta-v in under a minute; the 1% delta-v
boundary near eps = 5e-8, about a million revolutions, in at most 10 s with the
multi-revolution engine, and by direct integration for comparison). Each case runs in a
fresh process so that its time includes compilation and its peak memory is its own.

    python benchmarks/bench_boundary.py

Writes benchmarks/results/bench_boundary.json.
"""

import json
import sys
import time

from _common import machine, peak_rss_bytes, run_json, write_json  # this folder is on sys.path


CASES = {
    "delta_v 5%, default range [1e-8, 1/sqrt(20)]": ("delta_v", 0.05, None, {}),
    "delta_v 1%, default range [1e-8, 1/sqrt(20)]": ("delta_v", 0.01, None, {}),
    "delta_v 1%, range [2e-8, 1e-7], direct integration": (
        "delta_v",
        0.01,
        (2e-8, 1e-7),
        {"max_steps": 2**26, "engine": "fast"},
    ),
}


def worker(name):
    import escape_jax as ej

    quantity, tol, eps_range, kwargs = CASES[name]
    t0 = time.perf_counter()
    args = (quantity, tol) if eps_range is None else (quantity, tol, eps_range)
    res = ej.applicability(*args, **kwargs)
    seconds = time.perf_counter() - t0
    print(
        json.dumps(
            {
                "seconds": seconds,
                "peak_rss_bytes": peak_rss_bytes(),
                "intervals": res.intervals,
                "crossings": [
                    {"eps": c.eps, "iterations": c.iterations, "newton_steps": c.newton_steps}
                    for c in res.crossings
                ],
                "grid_points": res.grid_points,
            }
        )
    )


def main():
    if len(sys.argv) > 2 and sys.argv[1] == "--worker":
        return worker(sys.argv[2])
    report = {"machine": machine("platform", "cpu_count")}
    for name in CASES:
        report[name] = out = run_json([sys.executable, __file__, "--worker", name])
        print(
            f"{name}: {out['seconds']:.1f} s, peak {out['peak_rss_bytes'] / 2**20:.0f} MiB, "
            f"intervals {out['intervals']}, crossings {out['crossings']}"
        )
    write_json("bench_boundary.json", report)


if __name__ == "__main__":
    main()
