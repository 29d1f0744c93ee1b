"""The first batch of a fresh process: what it costs beyond the solve, and where it goes.

    python benchmarks/bench_first_call.py [--rounds 3] [--cases seed gto isp]
        [--other TREE] [--extra-path DIR]

Cases (one device, default tolerances):

- `seed`: the standard sweep's grid, 100 x 100 (`a` x `r0` about Earth, eps 1.1e-5 ..
  0.44): `escape_jax.solve(a, r0, MU)`;
- `gto`: a 20 x 20 grid from the perigee of a 6,678 x 42,164 km GTO to C3 = 1 km^2/s^2,
  thrust/mass 3e-5 .. 1e-3 m/s^2 (log-spaced) by Isp 1000 .. 3000 s;
- `isp`: the standard sweep's grid at an Isp of 3000 s (a circular start, finite Isp).

Each runs in a fresh process (nothing but the standard library loaded before its clock
starts) with an empty cache directory (`cold`: JAX's compilation cache and escape_jax's
executables) and then again with the directory that run left (`warm`), split into the
import (`import escape_jax` and the modules its `solve` loads: JAX, equinox, diffrax),
the first call, and the second identical call (the solve alone). Also counted: the
compilations of the first call, the bucket functions traced, and the seconds of
tracing, lowering and JAX's cache loads (`jax.monitoring`).

`--other TREE` measures another source tree too (a checkout of an earlier commit), the
two interleaved process by process. `--extra-path DIR` puts DIR first on the path of
every process (other versions of the packages, e.g. `pip install --target DIR
ml_dtypes==0.6.0`). Rounds alternate the trees and cases; reported are medians over
rounds, and the targets: the seed's first batch at most 1.5 s beyond the second call
(from the process start), a generalised first batch at most 2x its warm call.

Writes benchmarks/results/bench_first_call.json.
"""

import argparse
import os
import statistics
import sys
import tempfile

from _common import fresh_process, machine, MU, read_json, write_json


ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

CHILD = r"""
import json, sys, time
t0 = time.perf_counter()
import numpy as np
import escape_jax as ej

solve = ej.solve  # loads JAX, equinox, diffrax and escape_jax's modules
t1 = time.perf_counter()
import jax, jax.monitoring

seconds, counts = {}, {}


def on_duration(name, secs, fun_name="", **kw):
    name = name.rsplit("/", 1)[-1]
    seconds[name] = seconds.get(name, 0.0) + secs
    counts[name] = counts.get(name, 0) + 1
    if name == "jaxpr_trace_duration" and "bucket" in fun_name:
        counts["buckets_traced"] = counts.get("buckets_traced", 0) + 1


jax.monitoring.register_event_duration_secs_listener(on_duration)
MU = float(sys.argv[2])
case = sys.argv[1]
kw = {}
if case == "gto":
    a = np.logspace(np.log10(3e-5), -3, 20)[:, None]
    isp = np.linspace(1000.0, 3000.0, 20)[None, :]
    # The Orbit's numbers (ej.Orbit(perigee=6678e3, apogee=42164e3)), spelt out: its
    # own operations are no part of the solve.
    rp, ra = 6678e3, 42164e3
    r0 = rp
    kw = dict(eccentricity=(ra - rp) / (ra + rp), exhaust_velocity=isp * 9.80665, c3=1e6)
else:
    a = np.logspace(-4, -1, 100)[:, None]
    r0 = np.logspace(np.log10(6.6e6), np.log10(4.2e7), 100)[None, :]
    if case == "isp":
        kw = dict(exhaust_velocity=3000.0 * 9.80665)


def call():
    r = solve(a, r0, MU, **kw)
    return np.asarray(r.delta_v)


t2 = time.perf_counter()
first = call()
t3 = time.perf_counter()
first_counts, first_seconds = dict(counts), dict(seconds)
second = call()
t4 = time.perf_counter()
third = call()
t5 = time.perf_counter()
for again in (second, third):
    assert np.array_equal(first, again, equal_nan=True)
print(json.dumps({
    "import_s": t1 - t0,
    "first_s": t3 - t2,
    "second_s": min(t4 - t3, t5 - t4),
    "counts": first_counts,
    "seconds": first_seconds,
    "delta_v_sum": float(np.nansum(first)),
}))
"""


def measure(tree: str, case: str, cache: str, extra: str | None) -> dict:
    path = tree if extra is None else os.pathsep.join([extra, tree])
    env = {"PYTHONPATH": path, "ESCAPE_JAX_CACHE_DIR": cache, "JAX_PLATFORMS": "cpu"}
    # -P: the working directory is not put on the path (the tree's escape_jax is used).
    out = fresh_process([sys.executable, "-P", "-c", CHILD, case, repr(MU)], env)
    out["overhead_s"] = out["import_s"] + out["first_s"] - out["second_s"]
    out["first_over_warm"] = out["first_s"] / out["second_s"]
    out["start_to_result_over_warm"] = (out["import_s"] + out["first_s"]) / out["second_s"]
    return out


COLUMNS = ("import_s", "first_s", "second_s", "overhead_s", "first_over_warm")


def summary(runs: list[dict]) -> dict:
    keys = [*COLUMNS, "start_to_result_over_warm"]
    out = {k: statistics.median(r[k] for r in runs) for k in keys}
    for k in ("backend_compile_duration", "jaxpr_trace_duration", "buckets_traced"):
        out[k] = statistics.median(r["counts"].get(k, 0) for r in runs)
    for k in ("jaxpr_trace_duration", "jaxpr_to_mlir_module_duration"):
        out[k + "_s"] = statistics.median(r["seconds"].get(k, 0.0) for r in runs)
    out["cache_retrieval_s"] = statistics.median(
        r["seconds"].get("cache_retrieval_time_sec", 0.0) for r in runs
    )
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--cases", nargs="+", default=["seed", "gto", "isp"])
    parser.add_argument("--other", help="another source tree, measured interleaved")
    parser.add_argument("--extra-path", help="a folder put first on every process's path")
    args = parser.parse_args()
    trees = {"this": ROOT} | ({"other": os.path.abspath(args.other)} if args.other else {})
    runs = {(t, c, s): [] for t in trees for c in args.cases for s in ("cold", "warm")}
    for i in range(args.rounds):
        order = list(trees.items())
        if i % 2:
            order.reverse()
        for case in args.cases:
            for name, tree in order:
                with tempfile.TemporaryDirectory() as tmp:
                    cold = measure(tree, case, tmp, args.extra_path)
                    warm = measure(tree, case, tmp, args.extra_path)
                runs[name, case, "cold"].append(cold)
                runs[name, case, "warm"].append(warm)
                assert cold["delta_v_sum"] == warm["delta_v_sum"], (name, case)
                print(
                    f"round {i + 1} {name:>5} {case:>4}: cold {cold['first_s']:.2f} s, "
                    f"warm {warm['first_s']:.2f} s first, {warm['second_s']:.2f} s second",
                    flush=True,
                )
    table = {f"{t} {c} {s}": summary(r) for (t, c, s), r in runs.items()}
    print(f"\nfirst batch in a fresh process, medians of {args.rounds} rounds (s)")
    head = ["", "import", "1st call", "2nd call", "overhead", "1st/2nd", "compiles", "traced"]
    print(("{:>22}" + "{:>10}" * 7).format(*head))
    for name, s in table.items():
        print(
            f"{name:>22}{s['import_s']:>10.2f}{s['first_s']:>10.2f}{s['second_s']:>10.2f}"
            f"{s['overhead_s']:>10.2f}{s['first_over_warm']:>10.2f}"
            f"{s['backend_compile_duration']:>10.0f}{s['buckets_traced']:>10.0f}"
        )
    targets = {}
    if "seed" in args.cases:
        s = table["this seed warm"]
        targets["seed_overhead_s"] = {"value": s["overhead_s"], "target": 1.5}
    for case in ("gto", "isp"):
        if case in args.cases:
            s = table[f"this {case} warm"]
            targets[f"{case}_first_over_warm"] = {"value": s["first_over_warm"], "target": 2.0}
            targets[f"{case}_start_to_result_over_warm"] = {
                "value": s["start_to_result_over_warm"],
                "target": 2.0,
            }
    print("\ntargets (warm cache):")
    for name, t in targets.items():
        met = "met" if t["value"] <= t["target"] else "missed"
        print(f"  {name}: {t['value']:.2f} (target {t['target']}): {met}")
    report = {
        "machine": machine("platform", "processor", "cpu_count", "python", "jax", "jaxlib"),
        "trees": trees,
        "extra_path": args.extra_path,
        "rounds": args.rounds,
        "table": table,
        "targets": targets,
        "runs": {" ".join(k): v for k, v in runs.items()},
    }
    write_json("bench_first_call.json", read_json("bench_first_call.json") | report)


if __name__ == "__main__":
    main()
