"""The standard sweep, every competitor side by side in one run
(docs/performance.md, The standard sweep).

100 values of `a` log-spaced over [1e-4, 1e-1] m/s^2 times 100 values of `r0` log-spaced
over [6.6e6, 4.2e7] m, Earth: 10,000 pairs, eps from 1.1e-5 to 0.44. Competitors, each in
a fresh subprocess (so each has its own peak memory and device settings):

- `escape_jax` (all cores: one JAX host device per core, `shard_map` over them) and
  `escape_jax_1dev` (one device): `escape_jax.solve` with its defaults but the tolerance.
- `plain_vmap`: one `jax.jit(jax.vmap(diffrax.diffeqsolve))` over all pairs in grid
  order (Dopri8, PID controller): no deduplication, sorting or bucketing.
- `heyoka`: heyoka's batch mode (Taylor method, LLVM) on the same equations, batch size
  = the SIMD width, lanes fed in sorted eps order; single thread.
- `scipy`: `solve_ivp` DOP853 in a loop over a random subsample of the pairs, the time
  extrapolated to the whole sweep (mean per pair x 10,000).

Accuracy is the largest relative error over the sweep of radius, time and revolutions
against a reference (`escape_jax.solve` at rtol = atol = 1e-13, itself checked against
diffrax, the Cartesian formulation and scipy by `tests/` and `benchmarks/accuracy.py`).
Tolerances are chosen so that every competitor lands near 5e-8. Times are medians over
`--repeats` warm runs (the first, compiling run is reported apart); peak memory is the
subprocess's maximum resident set size. Also checks the fast engine against
`diffrax.diffeqsolve` over the whole sweep at rtol 1e-13, and measures peak memory of
`escape_jax.solve` on 10^5 pairs.

    python benchmarks/bench_sweep.py [--repeats 3] [--skip plain_vmap,...]

Writes benchmarks/results/bench_sweep.json.
"""

import argparse
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np


MU = 3.986004418e14
HERE = os.path.dirname(os.path.abspath(__file__))
# Tolerances that put each competitor's worst error near 5e-8 (measured; see the output).
TOLERANCES = {
    "escape_jax": 1e-10,
    "escape_jax_1dev": 1e-10,
    "escape_jax_diffrax": 1e-10,
    "plain_vmap": 1e-10,
    "heyoka": 1e-12,
    "scipy": 3e-10,
}
QUANTITIES = ("radius", "time", "revolutions")


def standard_sweep() -> np.ndarray:
    a = np.logspace(-4, -1, 100)[:, None]
    r0 = np.logspace(np.log10(6.6e6), np.log10(4.2e7), 100)[None, :]
    return (a * r0**2 / MU).ravel()


def _peak_rss_bytes() -> int:
    # VmHWM, not getrusage: ru_maxrss of a fork+exec'd child includes the parent's
    # pre-exec footprint.
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) * 1024
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024


def _timed(fn, repeats):
    t0 = time.perf_counter()
    out = fn()
    first = time.perf_counter() - t0
    warm = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        warm.append(time.perf_counter() - t0)
    return out, first, warm


def _jax_values(r):
    return np.stack([np.asarray(getattr(r, q)) for q in QUANTITIES], axis=1)


def worker_escape_jax(eps, tol, repeats, engine="auto"):
    import jax

    import escape_jax as ej

    def run():
        r = ej.solve(eps, 1.0, 1.0, rtol=tol, atol=tol, engine=engine)
        return _jax_values(r), int(np.sum(r.num_steps))

    if engine != "auto":
        (values, steps), first, warm = _timed(run, repeats)
        return values, first, warm, {"steps": steps}

    # The derivative of every output of the whole batch with respect to eps (one
    # forward-mode tangent per trajectory), and reverse mode: the gradient of one scalar
    # summary. Timed in interleaved rounds with the solve, so that the ratios see the
    # same machine (a shared one drifts).
    def derivative():
        def f(e):
            return ej.solve(e, 1.0, 1.0, rtol=tol, atol=tol).delta_v

        return np.asarray(jax.jvp(f, (eps,), (np.ones_like(eps),))[1])

    def gradient():
        def total(e):
            return ej.solve(e, 1.0, 1.0, rtol=tol, atol=tol).delta_v.sum()

        return np.asarray(jax.grad(total)(eps))

    (values, steps), first, _ = _timed(run, 0)
    derivative(), gradient()  # compile
    warm, warm_d, warm_g = [], [], []
    for _ in range(repeats):
        for fn, times in ((run, warm), (derivative, warm_d), (gradient, warm_g)):
            t0 = time.perf_counter()
            fn()
            times.append(time.perf_counter() - t0)
    extra = {
        "steps": steps,
        "derivative_median_s": statistics.median(warm_d),
        "gradient_median_s": statistics.median(warm_g),
    }
    return values, first, warm, extra


def worker_plain_vmap(eps, tol, repeats):
    import diffrax as dfx
    import jax
    import jax.numpy as jnp

    import escape_jax as ej

    controller = dfx.PIDController(rtol=tol, atol=tol)
    one = jax.jit(jax.vmap(lambda e: ej.ArcLength().solve_one(e, dfx.Dopri8(), controller, 2**24)))

    def run():
        out = np.asarray(one(jnp.asarray(eps)))
        return np.stack([out[:, 1], out[:, 2], out[:, 3]], axis=1)

    # One warm run only: a single lockstep vmap over 10^4 pairs takes minutes.
    values, first, warm = _timed(run, min(repeats, 1))
    return values, first, warm, {}


def worker_heyoka(eps, tol, repeats):
    import heyoka as hy

    order = np.argsort(eps)
    sorted_eps = eps[order]
    radius, y, time_, theta = hy.make_vars("R", "y", "T", "th")
    e, s = hy.par[0], hy.time
    w = 2.0 * e * s - 1.0
    v2 = w + 2.0 / radius
    system = [
        (radius, y),
        (y, (1.0 - y * y) / radius * (w + 1.0 / radius) / v2),
        (time_, v2**-0.5),
        (theta, hy.sqrt(1.0 - y * y) / radius),
    ]
    b = hy.recommended_simd_size()
    t0 = time.perf_counter()
    ta = hy.taylor_adaptive_batch(system, state=np.zeros((4, b)), pars=np.ones((1, b)), tol=tol)
    build = time.perf_counter() - t0
    n = len(eps)
    padded = np.concatenate([sorted_eps, np.full(-n % b, sorted_eps[-1])])

    def run():
        out = np.zeros((len(padded), 3))
        for i in range(0, len(padded), b):
            chunk = padded[i : i + b]
            ta.set_time(np.zeros(b))
            ta.state[:] = 0.0
            ta.state[0] = 1.0
            ta.pars[0] = chunk
            ta.propagate_until(0.5 / chunk)
            out[i : i + b] = np.stack([ta.state[0], ta.state[2], ta.state[3] / (2 * np.pi)], 1)
        values = np.empty((n, 3))
        values[order] = out[:n]
        return values

    values, first, warm = _timed(run, repeats)
    return values, first + build, warm, {"simd_batch": b, "llvm_build_s": build}


def worker_scipy(eps, tol, repeats, sample=20, seed=0):
    from escape_jax._reference import scipy_escape

    idx = np.random.default_rng(seed).choice(len(eps), size=sample, replace=False)
    values = np.full((len(eps), 3), np.nan)
    t0 = time.perf_counter()
    for i in idx:
        ref = scipy_escape(float(eps[i]), rtol=tol, atol=tol)
        values[i] = [ref[q] for q in QUANTITIES]
    spent = time.perf_counter() - t0
    extrapolated = spent / sample * len(eps)
    return (
        values,
        extrapolated,
        [extrapolated],
        {"sample": sample, "sample_s": spent, "extrapolated": True},
    )


WORKERS = {
    "escape_jax": worker_escape_jax,
    "escape_jax_1dev": worker_escape_jax,
    "escape_jax_diffrax": lambda eps, tol, repeats: worker_escape_jax(eps, tol, repeats, "diffrax"),
    "plain_vmap": worker_plain_vmap,
    "heyoka": worker_heyoka,
    "scipy": worker_scipy,
}


def worker_main(name, eps_file, out_file, tol, repeats):
    eps = np.load(eps_file)
    values, first, warm, extra = WORKERS[name](eps, tol, repeats)
    peak = _peak_rss_bytes()
    np.save(out_file, values)
    json.dump({"first_s": first, "warm_s": warm, "peak_rss_bytes": peak, **extra}, sys.stdout)


def memory_main(n):
    import escape_jax as ej

    rng = np.random.default_rng(1)
    a = 10 ** rng.uniform(-4, -1, n)
    r0 = 10 ** rng.uniform(np.log10(6.6e6), np.log10(4.2e7), n)
    t0 = time.perf_counter()
    r = ej.solve(a, r0, MU, rtol=1e-10, atol=1e-10)
    ok = int(np.sum(np.asarray(r.status) == 0))
    json.dump(
        {
            "pairs": n,
            "ok": ok,
            "seconds": time.perf_counter() - t0,
            "peak_rss_bytes": _peak_rss_bytes(),
        },
        sys.stdout,
    )


def _spawn(args, devices):
    env = dict(os.environ)
    env["XLA_FLAGS"] = (
        env.get("XLA_FLAGS", "") + f" --xla_force_host_platform_device_count={devices}"
    ).strip()
    proc = subprocess.run(
        [sys.executable, __file__, *args], env=env, capture_output=True, text=True
    )
    if proc.returncode != 0:
        raise RuntimeError(f"{args[:2]} failed:\n{proc.stderr[-3000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--skip", default="", help="comma-separated competitors to skip")
    parser.add_argument("--memory-pairs", type=int, default=100_000)
    parser.add_argument("--worker")
    parser.add_argument("--memory", type=int)
    parser.add_argument("--eps-file")
    parser.add_argument("--out-file")
    parser.add_argument("--tol", type=float)
    args = parser.parse_args()
    if args.worker:
        return worker_main(args.worker, args.eps_file, args.out_file, args.tol, args.repeats)
    if args.memory:
        return memory_main(args.memory)

    import jax

    import escape_jax as ej

    cores = os.cpu_count() or 1
    eps = standard_sweep()
    tmp = tempfile.mkdtemp()
    np.save(f"{tmp}/eps.npy", eps)
    print(
        f"standard sweep: {eps.size} pairs, eps {eps.min():.3g} .. {eps.max():.3g}; "
        f"{cores} cores; jax {jax.__version__}"
    )

    t0 = time.perf_counter()
    ref = ej.solve(eps, 1.0, 1.0, rtol=1e-13, atol=1e-13)
    ref_values = _jax_values(ref)
    print(f"reference (fast engine, rtol 1e-13): {time.perf_counter() - t0:.1f} s")
    t0 = time.perf_counter()
    dfx_values = _jax_values(ej.solve(eps, 1.0, 1.0, rtol=1e-13, atol=1e-13, engine="diffrax"))
    fast_vs_diffrax = float(np.max(np.abs(dfx_values / ref_values - 1)))
    print(
        f"fast engine vs diffrax.diffeqsolve over the sweep at rtol 1e-13: "
        f"{fast_vs_diffrax:.2e} max relative difference ({time.perf_counter() - t0:.1f} s)"
    )

    skip = set(filter(None, args.skip.split(",")))
    results = {}
    for name, tol in TOLERANCES.items():
        if name in skip:
            continue
        devices = cores if name == "escape_jax" else 1
        out_file = f"{tmp}/{name}.npy"
        info = _spawn(
            [
                "--worker",
                name,
                "--eps-file",
                f"{tmp}/eps.npy",
                "--out-file",
                out_file,
                "--tol",
                str(tol),
                "--repeats",
                str(args.repeats),
            ],
            devices,
        )
        values = np.load(out_file)
        rel = np.abs(values / ref_values - 1)
        info["max_rel_error"] = float(np.nanmax(rel))
        info["max_rel_error_by_quantity"] = dict(
            zip(QUANTITIES, map(float, np.nanmax(rel, axis=0)))
        )
        info["median_s"] = statistics.median(info["warm_s"])
        info["tol"] = tol
        info["devices"] = devices
        results[name] = info
        print(
            f"  {name:<16} tol {tol:.0e}: median {info['median_s']:.3f} s "
            f"(first {info['first_s']:.2f} s), max rel error {info['max_rel_error']:.1e}, "
            f"peak {info['peak_rss_bytes'] / 2**20:.0f} MiB"
        )

    base = results.get("escape_jax", {}).get("median_s")
    print()
    print(
        f"{'competitor':<18}{'median s':>10}{'vs escape_jax':>15}{'max rel err':>13}"
        f"{'peak MiB':>10}"
    )
    for name, info in results.items():
        ratio = info["median_s"] / base if base else float("nan")
        info["ratio_to_escape_jax"] = ratio
        print(
            f"{name:<18}{info['median_s']:>10.3f}{ratio:>14.2f}x"
            f"{info['max_rel_error']:>13.1e}{info['peak_rss_bytes'] / 2**20:>10.0f}"
        )
    memory = None
    if "derivative_median_s" in results.get("escape_jax", {}):
        d = results["escape_jax"]["derivative_median_s"]
        print(
            f"\nderivative of the whole batch (jax.jvp through solve): {d:.3f} s, "
            f"{d / base:.2f}x the batch solve (target at most 3x)"
        )
        g = results["escape_jax"]["gradient_median_s"]
        print(
            f"gradient of the batch's summed delta_v (jax.grad through solve): {g:.3f} s, "
            f"{g / base:.2f}x the batch solve"
        )
    if args.memory_pairs:
        memory = _spawn(["--memory", str(args.memory_pairs)], cores)
        print(
            f"\nescape_jax.solve on {memory['pairs']:,} random pairs: "
            f"{memory['seconds']:.1f} s, peak memory {memory['peak_rss_bytes'] / 2**30:.2f} GiB"
        )
    if "escape_jax" in results:
        for other, target in (
            ("plain_vmap", "at least 5x faster"),
            ("heyoka", "within 2x"),
        ):
            if other in results:
                print(
                    f"target {target} than {other}: escape_jax is "
                    f"{results[other]['median_s'] / base:.2f}x faster"
                )
    report = {
        "machine": {
            "platform": platform.platform(),
            "processor": platform.processor(),
            "cpu_count": cores,
            "python": platform.python_version(),
            "jax": jax.__version__,
            "devices": "cpu (no GPU available)",
        },
        "pairs": int(eps.size),
        "reference_steps": int(np.sum(ref.num_steps)),
        "fast_vs_diffrax_rtol_1e-13": fast_vs_diffrax,
        "results": results,
        "memory_1e5": memory,
    }
    os.makedirs(f"{HERE}/results", exist_ok=True)
    with open(f"{HERE}/results/bench_sweep.json", "w") as f:
        json.dump(report, f, indent=1)


if __name__ == "__main__":
    main()
