"""What the benchmark scripts share; not a benchmark itself.

Each script in this folder imports from here (the folder is on `sys.path` when a script
runs) and from escape_jax, never from another script. Only the standard library and
NumPy are loaded on import: JAX, escape_jax and heyoka are imported where they are used,
so that a worker process that does not need them neither pays for them nor counts them
in its peak memory.

- paths and constants: `HERE`, `RESULTS`, `MU`, `QUANTITIES`, `GENERAL_QUANTITIES`,
  `GENERAL_OUTPUTS`;
- the standard sweep's grid: `sweep_axes`, `sweep_eps`;
- timing: `median_time`, `timed`, `interleaved`;
- processes: `run_json`, `fresh_process`, `peak_rss_bytes`; what ran: `machine`;
- results: `read_json`, `write_json`;
- error measures: `errors`, `errors_with_worst`, `max_rel_error`, `values_of`;
- heyoka on the seed's arc-length system: `heyoka_system`, `over_threads`,
  `heyoka_batch`, `heyoka_batch_timed`, `heyoka_scalar`;
- the long-double reference of one trajectory: `escape_ld`, `ld_reference`;
- measurements in a fresh process: `boundary` (the 1% delta-v boundary), `run_first`
  (the first standard-sweep call, cold and warm persistent cache);
- the generalised problem's sample box: `general_sample`, `solve_general`,
  `general_errors`.
"""

import copy
import itertools
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from importlib.metadata import version

import numpy as np


HERE = os.path.dirname(os.path.abspath(__file__))
RESULTS = os.path.join(HERE, "results")
MU = 3.986004418e14  # Earth, m^3/s^2
# The seed's outputs whose relative errors the benchmarks report (with the flight-path
# angle's absolute error).
QUANTITIES = ("radius", "time", "revolutions")
# The same for the generalised problem.
GENERAL_QUANTITIES = ("path", "radius", "time", "delta_v", "revolutions", "propellant_fraction")
GENERAL_OUTPUTS = (*GENERAL_QUANTITIES, "flight_path_angle")


# --- the standard sweep's grid -----------------------------------------------------------


def sweep_axes(n: int = 100, decades: tuple[float, float] = (-4, -1)) -> tuple:
    """`n` values of `a` log-spaced over 10**decades m/s^2 (a column) and `n` of `r0`
    log-spaced over [6.6e6, 4.2e7] m (a row): the standard sweep's grid at the defaults."""
    a = np.logspace(*decades, n)[:, None]
    r0 = np.logspace(np.log10(6.6e6), np.log10(4.2e7), n)[None, :]
    return a, r0


def sweep_eps(n: int = 100, decades: tuple[float, float] = (-4, -1)) -> np.ndarray:
    """eps = a r0^2/mu over `sweep_axes(n, decades)`, about Earth, flattened."""
    a, r0 = sweep_axes(n, decades)
    return (a * r0**2 / MU).ravel()


# --- timing ------------------------------------------------------------------------------


def median_time(fn, repeats: int) -> float:
    """The median wall time of `repeats` calls of `fn`, after one call to compile."""
    fn()  # compile
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def timed(fn, repeats: int):
    """The first call's time, then each warm call's wall and process CPU time."""
    t0 = time.perf_counter()
    out = fn()
    first = time.perf_counter() - t0
    warm, cpu = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        out = fn()
        warm.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return out, first, warm, cpu


def interleaved(fns: dict, repeats: int) -> tuple[dict, dict]:
    """Each of `fns` (already called once) timed `repeats` times, round by round, so that
    every one sees the same machine (a shared one drifts): the wall and the process CPU
    times of each, by its key."""
    wall = {name: [] for name in fns}
    cpu = {name: [] for name in fns}
    for _ in range(repeats):
        for name, fn in fns.items():
            t0, c0 = time.perf_counter(), time.process_time()
            fn()
            wall[name].append(time.perf_counter() - t0)
            cpu[name].append(time.process_time() - c0)
    return wall, cpu


# --- processes and the machine -----------------------------------------------------------


def run_json(command: list[str], env: dict | None = None, what: str | None = None) -> dict:
    """Run `command`; the JSON object on the last line of its output. If it fails, a
    RuntimeError with the end of its standard error (after "`what` failed:" if given)."""
    proc = subprocess.run(command, env=env, capture_output=True, text=True)
    if proc.returncode != 0:
        tail = proc.stderr[-3000:]
        raise RuntimeError(tail if what is None else f"{what} failed:\n{tail}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def fresh_process(command: list[str], env_extra: dict) -> dict:
    """`run_json` in a clean environment (no `ESCAPE_JAX_*` variables, no `XLA_FLAGS`)
    plus `env_extra`, with the process's wall time as `process_wall_s`."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("ESCAPE_JAX_")}
    env.pop("XLA_FLAGS", None)
    env.update(env_extra)
    t0 = time.perf_counter()
    out = run_json(command, env)
    out["process_wall_s"] = time.perf_counter() - t0
    return out


def peak_rss_bytes() -> int:
    """This process's peak resident memory."""
    # VmHWM, not getrusage: ru_maxrss of a fork+exec'd child includes the parent's
    # pre-exec footprint.
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) * 1024
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024


def _devices() -> list[str]:
    import jax

    return [str(d) for d in jax.devices()]


_MACHINE = {
    "platform": platform.platform,
    "processor": platform.processor,
    "cpu_count": os.cpu_count,
    "python": platform.python_version,
    "jax": lambda: version("jax"),
    "jaxlib": lambda: version("jaxlib"),
    "heyoka": lambda: version("heyoka"),
    "devices": _devices,  # JAX's devices: imports JAX
}


def machine(*fields: str, **given) -> dict:
    """What ran a benchmark, for its report: each of `fields` (platform, processor,
    cpu_count, python, jax, jaxlib, heyoka, devices) in that order, then `given` as is."""
    return {name: _MACHINE[name]() for name in fields} | given


# --- results -----------------------------------------------------------------------------


def read_json(name: str) -> dict:
    """results/`name`, or {} where there is none yet."""
    path = os.path.join(RESULTS, name)
    if not os.path.exists(path):
        return {}
    with open(path) as f:
        return json.load(f)


def write_json(name: str, report) -> str:
    """Write `report` to results/`name` (the folder made if need be); the path."""
    os.makedirs(RESULTS, exist_ok=True)
    path = os.path.join(RESULTS, name)
    with open(path, "w") as f:
        json.dump(report, f, indent=1)
    return path


# --- error measures ----------------------------------------------------------------------


def values_of(r) -> np.ndarray:
    """An EscapeResult's radius, time and revolutions as columns: [n, 3]."""
    return np.stack([np.asarray(getattr(r, q)) for q in QUANTITIES], axis=1)


def max_rel_error(values: np.ndarray, ref: np.ndarray) -> float:
    """The largest relative error over every element (NaN if any is NaN)."""
    return float(np.max(np.abs(values / ref - 1)))


def errors(values, ref) -> dict:
    """Relative errors of radius, time and revolutions and the absolute error of the
    flight-path angle (rad), of `values` against `ref` (mappings of floats or arrays)."""
    out = {q: np.abs(values[q] / ref[q] - 1) for q in QUANTITIES}
    out["flight_path_angle"] = np.abs(values["flight_path_angle"] - ref["flight_path_angle"])
    return out


def errors_with_worst(values: dict, ref: dict) -> dict:
    """`errors` of one trajectory, and the largest of them as `worst`."""
    out = errors(values, ref)
    out["worst"] = max(out.values())
    return out


# --- heyoka ------------------------------------------------------------------------------


def heyoka_system(hy):
    """The seed's arc-length system in the path s (heyoka's time), eps as par[0]; the
    same equations as `escape_jax._physics.reference`."""
    radius, y, time_, theta = hy.make_vars("r", "y", "t", "th")
    w = 2.0 * hy.par[0] * hy.time - 1.0
    v2 = w + 2.0 / radius
    return [
        (radius, y),
        (y, (1.0 - y * y) / radius * (w + 1.0 / radius) / v2),
        (time_, v2**-0.5),
        (theta, hy.sqrt(1.0 - y * y) / radius),
    ]


def over_threads(integrators: list, items: int, run_item, pool=None) -> None:
    """Call `run_item(integrator, i)` for i in range(items), in that order of priority,
    each thread with its own integrator, pulling the next item from a shared queue; on
    `pool`'s threads if given (a `ThreadPoolExecutor` of as many workers as integrators)."""
    if len(integrators) == 1:
        for i in range(items):
            run_item(integrators[0], i)
        return
    queue, lock = iter(range(items)), threading.Lock()

    def work(ta):
        while True:
            with lock:
                i = next(queue, None)
            if i is None:
                return
            run_item(ta, i)

    if pool is not None:
        list(pool.map(work, integrators))
        return
    with ThreadPoolExecutor(max_workers=len(integrators)) as pool:
        list(pool.map(work, integrators))


def heyoka_batch(eps: np.ndarray, tol: float, threads: int = 1):
    """heyoka's batch mode over `eps`: lanes of the SIMD width in sorted eps order, on
    `threads` threads (one integrator each). Returns `run` (which gives the [n, 3] radius,
    time, revolutions) and facts about the set-up."""
    import heyoka as hy

    order = np.argsort(eps)
    sorted_eps = eps[order]
    b = hy.recommended_simd_size()
    n = len(eps)
    chunks = np.concatenate([sorted_eps, np.full(-n % b, sorted_eps[-1])]).reshape(-1, b)
    t0 = time.perf_counter()
    template = hy.taylor_adaptive_batch(
        heyoka_system(hy), state=np.zeros((4, b)), pars=np.ones((1, b)), tol=tol
    )
    build = time.perf_counter() - t0
    integrators = [template] + [copy.deepcopy(template) for _ in range(threads - 1)]
    # The same worker threads for every run, as the integrators.
    pool = ThreadPoolExecutor(max_workers=threads) if threads > 1 else None
    out = np.zeros((len(chunks), 3, b))
    steps = np.zeros(len(chunks), dtype=np.int64)
    limit = hy.taylor_outcome.time_limit

    def run_item(ta, i):
        chunk = chunks[i]
        ta.set_time(np.zeros(b))
        ta.state[:] = 0.0
        ta.state[0] = 1.0
        ta.pars[0] = chunk
        ta.propagate_until(0.5 / chunk)
        res = ta.propagate_res
        if any(r[0] != limit for r in res):
            raise RuntimeError(f"heyoka stopped early at eps {chunk}: {res}")
        steps[i] = sum(r[3] for r in res)
        out[i] = ta.state[0], ta.state[2], ta.state[3] / (2 * np.pi)

    def run():
        over_threads(integrators, len(chunks), run_item, pool)
        values = np.empty((n, 3))
        values[order] = out.transpose(0, 2, 1).reshape(-1, 3)[:n]
        return values

    info = {"simd_batch": b, "llvm_build_s": build, "order": template.order, "threads": threads}
    return run, info, steps


def heyoka_batch_timed(eps: np.ndarray, tol: float, repeats: int, threads: int = 1):
    """heyoka's batch mode, timed: values, first time (LLVM build included), warm times,
    facts, and the `run` that was timed."""
    run, info, steps = heyoka_batch(eps, tol, threads)
    values, first, warm, cpu = timed(run, repeats)
    info["steps"] = int(steps.sum())  # the padding lanes of the last batch included
    info["cpu_s"] = cpu
    return values, first + info["llvm_build_s"], warm, info, run


def heyoka_scalar(eps: float, tol: float) -> tuple[dict, float]:
    """heyoka's scalar Taylor integrator (float64) on one trajectory: its radius, time,
    revolutions and flight-path angle, and the median time of warm runs."""
    import heyoka as hy

    ta = hy.taylor_adaptive(heyoka_system(hy), [1.0, 0.0, 0.0, 0.0], pars=[eps], tol=tol)

    def run():
        ta.time = 0.0
        ta.state[:] = [1.0, 0.0, 0.0, 0.0]
        ta.propagate_until(0.5 / eps, max_delta_t=1e30)

    seconds = median_time(run, 3 if eps < 1e-6 else 5)
    radius, yy, tt, theta = ta.state
    values = {
        "radius": radius,
        "time": tt,
        "revolutions": theta / (2 * np.pi),
        "flight_path_angle": float(np.arcsin(yy)),
    }
    return values, seconds


# --- the long-double reference -----------------------------------------------------------

REFERENCE_LD = "reference_ld.json"  # in results/


def escape_ld(eps: float, tol: float) -> dict:
    """One trajectory by heyoka in 80-bit long double to the exact escape path
    S = 1/(2 eps): radius, time, revolutions, flight-path angle (decimal strings with 20
    digits), the outcome, the steps and the wall time."""
    import heyoka as hy

    ld = np.longdouble
    ta = hy.taylor_adaptive(
        heyoka_system(hy),
        np.array([1, 0, 0, 0], dtype=ld),
        pars=np.array([eps], dtype=ld),
        tol=ld(tol),
        fp_type=ld,
        compact_mode=True,
    )
    path = ld(1) / (ld(2) * ld(eps))
    start = time.perf_counter()
    outcome = ta.propagate_until(path, max_delta_t=ld(1e30))
    wall = time.perf_counter() - start
    radius, yy, tt, theta = ta.state
    return {
        "radius": f"{radius:.20e}",
        "time": f"{tt:.20e}",
        "revolutions": f"{theta / (2 * np.pi):.20e}",
        "flight_path_angle": f"{np.arcsin(yy):.20e}",
        "outcome": str(outcome[0]),
        "steps": int(outcome[3]) if len(outcome) > 3 else None,
        "wall_s": wall,
    }


def ld_reference(eps: float) -> dict:
    """The long-double reference at tol 1e-20 (cached in results/reference_ld.json)."""
    cache = read_json(REFERENCE_LD)
    row = cache.get(f"{eps:g}", {}).get("1e-20")
    if row is None:
        row = escape_ld(eps, 1e-20)
        cache.setdefault(f"{eps:g}", {})["1e-20"] = row
        write_json(REFERENCE_LD, cache)
    return {k: float(row[k]) for k in (*QUANTITIES, "flight_path_angle")}


# --- measurements in a fresh process -----------------------------------------------------

BOUNDARY = "import escape_jax as ej, json, time; t0 = time.perf_counter(); " + (
    "res = ej.applicability('delta_v', 0.01, (1e-8, 0.2236)); "
    "print(json.dumps({'seconds': time.perf_counter() - t0, 'intervals': res.intervals}))"
)


def boundary() -> dict:
    """The 1% delta-v boundary of Battin's forms over eps in [1e-8, 0.2236]: in a fresh
    process (compilation included, persistent cache as it is) and warm in this one."""
    import escape_jax as ej

    fresh = run_json([sys.executable, "-c", BOUNDARY])
    t0 = time.perf_counter()
    ej.applicability("delta_v", 0.01, (1e-8, 0.2236))
    warm = time.perf_counter() - t0
    return {"fresh_process_s": fresh["seconds"], "warm_s": warm, "intervals": fresh["intervals"]}


# A fresh process's first `escape_jax.solve` of the standard sweep's grid (sweep_axes(),
# spelt out: nothing but the standard library is loaded before the clock starts, the same
# modules as a benchmark script's), split into import, first and second call.
FIRST_CALL = f"""
import argparse, json, os, platform, statistics, subprocess, sys, tempfile, time

MU = {MU!r}
t0 = time.perf_counter()
import numpy as np

import escape_jax as ej

t1 = time.perf_counter()
a = np.logspace(-4, -1, 100)[:, None]
r0 = np.logspace(np.log10(6.6e6), np.log10(4.2e7), 100)[None, :]
r = ej.solve(a, r0, MU)
np.asarray(r.radius)
t2 = time.perf_counter()
r = ej.solve(a, r0, MU)
np.asarray(r.radius)
t3 = time.perf_counter()
report = dict(
    import_s=t1 - t0,
    first_call_s=t2 - t1,
    second_call_s=t3 - t2,
    total_first_s=t2 - t0,
    radius_sum=float(np.sum(r.radius)),
)
json.dump(report, sys.stdout)
"""


def run_first(rounds: int) -> list[dict]:
    """`FIRST_CALL` with an empty persistent compilation cache (cold), then with the
    cache that run left (warm), `rounds` times; printed and returned."""
    out = []
    for _ in range(rounds):
        with tempfile.TemporaryDirectory() as tmp:
            env = {"ESCAPE_JAX_CACHE_DIR": tmp}
            cold = fresh_process([sys.executable, "-c", FIRST_CALL], env)
            entries = len(os.listdir(tmp))
            warm = fresh_process([sys.executable, "-c", FIRST_CALL], env)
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


# --- the generalised problem's sample box ------------------------------------------------


def general_sample(n: int, seed: int) -> np.ndarray:
    """Rows (eps, kappa, lam, e0, nu0) of the box eps in [1e-5, 1] (log-uniform), kappa in
    [0, 3], lam in [0, 1], e0 in [0, 0.8], nu0 in [0, 2 pi): `n` random points, then the
    corners (kappa, lam, e0 at their ends, nu0 in {0, pi}) at eps = 1e-5, 1e-3 and 1."""
    rng = np.random.default_rng(seed)
    random = np.column_stack(
        [
            10.0 ** rng.uniform(-5.0, 0.0, n),
            rng.uniform(0.0, 3.0, n),
            rng.uniform(0.0, 1.0, n),
            rng.uniform(0.0, 0.8, n),
            rng.uniform(0.0, 2.0 * np.pi, n),
        ]
    )
    corners = np.array(
        list(itertools.product((1e-5, 1e-3, 1.0), (0.0, 3.0), (0.0, 1.0), (0.0, 0.8), (0.0, np.pi)))
    )
    return np.concatenate([random, corners])


def solve_general(p: np.ndarray, tol: float | None, formulation, **kw) -> tuple:
    """Outputs (dict of arrays, NaN where not ok), status, and wall time of one solve of
    the rows `p` of `general_sample`, dimensionless (mu = r0 = 1).

    `tol=None`: the default tolerances."""
    import jax

    import escape_jax as ej

    kappa = p[:, 1]
    c = np.where(kappa > 0, 1.0 / np.where(kappa > 0, kappa, 1.0), np.inf)
    if tol is not None:
        kw = {"rtol": tol, "atol": tol, **kw}
    t0 = time.perf_counter()
    r = ej.solve(
        p[:, 0], 1.0, 1.0, exhaust_velocity=c, v_inf=p[:, 2], eccentricity=p[:, 3],
        true_anomaly=p[:, 4], formulation=formulation, throw=False, bucket_size=4, **kw,
    )  # fmt: skip
    jax.block_until_ready(r)
    wall = time.perf_counter() - t0
    out = {q: np.asarray(getattr(r, q), float) for q in GENERAL_OUTPUTS}
    out["num_steps"] = np.asarray(r.num_steps)
    return out, np.asarray(r.status), wall


def general_errors(test: dict, ref: dict) -> dict[str, np.ndarray]:
    """Relative errors of `GENERAL_QUANTITIES` (absolute where the reference is 0) and the
    absolute error of the flight-path angle."""
    out = {}
    for q in GENERAL_QUANTITIES:
        diff = np.abs(test[q] - ref[q])
        out[q] = np.where(ref[q] != 0, diff / np.abs(np.where(ref[q] != 0, ref[q], 1.0)), diff)
    out["flight_path_angle"] = np.abs(test["flight_path_angle"] - ref["flight_path_angle"])
    return out
