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
    args = p.parse_args()
    import escape_jax as ej

    report = {
        "machine": machine("platform", "processor", "cpu_count", "jax"),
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
