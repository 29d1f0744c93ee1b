"""The accuracy envelope of the thrust strategies, against heyoka in long double.

Every steering and throttle law at `escape_jax.solve`'s defaults (the fast engine's
energy system for circumferential and fixed-angle thrust, the Cartesian run in time
through diffrax for radial thrust and perigee arcs) against an independent reference:
heyoka's Taylor integrator in 80-bit long double (`numpy.longdouble`) at tol 1e-19 (a
second run at `--check-tol` on the corners below bounds the reference's own error; a
run in float64 at 1e-15 says where that would do), on Newton's equations
in the plane written symbolically here, with the mass as a state (`m' = -eps kappa`,
the rocket equation for the exhaust velocity `1/kappa`), the delta-v as a state (`w' =
eps/m`), the path and the polar angle as quadratures, and terminal events for the
target energy. For perigee arcs every switch is an event too, and the coasts are
integrated in heyoka with the engine off: nothing of escape_jax's Kepler coast is used.

The switches are written without the square root of `|e|` (its Taylor coefficients are
singular on a circle): with `e sin(nu) = h v_r` and `e cos(nu) = h^2/r - 1`, the engine
goes on and off where `e sin(nu + w)` and `e sin(nu - w)` pass zero with `e cos(nu + w)`
(respectively `e cos(nu - w)`) positive, i.e. at `nu = -w` and `nu = w`, the zeros of
escape_jax's `e . r_hat - |e| cos(w)`; the sign of the crossing says which way.

Every state is kept O(1), since heyoka's error control acts on the state's largest
component: the path and the angle are integrated as `k s` and `k theta` with `k =
eps` (they grow like `1/eps`), and, where the engine switches, moved to an accumulator
at each switch and restarted with `k = min(eps, 1/(8 a))` on an orbit of semi-major
axis `a`.

The sample: for each law a Latin hypercube of `--n` problems over eps in [1e-5, 1]
(log-uniform; radial thrust [0.13, 1], above its critical 1/8), kappa = v0/c in [0, 3],
lambda = v_inf/v0 in [0, 1], e0 in [0, 0.8], nu0 in [0, 2 pi), plus the corners eps in
{1e-5, 1} (radial {0.13, 1}), e0 in {0, 0.8}, kappa 0 and lambda 0, nu0 = pi. The laws:
`Circumferential()`, `FixedAngle(alpha)` at 0.3, 0.8 and 1.2 rad, `Radial()`,
`PerigeeArcs(w)` at 0.5, 1.5 and 2.5 rad (tangential steering).

Reported per law: the worst relative error of each output (absolute where the
reference is 0, rad for the flight-path angle) and where it is; escape_jax's steps and
wall time (medians of `--repeats` warm runs, interleaved) against tangential thrust on
the same problems (the default engine, and the direct fast engine); for perigee arcs the
cost per revolution flown against continuous thrust (the same problems, the default
engine and the same Cartesian run in time).

    python benchmarks/accuracy_steering.py [--n 12] [--repeats 2] [--laws ...]

Writes benchmarks/results/accuracy_steering.json. On the shared 2-core machine the five
steering laws took 17 minutes, most of it the long-double references at eps near 1e-5;
the first half-width of perigee arcs had not finished after 25 minutes (thousands of
coasts at eps 1e-5, each integrated in long double), so run them on their own
(`--laws perigee_arcs_0.5 ...`, `--out`).
"""

import argparse
import itertools
import time

import numpy as np
from _common import (  # this folder is on sys.path when run as a script
    general_errors,
    GENERAL_OUTPUTS,
    interleaved,
    machine,
    write_json,
)


TARGET = 1e-9  # relative, and rad for the flight-path angle
PARAMS = ("eps", "kappa", "lam", "e0", "nu0")
LD = np.longdouble
# The parameters of every reference integrator, in this order (heyoka's `par[i]`).
PARS = ("eps", "kappa", "on", "cos_a", "sin_a", "k", "target", "cos_w", "sin_w")
# (kind of heyoka system, law parameter) by name; escape_jax's law from `make_law`.
LAWS = {
    "circumferential": ("circumferential", None),
    "fixed_angle_0.3": ("angle", 0.3),
    "fixed_angle_0.8": ("angle", 0.8),
    "fixed_angle_1.2": ("angle", 1.2),
    "radial": ("radial", None),
    "perigee_arcs_0.5": ("arcs", 0.5),
    "perigee_arcs_1.5": ("arcs", 1.5),
    "perigee_arcs_2.5": ("arcs", 2.5),
}
RADIAL_EPS = (0.13, 1.0)


def make_law(ej, name: str) -> dict:
    """escape_jax's keyword arguments for the law `name`."""
    kind, value = LAWS[name]
    if kind == "circumferential":
        return {"steering": ej.Circumferential()}
    if kind == "radial":
        return {"steering": ej.Radial()}
    if kind == "angle":
        return {"steering": ej.FixedAngle(value)}
    return {"throttle": ej.PerigeeArcs(value)}


# --- the sample --------------------------------------------------------------------------


def sample(n: int, seed: int, eps_range=(1e-5, 1.0)) -> np.ndarray:
    """Rows (eps, kappa, lam, e0, nu0): a Latin hypercube of `n` points over the box, then
    the corners eps at its ends, e0 in {0, 0.8} (kappa = lam = 0, nu0 = pi)."""
    rng = np.random.default_rng(seed)
    u = (rng.permuted(np.tile(np.arange(n), (5, 1)), axis=1).T + rng.random((n, 5))) / n
    lo, hi = np.log10(eps_range)
    rows = np.column_stack(
        [10.0 ** (lo + (hi - lo) * u[:, 0]), 3.0 * u[:, 1], u[:, 2], 0.8 * u[:, 3],
         2.0 * np.pi * u[:, 4]]
    )  # fmt: skip
    corners = [(e, 0.0, 0.0, e0, np.pi) for e, e0 in itertools.product(eps_range, (0.0, 0.8))]
    return np.concatenate([rows, np.array(corners)])


# --- the reference: heyoka ---------------------------------------------------------------


def _system(hy, kind):
    # d(x, y, vx, vy, m, w, k s, k theta)/dt, the thrust `on eps/m` along the law.
    x, y, vx, vy, m, w, s, th = hy.make_vars("x", "y", "vx", "vy", "m", "w", "s", "th")
    eps, kappa, on, ca, sa, k = (hy.par[i] for i in range(6))
    r2 = x * x + y * y
    r = hy.sqrt(r2)
    v = hy.sqrt(vx * vx + vy * vy)
    if kind == "circumferential":  # perpendicular to the radius, prograde
        ux, uy = -y / r, x / r
    elif kind == "radial":
        ux, uy = x / r, y / r
    else:  # at alpha from the velocity toward its outward normal (vy, -vx)/v
        ux, uy = (ca * vx + sa * vy) / v, (ca * vy - sa * vx) / v
    acc = on * eps / m
    g = -1.0 / (r2 * r)
    return [
        (x, vx),
        (y, vy),
        (vx, g * x + acc * ux),
        (vy, g * y + acc * uy),
        (m, -on * eps * kappa),
        (w, acc),
        (s, k * v),
        (th, k * (x * vy - y * vx) / r2),
    ]


class _Run:
    """The bookkeeping of one reference run, which the switch events' callbacks update
    (heyoka copies an integrator's callbacks, not the objects they close over)."""

    def __init__(self):
        self.reset(0.0, 0.0)

    def reset(self, cos_w, sin_w):
        self.cos_w, self.sin_w = LD(cos_w), LD(sin_w)
        self.path = self.angle = LD(0)
        self.switches = 0
        self.unbound = False


def _orbit(state):
    # (h, e sin(nu), e cos(nu), e, energy, r) of the state (mu = 1).
    x, y, vx, vy = state[:4]
    r = np.sqrt(x * x + y * y)
    h = x * vy - y * vx
    e_sin, e_cos = h * (x * vx + y * vy) / r, h * h / r - 1
    energy = (vx * vx + vy * vy) / 2 - 1 / r
    return h, e_sin, e_cos, np.sqrt(e_sin * e_sin + e_cos * e_cos), energy, r


def _switch_callback(run: _Run, sign: int):
    # At a zero of e sin(nu + sign w): a switch where e cos(nu + sign w) > 0 (nu = -sign
    # w), else the other zero of the sine, no switch. Entering |nu| < w (nu = -w passed
    # forward, or nu = w backward) turns the engine on.
    def callback(ta, d_sgn):
        _, e_sin, e_cos, e, energy, _ = _orbit(ta.state)
        c = e_cos * run.cos_w - sign * e_sin * run.sin_w
        if not c > e / 2:
            return True
        forward = int(d_sgn) > 0
        on = forward if sign > 0 else not forward
        run.switches += 1
        # The quadratures to the accumulators, restarted on this orbit's scale.
        k = ta.pars[5]
        run.path += ta.state[6] / k
        run.angle += ta.state[7] / k
        ta.state[6] = ta.state[7] = 0
        semi = -1 / (2 * energy) if energy < 0 else LD(1)
        ta.pars[5] = min(ta.pars[0], 1 / (8 * semi))
        ta.pars[2] = 1 if on else 0
        if not on and energy >= 0:  # an unbound coast never returns
            run.unbound = True
            return False
        return True

    return callback


def build(hy, kind: str, fp, tol: float):
    """A heyoka integrator for a system `kind` (angle, circumferential, radial, arcs:
    thrust at an angle with switches) in `fp` at `tol`, and its `_Run`."""
    x, y, vx, vy = hy.make_vars("x", "y", "vx", "vy")
    energy = 0.5 * (vx * vx + vy * vy) - 1.0 / hy.sqrt(x * x + y * y) - hy.par[6]
    events = [hy.t_event(energy, direction=hy.event_direction.positive, fp_type=fp)]
    run = _Run()
    if kind == "arcs":
        r = hy.sqrt(x * x + y * y)
        h = x * vy - y * vx
        e_sin, e_cos = h * (x * vx + y * vy) / r, h * h / r - 1.0
        cw, sw = hy.par[7], hy.par[8]
        for sign in (1, -1):
            f = e_sin * cw + sign * e_cos * sw  # e sin(nu + sign w)
            events.append(hy.t_event(f, callback=_switch_callback(run, sign), fp_type=fp))
    system = _system(hy, "angle" if kind == "arcs" else kind)
    ta = hy.taylor_adaptive(
        system,
        np.zeros(8, dtype=fp),
        pars=np.zeros(len(PARS) if kind == "arcs" else PARS.index("cos_w"), dtype=fp),
        t_events=events,
        tol=fp(tol),
        fp_type=fp,
        compact_mode=True,
    )
    return ta, run


def reference(ta, run: _Run, kind: str, value, row, fp) -> dict:
    """One problem `row` (eps, kappa, lam, e0, nu0) on the integrator `ta`: its outputs
    (NaN where it does not escape), steps, wall time and switches."""
    eps, kappa, lam, e0, nu0 = (fp(v) for v in row)
    p = 1 + e0 * np.cos(nu0)
    energy0, gamma0 = -(1 - e0 * e0) / (2 * p), np.arctan2(e0 * np.sin(nu0), p)
    speed = np.sqrt(2 * (energy0 + 1))
    ta.time = fp(0)
    ta.state[:] = np.array(
        [1, 0, speed * np.sin(gamma0), speed * np.cos(gamma0), 1, 0, 0, 0], dtype=fp
    )
    pars = dict.fromkeys(PARS, fp(0))
    pars.update(eps=eps, kappa=kappa, on=fp(1), cos_a=fp(1), k=eps, target=lam * lam / 2)
    t_max = fp(1e15)  # coasts: bounded by the physics
    if kind == "angle":
        pars.update(cos_a=np.cos(fp(value)), sin_a=np.sin(fp(value)))
    if kind == "arcs":
        w = fp(value)
        pars.update(cos_w=np.cos(w), sin_w=np.sin(w))
        run.reset(np.cos(w), np.sin(w))
        # On at the start where e . r_hat >= |e| cos(w) (escape_jax's rule, on a circle
        # too): e cos(nu0) >= e cos(w).
        _, _, e_cos, e, _, _ = _orbit(ta.state)
        pars["on"] = fp(1 if e_cos >= e * np.cos(w) else 0)
    else:
        run.reset(0, 0)
        # Well past the delta-v of any escape here, and before the mass runs out.
        t_max = fp(60) / eps if kappa == 0 else min(fp(60) / eps, (1 - fp(1e-9)) / (eps * kappa))
    ta.pars[:] = np.array([pars[n] for n in PARS], dtype=fp)[: len(ta.pars)]
    start = time.perf_counter()
    res = ta.propagate_until(t_max, max_delta_t=fp(1e30))
    wall = time.perf_counter() - start
    x, y, vx, vy, m, w, s, th = ta.state
    k = ta.pars[5]
    escaped = int(res[0]) == -1 and not run.unbound  # the first event: the target energy
    r = np.sqrt(x * x + y * y)
    out = {
        "path": run.path + s / k,
        "radius": r,
        "time": ta.time,
        "delta_v": w,
        "revolutions": (run.angle + th / k) / (2 * np.pi),
        "propellant_fraction": 1 - m,
        "flight_path_angle": np.arctan2(x * vx + y * vy, x * vy - y * vx),
    }
    out = {q: float(v) if escaped else np.nan for q, v in out.items()}
    return {**out, "steps": int(res[3]), "wall_s": wall, "switches": run.switches}


def references(hy, kind, value, rows, fp, tol) -> dict:
    """`reference` of every row: outputs and steps as arrays, the total wall time."""
    ta, run = build(hy, kind, fp, tol)
    out = [reference(ta, run, kind, value, row, fp) for row in rows]
    return {q: np.array([o[q] for o in out]) for q in out[0]}


# --- escape_jax --------------------------------------------------------------------------


def solve(ej, rows, **kw):
    """escape_jax's solve of `rows` (dimensionless: a = eps, r0 = mu = 1), at its defaults."""
    kappa = rows[:, 1]
    c = np.where(kappa > 0, 1.0 / np.where(kappa > 0, kappa, 1.0), np.inf)
    return ej.solve(
        rows[:, 0], 1.0, 1.0, exhaust_velocity=c, v_inf=rows[:, 2], eccentricity=rows[:, 3],
        true_anomaly=rows[:, 4], throw=False, bucket_size=4, **kw,
    )  # fmt: skip


def outputs(r) -> dict:
    ok = np.asarray(r.status) == 0
    out = {q: np.where(ok, np.asarray(getattr(r, q), float), np.nan) for q in GENERAL_OUTPUTS}
    out["num_steps"] = np.asarray(r.num_steps)
    out["status"] = np.asarray(r.status)
    return out


def worst(err: dict, rows: np.ndarray) -> dict:
    res = {}
    for q, e in err.items():
        if np.all(np.isnan(e)):
            res[q] = {"error": None}
            continue
        i = int(np.nanargmax(e))
        res[q] = {"error": float(e[i]), "index": i, **dict(zip(PARAMS, map(float, rows[i])))}
        res[q]["met"] = bool(e[i] <= TARGET)
    return res


def cost(ej, rows, law: dict, repeats: int) -> dict:
    """Steps and warm wall time of the law against tangential thrust on `rows` (the
    default engine and the direct fast engine), interleaved; with a throttle law also
    continuous thrust on the same Cartesian run in time, and the revolutions flown."""
    runs = {"law": law, "tangential": {}, "tangential_direct": {"engine": "fast"}}
    if "throttle" in law:
        runs["continuous_cartesian"] = {"engine": "diffrax", "formulation": ej.Cartesian()}
    results = {name: solve(ej, rows, **kw) for name, kw in runs.items()}  # compiles

    def timed(kw):
        return lambda: np.asarray(solve(ej, rows, **kw).time)

    wall, _ = interleaved({name: timed(kw) for name, kw in runs.items()}, repeats)
    out = {}
    for name, r in results.items():
        ok = np.asarray(r.status) == 0
        out[name] = {
            "median_s": float(np.median(wall[name])),
            "steps": int(np.sum(np.asarray(r.num_steps))),
            "revolutions": float(np.sum(np.asarray(r.revolutions)[ok])),
            "solved": int(ok.sum()),
        }
    for name in runs:
        if name != "law":
            out[f"law_over_{name}"] = {
                "wall": out["law"]["median_s"] / out[name]["median_s"],
                "steps": out["law"]["steps"] / out[name]["steps"],
            }
            if "throttle" in law:  # per revolution flown
                for q, key in (("median_s", "wall"), ("steps", "steps")):
                    per_law = out["law"][q] / out["law"]["revolutions"]
                    out[f"law_over_{name}"][f"{key}_per_revolution"] = per_law / (
                        out[name][q] / out[name]["revolutions"]
                    )
    return out


# --- the report --------------------------------------------------------------------------


def one_law(ej, hy, name, n, seed, check_tol, repeats, eps_min=1e-5) -> dict:
    kind, value = LAWS[name]
    rows = sample(n, seed, RADIAL_EPS if kind == "radial" else (eps_min, 1.0))
    law = make_law(ej, name)
    t0 = time.perf_counter()
    ref = references(hy, kind, value, rows, LD, 1e-19)
    ref_wall = time.perf_counter() - t0
    corners = rows[-4:]  # the reference against itself where it is hardest
    check = references(hy, kind, value, corners, LD, check_tol)
    f64 = references(hy, kind, value, rows, float, 1e-15)
    got = outputs(solve(ej, rows, **law))
    ok_ref = np.isfinite(ref["time"])
    ok = (got["status"] == 0) & ok_ref
    err = {q: np.where(ok, e, np.nan) for q, e in general_errors(got, ref).items()}
    err_check = general_errors(check, {q: v[-4:] for q, v in ref.items()})
    err_f64 = general_errors(f64, ref)
    report = {
        "rows": rows.tolist(),
        "escaped": {"escape_jax": int((got["status"] == 0).sum()), "reference": int(ok_ref.sum())},
        "status": got["status"].tolist(),
        "worst": worst(err, rows),
        "reference_self": {q: float(np.nanmax(e)) for q, e in err_check.items()},
        "float64_1e-15_against_reference": {q: float(np.nanmax(e)) for q, e in err_f64.items()},
        "reference_steps": int(ref["steps"].sum()),
        "reference_wall_s": ref_wall,
        "reference_switches": int(ref["switches"].sum()),
        "errors": {q: e.tolist() for q, e in err.items()},
        "cost": cost(ej, rows, law, repeats),
    }
    return report


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--n", type=int, default=12)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--repeats", type=int, default=2)
    p.add_argument("--check-tol", type=float, default=1e-17)
    p.add_argument("--laws", nargs="+", default=list(LAWS), choices=list(LAWS))
    p.add_argument("--out", default="accuracy_steering.json")
    p.add_argument(
        "--eps-min", type=float, default=1e-5, help="the sample's lower end of eps (not radial)"
    )
    args = p.parse_args()
    import heyoka as hy

    import escape_jax as ej

    report = {
        "machine": machine("platform", "processor", "cpu_count", "jax", "heyoka"),
        "settings": vars(args),
        "laws": {},
    }
    for name in args.laws:
        t0 = time.perf_counter()
        rep = report["laws"][name] = one_law(
            ej, hy, name, args.n, args.seed, args.check_tol, args.repeats, args.eps_min
        )
        worst_out = {q: w["error"] for q, w in rep["worst"].items()}
        c = rep["cost"]
        print(f"{name}: {rep['escaped']} escaped, {time.perf_counter() - t0:.0f} s", flush=True)
        print(
            "  worst: " + ", ".join(f"{q} {e:.1e}" for q, e in worst_out.items() if e is not None)
        )
        print("  reference against itself: " + ", ".join(
            f"{q} {e:.1e}" for q, e in rep["reference_self"].items()))  # fmt: skip
        for k, v in c.items():
            print(f"  {k}: {v}")
        write_json(args.out, report)
    print(write_json(args.out, report))


if __name__ == "__main__":
    main()
