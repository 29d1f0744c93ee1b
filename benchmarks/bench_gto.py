"""Spirals from GTO: escape_jax (auto: macro steps from elliptic starts where cheaper)
against its own direct engine and heyoka's batch mode, one core each.

From the perigee of a 6,678 x 42,164 km GTO to C3 = 1 km^2/s^2, thrust along the
velocity, Earth:

1. **The GTO grid**: 20 x 20, thrust/mass 3e-5 .. 1e-3 m/s^2 times Isp 1000 .. 3000 s
   (eps 3.4e-6 .. 1.1e-4 at perigee).
2. **The low-thrust grid**: 6 x 6, thrust/mass 1e-6 .. 3e-5 m/s^2, same Isp (eps 1.1e-7
   .. 3.4e-6; up to 30,000 revolutions). `--low N` subsamples it to N x N.
3. **One trajectory** at eps 1e-5, 1e-6, 1e-7 (perigee), Isp 2000 s.

escape_jax runs at its defaults (`engine="auto"`, accuracy 1e-9) and with
`engine="fast"` (direct integration); heyoka (`taylor_adaptive_batch`, SIMD lanes, one
thread) integrates the energy system in `sigma` with `eps theta` and `eps t` as states
(every state O(1): its error control acts on the state's norm) at `--heyoka-tol`.
Errors against escape_jax's direct engine at `accuracy=1e-12` (its tolerance law,
calibrated against long-double references; `benchmarks/accuracy_general.py`).

    python benchmarks/bench_gto.py [--repeats 3] [--low 6] [--heyoka-tol 1e-15]

Writes benchmarks/results/bench_gto.json.
"""

import argparse
import statistics
import time

import numpy as np
from _common import machine, write_json  # this folder is on sys.path when run as a script


MU = 3.986004418e14
PERIGEE, APOGEE = 6678e3, 42164e3
G0 = 9.80665
C3 = 1e6
OUTPUTS = ("radius", "time", "delta_v", "revolutions")


def grid(a_range, n_a, n_isp):
    a = np.logspace(np.log10(a_range[0]), np.log10(a_range[1]), n_a)
    isp = np.linspace(1000.0, 3000.0, n_isp)
    a, isp = np.meshgrid(a, isp, indexing="ij")
    return a.ravel(), isp.ravel()


def solve(a, isp, repeats, **kw):
    import escape_jax as ej

    orbit = ej.Orbit(perigee=PERIGEE, apogee=APOGEE)

    def run():
        r = ej.solve(a, **orbit, exhaust_velocity=isp * G0, c3=C3, throw=False, **kw)
        r.time.block_until_ready()
        return r

    t = time.perf_counter()
    r = run()
    first = time.perf_counter() - t
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        r = run()
        times.append(time.perf_counter() - t)
    values = {q: np.asarray(getattr(r, q)) for q in (*OUTPUTS, "flight_path_angle")}
    return values, {
        "first_s": first,
        "median_s": statistics.median(times) if times else first,
        "steps": int(np.asarray(r.num_steps).sum()),
        "ok": int((np.asarray(r.status) == 0).sum()),
    }


def heyoka_run(a, isp, tol, repeats):
    """heyoka's batch mode on the energy system (sorted by cost, SIMD lanes, 1 thread)."""
    import heyoka as hy

    r0 = PERIGEE
    v0 = np.sqrt(MU / r0)
    e0 = (APOGEE - PERIGEE) / (APOGEE + PERIGEE)
    eps = a * r0**2 / MU
    kappa = v0 / (isp * G0)
    energy0 = -(1.0 - e0 * e0) / (2.0 * (1.0 + e0))
    span = 0.5 * C3 / v0**2 - energy0
    r, th, g, w, t = hy.make_vars("r", "th", "g", "w", "t")
    p_eps, p_kappa, p_e0, p_span = hy.par[0], hy.par[1], hy.par[2], hy.par[3]
    energy = p_e0 + p_span * hy.time
    v2 = 2.0 * (energy + 1.0 / r)
    mass = hy.exp(-p_kappa * w)  # m/m0; 1/a = mass/eps
    sys = [
        (r, p_span * hy.sin(g) * mass / p_eps),
        (th, p_span * hy.cos(g) * mass / r),  # eps theta
        (g, p_span * (1.0 - 1.0 / (r * v2)) * hy.cos(g) * mass / (r * p_eps)),
        (w, p_span * v2**-0.5),
        (t, p_span * mass * v2**-0.5),  # eps t
    ]
    b = hy.recommended_simd_size()
    order = np.argsort(eps)
    n = len(eps)
    pad = -n % b
    idx = np.concatenate([order, np.full(pad, order[-1])]).reshape(-1, b)
    ta = hy.taylor_adaptive_batch(sys, state=np.zeros((5, b)), pars=np.ones((4, b)), tol=tol)
    gamma0 = 0.0  # perigee

    def run():
        out = np.zeros((n, 5))
        for chunk in idx:
            ta.set_time(np.zeros(b))
            ta.state[:] = 0.0
            ta.state[0] = 1.0
            ta.state[2] = gamma0
            ta.pars[0] = eps[chunk]
            ta.pars[1] = kappa[chunk]
            ta.pars[2] = energy0
            ta.pars[3] = span
            ta.propagate_until(1.0)
            s = ta.state
            out[chunk] = np.stack([s[0], s[4], s[3], s[1], s[2]], axis=1)
        return out

    t0 = time.perf_counter()
    out = run()
    first = time.perf_counter() - t0
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = run()
        times.append(time.perf_counter() - t0)
    values = {
        "radius": out[:, 0] * r0,
        "time": out[:, 1] / eps * r0 / v0,
        "delta_v": out[:, 2] * v0,
        "revolutions": out[:, 3] / eps / (2 * np.pi),
        "flight_path_angle": out[:, 4],
    }
    return values, {"first_s": first, "median_s": statistics.median(times), "tol": tol}


def worst(values, ref):
    rel = max(float(np.max(np.abs(values[q] / ref[q] - 1))) for q in OUTPUTS)
    ang = float(np.max(np.abs(values["flight_path_angle"] - ref["flight_path_angle"])))
    return max(rel, ang)


def compare(label, a, isp, repeats, heyoka_tols, skip):
    ref, _ = solve(a, isp, 0, engine="fast", accuracy=1e-12, max_steps=2**27)
    row = {"n": len(a)}
    for name, kw in (("auto", {}), ("direct", {"engine": "fast"})):
        values, info = solve(a, isp, repeats, max_steps=2**27, **kw)
        row[name] = info | {"error": worst(values, ref)}
    if "heyoka" not in skip:
        for tol in heyoka_tols:
            values, info = heyoka_run(a, isp, tol, repeats)
            row[f"heyoka_{tol:g}"] = info | {"error": worst(values, ref)}
    print(label)
    for k, v in row.items():
        if isinstance(v, dict):
            ratio = row["direct"]["median_s"] / v["median_s"]
            seconds, error = v["median_s"], v["error"]
            print(f"  {k:14s} {seconds:8.3f} s  error {error:.1e}  direct/this {ratio:6.2f}")
    for k, v in row.items():
        if k.startswith("heyoka"):
            print(f"  auto vs {k}: {v['median_s'] / row['auto']['median_s']:.2f}x faster")
    return row


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--low", type=int, default=6)
    parser.add_argument("--heyoka-tol", default="1e-15,1e-14")
    parser.add_argument("--skip", default="")
    args = parser.parse_args()
    skip = set(args.skip.split(","))
    tols = [float(t) for t in args.heyoka_tol.split(",")]
    report = {"machine": machine()}
    if "gto" not in skip:
        a, isp = grid((3e-5, 1e-3), 20, 20)
        report["gto_20x20"] = compare("GTO grid 20 x 20", a, isp, args.repeats, tols, skip)
    if "low" not in skip:
        a, isp = grid((1e-6, 3e-5), args.low, args.low)
        label = f"low-thrust grid {args.low} x {args.low}" + (
            " (of 6 x 6)" if args.low != 6 else ""
        )
        report["low_thrust"] = compare(label, a, isp, args.repeats, tols, skip)
    if "single" not in skip:
        rows = {}
        for eps in (1e-5, 1e-6, 1e-7):
            a = np.array([eps * MU / PERIGEE**2])
            isp = np.array([2000.0])
            rows[f"{eps:g}"] = compare(
                f"one trajectory at eps {eps:g}", a, isp, args.repeats, [tols[0]], skip | {"heyoka"}
            )
        base, direct = (rows["1e-05"][k]["median_s"] for k in ("auto", "direct"))
        for k, v in rows.items():
            auto, slow = v["auto"]["median_s"] / base, v["direct"]["median_s"] / direct
            print(f"  eps {k}: auto {auto:.1f}x the time at 1e-5 (direct: {slow:.1f}x)")
        report["single"] = rows
    print(write_json("bench_gto.json", report))


if __name__ == "__main__":
    main()
