"""Steering laws: what each costs against tangential thrust, and how accurate it is.

Cost: the standard sweep's grid (`sweep_axes`, here `--n` by `--n`, eps about 1e-5 to
0.4 at the defaults; `--decades` moves it) solved with each law, interleaved round by
round, medians of `--repeats`, as ratios to tangential thrust in two forms: the seed's
case (the multi-revolution engine, whose cost barely grows with the revolutions) and
the same energy system's direct fast engine (`engine="fast"`, tangential with a finite
exhaust velocity of 1e9 m/s so that the seed's shortcut is off), which shows the
per-step price of a law.

Accuracy: each law through the fast engine (accuracy 1e-9, the default) against the
Cartesian integration in time through diffrax at rtol = atol = 1e-14, which shares no
equations with the energy system, on a sample over eps in [1e-3, 1], kappa in [0, 3],
lambda in [0, 1], e0 in [0, 0.8]; radial thrust (run in time whatever the engine)
against its exact solution by quadrature over eps in (1/8, 10].

    python benchmarks/bench_steering.py [--n 20] [--repeats 5]

Perigee arcs (`--arcs N` trajectories, 128 by default; 0 skips them): from GTO (perigee
6,678 km, apogee 42,164 km) at a = 1e-3 m/s^2, Isp 1,600 s, to c3 = 0, half-widths
0.3 to pi with `max_apoapsis` the Moon's distance, the fast engine (the energy system's
thrust arcs, each coast a jump on Kepler's solution) against the diffrax Cartesian run
(arc by arc in time), interleaved, medians of `--repeats`: first call (compile
included), warm wall time, steps, and their agreement; and the fast engine's cost per
revolution flown with arcs against continuous thrust on the same batch.

Writes results/bench_steering.json.
"""

import argparse

import numpy as np
from _common import GENERAL_OUTPUTS, interleaved, machine, MU, sweep_axes, write_json


def _laws(ej):
    return {
        "circumferential": ej.Circumferential(),
        "fixed_angle_0.3": ej.FixedAngle(0.3),
        "fixed_angle_1.0": ej.FixedAngle(1.0),
    }


def cost(ej, n: int, repeats: int, decades) -> dict:
    a, r0 = (np.broadcast_to(x, (n, n)).ravel() for x in sweep_axes(n, decades))

    def run(**kw):
        return lambda: ej.solve(a, r0, MU, throw=False, **kw).delta_v.block_until_ready()

    fns = {
        "tangential_seed": run(),
        "tangential_direct": run(exhaust_velocity=1e9, engine="fast"),
    }
    fns |= {name: run(steering=law) for name, law in _laws(ej).items()}
    steps = {}
    for name, fn in fns.items():
        fn()  # compile
    for name, kw in (("tangential_seed", {}), ("tangential_direct", {"exhaust_velocity": 1e9})):
        steps[name] = int(np.sum(ej.solve(a, r0, MU, throw=False, **kw).num_steps))
    for name, law in _laws(ej).items():
        steps[name] = int(np.sum(ej.solve(a, r0, MU, throw=False, steering=law).num_steps))
    wall, _ = interleaved(fns, repeats)
    median = {k: float(np.median(v)) for k, v in wall.items()}
    return {
        "points": int(a.size),
        "eps_range": [float((a * r0**2 / MU).min()), float((a * r0**2 / MU).max())],
        "median_s": median,
        "steps": steps,
        "ratio_to_seed": {k: median[k] / median["tangential_seed"] for k in median},
        "ratio_to_direct": {k: median[k] / median["tangential_direct"] for k in median},
    }


def accuracy(ej, points: int, seed: int = 0) -> dict:
    rng = np.random.default_rng(seed)
    eps = 10.0 ** rng.uniform(-3, 0, points)
    kappa = np.where(rng.random(points) < 0.3, 0.0, rng.uniform(0.0, 3.0, points))
    lam = np.where(rng.random(points) < 0.3, 0.0, rng.uniform(0.0, 1.0, points))
    e0 = np.where(rng.random(points) < 0.3, 0.0, rng.uniform(0.0, 0.8, points))
    nu0 = rng.uniform(-np.pi, np.pi, points)
    c = np.where(kappa > 0, 1.0 / np.where(kappa > 0, kappa, 1.0), np.inf)
    case = dict(exhaust_velocity=c, v_inf=lam, eccentricity=e0, true_anomaly=nu0)
    out = {}
    for name, law in _laws(ej).items():
        fast = ej.solve(eps, 1.0, 1.0, steering=law, throw=False, **case)
        ref = ej.solve(
            eps, 1.0, 1.0, steering=law, throw=False, engine="diffrax",
            formulation=ej.Cartesian(), rtol=1e-14, atol=1e-14, **case,
        )  # fmt: skip
        ok = (np.asarray(fast.status) == 0) & (np.asarray(ref.status) == 0)
        worst = {}
        for q in GENERAL_OUTPUTS:
            x, y = np.asarray(getattr(fast, q))[ok], np.asarray(getattr(ref, q))[ok]
            if q == "flight_path_angle":
                worst[q] = float(np.max(np.abs(x - y)))
            else:
                scale = np.where(y == 0, 1.0, np.abs(y))
                worst[q] = float(np.max(np.abs(x - y) / scale))
        out[name] = {"solved": int(ok.sum()), "of": points, "worst": worst}
    return out


def gto_arcs(ej, n: int, repeats: int) -> dict:
    import time

    orbit = ej.Orbit(perigee=6678e3, apogee=42164e3)
    case = dict(exhaust_velocity=1600 * 9.80665, c3=0.0, throw=False, **orbit)
    law = ej.PerigeeArcs(np.linspace(0.3, np.pi, n), max_apoapsis=384.4e6)
    a = np.full(n, 1e-3)
    spread = np.linspace(1.0, 1.001, n)

    def run(**kw):
        return lambda: ej.solve(a, **case, **kw).time.block_until_ready()

    fns = {
        "arcs_fast": run(throttle=law),
        "arcs_diffrax": run(throttle=law, engine="diffrax"),
        # Distinct trajectories (the same a would be solved once): a within 1e-3 of it.
        "continuous_fast": lambda: ej.solve(
            a * spread, engine="fast", **case
        ).time.block_until_ready(),
    }
    first = {}
    for name, fn in fns.items():
        t0 = time.perf_counter()
        fn()  # compile
        first[name] = time.perf_counter() - t0
    wall, _ = interleaved(fns, repeats)
    median = {k: float(np.median(v)) for k, v in wall.items()}
    new = ej.solve(a, throttle=law, **case)
    old = ej.solve(a, throttle=law, engine="diffrax", **case)
    cont = ej.solve(a * spread, engine="fast", **case)
    ok = (np.asarray(new.status) == 0) & (np.asarray(old.status) == 0)
    # Where the runs' revolutions differ by more than 1e-6, one of them flew one more arc
    # or one fewer (a switch lost in a step that also reaches max_apoapsis): counted,
    # and left out of the worst difference.
    revs_new, revs_old = np.asarray(new.revolutions), np.asarray(old.revolutions)
    discrete = ok & (np.abs(revs_new - revs_old) > 1e-6 * np.abs(revs_old))
    ok = ok & ~discrete
    worst = {}
    for q in GENERAL_OUTPUTS:
        x, y = np.asarray(getattr(new, q))[ok], np.asarray(getattr(old, q))[ok]
        d = np.abs(x - y) if q == "flight_path_angle" else np.abs(x - y) / np.abs(y)
        worst[q] = float(np.max(d, initial=0.0))
    steps = {k: int(np.sum(r.num_steps)) for k, r in (("arcs_fast", new), ("arcs_diffrax", old),
                                                      ("continuous_fast", cont))}  # fmt: skip
    revs = {"arcs": float(np.sum(new.revolutions)), "continuous": float(np.sum(cont.revolutions))}
    per_rev = {
        "arcs_fast": median["arcs_fast"] / revs["arcs"],
        "continuous_fast": median["continuous_fast"] / revs["continuous"],
    }
    return {
        "points": n,
        "first_call_s": first,
        "median_s": median,
        "steps": steps,
        "steps_per_s": {k: steps[k] / median[k] for k in steps},
        "speedup_fast_over_diffrax": median["arcs_diffrax"] / median["arcs_fast"],
        "revolutions": revs,
        "cost_per_revolution_s": per_rev,
        "arcs_per_revolution_over_continuous": per_rev["arcs_fast"] / per_rev["continuous_fast"],
        "solved": {
            "fast": int(np.sum(np.asarray(new.status) == 0)),
            "diffrax": int(np.sum(np.asarray(old.status) == 0)),
        },  # fmt: skip
        "worst_fast_against_diffrax": worst,
        "another_number_of_arcs": int(discrete.sum()),
    }


def radial(ej) -> dict:
    from scipy.integrate import quad

    eps = np.array([0.126, 0.13, 0.2, 0.5, 1.0, 3.0, 10.0])
    r = ej.solve(eps, 1.0, 1.0, steering=ej.Radial(), throw=False)
    worst = 0.0
    for i, e in enumerate(eps):
        top = np.sqrt(1.0 / (2.0 * e))

        def q(u, e=e):
            rr = 1.0 + u * u
            return 2.0 * e * rr * rr - rr + 1.0

        t = quad(lambda u: 2.0 * (1.0 + u * u) / np.sqrt(q(u)), 0, top, epsabs=0, epsrel=2e-14)[0]
        worst = max(worst, abs(float(r.time[i]) / t - 1.0))
    return {"eps": eps.tolist(), "worst_time_rel_error": worst}


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--n", type=int, default=20)
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--decades", type=float, nargs=2, default=(-4, -1))
    p.add_argument("--points", type=int, default=24)
    p.add_argument("--arcs", type=int, default=128)
    p.add_argument("--only-arcs", action="store_true", help="the perigee arcs alone")
    args = p.parse_args()
    import escape_jax as ej

    report = {"machine": machine("platform", "processor", "cpu_count", "jax")}
    if args.arcs:
        report["perigee_arcs_gto"] = g = gto_arcs(ej, args.arcs, args.repeats)
        print(f"perigee arcs from GTO, {g['points']} trajectories:")
        for k in g["median_s"]:
            print(
                f"  {k:16s} first {g['first_call_s'][k]:6.1f} s, warm {g['median_s'][k]:7.3f} s, "
                f"{g['steps'][k]:>10,} steps ({g['steps_per_s'][k]:,.0f}/s)"
            )
        print(
            f"  fast x{g['speedup_fast_over_diffrax']:.1f} faster than diffrax; arcs cost "
            f"x{g['arcs_per_revolution_over_continuous']:.2f} continuous thrust per revolution; "
            f"worst difference {max(g['worst_fast_against_diffrax'].values()):.2e} "
            f"({g['another_number_of_arcs']} with another number of arcs left out)"
        )
    if args.only_arcs:
        print(write_json("bench_steering_arcs.json", report))
        return
    report |= {
        "cost": cost(ej, args.n, args.repeats, tuple(args.decades)),
        "accuracy_against_cartesian": accuracy(ej, args.points),
        "radial_against_exact": radial(ej),
    }
    c = report["cost"]
    print(f"{c['points']} points, eps {c['eps_range'][0]:.2g} to {c['eps_range'][1]:.2g}:")
    for k in c["median_s"]:
        print(
            f"  {k:20s} {c['median_s'][k]:8.3f} s  {c['steps'][k]:>10,} steps  "
            f"x{c['ratio_to_seed'][k]:.2f} the seed's, x{c['ratio_to_direct'][k]:.2f} direct"
        )
    for k, v in report["accuracy_against_cartesian"].items():
        print(f"  {k}: {v['solved']}/{v['of']} solved, worst {max(v['worst'].values()):.2e}")
    radial_error = report["radial_against_exact"]["worst_time_rel_error"]
    print(f"  radial, time against exact: {radial_error:.2e}")
    print(write_json("bench_steering.json", report))


if __name__ == "__main__":
    main()
