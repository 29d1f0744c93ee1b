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
import platform
import statistics
import subprocess
import sys
import tempfile
import time


HERE = os.path.dirname(os.path.abspath(__file__))
MU = 3.986004418e14
SINGLE_EPS = (1e-4, 1e-5, 1e-6)


def _grid():
    import numpy as np

    a = np.logspace(-4, -1, 100)[:, None]
    r0 = np.logspace(np.log10(6.6e6), np.log10(4.2e7), 100)[None, :]
    return a, r0


def _median_time(fn, repeats):
    fn()  # compile
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def worker_xla(repeats):
    import hashlib

    import jax
    import numpy as np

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
            "solve_s": _median_time(solve, repeats),
            "grad_s": _median_time(grad, max(1, repeats // 2)),
            "steps": int(ej.solve(eps, 1.0, 1.0).num_steps),
        }
    a, r0 = _grid()

    def sweep():
        r = ej.solve(a, r0, MU)
        return np.asarray(r.radius), np.asarray(r.num_steps)

    radius, steps = sweep()
    digest.update(radius.tobytes())
    out["sweep_s"] = _median_time(sweep, max(1, repeats // 2))
    out["sweep_steps"] = int(steps.sum())
    out["digest"] = digest.hexdigest()
    out["grad_digest"] = grad_digest.hexdigest()
    out["grad"] = [float(jax.grad(lambda e: ej.solve(e, 1.0, 1.0).delta_v)(e)) for e in SINGLE_EPS]
    return out


def worker_first():
    t0 = time.perf_counter()
    import numpy as np

    import escape_jax as ej

    t1 = time.perf_counter()
    a, r0 = _grid()
    r = ej.solve(a, r0, MU)
    np.asarray(r.radius)
    t2 = time.perf_counter()
    r = ej.solve(a, r0, MU)
    np.asarray(r.radius)
    t3 = time.perf_counter()
    return {
        "import_s": t1 - t0,
        "first_call_s": t2 - t1,
        "second_call_s": t3 - t2,
        "total_first_s": t2 - t0,
        "radius_sum": float(np.sum(r.radius)),
    }


def _spawn(args, env_extra):
    env = {k: v for k, v in os.environ.items() if not k.startswith("ESCAPE_JAX_")}
    env.pop("XLA_FLAGS", None)
    env.update(env_extra)
    t0 = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, __file__, *args], env=env, capture_output=True, text=True
    )
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(proc.stderr[-3000:])
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    out["process_wall_s"] = wall
    return out


def run_xla(rounds, repeats):
    runs = {"tuned": [], "untuned": []}
    for _ in range(rounds):
        for name, env in (("tuned", {}), ("untuned", {"ESCAPE_JAX_NO_XLA_TUNING": "1"})):
            env = {**env, "ESCAPE_JAX_NO_CACHE": "1"}
            runs[name].append(_spawn(["--worker", "xla", "--repeats", str(repeats)], env))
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


def run_first(rounds):
    out = []
    for _ in range(rounds):
        with tempfile.TemporaryDirectory() as tmp:
            env = {"ESCAPE_JAX_CACHE_DIR": tmp}
            cold = _spawn(["--worker", "first"], env)
            entries = len(os.listdir(tmp))
            warm = _spawn(["--worker", "first"], env)
            out.append({"cold": cold, "warm": warm, "cache_entries": entries})
    print("\nfirst standard-sweep solve in a fresh process (s):")
    print(f"{'':>6}{'import':>8}{'1st call':>10}{'2nd call':>10}{'to 1st result':>15}")
    for r in out:
        for name in ("cold", "warm"):
            x = r[name]
            print(
                f"{name:>6}{x['import_s']:>8.2f}{x['first_call_s']:>10.2f}"
                f"{x['second_call_s']:>10.2f}{x['total_first_s']:>15.2f}"
            )
        assert r["cold"]["radius_sum"] == r["warm"]["radius_sum"]
    return out


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("what", nargs="?", default="all", choices=["xla", "first", "all"])
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--worker")
    args = parser.parse_args()
    if args.worker == "xla":
        return json.dump(worker_xla(args.repeats), sys.stdout)
    if args.worker == "first":
        return json.dump(worker_first(), sys.stdout)
    import jax
    import jaxlib

    report = {
        "machine": {
            "platform": platform.platform(),
            "cpu_count": os.cpu_count(),
            "jax": jax.__version__,
            "jaxlib": jaxlib.__version__,
        }
    }
    if args.what in ("xla", "all"):
        report["xla"] = run_xla(args.rounds, args.repeats)
    if args.what in ("first", "all"):
        report["first"] = run_first(args.rounds)
    path = f"{HERE}/results/bench_levers.json"
    old = json.load(open(path)) if os.path.exists(path) else {}
    old.update(report)
    os.makedirs(f"{HERE}/results", exist_ok=True)
    with open(path, "w") as f:
        json.dump(old, f, indent=1)


if __name__ == "__main__":
    main()
