"""Calibration of the fast general engine's tolerance law (`tolerance_for_accuracy_general`).

On the sample of `accuracy_general.py` (`--n` random points, fixed `--seed`, plus the
box's corners), the fast general engine runs at uniform tolerances from 1e-6 to 1e-15
and is compared with the Energy formulation through diffrax at rtol = atol = 1e-15 (the
worst of the relative errors of path, radius, time, delta_v, revolutions and propellant
fraction, and the absolute error of the flight-path angle, per point). For each
accuracy `A` from 1e-6 to 1e-12 and each point, `tol*` is the largest tolerance whose
error stays below `A` (log-log interpolation between the measured tolerances, on the
error's running maximum so that a lucky tolerance does not count); the law must stay
below it. Printed per accuracy: the worst ratio `law / tol*` (below 1 means the law
meets `A` at every point; the margin is `1/ratio` in tolerance) and where it occurs.

Uniform 1e-13 is left out: at the default tolerances the fast engine runs the law itself.

    python benchmarks/calibrate_general.py [--n 60] [--seed 0]

Writes benchmarks/results/calibrate_general.json.
"""

import argparse
import time

import numpy as np
from _common import (  # this folder is on sys.path when run as a script
    general_errors,
    general_sample,
    solve_general,
    write_json,
)

import escape_jax as ej
from escape_jax._physics import estimates as _general


TOLS = (1e-6, 1e-7, 3e-8, 1e-8, 1e-9, 1e-10, 3e-11, 1e-11, 3e-12, 1e-12, 3e-13, 3e-14, 1e-14, 1e-15)
ACCURACIES = (1e-6, 1e-7, 1e-8, 1e-9, 1e-10, 1e-11, 1e-12)


def tol_star(tols: np.ndarray, err: np.ndarray, target: float) -> float:
    """The largest tolerance whose (running-maximum) error is below `target`."""
    env = np.maximum.accumulate(err)  # tols ascending
    ok = env <= target
    if ok.all():
        return np.inf
    if not ok.any():
        return np.nan
    j = int(np.argmax(~ok))
    x0, x1 = np.log(tols[j - 1]), np.log(tols[j])
    y0, y1 = np.log(env[j - 1]), np.log(env[j])
    return float(np.exp(x0 + (np.log(target) - y0) * (x1 - x0) / (y1 - y0)))


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--n", type=int, default=60)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    p = general_sample(args.n, args.seed)
    t0 = time.perf_counter()
    ref, status, _ = solve_general(p, 1e-15, ej.ArcLength(), max_steps=2**26, engine="diffrax")
    assert np.all(status == 0), "the reference did not return every point"
    print(f"{len(p)} points; reference (diffrax, 1e-15): {time.perf_counter() - t0:.0f} s")
    tols = np.array(sorted(TOLS))
    worst = np.zeros((len(p), len(tols)))
    steps = np.zeros((len(p), len(tols)), dtype=np.int64)
    for k, tol in enumerate(tols):
        t0 = time.perf_counter()
        out, status, _ = solve_general(p, tol, ej.ArcLength(), max_steps=2**26, engine="fast")
        err = general_errors(out, ref)
        worst[:, k] = np.nanmax(np.stack(list(err.values())), axis=0)
        worst[status != 0, k] = np.inf
        steps[:, k] = out["num_steps"]
        print(
            f"  fast at {tol:.0e}: worst {np.max(worst[:, k]):.1e}, "
            f"{time.perf_counter() - t0:.0f} s, {int(np.sum(status != 0))} not returned"
        )
    revs = np.asarray(_general.estimated_revolutions_general(*p.T))
    table = {}
    print(f"\n{'accuracy':>9} {'law/tol* worst':>15}  at (eps, kappa, lam, e0, nu0), N")
    for acc in ACCURACIES:
        star = np.array([tol_star(tols, worst[i], acc) for i in range(len(p))])
        law = np.asarray(_general.tolerance_for_accuracy_general(*p.T, acc))
        ratio = law / star
        i = int(np.nanargmax(ratio))
        table[f"{acc:g}"] = {
            "worst_ratio": float(ratio[i]),
            "at": p[i].tolist(),
            "revolutions": float(revs[i]),
            "unreachable": int(np.sum(np.isnan(star))),
            "law": law.tolist(),
            "tol_star": [None if not np.isfinite(x) else float(x) for x in star],
        }
        at = ", ".join(f"{x:.3g}" for x in p[i])
        print(f"{acc:>9.0e} {ratio[i]:>15.2f}  ({at}), N = {revs[i]:,.0f}")
    unreachable = {a: t["unreachable"] for a, t in table.items() if t["unreachable"]}
    if unreachable:
        print(f"points no tolerance down to {tols[0]:g} brings below the accuracy: {unreachable}")
    out = {
        "seed": args.seed,
        "n_random": args.n,
        "points": p.tolist(),
        "tols": tols.tolist(),
        "worst_error": worst.tolist(),
        "num_steps": steps.tolist(),
        "accuracies": table,
    }
    write_json("calibrate_general.json", out)


if __name__ == "__main__":
    main()
