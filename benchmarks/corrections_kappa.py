"""The shipped finite-exhaust-velocity forms against the solver, on pairs the fit never saw.

Dimensionless (mu = r0 = 1: a = eps, exhaust_velocity = 1/kappa), circular start, zero
target energy. `--n` pairs (eps log-uniform in [1e-5, 0.1], kappa uniform in [0, 2],
seed `--seed`; the fit used seeds 0 and 1) plus the edges of the range, where a fitted
series is least constrained: eps = 0.1 and eps = 1e-5 at 21 kappa from 0 to 2, and
kappa = 0 and kappa = 2 at 41 eps from 1e-3 to 0.1. Also the kappa = 0 limit against
the constant-acceleration forms (`escape_jax.corrected` without an exhaust velocity) at
200 log-spaced eps. Worst |relative error| per quantity (the propellant fraction:
absolute) and where. Writes benchmarks/results/corrections_kappa.json.

    python benchmarks/corrections_kappa.py [--n 300] [--seed 7]
"""

import argparse
import platform
import time

import jax
import numpy as np
from _common import write_json  # this folder is on sys.path when run as a script

import escape_jax as ej
from escape_jax._workflows.fit_model import exact, sample_pairs


QUANTITIES = ("path", "radius", "time", "delta_v", "revolutions")


def edges():
    kappa, eps = np.linspace(0.0, 2.0, 21), np.geomspace(1e-3, 0.1, 41)
    e = np.concatenate([np.full(21, 0.1), np.full(21, 1e-5), eps, eps])
    k = np.concatenate([kappa, kappa, np.zeros(41), np.full(41, 2.0)])
    return e, k


def worst(c, eps, kappa):
    y = exact(eps, kappa)
    m = {q: np.asarray(v) for q, v in c.dimensionless(eps, kappa).items()}
    out = {}
    for q in QUANTITIES:
        err = np.abs((y[q] - m[q]) / y[q])
        i = int(np.argmax(err))
        out[q] = {"error": float(err[i]), "eps": float(eps[i]), "kappa": float(kappa[i])}
    err = np.abs(y["propellant_fraction"] - m["propellant_fraction"])
    i = int(np.argmax(err))
    out["propellant_fraction (absolute)"] = {
        "error": float(err[i]),
        "eps": float(eps[i]),
        "kappa": float(kappa[i]),
    }
    return out


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=300)
    parser.add_argument("--seed", type=int, default=7)
    args = parser.parse_args()
    c = ej.default_kappa_corrections()
    t0 = time.perf_counter()
    fresh = sample_pairs(args.n, c.eps_range, c.kappa_range, args.seed)
    results = {"fresh": worst(c, *fresh), "edges": worst(c, *edges())}
    eps = np.geomspace(*c.eps_range, 200)
    k0 = c.dimensionless(eps, np.zeros_like(eps))
    const = ej.default_corrections().dimensionless(eps)
    num = exact(eps)
    limit = {}
    for q in QUANTITIES:
        limit[q] = {
            "vs_constant_acceleration_forms": float(
                np.max(np.abs(np.asarray(k0[q]) / np.asarray(const[q]) - 1))
            ),
            "vs_solver": float(np.max(np.abs(np.asarray(k0[q]) / num[q] - 1))),
        }
    results["kappa_0"] = limit
    seconds = time.perf_counter() - t0
    for name in ("fresh", "edges"):
        print(f"{name}:")
        for q, r in results[name].items():
            print(f"  {q:<32}{r['error']:.2e}  at eps {r['eps']:.3g}, kappa {r['kappa']:.3g}")
    print("kappa = 0 against the constant-acceleration forms / the solver:")
    for q, r in limit.items():
        print(f"  {q:<12}{r['vs_constant_acceleration_forms']:.2e} / {r['vs_solver']:.2e}")
    print(f"{seconds:.0f} s")
    out = {
        "machine": platform.platform(),
        "processor": platform.processor(),
        "devices": [str(d) for d in jax.devices()],
        "seed": args.seed,
        "n": args.n,
        "eps_range": list(c.eps_range),
        "kappa_range": list(c.kappa_range),
        "wall_s": seconds,
        **results,
    }
    write_json("corrections_kappa.json", out)


if __name__ == "__main__":
    main()
