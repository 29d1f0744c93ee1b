"""An independent high-precision reference for small eps: heyoka in extended precision.

The seed's arc-length system (the same equations as `escape_jax._physics.reference`, written
for heyoka's Taylor integrator) in 80-bit long double (`numpy.longdouble`, 64-bit
mantissa, 1.1e-19 unit roundoff), integrated to the exact escape path `S = 1/(2 eps)`
at two tolerances. The two runs' agreement bounds the reference's own error; below
eps = 1e-6 a float64 integration cannot serve (its rounding accumulates over 10^5+
revolutions to 1e-10..1e-9). Takes minutes at eps = 1e-8 (4 million revolutions).

    python benchmarks/reference_ld.py [--eps 1e-6 1e-7 1e-8] [--tol 1e-17 1e-19]

Writes benchmarks/results/reference_ld.json: for each eps and tolerance, radius, time,
revolutions, flight-path angle (dimensionless, as decimal strings with 20 digits), and
the wall time.
"""

import argparse
import json
import os
import time

import numpy as np


HERE = os.path.dirname(os.path.abspath(__file__))
OUT = os.path.join(HERE, "results", "reference_ld.json")


def escape_ld(eps: float, tol: float) -> dict:
    import heyoka as hy

    ld = np.longdouble
    s, r, y, t, th = hy.make_vars("s", "r", "y", "t", "th")
    e = hy.par[0]
    w = 2.0 * e * hy.time - 1.0
    v2 = w + 2.0 / r
    sys_ = [
        (r, y),
        (y, (1.0 - y * y) / r * (w + 1.0 / r) / v2),
        (t, v2 ** (-0.5)),
        (th, hy.sqrt(1.0 - y * y) / r),
    ]
    ta = hy.taylor_adaptive(
        sys_,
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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--eps", type=float, nargs="+", default=[1e-6, 1e-7, 1e-8])
    parser.add_argument("--tol", type=float, nargs="+", default=[1e-17, 1e-19])
    args = parser.parse_args()
    results = {}
    if os.path.exists(OUT):
        with open(OUT) as f:
            results = json.load(f)
    for eps in args.eps:
        for tol in args.tol:
            key = f"{eps:g}"
            results.setdefault(key, {})[f"{tol:g}"] = row = escape_ld(eps, tol)
            print(f"eps={eps:g} tol={tol:g}: {row}", flush=True)
            os.makedirs(os.path.dirname(OUT), exist_ok=True)
            with open(OUT, "w") as f:
                json.dump(results, f, indent=1)


if __name__ == "__main__":
    main()
