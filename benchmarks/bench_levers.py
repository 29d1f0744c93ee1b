"""The import-time levers, measured in fresh processes: the XLA:CPU loop option and the cache.

- `xla`: single-trajectory `solve` and `jax.grad` at eps 1e-4, 1e-5, 1e-6 and the
  standard sweep (10,000 pairs, one device, default tolerances), each in a process with
  the option (the default) and one with `ESCAPE_JAX_NO_XLA_TUNING=1`, alternated over
  `--rounds`; medians of `--repeats` warm runs per process, and whether the outputs are
  bit-identical.
- `first`: a fresh process's first `escape_jax.solve` of the standard sweep grid
  (`a` x `r0` about Earth) with an empty persistent cache (cold) and then with the cache
  that run left (warm), split into import, first call (compile or cache load, plus the
  solve) and a second call (the solve alone).

    python benchmarks/bench_levers.py [xla|first|all] [--rounds 2] [--repeats 5]

Writes benchmarks/results/bench_levers.json.
"""

import argparse
import json
import os
import statistics
import sys

import numpy as np
from _common import (  # this folder is on sys.path when run as a script
    fresh_process,
    machine,
    median_time,
    MU,
    read_json,
    run_first,
    sweep_axes,
    write_json,
)


SINGLE_EPS = (1e-4, 1e-5, 1e-6)


def worker_xla(repeats):
    import hashlib

    import jax

    import escape_jax as ej

    out = {"XLA_FLAGS": os.environ.get("XLA_FLAGS"), "single": {}}
    digest, grad_digest = hashlib.sha256(), hashlib.sha256()
    for eps in SINGLE_EPS:

        def solve(eps=eps):
            return np.asarray(ej.solve(eps, 1.0, 1.0).delta_v)

        def grad(eps=eps):
            return np.asarray(jax.grad(lambda e: ej.solve(e, 1.0, 1.0).delta_v)(eps))

        digest.update(solve().tobytes())
        grad_digest.update(grad().tobytes())
        out["single"][str(eps)] = {
            "solve_s": median_time(solve, repeats),
            "grad_s": median_time(grad, max(1, repeats // 2)),
            "steps": int(ej.solve(eps, 1.0, 1.0).num_steps),
        }
    a, r0 = sweep_axes()

    def sweep():
        r = ej.solve(a, r0, MU)
        return np.asarray(r.radius), np.asarray(r.num_steps)

    radius, steps = sweep()
    digest.update(radius.tobytes())
    out["sweep_s"] = median_time(sweep, max(1, repeats // 2))
    out["sweep_steps"] = int(steps.sum())
    out["digest"] = digest.hexdigest()
    out["grad_digest"] = grad_digest.hexdigest()
    out["grad"] = [float(jax.grad(lambda e: ej.solve(e, 1.0, 1.0).delta_v)(e)) for e in SINGLE_EPS]
    return out


def run_xla(rounds, repeats):
    runs = {"tuned": [], "untuned": []}
    for _ in range(rounds):
        for name, env in (("tuned", {}), ("untuned", {"ESCAPE_JAX_NO_XLA_TUNING": "1"})):
            env = {**env, "ESCAPE_JAX_NO_CACHE": "1"}
            command = [sys.executable, __file__, "--worker", "xla", "--repeats", str(repeats)]
            runs[name].append(fresh_process(command, env))
    every = [r for v in runs.values() for r in v]
    grads = [r["grad"] for r in every]
    summary = {
        "solve_bit_identical": len({r["digest"] for r in every}) == 1,
        "grad_bit_identical": len({r["grad_digest"] for r in every}) == 1,
        "grad_max_rel_difference": max(
            abs(g / h - 1) for other in grads for g, h in zip(other, grads[0])
        ),
    }
    for name, rs in runs.items():
        summary[name] = {
            "sweep_s": statistics.median(r["sweep_s"] for r in rs),
            "sweep_steps": rs[0]["sweep_steps"],
            "single": {
                e: {
                    k: statistics.median(r["single"][e][k] for r in rs)
                    for k in ("solve_s", "grad_s")
                }
                | {"steps": rs[0]["single"][e]["steps"]}
                for e in rs[0]["single"]
            },
        }
    t, u = summary["tuned"], summary["untuned"]
    print(
        f"XLA option; solves bit-identical: {summary['solve_bit_identical']}, gradients: "
        f"{summary['grad_bit_identical']} (max rel difference "
        f"{summary['grad_max_rel_difference']:.1e})"
    )
    print(f"{'':>16}{'untuned s':>11}{'tuned s':>10}{'speed-up':>10}")
    for e in t["single"]:
        for k in ("solve_s", "grad_s"):
            a, b = u["single"][e][k], t["single"][e][k]
            label = f"eps {float(e):.0e} {k[:-2]}"
            print(f"{label:>16}{a:>11.3f}{b:>10.3f}{a / b:>9.2f}x")
    a, b = u["sweep_s"], t["sweep_s"]
    print(f"{'sweep (1 dev)':>16}{a:>11.3f}{b:>10.3f}{a / b:>9.2f}x")
    return {"runs": runs, "summary": summary}


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("what", nargs="?", default="all", choices=["xla", "first", "all"])
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--worker", choices=["xla"])
    args = parser.parse_args()
    if args.worker == "xla":
        return json.dump(worker_xla(args.repeats), sys.stdout)
    report = {"machine": machine("platform", "cpu_count", "jax", "jaxlib")}
    if args.what in ("xla", "all"):
        report["xla"] = run_xla(args.rounds, args.repeats)
    if args.what in ("first", "all"):
        report["first"] = run_first(args.rounds)
    write_json("bench_levers.json", read_json("bench_levers.json") | report)


if __name__ == "__main__":
    main()
