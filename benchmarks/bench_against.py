"""The cost of this source tree against another (a checkout of an earlier commit), the two
measured interleaved, process by process, on the same machine.

    git worktree add /tmp/before <commit>
    python benchmarks/bench_against.py /tmp/before [--grid 100] [--pairs 4] [--repeats 3]

Each process imports escape_jax from one tree (PYTHONPATH) with JAX's persistent
compilation cache off, and times the first call of the standard sweep's grid (every
`100 // --grid`-th value of `a` and `r0`; imports and compilation included), then the
fastest of `--repeats` warm calls of `constant` (the seed's case), `isp` (exhaust
velocity 3000 s g0: the generalised problem), `jvp_constant` and `jvp_isp` (`jax.jvp`
of every delta-v with respect to `a`). The trees alternate, `--pairs` processes each,
the first of each pair in turn; reported: the median of each time per tree, and the
median of the ratios this/other within the pairs. Writes
benchmarks/results/bench_against.json.
"""

import argparse
import json
import os
import statistics
import subprocess
import sys

from _common import HERE, machine, write_json


CHILD = r"""
import json, sys, time
t0 = time.perf_counter()
import jax
import numpy as np
import escape_jax as ej

grid, repeats = int(sys.argv[1]), int(sys.argv[2])
MU, C = 3.986004418e14, 3000.0 * 9.80665
k = 100 // grid
a = np.logspace(-4, -1, 100)[::k][:, None]
r0 = np.geomspace(6.6e6, 4.2e7, 100)[::k][None, :]


def jvp(**kw):
    f = lambda x: ej.solve(x, r0, MU, **kw).delta_v
    return jax.jvp(f, (a,), (np.ones_like(a),))[1]


cases = {
    "constant": lambda: ej.solve(a, r0, MU).delta_v,
    "isp": lambda: ej.solve(a, r0, MU, exhaust_velocity=C).delta_v,
    "jvp_constant": jvp,
    "jvp_isp": lambda: jvp(exhaust_velocity=C),
}
jax.block_until_ready(cases["constant"]())
out = {"first_constant": time.perf_counter() - t0}
for name, f in cases.items():
    jax.block_until_ready(f())  # compiled
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        jax.block_until_ready(f())
        times.append(time.perf_counter() - t)
    out[name] = min(times)
print(json.dumps(out))
"""


def run(tree: str, grid: int, repeats: int) -> dict:
    env = dict(os.environ, PYTHONPATH=tree, ESCAPE_JAX_NO_CACHE="1")
    command = [sys.executable, "-c", CHILD, str(grid), str(repeats)]
    done = subprocess.run(command, env=env, capture_output=True, text=True, check=True, cwd=tree)
    return json.loads(done.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("other", help="the other source tree (a checkout's root folder)")
    parser.add_argument("--grid", type=int, default=100)
    parser.add_argument("--pairs", type=int, default=4)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    trees = {"this": os.path.dirname(HERE), "other": os.path.abspath(args.other)}
    rows = {"this": [], "other": []}
    for i in range(args.pairs):
        for name in ("this", "other") if i % 2 == 0 else ("other", "this"):
            rows[name].append(run(trees[name], args.grid, args.repeats))
            print(name, json.dumps(rows[name][-1]), flush=True)
    table = {}
    print(f"\n{'case':16s} {'this s':>9s} {'other s':>9s} {'this/other':>10s}")
    for case in rows["this"][0]:
        mine = statistics.median(r[case] for r in rows["this"])
        theirs = statistics.median(r[case] for r in rows["other"])
        ratio = statistics.median(t[case] / o[case] for t, o in zip(rows["this"], rows["other"]))
        table[case] = {"this_s": mine, "other_s": theirs, "ratio": ratio}
        print(f"{case:16s} {mine:9.3f} {theirs:9.3f} {ratio:10.3f}")
    report = {"settings": vars(args), "trees": trees, "table": table, "runs": rows}
    report["machine"] = machine("platform", "processor", "cpu_count", "python", "jax")
    print("wrote", write_json("bench_against.json", report))


if __name__ == "__main__":
    main()
