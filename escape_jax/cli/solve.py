"""`escape-jax solve`: one (a, r0) case, numeric against Battin's and the corrected forms."""

import math

from .._core.cases import is_kappa_case, is_seed_case
from .._core.fields import document, FIELDS, OUTPUTS, QUANTITIES
from .._io.units import LENGTH_UNITS, parse_quantity
from .args import (
    add_body_options,
    add_max_steps,
    add_problem_options,
    add_tolerances,
    mu_from_args,
    thrust_args,
)
from .output import fmt, label, number, pct, print_json


def add_parser(sub) -> None:
    p = sub.add_parser("solve", help="one (a, r0) case: numeric, Battin, relative error")
    p.add_argument(
        "--a", help="(initial) thrust acceleration, m/s^2 (or mm/s^2); or --thrust and --mass"
    )
    p.add_argument("--thrust", help="thrust, N or mN (with --mass: a = thrust/mass)")
    p.add_argument("--mass", help="initial mass, kg (with --thrust)")
    p.add_argument("--r0", required=True, help="initial orbit radius: m, km or au (7000km)")
    add_body_options(p)
    add_problem_options(p)
    p.add_argument("--formulation", choices=("arc-length", "cartesian"), default="arc-length")
    add_tolerances(p, accuracy=True)
    p.add_argument(
        "--engine",
        choices=("auto", "multirev", "fast", "diffrax"),
        default="auto",
        help="auto (default): multi-revolution below eps = 5e-5, where it pays; fast: "
        "direct integration of every revolution; diffrax: the integrator of record",
    )
    add_max_steps(p)
    p.add_argument(
        "--sensitivities",
        action="store_true",
        help="also the elasticities d ln(output)/d ln(input) (forward-mode derivatives)",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object, SI units")
    p.set_defaults(func=run)


def _solve_settings(args) -> dict:
    return {
        "formulation": args.formulation,
        "rtol": args.rtol,
        "atol": args.atol,
        "accuracy": args.accuracy,
        "max_steps": args.max_steps,
        "engine": args.engine,
    }


def run(args) -> int:
    from .._physics.arclength import ArcLength
    from .._physics.battin import EPS_BATTIN_MAX
    from .._physics.cartesian import Cartesian
    from .._workflows.compare import compare
    from .._workflows.fit import default_corrections

    given = thrust_args(args)
    a = given.pop("a")
    r0 = parse_quantity(args.r0, LENGTH_UNITS, "r0")
    mu, body = mu_from_args(args)
    formulation = Cartesian() if args.formulation == "cartesian" else ArcLength()
    c = compare(
        a,
        r0,
        mu,
        formulation=formulation,
        rtol=args.rtol,
        atol=args.atol,
        accuracy=args.accuracy,
        max_steps=args.max_steps,
        engine=args.engine,
        **given,
    )
    num, bat, cor = c.numeric, c.battin, c.corrected
    rel, rel_cor = c.relative_error, c.corrected_relative_error
    eps = float(num.eps)
    case = {k: given[k] for k in ("exhaust_velocity", "v_inf", "eccentricity")}
    seed_case = is_seed_case(**case)
    battin_valid = eps < EPS_BATTIN_MAX and seed_case
    elasticities = None
    if getattr(args, "sensitivities", False):
        from .._workflows.sensitivity import sensitivities

        elasticities = sensitivities(
            a, r0, mu, rtol=args.rtol, atol=args.atol, max_steps=args.max_steps,
            formulation=formulation, **given,
        ).table()  # fmt: skip
    if args.json:
        inputs = {"a": a, "r0": r0, "mu": mu}
        # An infinite exhaust velocity (constant acceleration) is null in JSON.
        inputs.update({k: number(v) for k, v in given.items()})
        out = {
            "eps": eps,
            "numeric": {k: number(getattr(num, k)) for k in OUTPUTS},
            "battin": {k: number(getattr(bat, k)) for k in FIELDS},
            "relative_error": {k: number(rel[k]) for k in QUANTITIES},
            "corrected": {k: number(getattr(cor, k)) for k in FIELDS},
            "corrected_relative_error": {k: number(rel_cor[k]) for k in QUANTITIES},
            "inputs": inputs,
            "battin_valid": battin_valid,
            "num_steps": int(num.num_steps),
        }
        if elasticities is not None:
            out["elasticities"] = {
                o: {i: number(v) for i, v in row.items()} for o, row in elasticities.items()
            }
        names = ("a", "r0", "mu", *given, "eps", *OUTPUTS, "num_steps")
        print_json(document(out, names=names, settings=_solve_settings(args)))
        return 0
    v0 = math.sqrt(mu / r0)
    orbit = "a circular orbit" if given["eccentricity"] == 0 else "an elliptic orbit at"
    print(
        f"Tangential thrust a = {a:g} m/s^2 from {orbit} r0 = {r0 / 1e3:,.3f} km"
        f" ({body}, mu = {mu:.10g} m^3/s^2)"
    )
    if not seed_case or given["true_anomaly"] != 0:
        print(
            f"exhaust velocity = {given['exhaust_velocity']:g} m/s    v_inf = "
            f"{given['v_inf']:g} m/s    eccentricity = {given['eccentricity']:g}    "
            f"true anomaly = {given['true_anomaly']:g} rad"
        )
    print(
        f"eps = a r0^2/mu = {eps:.6e}    v0 = {v0:,.3f} m/s"
        f"    integrator steps: {int(num.num_steps):,}"
    )
    print()
    print(
        f"{'quantity':<22}{'numeric':>30}{'Battin':>30}{'rel. error':>12}"
        f"{'corrected':>30}{'rel. error':>12}"
    )
    for k in OUTPUTS:
        err = rel[k] if k in rel else float("nan")
        err_c = rel_cor[k] if k in rel_cor else float("nan")
        print(
            f"{label(k):<22}{fmt(k, getattr(num, k)):>30}{fmt(k, getattr(bat, k)):>30}"
            f"{pct(err):>12}{fmt(k, getattr(cor, k)):>30}{pct(err_c):>12}"
        )
    print()
    with_mass = is_kappa_case(**case)
    if with_mass:
        from .._workflows.corrections import default_kappa_corrections

        k = default_kappa_corrections()
        (lo, hi), (klo, khi) = k.eps_range, k.kappa_range
        print(
            "relative error = (numeric - approximation) / numeric; corrected = the fitted "
            "closed forms for a finite exhaust velocity (escape_jax.corrected, valid for eps "
            f"in [{lo:g}, {hi:g}] and kappa = v0/c in [{klo:g}, {khi:g}]; kappa = "
            f"{v0 / given['exhaust_velocity']:.4g} here)"
        )
    else:
        lo, hi = default_corrections().eps_range
        print(
            "relative error = (numeric - approximation) / numeric; corrected = the fitted "
            f"closed forms (escape_jax.corrected, valid for eps in [{lo:g}, {hi:g}])"
        )
    if elasticities is not None:
        _print_elasticities(elasticities)
    if with_mass:
        print("Battin's forms are not applicable here: they describe constant acceleration.")
    elif not seed_case:
        print(
            "The closed forms are not applicable here: they describe constant acceleration "
            "from a circular orbit to zero energy."
        )
    elif not battin_valid:
        print(
            f"Battin's closed forms do not apply here: eps = {eps:.4g} >= 1/sqrt(20) = "
            f"{EPS_BATTIN_MAX:.4f} (they would give zero or negative values)."
        )
    return 0


def _print_elasticities(table: dict) -> None:
    inputs = list(next(iter(table.values())))
    print()
    print("elasticities d ln(output) / d ln(input):")
    print(f"{'output':<22}" + "".join(f"{i:>18}" for i in inputs))
    for o, row in table.items():
        cells = "".join(
            f"{row[i]:>18.6f}" if math.isfinite(row[i]) else f"{'n/a':>18}" for i in inputs
        )
        print(f"{label(o):<22}{cells}")
