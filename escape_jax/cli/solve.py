"""`escape-jax solve`: one (a, r0) case, numeric against Battin's and the corrected forms."""

import math

from .._core.bodies import body_of_mu, G0, sphere_of_influence
from .._core.cases import is_kappa_case, is_seed_case
from .._core.fields import document, FIELDS, OUTPUTS, QUANTITIES
from .args import (
    acceleration,
    add_body_options,
    add_max_steps,
    add_orbit_options,
    add_problem_options,
    add_strategy_options,
    add_tolerances,
    mu_from_args,
    problem_args,
    start_args,
    strategy_args,
    strategy_laws,
    strategy_text,
)
from .output import c3_text, fmt, km, label, number, pct, print_json


def add_parser(sub) -> None:
    p = sub.add_parser("solve", help="one (a, r0) case: numeric, Battin, relative error")
    p.add_argument(
        "--a", help="(initial) thrust acceleration, m/s^2 (or mm/s^2); or --thrust and --mass"
    )
    p.add_argument("--thrust", help="thrust, N or mN (with --mass: a = thrust/mass)")
    p.add_argument("--mass", help="initial mass, kg (with --thrust)")
    add_orbit_options(p, "initial orbit radius: m, km or au (7000km); or --perigee/--apogee")
    add_body_options(p)
    add_problem_options(p)
    add_strategy_options(p)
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


def _solve_settings(args, given: dict, strategy: dict) -> dict:
    return {
        "formulation": _formulation_used(args.formulation, given, strategy),
        "rtol": args.rtol,
        "atol": args.atol,
        "accuracy": args.accuracy,
        "max_steps": args.max_steps,
        "engine": args.engine,
        **strategy,
    }


def _formulation_used(asked: str, given: dict, strategy: dict) -> str:
    """The formulation `solve` runs: the arc-length system stands for the energy one
    away from the seed's case (every parameter at its default), and for the Cartesian
    run in time with radial thrust or perigee arcs."""
    seed = is_seed_case(**{k: given[k] for k in _CASE}) and given["true_anomaly"] == 0
    if asked != "arc-length":
        return asked
    if strategy["steering"] == "radial" or strategy["perigee_arcs"] is not None:
        return "cartesian"
    tangential = strategy["steering"] == "tangential"
    return "arc-length" if seed and tangential else "energy"


_CASE = ("exhaust_velocity", "v_inf", "eccentricity")


def start_orbit(r0: float, mu: float, eccentricity: float, true_anomaly: float) -> dict:
    """The initial orbit of `solve`'s parameters: its apsides (m) and the speed at the
    start point (vis-viva), beside the circular speed `v0 = sqrt(mu/r0)`."""
    p = r0 * (1.0 + eccentricity * math.cos(true_anomaly))  # the semi-latus rectum
    perigee = r0 if true_anomaly == 0 else p / (1.0 + eccentricity)
    apogee = p / (1.0 - eccentricity) if eccentricity < 1 else math.inf
    return {
        "perigee": perigee,
        "apogee": r0 if true_anomaly == math.pi else apogee,
        "start_speed": math.sqrt(mu * (2.0 / r0 - (1.0 - eccentricity**2) / p)),
        "circular_speed": math.sqrt(mu / r0),
    }


def run(args) -> int:
    # Every input is read before JAX loads: a missing or bad one is reported at once.
    a = acceleration(args)
    if a is None:
        raise ValueError("the thrust acceleration is needed: --a, or --thrust with --mass")
    mu, body = mu_from_args(args)
    given = {**problem_args(args), **start_args(args, mu)}
    r0 = given.pop("r0")
    strategy = strategy_args(args)

    from .._physics.arclength import ArcLength
    from .._physics.battin import EPS_BATTIN_MAX
    from .._physics.cartesian import Cartesian
    from .._workflows.compare import compare
    from .._workflows.fit import default_corrections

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
        **strategy_laws(strategy),
    )
    num, bat, cor = c.numeric, c.battin, c.corrected
    rel, rel_cor = c.relative_error, c.corrected_relative_error
    eps = float(num.eps)
    case = {k: given[k] for k in _CASE}
    along = strategy["steering"] == "tangential" and strategy["perigee_arcs"] is None
    seed_case = is_seed_case(**case) and along
    battin_valid = eps < EPS_BATTIN_MAX and seed_case
    orbit = start_orbit(r0, mu, given["eccentricity"], given["true_anomaly"])
    name = body_of_mu(mu)
    soi = sphere_of_influence(name) if name is not None else None
    end = float(num.radius)
    beyond = None if soi is None or not math.isfinite(end) else end > soi
    elasticities = None
    if getattr(args, "sensitivities", False):
        from .._workflows.sensitivity import sensitivities

        elasticities = sensitivities(
            a, r0, mu, rtol=args.rtol, atol=args.atol, max_steps=args.max_steps,
            formulation=formulation, **given, **strategy_laws(strategy),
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
            "c3": given["v_inf"] ** 2,
            "start_orbit": {k: number(orbit[k]) for k in ("perigee", "apogee", "start_speed")},
            "sphere_of_influence": None if soi is None else number(soi),
            "beyond_sphere_of_influence": beyond,
        }
        if elasticities is not None:
            out["elasticities"] = {
                o: {i: number(v) for i, v in row.items()} for o, row in elasticities.items()
            }
        names = ("a", "r0", "mu", *given, "c3", "perigee", "apogee", "eps", *OUTPUTS)
        names += ("num_steps", "start_speed", "sphere_of_influence")
        print_json(document(out, names=names, settings=_solve_settings(args, given, strategy)))
        return 0
    target = None if given["v_inf"] == 0 else c3_text(given["v_inf"] ** 2)
    _print_header(args, a, r0, mu, body, given, orbit, target, strategy)
    print(
        f"eps = a r0^2/mu = {eps:.6e}    integrator steps: {int(num.num_steps):,}    "
        f"formulation: {_formulation_used(args.formulation, given, strategy)}"
    )
    print()
    columns = [("numeric", lambda k: fmt(k, getattr(num, k)))]
    if _any_value(bat):
        columns.append(("Battin", lambda k: fmt(k, getattr(bat, k))))
        columns.append(("rel. error", lambda k: pct(rel[k]) if k in rel else "n/a"))
    if _any_value(cor):
        columns.append(("corrected", lambda k: fmt(k, getattr(cor, k))))
        columns.append(("rel. error", lambda k: pct(rel_cor[k]) if k in rel_cor else "n/a"))
    width = max(len("quantity"), *(len(label(k, target)) for k in OUTPUTS)) + 2
    cell = {"rel. error": 12}
    print(f"{'quantity':<{width}}" + "".join(f"{h:>{cell.get(h, 30)}}" for h, _ in columns))
    for k in OUTPUTS:
        cells = "".join(f"{value(k):>{cell.get(h, 30)}}" for h, value in columns)
        print(f"{label(k, target):<{width}}{cells}")
    print()
    if soi is not None:
        _print_soi(name, soi, end)
    with_mass = is_kappa_case(**case)
    if len(columns) > 1:
        if with_mass:
            from .._workflows.corrections import default_kappa_corrections

            k = default_kappa_corrections()
            (lo, hi), (klo, khi) = k.eps_range, k.kappa_range
            print(
                "relative error = (numeric - approximation) / numeric; corrected = the fitted "
                "closed forms for a finite exhaust velocity (escape_jax.corrected, valid for "
                f"eps in [{lo:g}, {hi:g}] and kappa = v0/c in [{klo:g}, {khi:g}]; kappa = "
                f"{orbit['circular_speed'] / given['exhaust_velocity']:.4g} here)"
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
            "along the velocity from a circular orbit to zero energy."
        )
    elif not battin_valid:
        print(
            f"Battin's closed forms do not apply here: eps = {eps:.4g} >= 1/sqrt(20) = "
            f"{EPS_BATTIN_MAX:.4f} (they would give zero or negative values)."
        )
    return 0


def _any_value(result) -> bool:
    return result is not None and any(math.isfinite(float(getattr(result, k))) for k in OUTPUTS)


def _print_header(args, a, r0, mu, body, given, orbit, target, strategy) -> None:
    thrust = ""
    if args.thrust is not None:
        thrust = f" ({args.thrust} on {args.mass})"
    c = given["exhaust_velocity"]
    engine = "constant acceleration (infinite exhaust velocity)"
    if math.isfinite(c):
        engine = f"exhaust velocity {c:,.6g} m/s (Isp {c / G0:,.6g} s)"
    print(f"{strategy_text(strategy)}: a = {a:g} m/s^2{thrust}, {engine}")
    e, nu = given["eccentricity"], given["true_anomaly"]
    speed = f"start speed {orbit['start_speed']:,.3f} m/s"
    if e == 0:
        print(
            f"from a circular orbit, r0 = {r0 / 1e3:,.3f} km ({body}, mu = {mu:.10g} "
            f"m^3/s^2), {speed}"
        )
    else:
        rp, ra = orbit["perigee"], orbit["apogee"]
        where = {0.0: "at perigee", math.pi: "at apogee"}.get(nu, f"at true anomaly {nu:g} rad")
        if e < 1:
            shape = f"an elliptic orbit, perigee {km(rp)} x apogee {km(ra)}"
        else:
            shape = f"a{' parabolic' if e == 1 else ' hyperbolic'} orbit, perigee {km(rp)}"
        print(f"from {shape} (e = {e:.10g}) ({body}, mu = {mu:.10g} m^3/s^2)")
        print(
            f"  start {where}: r0 = {r0 / 1e3:,.3f} km, {speed} (the circular speed there "
            f"is v0 = {orbit['circular_speed']:,.3f} m/s)"
        )
    if target is None:
        print("to escape: zero energy (v_inf = 0)")
    else:
        print(f"to {target} (v_inf = {given['v_inf']:,.6g} m/s)")


def _print_soi(name: str, soi: float, end: float) -> None:
    what = f"{name.capitalize()}'s sphere of influence (Laplace radius) is {km(soi)}"
    if not math.isfinite(soi) or not math.isfinite(end):
        print(f"{what}.")
    elif end > soi:
        primary = "the Sun's" if name != "moon" else "Earth's"
        print(
            f"{what}: the end point, {km(end)} from the centre, lies beyond it, where "
            f"{primary} pull is no longer a small perturbation (a note: the two-body "
            "result stands)."
        )
    else:
        print(f"{what}: the end point, {km(end)} from the centre, lies within it.")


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
