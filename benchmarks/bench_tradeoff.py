"""The propellant-time trade over a grid of spacecraft from GTO, with progress.

`escape_jax.tradeoff` over an `--n` x `--n` grid of (thrust, Isp) on 1,000 kg from the
perigee of a 6,678 x 42,164 km GTO to C3 = 0, coasting while the apoapsis is below the
Moon's distance: the least propellant that escapes within a year. The thrust runs from
0.3 to 3 N (3e-4 to 3e-3 m/s^2: 150 to 1,500 revolutions with narrow arcs), the Isp
from 1,000 to 4,000 s. Two settings: the defaults (16 samples, 8 more in the window, 3
teeth, 8 polish steps, xtol 1e-4), and a survey (`--survey`: 8 samples, 4, the frontier
pair only, 2 steps, xtol 1e-3).

A hand check of two grid points: the optimum's solve is repeated alone, and a dense
scan of the half-width around it (`--check 64` points over the window of two sample
spacings below the optimum, where a better feasible half-width would lie) must find no
feasible point with less propellant.

    python benchmarks/bench_tradeoff.py [--n 50] [--survey] [--check 64]

Writes benchmarks/results/bench_tradeoff.json.
"""

import argparse
import time

import numpy as np
from _common import machine, write_json  # this folder is on sys.path when run as a script


PERIGEE, APOGEE, MASS = 6678e3, 42164e3, 1000.0
THRUST, ISP = (0.3, 3.0), (1000.0, 4000.0)
LIMIT, MAX_APOAPSIS = 365.25 * 86400.0, 384.4e6
SURVEY = dict(samples=8, refine=4, teeth=1, polish_steps=2, xtol=1e-3)


def grid(n: int):
    thrust = np.geomspace(*THRUST, n)
    isp = np.linspace(*ISP, n)
    return np.meshgrid(thrust, isp, indexing="ij")


def hand_check(ej, t, i, j, thrust, isp, points: int) -> dict:
    """The optimum at grid point (i, j) against a dense scan below it."""
    gto = ej.Orbit(perigee=PERIGEE, apogee=APOGEE)
    kw = dict(**gto, exhaust_velocity=isp[i, j] * 9.80665, c3=0.0)
    w = float(t.half_width[i, j])
    law = ej.PerigeeArcs(w, max_apoapsis=MAX_APOAPSIS)
    alone = ej.solve(thrust[i, j] / MASS, **kw, throttle=law)
    step = (t.front.half_width[1] - t.front.half_width[0]) * 2
    widths = np.linspace(max(w - step, t.front.half_width[0]), w + 0.25 * step, points)
    scan = ej.solve(thrust[i, j] / MASS, **kw, throw=False,
                    throttle=ej.PerigeeArcs(widths, max_apoapsis=MAX_APOAPSIS))  # fmt: skip
    ok = (np.asarray(scan.status) == 0) & (np.asarray(scan.time) <= LIMIT)
    best = float(np.min(np.asarray(scan.propellant_fraction)[ok])) if ok.any() else None
    return {
        "thrust": float(thrust[i, j]),
        "isp": float(isp[i, j]),
        "half_width": w,
        "propellant_fraction": float(t.solution.propellant_fraction[i, j]),
        "time_days": float(t.solution.time[i, j]) / 86400,
        "alone_propellant_fraction": float(alone.propellant_fraction),
        "scan_points": points,
        "scan_best_feasible_propellant_fraction": best,
        "beaten_by_scan": best is not None and best < float(t.solution.propellant_fraction[i, j]),
    }


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--n", type=int, default=50)
    p.add_argument("--survey", action="store_true")
    p.add_argument("--check", type=int, default=64)
    args = p.parse_args()
    import escape_jax as ej

    thrust, isp = grid(args.n)
    gto = ej.Orbit(perigee=PERIGEE, apogee=APOGEE)
    settings = SURVEY if args.survey else {}
    t0 = time.perf_counter()
    t = ej.tradeoff(thrust / MASS, isp=isp, **gto, c3=0.0, time_limit=LIMIT,
                    max_apoapsis=MAX_APOAPSIS, progress=True, **settings)  # fmt: skip
    wall = time.perf_counter() - t0
    status = np.asarray(t.status)
    spent = np.asarray(t.solution.propellant_fraction)
    print(f"{args.n} x {args.n} grid, {'survey' if args.survey else 'defaults'}: {wall:.0f} s, "
          f"{int(np.sum(t.evaluations))} solves, {int((status == 0).sum())} found")  # fmt: skip
    print(f"  propellant {np.nanmin(spent):.1%} to {np.nanmax(spent):.1%} of the mass")
    n = args.n
    checks = [hand_check(ej, t, i, j, thrust, isp, args.check)
              for i, j in ((n // 4, n // 4), (3 * n // 4, n // 2))]  # fmt: skip
    for c in checks:
        best = c["scan_best_feasible_propellant_fraction"]
        print(f"  hand check at {c['thrust']:.3g} N, Isp {c['isp']:.0f} s: "
              f"{c['propellant_fraction']:.4%} (alone {c['alone_propellant_fraction']:.4%}); "
              f"best of a {c['scan_points']}-point scan "
              + ("none feasible" if best is None else f"{best:.4%}"))  # fmt: skip
    write_json("bench_tradeoff.json", {
        "machine": machine("platform", "processor", "cpu_count", "jax"),
        "n": n, "settings": settings or "defaults", "wall_s": wall,
        "solves": int(np.sum(t.evaluations)), "found": int((status == 0).sum()),
        "unreachable": int((status == ej.Status.unreachable_target).sum()),
        "propellant_fraction": {"min": float(np.nanmin(spent)), "max": float(np.nanmax(spent))},
        "hand_checks": checks,
    })  # fmt: skip


if __name__ == "__main__":
    main()
