"""Accuracy envelope of `escape_jax.solve` at its default tolerances.

For eps log-spaced over [1e-6, 1e3], compares the default solve (Dopri8, rtol = atol =
1e-13, the seed's arc-length system) with three references:

- the same system at rtol = atol = 1e-15 (Dopri8),
- the independent Cartesian time-domain formulation with its zero-energy event
  (rtol = atol = 1e-14),
- scipy's `solve_ivp` DOP853 at rtol = atol = 1e-13 on the seed's system in arc
  length (only where it finishes in reasonable time: eps >= --scipy-min).

Prints, per eps, the largest relative error of radius, time, delta_v (= eps T, the same
relative error as time), revolutions, and the absolute error of the flight-path angle,
and writes them to benchmarks/results/accuracy.json.

    python benchmarks/accuracy.py [--n 19] [--scipy-min 1e-5]
"""

import argparse
import json
import platform
import time

import numpy as np
from _common import errors, QUANTITIES, write_json  # this folder is on sys.path

import escape_jax as ej
from escape_jax._physics.reference import scipy_escape


def as_ref(r: ej.EscapeResult) -> dict[str, np.ndarray]:
    return {k: np.asarray(v) for k, v in r.to_dict().items()}


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--n", type=int, default=19)
    parser.add_argument("--scipy-min", type=float, default=1e-5)
    args = parser.parse_args()
    eps = np.logspace(-6, 3, args.n)
    t0 = time.perf_counter()
    default = ej.solve(eps, 1.0, 1.0)
    t_default = time.perf_counter() - t0
    tight = ej.solve(eps, 1.0, 1.0, rtol=1e-15, atol=1e-15, max_steps=2**26)
    cart = ej.solve(
        eps, 1.0, 1.0, formulation=ej.Cartesian(), rtol=1e-14, atol=1e-14, max_steps=2**26
    )
    got = as_ref(default)
    refs = {
        "arc_length_1e-15": errors(got, as_ref(tight)),
        "cartesian_1e-14": errors(got, as_ref(cart)),
    }
    sc = {q: np.full(eps.shape, np.nan) for q in (*QUANTITIES, "flight_path_angle")}
    for i, e in enumerate(eps):
        if e >= args.scipy_min:
            ref = scipy_escape(float(e))
            for q in sc:
                sc[q][i] = ref[q]
    refs["scipy_dop853_1e-13"] = errors(got, sc)

    print(f"default solve of {eps.size} eps: {t_default:.1f} s (incl. compilation)")
    header = f"{'eps':>9} {'steps':>8} " + " ".join(f"{n:>26}" for n in refs)
    print(header)
    print(f"{'':>18} " + " ".join(f"{'rel R,T,N | abs gamma':>26}" for _ in refs))
    for i, e in enumerate(eps):
        cells = []
        for err in refs.values():
            rel = max(err[q][i] for q in QUANTITIES)
            cells.append(f"{rel:11.1e} | {err['flight_path_angle'][i]:9.1e}")
        print(f"{e:9.2e} {int(default.num_steps[i]):8d} " + " ".join(f"{c:>26}" for c in cells))
    worst = {name: {q: float(np.nanmax(v)) for q, v in err.items()} for name, err in refs.items()}
    print("worst over the range:", json.dumps(worst, indent=1))
    out = {
        "machine": platform.platform(),
        "processor": platform.processor(),
        "eps": eps.tolist(),
        "num_steps": np.asarray(default.num_steps).tolist(),
        "errors": {n: {q: v.tolist() for q, v in e.items()} for n, e in refs.items()},
        "worst": worst,
    }
    write_json("accuracy.json", out)


if __name__ == "__main__":
    main()
