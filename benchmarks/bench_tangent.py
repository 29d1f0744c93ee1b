"""The derivatives' cost: `jax.grad` and `jax.jvp` beside the solve (docs/performance.md,
Derivatives).

- `seed`: the standard sweep (100 x 100 pairs, `_common.sweep_eps`, eps 1.1e-5 .. 0.44),
  dimensionless (`escape_jax.solve(eps, 1, 1)`, defaults: the multi-revolution engine
  below eps 5e-5, the fast one above): the solve, `jax.jvp` of every delta-v along eps,
  and `jax.grad` of their sum.
- `general`: the generalised problem on the standard grid's `--grid` x `--grid`
  subsample (every `100 // --grid`-th value of `a` and `r0`, Earth), with an Isp of
  `--isp` s, `v_inf` = 1 km/s and elliptic starts (eccentricity 0.3, at perigee): the
  fast general engine on the energy system. The solve; `jax.jvp` of every delta-v with
  respect to `a` (`jvp`); `jax.jvp` along `a`, the exhaust velocity, `v_inf` and the
  eccentricity at once (`jvp_all`); and `jax.grad` of their sum with respect to `a`
  (`grad`).

Each case is compiled once, then timed in `--repeats` interleaved rounds (every case of
a round back to back, so that all see the same machine: a shared one drifts); reported:
the median wall and process CPU time of each, and each derivative over its solve, as the
ratio of the medians (CPU time, the steadier on a shared machine) and as the median of
the ratios within a round (wall). The targets: the seed's `grad` at most 2.0x its solve
(moonshot 1.5x), the general `jvp` at most 2.5x its solve.

With `--against TREE` (another checkout's root folder, for instance `git worktree add
/tmp/before <commit>`), both trees run, each in a process of its own that imports
escape_jax from it (PYTHONPATH), and the rounds alternate between them case by case (the
first tree in turn): a before/after table of the same run.

    python benchmarks/bench_tangent.py [--repeats 7] [--grid 20] [--isp 3000]
        [--only seed,general] [--against TREE]

Writes benchmarks/results/bench_tangent.json.
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import time

import numpy as np
from _common import HERE, machine, MU, sweep_axes, sweep_eps, write_json


G0 = 9.80665
TARGETS = {("seed", "grad"): 2.0, ("general", "jvp"): 2.5}
MOONSHOTS = {("seed", "grad"): 1.5}


def cases(only: tuple[str, ...], grid: int, isp: float) -> dict:
    """The timed calls by `(problem, case)`, each returning a NumPy array."""
    import jax

    import escape_jax as ej

    out = {}
    if "seed" in only:
        eps = sweep_eps()

        def seed(e):
            return ej.solve(e, 1.0, 1.0).delta_v

        out["seed", "solve"] = lambda: np.asarray(seed(eps))
        out["seed", "jvp"] = lambda: np.asarray(jax.jvp(seed, (eps,), (np.ones_like(eps),))[1])
        out["seed", "grad"] = lambda: np.asarray(jax.grad(lambda e: seed(e).sum())(eps))
    if "general" in only:
        step = 100 // grid
        a, r0 = sweep_axes()
        a, r0 = (x.ravel() for x in np.broadcast_arrays(a[::step], r0[:, ::step]))
        start = {"v_inf": 1000.0, "eccentricity": 0.3, "true_anomaly": 0.0}

        def general(a, c=isp * G0, v_inf=start["v_inf"], e0=start["eccentricity"]):
            kw = {"v_inf": v_inf, "eccentricity": e0, "true_anomaly": start["true_anomaly"]}
            return ej.solve(a, r0, MU, exhaust_velocity=c, **kw).delta_v

        ones = np.ones_like(a)
        every = (a, isp * G0 + 0 * a, start["v_inf"] + 0 * a, start["eccentricity"] + 0 * a)
        along = (ones, 10.0 * ones, 1.0 * ones, 1e-3 * ones)
        out["general", "solve"] = lambda: np.asarray(general(a))
        out["general", "jvp"] = lambda: np.asarray(jax.jvp(general, (a,), (ones,))[1])
        out["general", "jvp_all"] = lambda: np.asarray(jax.jvp(general, every, along)[1])
        out["general", "grad"] = lambda: np.asarray(jax.grad(lambda x: general(x).sum())(a))
    return out


def child(args) -> None:
    """Serve timings over stdin/stdout: compile every case, say "ready", then time the
    case named on each line."""
    todo = cases(args.only, args.grid, args.isp)
    first = {}
    for key, fn in todo.items():
        t0 = time.perf_counter()
        fn()
        first["/".join(key)] = time.perf_counter() - t0
    print(json.dumps({"ready": first}), flush=True)
    for line in sys.stdin:
        fn = todo[tuple(line.strip().split("/"))]
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        print(json.dumps({"wall": wall, "cpu": cpu}), flush=True)


def start(tree: str, args) -> subprocess.Popen:
    command = [sys.executable, os.path.abspath(__file__), "--child", "--only", ",".join(args.only)]
    command += ["--grid", str(args.grid), "--isp", str(args.isp)]
    env = dict(os.environ, PYTHONPATH=tree)
    return subprocess.Popen(
        command, env=env, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--grid", type=int, default=20, help="the general grid's points per axis")
    parser.add_argument("--isp", type=float, default=3000.0, help="s")
    parser.add_argument("--only", default="seed,general", help="comma-separated problems")
    parser.add_argument("--against", help="another source tree, timed alongside this one")
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    args.only = tuple(filter(None, args.only.split(",")))
    if args.child:
        child(args)
        return
    trees = {"this": os.path.dirname(HERE)}
    if args.against:
        trees["other"] = os.path.abspath(args.against)
    procs = {name: start(tree, args) for name, tree in trees.items()}
    first = {name: json.loads(p.stdout.readline())["ready"] for name, p in procs.items()}
    names = list(first["this"])
    wall = {t: {n: [] for n in names} for t in trees}
    cpu = {t: {n: [] for n in names} for t in trees}
    for r in range(args.repeats):
        for n in names:
            for t in list(trees)[:: 1 if r % 2 == 0 else -1]:
                procs[t].stdin.write(n + "\n")
                procs[t].stdin.flush()
                x = json.loads(procs[t].stdout.readline())
                wall[t][n].append(x["wall"])
                cpu[t][n].append(x["cpu"])
    for p in procs.values():
        p.stdin.close()
        p.wait()

    report = {"settings": vars(args), "trees": trees, "first_s": first, "wall_s": wall}
    report["cpu_s"] = cpu
    report["machine"] = machine("platform", "processor", "cpu_count", "python", "jax")
    print(f"\n{len(names)} cases, {args.repeats} interleaved rounds; medians (s)")
    head = "".join(f"{f'{t} cpu':>11}{f'{t} wall':>11}{f'{t} x solve':>13}" for t in trees)
    print(f"{'case':<18}{head}")
    ratios = {t: {} for t in trees}
    for n in names:
        problem = n.split("/")[0]
        row = ""
        for t in trees:
            c, w = statistics.median(cpu[t][n]), statistics.median(wall[t][n])
            solve = f"{problem}/solve"
            ratio = c / statistics.median(cpu[t][solve])
            per_round = statistics.median(x / y for x, y in zip(wall[t][n], wall[t][solve]))
            ratios[t][n] = {"cpu": ratio, "wall_per_round": per_round}
            row += f"{c:>11.3f}{w:>11.3f}{ratio:>8.2f} ({per_round:.2f})"
        print(f"{n:<18}{row}")
    if "other" in trees:
        print("\nthis / other (median of the CPU times):")
        for n in names:
            mine, theirs = (statistics.median(cpu[t][n]) for t in ("this", "other"))
            print(f"  {n:<18}{mine / theirs:6.2f}")
    print("\ntargets (this tree, CPU time over its solve's):")
    for key, target in TARGETS.items():
        n = "/".join(key)
        if n in ratios["this"]:
            got = ratios["this"][n]["cpu"]
            moon = MOONSHOTS.get(key)
            verdict = "met" if got <= target else "missed"
            extra = f", moonshot {moon}x: {'met' if got <= moon else 'missed'}" if moon else ""
            print(f"  {n} / solve {got:.2f}x, target {target}x: {verdict}{extra}")
    report["ratios"] = ratios
    print("wrote", write_json("bench_tangent.json", report))


if __name__ == "__main__":
    main()
