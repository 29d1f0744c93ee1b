"""The speed benchmark: escape_jax against heyoka at matched accuracy, in one run
(docs/performance.md, The standard sweep).

The standard sweep: 100 values of `a` log-spaced over [1e-4, 1e-1] m/s^2 times 100 values
of `r0` log-spaced over [6.6e6, 4.2e7] m, Earth: 10,000 pairs, eps = a r0^2/mu from 1.1e-5
to 0.44, solved in dimensionless form (`escape_jax.solve(eps, 1, 1, ...)`). Accuracy is the
worst relative error over the sweep of radius, time and revolutions. Every timed
competitor runs in its own subprocess (own peak memory, own device settings), pinned to as
many CPUs as it is given cores (`os.sched_setaffinity`; `--no-pin` to leave it free).

1. **Reference.** heyoka's Taylor integrator in 80-bit long double at tol 1e-20 (the
   seed's arc-length system, as `reference_ld.py`), checked against itself at tol 1e-18
   and against an independent method: escape_jax's fast engine with `escape_jax.Vern9()`
   at rtol = atol = 1e-15 (float64). Cached in `results/reference_sweep_<hash>.npz`, keyed
   by a hash of the eps (`--recompute-reference` to redo it).
2. **The sweep.** escape_jax at its defaults (rtol = atol = 1e-13), at `accuracy=1e-9` and
   at `accuracy=5e-8`, each on 1 JAX CPU device (1 core) and on 2
   (`--xla_force_host_platform_device_count=2`, 2 cores). heyoka's batch mode (lanes of
   the SIMD width in sorted eps order): its worst error is measured once at each rung of a
   ladder of tolerances (1e-9 .. 1e-16, half decades); for each escape_jax setting the
   loosest rung at least as accurate as escape_jax's worst error is timed on 1 thread and
   on 2. Two threads: each drives its own `taylor_adaptive_batch` (a copy of one
   template) over a shared queue of lane batches, the costliest (smallest eps) first,
   through a `ThreadPoolExecutor(max_workers=2)`; heyoka releases the GIL while it
   integrates. This is how heyoka's own ensemble mode runs threads, without its
   per-iteration copy of the integrator (about 1 ms under the GIL, for each of the 2,500
   batches of 4 lanes) that made `ensemble_propagate_until_batch` 6x slower than one
   thread here; the ensemble also needs one end time for every lane. The number of
   threads that really work is checked: one extra run samples each thread's CPU time
   from /proc and counts those busy for at least 20% of the wall time.
3. **One trajectory** at eps 1e-4, 1e-5, 1e-6: `escape_jax.solve(eps, 1, 1)` (engine
   "auto") and with `accuracy=1e-9`, against heyoka's scalar `taylor_adaptive` at the
   loosest tolerance of the ladder that is at least as accurate (else its most accurate
   one); errors against the long-double values in `results/reference_ld.json`
   (`_common.ld_reference`); medians of warm calls; one core.
4. **First call in a fresh process**: `_common.run_first`, as `bench_levers.py first`
   (the 100 x 100 grid in SI units, cold and then warm persistent compilation cache).
5. **Gradient cost**: `jax.grad` of the summed delta_v and `jax.jvp` of delta_v over the
   sweep at the defaults, each over the batch solve timed in interleaved rounds in the
   same process.
6. **The 1% delta-v boundary**: `_common.boundary()`, as `bench_multirev.py` (fresh
   process, warm cache).

Optional competitors (`--with plain_vmap,scipy,escape_jax_diffrax,diffrax_check,memory` or
`--all`; plain vmap takes about 4 minutes, scipy over 20): one `jax.vmap(diffeqsolve)` over
all pairs, scipy's DOP853 on 20 pairs extrapolated, escape_jax through diffrax, the fast
engine against diffrax at rtol 1e-13, and the peak memory of 10^5 pairs.

    python benchmarks/bench_sweep.py [--quick] [--repeats 5] [--skip single,first,...]
        [--cores 1,2] [--rounds 1] [--all | --with ...] [--recompute-reference] [--no-pin]

Writes benchmarks/results/bench_sweep.json and a copy of the printed output in
bench_sweep.txt (with `--quick`, bench_sweep_quick.json and .txt).
"""

import argparse
import contextlib
import copy
import hashlib
import io
import json
import os
import statistics
import sys
import tempfile
import threading
import time
from importlib.metadata import version

import numpy as np
from _common import (  # this folder is on sys.path when run as a script
    boundary,
    errors_with_worst,
    HERE,
    heyoka_batch,
    heyoka_batch_timed,
    heyoka_scalar,
    heyoka_system,
    interleaved,
    ld_reference,
    machine,
    median_time,
    MU,
    over_threads,
    peak_rss_bytes,
    QUANTITIES,
    RESULTS,
    run_first,
    run_json,
    sweep_eps,
    timed,
    values_of,
    write_json,
)


SETTINGS = {
    "defaults": {},
    "accuracy 1e-9": {"accuracy": 1e-9},
    "accuracy 5e-8": {"accuracy": 5e-8},
}
SINGLE_EPS = (1e-4, 1e-5, 1e-6)
SINGLE_SETTINGS = ("defaults", "accuracy 1e-9")
# heyoka's tolerances, from which the one that matches each accuracy is picked.
LADDER = (1e-9, 3e-10, 1e-10, 3e-11, 1e-11, 3e-12, 1e-12, 3e-13, 1e-13, 3e-14, 1e-14, 3e-15,
          1e-15, 3e-16, 1e-16)  # fmt: skip
QUICK_LADDER = LADDER[::2]
PARTS = ("sweep", "gradient", "single", "first", "boundary")
TARGETS = {
    "sweep": 1.0,  # escape_jax / heyoka at matched accuracy and the same cores
    "single_1e-06": 1.5,  # one trajectory at eps 1e-6, escape_jax / heyoka scalar
    "gradient": 2.0,  # jax.grad of the whole batch / the batch solve
    "first_warm_s": 2.0,  # first 100 x 100 batch in a fresh process, warm cache
    "boundary_s": 30.0,  # the 1% delta-v boundary, fresh process
}
# The optional competitors, at tolerances that put each worst error near 5e-8.
EXTRAS = {
    "escape_jax_diffrax": 1e-10,
    "plain_vmap": 1e-10,
    "scipy": 3e-10,
    "diffrax_check": 1e-13,
    "memory": 1e-10,
}

_lines: list[str] = []


def say(text: str = "") -> None:
    """Print, and keep the line for the .txt copy of the output."""
    print(text, flush=True)
    _lines.append(text)


def _thread_ticks() -> dict[int, int]:
    """CPU clock ticks (user + system) of each live thread of this process."""
    out = {}
    for tid in os.listdir("/proc/self/task"):
        try:
            with open(f"/proc/self/task/{tid}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
        except OSError:  # the thread ended meanwhile
            continue
        out[int(tid)] = int(fields[11]) + int(fields[12])  # utime, stime
    return out


def thread_probe(fn, min_seconds: float = 0.5) -> dict:
    """Run `fn` (repeatedly, for at least `min_seconds`) while sampling each thread's CPU
    time from /proc every 20 ms. Returns the wall and process CPU time and the threads that
    worked: `threads_busy` counts those that used at least 20% of the wall time."""
    tick = os.sysconf("SC_CLK_TCK")
    start = _thread_ticks()
    last = dict(start)
    stop = threading.Event()

    def sample():
        while not stop.wait(0.02):
            last.update(_thread_ticks())

    sampler = threading.Thread(target=sample, daemon=True)
    sampler.start()
    t0, c0 = time.perf_counter(), time.process_time()
    runs = 0
    while runs == 0 or time.perf_counter() - t0 < min_seconds:
        fn()
        runs += 1
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    stop.set()
    sampler.join()
    last.update(_thread_ticks())
    used = {
        tid: (n - start.get(tid, 0)) / tick for tid, n in last.items() if tid != sampler.native_id
    }
    busy = sorted((s for s in used.values() if s >= 0.2 * wall), reverse=True)
    return {
        "runs": runs,
        "wall_s": wall,
        "cpu_s": cpu,
        "cpu_over_wall": cpu / wall,
        "threads_busy": len(busy),
        "busy_thread_cpu_s": busy,
        "threads_seen": len(used),
        "cpus_allowed": len(os.sched_getaffinity(0)),
    }


def _worst(values: np.ndarray, ref: np.ndarray) -> tuple[float, dict]:
    rel = np.abs(values / ref - 1)
    by = dict(zip(QUANTITIES, map(float, np.nanmax(rel, axis=0))))
    return float(np.nanmax(rel)), by


# --- heyoka -----------------------------------------------------------------------------


def long_double_reference(eps: np.ndarray, tol: float, threads: int) -> np.ndarray:
    """heyoka in 80-bit long double (as reference_ld.py) over every eps, one integrator
    per thread: the [n, 3] radius, time, revolutions."""
    import heyoka as hy

    ld = np.longdouble
    start = np.array([1, 0, 0, 0], dtype=ld)
    template = hy.taylor_adaptive(
        heyoka_system(hy),
        start,
        pars=np.array([0.1], dtype=ld),
        tol=ld(tol),
        fp_type=ld,
        compact_mode=True,
    )
    integrators = [template] + [copy.deepcopy(template) for _ in range(threads - 1)]
    out = np.zeros((len(eps), 3), dtype=ld)
    order = np.argsort(eps)  # the longest first

    def run_item(ta, k):
        i = order[k]
        ta.time = ld(0)
        ta.state[:] = start
        ta.pars[0] = ld(eps[i])
        res = ta.propagate_until(ld(1) / (ld(2) * ld(eps[i])), max_delta_t=ld(1e30))
        if res[0] != hy.taylor_outcome.time_limit:
            raise RuntimeError(f"long-double reference stopped early at eps {eps[i]}: {res}")
        radius, _, time_, theta = ta.state
        out[i] = radius, time_, theta / (2 * np.pi)

    over_threads(integrators, len(eps), run_item)
    return out.astype(float)


# --- escape_jax and the optional competitors ---------------------------------------------


def worker_escape_jax(eps, kwargs, repeats, derivatives, probe=True):
    import jax

    import escape_jax as ej

    if kwargs.get("solver") == "Vern9":
        kwargs = {**kwargs, "solver": ej.Vern9()}

    def solve(e):
        return ej.solve(e, 1.0, 1.0, **kwargs)

    def run():
        r = solve(eps)
        return values_of(r), int(np.sum(r.num_steps))

    (values, steps), first, _, _ = timed(run, 0)
    extra = {"steps": steps, "devices": jax.local_device_count()}
    if probe:
        extra["probe"] = thread_probe(run)
    fns = {"solve": run}
    if derivatives:
        # The derivative of every output of the whole batch with respect to eps (one
        # forward-mode tangent per trajectory), and reverse mode: the gradient of one
        # scalar summary. Timed in interleaved rounds with the solve, so that the ratios
        # see the same machine (a shared one drifts).
        def derivative():
            f = lambda e: solve(e).delta_v  # noqa: E731
            return np.asarray(jax.jvp(f, (eps,), (np.ones_like(eps),))[1])

        def gradient():
            return np.asarray(jax.grad(lambda e: solve(e).delta_v.sum())(eps))

        for name, fn in (("derivative", derivative), ("gradient", gradient)):
            t0 = time.perf_counter()
            fn()
            extra[f"{name}_first_s"] = time.perf_counter() - t0
            fns[name] = fn
    times, cpu = interleaved(fns, repeats)
    extra["cpu_s"] = cpu["solve"]
    for name in ("derivative", "gradient"):
        if name in times:
            extra[f"{name}_s"] = times[name]
            extra[f"{name}_median_s"] = statistics.median(times[name])
    return values, first, times["solve"], extra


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
    values, first, warm, _ = timed(run, min(repeats, 1))
    return values, first, warm, {}


def worker_scipy(eps, tol, repeats, sample=20, seed=0):
    from escape_jax._physics.reference import scipy_escape

    idx = np.random.default_rng(seed).choice(len(eps), size=min(sample, len(eps)), replace=False)
    values = np.full((len(eps), 3), np.nan)
    t0 = time.perf_counter()
    for i in idx:
        ref = scipy_escape(float(eps[i]), rtol=tol, atol=tol)
        values[i] = [ref[q] for q in QUANTITIES]
    spent = time.perf_counter() - t0
    extrapolated = spent / len(idx) * len(eps)
    extra = {"sample": len(idx), "sample_s": spent, "extrapolated": True}
    return values, extrapolated, [extrapolated], extra


def worker_diffrax_check(eps, tol):
    import escape_jax as ej

    t0 = time.perf_counter()
    fast = values_of(ej.solve(eps, 1.0, 1.0, rtol=tol, atol=tol, engine="fast"))
    slow = values_of(ej.solve(eps, 1.0, 1.0, rtol=tol, atol=tol, engine="diffrax"))
    return {"max_rel_difference": _worst(fast, slow)[0], "seconds": time.perf_counter() - t0}


def worker_memory(n, tol):
    import escape_jax as ej

    rng = np.random.default_rng(1)
    a = 10 ** rng.uniform(-4, -1, n)
    r0 = 10 ** rng.uniform(np.log10(6.6e6), np.log10(4.2e7), n)
    t0 = time.perf_counter()
    r = ej.solve(a, r0, MU, rtol=tol, atol=tol)
    ok = int(np.sum(np.asarray(r.status) == 0))
    return {"pairs": n, "ok": ok, "seconds": time.perf_counter() - t0}


def worker_single(repeats, ladder):
    """One trajectory at each of SINGLE_EPS: escape_jax's settings and heyoka's scalar
    integrator at every rung of the ladder, against the long-double reference."""
    import escape_jax as ej

    rows = []
    for eps in SINGLE_EPS:
        ref = ld_reference(eps)
        row = {"eps": eps, "escape_jax": {}, "heyoka": []}
        for name in SINGLE_SETTINGS:
            kwargs = SETTINGS[name]

            def solve(kwargs=kwargs):
                return ej.solve(eps, 1.0, 1.0, **kwargs)

            seconds = median_time(lambda: solve().radius.block_until_ready(), repeats)
            r = solve()
            values = {q: float(getattr(r, q)) for q in (*QUANTITIES, "flight_path_angle")}
            error = errors_with_worst(values, ref)
            row["escape_jax"][name] = {
                "seconds": seconds,
                "steps": int(r.num_steps),
                "error": error,
                "worst": max(error[q] for q in QUANTITIES),
            }
        for tol in ladder:
            values, seconds = heyoka_scalar(eps, tol)
            error = errors_with_worst(values, ref)
            worst = max(error[q] for q in QUANTITIES)
            row["heyoka"].append({"tol": tol, "seconds": seconds, "error": error, "worst": worst})
        rows.append(row)
    return rows


def worker_main(job: dict) -> None:
    kind = job["kind"]
    eps = np.load(job["eps"]) if "eps" in job else None
    if kind == "escape_jax":
        values, first, warm, extra = worker_escape_jax(
            eps,
            job["kwargs"],
            job["repeats"],
            job.get("derivatives", False),
            job.get("probe", True),
        )
    elif kind == "heyoka":
        values, first, warm, extra, run = heyoka_batch_timed(
            eps, job["tol"], job["repeats"], job["threads"]
        )
        extra["probe"] = thread_probe(run)
    elif kind == "heyoka_ladder":
        values = []
        for tol in job["ladder"]:
            run, _, _ = heyoka_batch(eps, tol, job["threads"])
            values.append(run())
        values, first, warm, extra = np.stack(values), 0.0, [], {}
    elif kind == "plain_vmap":
        values, first, warm, extra = worker_plain_vmap(eps, job["tol"], job["repeats"])
    elif kind == "scipy":
        values, first, warm, extra = worker_scipy(eps, job["tol"], job["repeats"])
    else:
        out = {
            "single": lambda: {"rows": worker_single(job["repeats"], job["ladder"])},
            "boundary": boundary,
            "diffrax_check": lambda: worker_diffrax_check(eps, job["tol"]),
            "memory": lambda: worker_memory(job["pairs"], job["tol"]),
        }[kind]()
        out["peak_rss_bytes"] = peak_rss_bytes()
        print(json.dumps(out))
        return
    np.save(job["out"], values)
    info = {"first_s": first, "warm_s": warm, "peak_rss_bytes": peak_rss_bytes(), **extra}
    if warm:
        info["median_s"] = statistics.median(warm)
    print(json.dumps(info))


# Sets the CPU affinity, then runs the worker in its place (the affinity is inherited).
_PIN = (
    "import os, sys; n = int(sys.argv[1]); "
    "os.sched_setaffinity(0, sorted(os.sched_getaffinity(0))[:n]); "
    "os.execv(sys.executable, [sys.executable, *sys.argv[2:]])"
)


def spawn(job: dict, devices: int | None = None, cpus: int | None = None) -> dict:
    """Run one worker in a fresh process with `devices` JAX CPU devices (None: JAX's
    default) pinned to `cpus` CPUs (None: not pinned); its JSON report."""
    env = dict(os.environ)
    if devices is not None:
        env["XLA_FLAGS"] = (
            env.get("XLA_FLAGS", "") + f" --xla_force_host_platform_device_count={devices}"
        ).strip()
    command = [sys.executable, __file__, "--worker", json.dumps(job)]
    if cpus is not None:
        command = [sys.executable, "-c", _PIN, str(cpus), *command[1:]]
    return run_json(command, env, what=f"worker {job['kind']}")


# --- the parts of the run -----------------------------------------------------------------


def sweep_reference(eps: np.ndarray, tmp: str, recompute: bool, cores: int) -> tuple:
    """The long-double reference and its two checks, cached by a hash of the eps."""
    key = hashlib.sha256(np.ascontiguousarray(eps, dtype=np.float64).tobytes()).hexdigest()
    path = os.path.join(RESULTS, f"reference_sweep_{key[:16]}.npz")
    cached = {} if recompute or not os.path.exists(path) else dict(np.load(path))
    makers = {
        "long_double_1e-20": lambda: long_double_reference(eps, 1e-20, cores),
        "long_double_1e-18": lambda: long_double_reference(eps, 1e-18, cores),
        "vern9_1e-15": lambda: _vern9_reference(tmp, cores),
    }
    made = {}
    for name, make in makers.items():
        if name not in cached:
            t0 = time.perf_counter()
            cached[name] = make()
            made[name] = time.perf_counter() - t0
    if made:
        os.makedirs(RESULTS, exist_ok=True)
        np.savez(path, **cached)
    ref = cached["long_double_1e-20"]
    info = {
        "reference": "heyoka Taylor, 80-bit long double, tol 1e-20",
        "cache": os.path.relpath(path, HERE),
        "computed_s": made,
        "vs_long_double_1e-18": _worst(cached["long_double_1e-18"], ref)[0],
        "vs_vern9_1e-15": _worst(cached["vern9_1e-15"], ref)[0],
        "vs_vern9_1e-15_by_quantity": _worst(cached["vern9_1e-15"], ref)[1],
    }
    how = ", ".join(f"{k} computed in {v:.1f} s" for k, v in made.items()) or "cached"
    say(f"reference: {info['reference']} ({how}; {info['cache']})")
    say(f"  against itself at tol 1e-18: {info['vs_long_double_1e-18']:.1e} worst rel. difference")
    say(
        f"  against escape_jax Vern9 rtol = atol = 1e-15 (float64, another method): "
        f"{info['vs_vern9_1e-15']:.1e} (an independent bound on the reference's error)"
    )
    return ref, info


def _vern9_reference(tmp: str, cores: int) -> np.ndarray:
    out = os.path.join(tmp, "vern9.npy")
    kwargs = {"rtol": 1e-15, "atol": 1e-15, "solver": "Vern9", "engine": "fast"}
    job = {"kind": "escape_jax", "eps": os.path.join(tmp, "eps.npy"), "out": out}
    spawn({**job, "kwargs": kwargs, "repeats": 0, "probe": False}, devices=cores)
    return np.load(out)


def _match(ladder_errors: list[tuple[float, float]], target: float) -> dict:
    """The loosest tolerance whose worst error is at most `target`, else the most accurate."""
    ok = [(tol, err) for tol, err in ladder_errors if err <= target]
    if ok:
        tol, err = max(ok)
        return {"tol": tol, "worst": err, "matched": True}
    tol, err = min(ladder_errors, key=lambda te: (te[1], -te[0]))
    return {"tol": tol, "worst": err, "matched": False}


def run_sweep(eps, ref, tmp, args, ladder, cores_list, derivatives) -> dict:
    eps_file = os.path.join(tmp, "eps.npy")
    total = os.cpu_count() or 1

    # heyoka's error at every rung (values do not depend on the threads: checked below).
    t0 = time.perf_counter()
    out = os.path.join(tmp, "ladder.npy")
    spawn(
        {"kind": "heyoka_ladder", "eps": eps_file, "out": out, "ladder": ladder, "threads": total}
    )
    ladder_errors = [(tol, _worst(v, ref)[0]) for tol, v in zip(ladder, np.load(out))]
    say(f"\nheyoka batch mode, worst error by tolerance ({time.perf_counter() - t0:.1f} s):")
    say("  " + ", ".join(f"{tol:.0e}: {err:.1e}" for tol, err in ladder_errors))

    result = {"heyoka_ladder": [{"tol": t, "worst": e} for t, e in ladder_errors], "settings": {}}
    for name, kwargs in SETTINGS.items():
        entry = result["settings"][name] = {"kwargs": kwargs, "escape_jax": {}, "heyoka": {}}
        for rnd in range(args.rounds):
            for n in cores_list:
                out = os.path.join(tmp, f"ej_{n}.npy")
                job = {"kind": "escape_jax", "eps": eps_file, "out": out, "kwargs": kwargs}
                job["repeats"] = args.repeats
                job["derivatives"] = derivatives and name == "defaults"
                info = spawn(job, devices=n, cpus=None if args.no_pin else n)
                info["max_rel_error"], info["max_rel_error_by_quantity"] = _worst(np.load(out), ref)
                _merge(entry["escape_jax"], str(n), info)
            if rnd == 0:
                worst = max(v["max_rel_error"] for v in entry["escape_jax"].values())
                entry["match"] = match = _match(ladder_errors, worst)
            values_by_n = {}
            for n in cores_list:
                out = os.path.join(tmp, f"hy_{n}.npy")
                job = {"kind": "heyoka", "eps": eps_file, "out": out, "tol": match["tol"]}
                job.update(repeats=args.repeats, threads=n)
                info = spawn(job, cpus=None if args.no_pin else n)
                values_by_n[n] = values = np.load(out)
                info["max_rel_error"] = _worst(values, ref)[0]
                if n != cores_list[0]:
                    same = np.array_equal(values, values_by_n[cores_list[0]])
                    info["same_values_as_first"] = bool(same)
                _merge(entry["heyoka"], str(n), info)
        _print_setting(name, entry)
    return result


_POOLED = {"warm_s": "median_s", "derivative_s": "derivative_median_s",
           "gradient_s": "gradient_median_s"}  # fmt: skip


def _merge(where: dict, key: str, info: dict) -> None:
    """Keep the first round's report, with every round's warm times pooled."""
    if key in where:
        for times in _POOLED:
            if times in info:
                where[key][times] = where[key][times] + info[times]
        where[key]["rounds"] += 1
    else:
        where[key] = {**info, "rounds": 1}
    for times, median in _POOLED.items():
        if times in where[key]:
            where[key][median] = statistics.median(where[key][times])


def _print_setting(name: str, entry: dict) -> None:
    m = entry["match"]
    say(
        f"\n{name}: heyoka tol {m['tol']:.0e} (worst {m['worst']:.1e}"
        f"{'' if m['matched'] else ', the most accurate rung; it does not reach escape_jax'})"
    )
    for who in ("escape_jax", "heyoka"):
        for n, x in entry[who].items():
            p = x["probe"]
            unit = "device" if who == "escape_jax" else "thread"
            label = f"{who} {n} {unit}{'s' if n != '1' else ''}"
            say(
                f"  {label:<22} median {x['median_s']:.3f} s (first {x['first_s']:.2f} s), "
                f"worst error {x['max_rel_error']:.1e}, cpu/wall {p['cpu_over_wall']:.2f}, "
                f"busy threads {p['threads_busy']} (cpus {p['cpus_allowed']}), "
                f"peak {x['peak_rss_bytes'] / 2**20:.0f} MiB"
            )
            if "same_values_as_first" in x:
                say(f"  {'':<22} same values as with fewer threads: {x['same_values_as_first']}")
            if "gradient_median_s" in x:
                d, g = x["derivative_median_s"], x["gradient_median_s"]
                say(
                    f"  {'':<22} jax.jvp of delta_v {d:.3f} s ({d / x['median_s']:.2f}x), "
                    f"jax.grad of its sum {g:.3f} s ({g / x['median_s']:.2f}x)"
                )


def run_single(args, ladder) -> dict:
    job = {"kind": "single", "repeats": args.single_repeats, "ladder": ladder}
    out = spawn(job, devices=1, cpus=None if args.no_pin else 1)
    say("\none trajectory (one core; errors against the long-double reference; medians):")
    say(f"{'eps':>8} {'setting':<16}{'escape_jax':>12}{'error':>9}{'heyoka tol':>12}"
        f"{'heyoka':>11}{'error':>9}{'ratio':>8}")  # fmt: skip
    for row in out["rows"]:
        ladder_errors = [(h["tol"], h["worst"]) for h in row["heyoka"]]
        row["match"] = {}
        for name, x in row["escape_jax"].items():
            m = _match(ladder_errors, x["worst"])
            h = next(h for h in row["heyoka"] if h["tol"] == m["tol"])
            m.update(seconds=h["seconds"], ratio=x["seconds"] / h["seconds"])
            row["match"][name] = m
            flag = "" if m["matched"] else " (heyoka's most accurate; less accurate)"
            say(
                f"{row['eps']:8.0e} {name:<16}{x['seconds'] * 1e3:>10.2f}ms{x['worst']:>9.1e}"
                f"{m['tol']:>12.0e}{h['seconds'] * 1e3:>9.2f}ms{h['worst']:>9.1e}"
                f"{m['ratio']:>7.2f}x{flag}"
            )
    return out


def run_extras(which, eps, ref, tmp, args, sweep) -> dict:
    eps_file = os.path.join(tmp, "eps.npy")
    out = {}
    base = None
    if sweep:
        base = sweep["settings"]["accuracy 5e-8"]["escape_jax"].get("1", {}).get("median_s")
    say("\noptional competitors (one device or thread; ratios to escape_jax at accuracy 5e-8):")
    for name in which:
        tol = EXTRAS[name]
        if name == "diffrax_check":
            info = spawn({"kind": name, "eps": eps_file, "tol": tol}, devices=1)
            say(
                f"  fast engine vs diffrax.diffeqsolve at rtol {tol:g}: "
                f"{info['max_rel_difference']:.2e} ({info['seconds']:.1f} s)"
            )
        elif name == "memory":
            info = spawn({"kind": name, "pairs": args.memory_pairs, "tol": tol})
            say(
                f"  escape_jax.solve on {info['pairs']:,} random pairs: {info['seconds']:.1f} s, "
                f"peak memory {info['peak_rss_bytes'] / 2**30:.2f} GiB"
            )
        else:
            path = os.path.join(tmp, f"{name}.npy")
            job = {"kind": name, "eps": eps_file, "out": path, "tol": tol, "repeats": args.repeats}
            if name == "escape_jax_diffrax":
                kwargs = {"rtol": tol, "atol": tol, "engine": "diffrax"}
                job = {**job, "kind": "escape_jax", "kwargs": kwargs}
            info = spawn(job, devices=1)
            info["max_rel_error"] = _worst(np.load(path), ref)[0]
            ratio = info["median_s"] / base if base else float("nan")
            info["ratio_to_escape_jax"] = ratio
            say(
                f"  {name:<20} tol {tol:.0e}: median {info['median_s']:.3f} s ({ratio:.1f}x), "
                f"worst error {info['max_rel_error']:.1e}, "
                f"peak {info['peak_rss_bytes'] / 2**20:.0f} MiB"
            )
        out[name] = {"tol": tol, **info}
    return out


def summary(report: dict) -> list[dict]:
    rows = []

    def add(what, value, target):
        rows.append({"what": what, "value": value, "target": target, "met": value <= target})

    sweep = report.get("sweep")
    if sweep:
        for name, entry in sweep["settings"].items():
            for n, x in entry["escape_jax"].items():
                h = entry["heyoka"].get(n)
                if h:
                    what = (
                        f"sweep {name}, {n} core{'s' if n != '1' else ''} / heyoka {n} "
                        f"thread{'s' if n != '1' else ''} (tol {entry['match']['tol']:.0e})"
                    )
                    add(what, x["median_s"] / h["median_s"], TARGETS["sweep"])
            for n, x in entry["escape_jax"].items():
                if "gradient_median_s" in x:
                    add(
                        f"jax.grad of the batch / the solve, defaults, {n} device(s)",
                        x["gradient_median_s"] / x["median_s"],
                        TARGETS["gradient"],
                    )
    single = report.get("single")
    if single:
        for row in single["rows"]:
            if row["eps"] == 1e-6:
                for name, m in row["match"].items():
                    what = f"one trajectory eps 1e-6, {name} / heyoka scalar (tol {m['tol']:.0e})"
                    add(what, m["ratio"], TARGETS["single_1e-06"])
    first = report.get("first")
    if first:
        warm = first[0]["warm"]
        add("first 100 x 100 call, fresh process, warm cache (s)", warm["first_call_s"],
            TARGETS["first_warm_s"])  # fmt: skip
        add("  process start to first result, warm cache (s)", warm["total_first_s"],
            TARGETS["first_warm_s"])  # fmt: skip
    b = report.get("boundary")
    if b:
        add("1% delta-v boundary, fresh process (s)", b["fresh_process_s"], TARGETS["boundary_s"])
    say("\nsummary (this machine, this run):")
    say(f"{'':<72}{'value':>8}{'target':>8}  met")
    for r in rows:
        say(f"{r['what']:<72}{r['value']:>8.2f}{r['target']:>8.2f}  {'yes' if r['met'] else 'NO'}")
    return rows


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="20 x 20 subsample, fewer repeats")
    parser.add_argument("--repeats", type=int, help="warm runs per sweep competitor (5; quick 2)")
    parser.add_argument("--single-repeats", type=int, help="warm calls per trajectory (7; 3)")
    parser.add_argument("--rounds", type=int, default=1, help="alternations of the sweep runs")
    parser.add_argument("--cores", default="1,2", help="device and thread counts to compare")
    parser.add_argument("--skip", default="", help="comma-separated parts: " + ",".join(PARTS))
    parser.add_argument("--with", dest="extras", default="", help=",".join(EXTRAS))
    parser.add_argument("--all", action="store_true", help="every optional competitor too")
    parser.add_argument("--recompute-reference", action="store_true")
    parser.add_argument("--no-pin", action="store_true", help="do not pin workers to CPUs")
    parser.add_argument("--memory-pairs", type=int, default=100_000)
    parser.add_argument("--worker", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        return worker_main(json.loads(args.worker))
    if args.repeats is None:
        args.repeats = 2 if args.quick else 5
    if args.single_repeats is None:
        args.single_repeats = 3 if args.quick else 7
    skip = set(filter(None, args.skip.split(",")))
    extras = list(EXTRAS) if args.all else [x for x in args.extras.split(",") if x]
    for name in skip - set(PARTS):
        parser.error(f"unknown part {name!r}; parts: {', '.join(PARTS)}")
    for name in set(extras) - set(EXTRAS):
        parser.error(f"unknown competitor {name!r}; optional: {', '.join(EXTRAS)}")
    cores_list = [int(c) for c in args.cores.split(",")]
    ladder = QUICK_LADDER if args.quick else LADDER
    started = time.perf_counter()

    eps = sweep_eps(20 if args.quick else 100)
    tmp = tempfile.mkdtemp()
    np.save(os.path.join(tmp, "eps.npy"), eps)
    cores = os.cpu_count() or 1
    say(
        f"standard sweep{' (quick: 20 x 20 subsample)' if args.quick else ''}: {eps.size} pairs, "
        f"eps {eps.min():.3g} .. {eps.max():.3g}; {cores} cores "
        f"(this process may use {len(os.sched_getaffinity(0))}); jax {version('jax')}, "
        f"heyoka {version('heyoka')}; medians of {args.repeats} warm runs"
    )
    report = {
        "machine": machine(
            "platform",
            "processor",
            "cpu_count",
            "python",
            "jax",
            "jaxlib",
            "heyoka",
            devices="cpu (no GPU)",
        ),
        "options": {**vars(args), "worker": None, "ladder": list(ladder)},
        "pairs": int(eps.size),
        "eps_range": [float(eps.min()), float(eps.max())],
        "targets": TARGETS,
    }
    parts_s = report["parts_s"] = {}

    def part(name, fn):
        t0 = time.perf_counter()
        out = fn()
        parts_s[name] = time.perf_counter() - t0
        return out

    ref, report["reference"] = part(
        "reference", lambda: sweep_reference(eps, tmp, args.recompute_reference, cores)
    )
    if "sweep" not in skip:
        derivatives = "gradient" not in skip
        report["sweep"] = part(
            "sweep", lambda: run_sweep(eps, ref, tmp, args, list(ladder), cores_list, derivatives)
        )
    if "single" not in skip:
        report["single"] = part("single", lambda: run_single(args, list(ladder)))
    if "first" not in skip:
        buffer = io.StringIO()
        with contextlib.redirect_stdout(buffer):
            report["first"] = part("first", lambda: run_first(1))
        for line in buffer.getvalue().rstrip().splitlines():
            say(line)
    if "boundary" not in skip:
        report["boundary"] = b = part("boundary", lambda: spawn({"kind": "boundary"}))
        say(
            f"\n1% delta-v boundary {b['intervals']}: fresh process {b['fresh_process_s']:.1f} s, "
            f"warm {b['warm_s']:.1f} s (bench_multirev.py)"
        )
    if extras:
        report["extras"] = part(
            "extras", lambda: run_extras(extras, eps, ref, tmp, args, report.get("sweep"))
        )
    report["summary"] = summary(report)
    report["wall_s"] = time.perf_counter() - started
    say(
        f"\nwhole run: {report['wall_s']:.0f} s ("
        + ", ".join(f"{k} {v:.0f} s" for k, v in parts_s.items())
        + ")"
    )
    stem = "bench_sweep_quick" if args.quick else "bench_sweep"
    write_json(f"{stem}.json", report)
    with open(os.path.join(RESULTS, f"{stem}.txt"), "w") as f:
        f.write("\n".join(_lines) + "\n")


if __name__ == "__main__":
    main()
