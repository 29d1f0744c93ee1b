"""An independent high-precision reference for small eps: heyoka in extended precision.

The seed's arc-length system (the same equations as `escape_jax._physics.reference`,
written for heyoka's Taylor integrator: `_common.escape_ld`) in 80-bit long double
(`numpy.longdouble`, 64-bit mantissa, 1.1e-19 unit roundoff), integrated to the exact
escape path `S = 1/(2 eps)` at two tolerances. The two runs' agreement bounds the
reference's own error; below eps = 1e-6 a float64 integration cannot serve (its rounding
accumulates over 10^5+ revolutions to 1e-10..1e-9). Takes minutes at eps = 1e-8 (4
million revolutions).

    python benchmarks/reference_ld.py [--eps 1e-6 1e-7 1e-8] [--tol 1e-17 1e-19]

Writes benchmarks/results/reference_ld.json: for each eps and tolerance, radius, time,
revolutions, flight-path angle (dimensionless, as decimal strings with 20 digits), and
the wall time.
"""

import argparse

from _common import escape_ld, read_json, REFERENCE_LD, write_json  # this folder is on sys.path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--eps", type=float, nargs="+", default=[1e-6, 1e-7, 1e-8])
    parser.add_argument("--tol", type=float, nargs="+", default=[1e-17, 1e-19])
    args = parser.parse_args()
    results = read_json(REFERENCE_LD)
    for eps in args.eps:
        for tol in args.tol:
            key = f"{eps:g}"
            results.setdefault(key, {})[f"{tol:g}"] = row = escape_ld(eps, tol)
            print(f"eps={eps:g} tol={tol:g}: {row}", flush=True)
            write_json(REFERENCE_LD, results)


if __name__ == "__main__":
    main()
