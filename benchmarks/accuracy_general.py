"""Accuracy envelope of the generalised `escape_jax.solve` at its default tolerances.

Dimensionless (mu = r0 = 1, so a = eps, exhaust_velocity = 1/kappa, v_inf = lambda),
over the box eps in [1e-5, 1] (log-uniform), kappa = v0/c in [0, 3], lambda = v_inf/v0
in [0, 1], e0 in [0, 0.8], nu0 in [0, 2 pi): `--n` random points (fixed `--seed`) plus
the box's corners (kappa in {0, 3}, lambda in {0, 1}, e0 in {0, 0.8}, nu0 in {0, pi}:
periapsis and apoapsis) at eps = 1e-5, 1e-3 and 1.

The default solve (the Energy formulation through the fast general engine, Dopri8, each
trajectory's tolerance from `tolerance_for_accuracy_general` for 1e-9, at most 1e-13) is
compared with two references:

- the same Energy formulation through diffrax at rtol = atol = 1e-15 (its agreement with
  itself at 1e-14 is reported too, to show that the reference has converged),
- the independent generalised Cartesian run (time domain, mass flow, an event at the
  target energy) at rtol = atol = `--cartesian-tol` (1e-14), for the points with
  eps >= `--cartesian-eps-min`.

The diffrax engine at its default tolerances (uniform 1e-13, the generalised solve's
default before the fast engine) is compared with the first reference too.

Per output: relative error of path, radius, time, delta_v, revolutions and
propellant_fraction (absolute where the reference is 0, i.e. kappa = 0), absolute error
of the flight-path angle in rad; the worst over the sample and its parameters. Elements
that a run does not return (status not ok) are counted and left out of the comparison.
Writes benchmarks/results/accuracy_general.json.

    python benchmarks/accuracy_general.py [--n 60] [--seed 0] [--cartesian-eps-min 0]
        [--cartesian-tol 1e-14]
"""

import argparse
import json
import platform

import jax
import numpy as np
from _common import (  # this folder is on sys.path when run as a script
    general_errors,
    GENERAL_OUTPUTS,
    general_sample,
    solve_general,
    write_json,
)

import escape_jax as ej


TARGET = 1e-9  # relative, and rad for the flight-path angle
PARAMS = ("eps", "kappa", "lam", "e0", "nu0")


def worst(err: dict[str, np.ndarray], p: np.ndarray) -> dict:
    res = {}
    for q, e in err.items():
        if np.all(np.isnan(e)):
            res[q] = {"error": None}
            continue
        i = int(np.nanargmax(e))
        res[q] = {
            "error": float(e[i]),
            "index": i,
            **{k: float(v) for k, v in zip(PARAMS, p[i])},
            "met": bool(e[i] <= TARGET),
        }
    return res


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--n", type=int, default=60)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--cartesian-eps-min", type=float, default=0.0)
    parser.add_argument("--cartesian-tol", type=float, default=1e-14)
    args = parser.parse_args()
    p = general_sample(args.n, args.seed)
    big = 2**26
    default, st_default, t_default = solve_general(p, None, ej.ArcLength())
    old, st_old, t_old = solve_general(p, None, ej.ArcLength(), engine="diffrax")
    tight, st_tight, t_tight = solve_general(
        p, 1e-15, ej.ArcLength(), max_steps=big, engine="diffrax"
    )
    mid, st_mid, t_mid = solve_general(p, 1e-14, ej.ArcLength(), max_steps=big, engine="diffrax")
    cmask = p[:, 0] >= args.cartesian_eps_min
    ctol = args.cartesian_tol
    cart, st_cart_sub, t_cart = solve_general(p[cmask], ctol, ej.Cartesian(), max_steps=big)
    st_cart = np.full(len(p), -1)
    st_cart[cmask] = st_cart_sub
    cart = {q: np.full(len(p), np.nan) for q in cart} | {
        q: _scatter(v, cmask) for q, v in cart.items()
    }

    cname = f"cartesian_{ctol:g}"
    refs = {
        "energy_1e-15": general_errors(default, tight),
        cname: general_errors(default, cart),
    }
    diffrax_default = general_errors(old, tight)  # the diffrax engine at uniform 1e-13
    converged = general_errors(mid, tight)  # the reference against itself at 1e-14
    statuses = {
        "default": st_default,
        "diffrax_1e-13": st_old,
        "energy_1e-15": st_tight,
        "energy_1e-14": st_mid,
        cname: st_cart,
    }
    failures = {
        name: [
            {"index": int(i), "status": ej.Status(int(s[i])).name}
            | {k: float(v) for k, v in zip(PARAMS, p[i])}
            for i in np.flatnonzero((s != 0) & (s != -1))
        ]
        for name, s in statuses.items()
    }

    print(f"{len(p)} points ({args.n} random, seed {args.seed}, + {len(p) - args.n} corners)")
    print(
        f"wall time (incl. compilation): default {t_default:.1f} s, diffrax 1e-13 "
        f"{t_old:.1f} s, 1e-15 {t_tight:.1f} s, 1e-14 {t_mid:.1f} s, Cartesian {ctol:g} "
        f"{t_cart:.1f} s ({int(cmask.sum())} points)"
    )
    print(
        f"steps of the default solve: median {int(np.median(default['num_steps'])):,}, "
        f"max {int(default['num_steps'].max()):,}, total {int(default['num_steps'].sum()):,} "
        f"(diffrax at 1e-13: total {int(old['num_steps'].sum()):,})"
    )
    for name, f in failures.items():
        if f:
            print(f"{name}: {len(f)} element(s) not returned:", json.dumps(f))

    w = {name: worst(err, p) for name, err in refs.items()}
    w["diffrax_1e-13_vs_1e-15"] = worst(diffrax_default, p)
    w["energy_1e-14_vs_1e-15"] = worst(converged, p)
    head = f"{'output':>20} " + " ".join(f"{n:>22}" for n in w)
    print(head)
    for q in GENERAL_OUTPUTS:
        cells = []
        for res in w.values():
            e = res[q]["error"]
            cells.append(f"{'n/a':>22}" if e is None else f"{e:22.2e}")
        print(f"{q:>20} " + " ".join(cells))
    print("where (eps, kappa, lam, e0, nu0) of the worst errors:")
    for name, res in w.items():
        for q in GENERAL_OUTPUTS:
            r = res[q]
            if r["error"] is not None:
                at = ", ".join(f"{r[k]:.3g}" for k in PARAMS)
                print(f"  {name:>22} {q:>20}: {r['error']:.2e} at ({at})")
    met = {
        name: all(r["error"] is None or r["met"] for r in res.values())
        for name, res in w.items()
        if name in refs
    }
    print(f"target {TARGET:g} (relative; rad for the flight-path angle) met:", met)
    over = {
        name: [
            {"index": int(i), **{k: float(v) for k, v in zip(PARAMS, p[i])}}
            | {q: float(err[q][i]) for q in GENERAL_OUTPUTS if err[q][i] > TARGET}
            for i in np.flatnonzero(np.any([err[q] > TARGET for q in GENERAL_OUTPUTS], axis=0))
        ]
        for name, err in {**refs, "diffrax_1e-13_vs_1e-15": diffrax_default}.items()
    }
    for name, rows in over.items():
        print(f"{name}: {len(rows)} of {len(p)} point(s) over the target")
        for row in rows:
            at = ", ".join(f"{row[k]:.3g}" for k in PARAMS)
            bad = ", ".join(f"{q} {v:.2e}" for q, v in row.items() if q in GENERAL_OUTPUTS)
            print(f"    ({at}): {bad}")

    out = {
        "machine": platform.platform(),
        "processor": platform.processor(),
        "devices": [str(d) for d in jax.devices()],
        "seed": args.seed,
        "n_random": args.n,
        "cartesian_eps_min": args.cartesian_eps_min,
        "cartesian_tol": ctol,
        "params": PARAMS,
        "points": p.tolist(),
        "num_steps": default["num_steps"].tolist(),
        "num_steps_diffrax_1e-13": old["num_steps"].tolist(),
        "wall_s": {
            "default": t_default,
            "diffrax_1e-13": t_old,
            "energy_1e-15": t_tight,
            "energy_1e-14": t_mid,
            cname: t_cart,
        },
        "failures": failures,
        "errors": {
            n: {q: [None if np.isnan(x) else float(x) for x in v] for q, v in e.items()}
            for n, e in {
                **refs,
                "diffrax_1e-13_vs_1e-15": diffrax_default,
                "energy_1e-14_vs_1e-15": converged,
            }.items()
        },
        "worst": w,
        "target": TARGET,
        "target_met": met,
        "over_target": over,
    }
    write_json("accuracy_general.json", out)


def _scatter(values: np.ndarray, mask: np.ndarray) -> np.ndarray:
    full = np.full(mask.shape, np.nan)
    full[mask] = values
    return full


if __name__ == "__main__":
    main()
