"""The main job: the seed's study end to end, on built-in defaults.

Okhitina & Mirer (MIPT, 2016) solve one case numerically (a = 0.005 m/s^2 from a
7000 km circular Earth orbit), sweep the thrust, and compare five quantities with
Battin's closed forms. This reproduces that, adds the applicability boundaries for 1%, 5%
and 10%, and writes every figure and table to one folder.

`run_study` runs named stages, each a function that returns its data (`seed_case`,
`sweep_over_a`, `boundaries`, `grid_sweep`, `real_spacecraft`, `thrust_strategies`),
then writes their tables and `figures`.

`thrust_strategies` compares the steering laws with tangential thrust over eps, and maps
the propellant-time trade of thrusting on arcs around perigee from the GTO (`tradeoff`).

`real_spacecraft` answers what users ask first, beyond the seed's constant acceleration:
what a real engine (finite specific impulse: the acceleration grows as propellant is
spent) costs in time, delta-v and propellant; what a target C3 (`v_inf > 0`) adds; and
how escape from a GTO (from its perigee) compares with a circular start there.
"""

import dataclasses
import json
import math
import time
from pathlib import Path

import jax
import numpy as np

from .._core.bodies import BODIES, G0, MU_EARTH
from .._core.defaults import (
    DEFAULT_ATOL,
    DEFAULT_EPS_MIN,
    DEFAULT_MAX_STEPS,
    DEFAULT_RTOL,
    DEFAULT_STUDY_A_POINTS,
    DEFAULT_STUDY_GRID_POINTS,
    DEFAULT_STUDY_REAL_POINTS,
    DEFAULT_STUDY_STRATEGY_POINTS,
)
from .._core.fields import document, FIELDS, OUTPUTS, QUANTITIES
from .._core.result import Status, without_answer
from .._core.steering import Circumferential, FixedAngle, Radial
from .._io.files import write_csv
from .._io.progress import logger, progress_bar
from .._physics.battin import battin, EPS_BATTIN_MAX
from .._solve import estimated_cost, solve
from .boundary import Applicability, applicability_table, CHOICES
from .compare import compare, Comparison
from .fit import corrected
from .tradeoff import Tradeoff, tradeoff
from .trajectory import trajectory


SEED_A, SEED_R0 = 0.005, 7.0e6
TOLERANCES = (0.01, 0.05, 0.10)
GRID_A, GRID_R0 = (1e-4, 1e-1), (6.6e6, 4.2e7)  # the heat map's ranges, m/s^2 and m
# The real spacecraft stage: specific impulses (s; inf: constant acceleration), target
# hyperbolic excess speeds (m/s), and a GTO (perigee, apogee radii, m) started at perigee.
REAL_A = (1e-4, 1e-1)
REAL_ISP = (1000.0, 1600.0, 3000.0, math.inf)
REAL_V_INF = (0.0, 1000.0, 2000.0, 3000.0)
GTO_PERIGEE, GTO_APOGEE = 6678e3, 42164e3
GTO_ECCENTRICITY = (GTO_APOGEE - GTO_PERIGEE) / (GTO_APOGEE + GTO_PERIGEE)
GTO_ZOOM_A = (1.0e-3, 1.3e-3)  # m/s^2: figure 13's zoom on the GTO's wiggles
# The thrust strategies stage: the steering laws over eps (circular start), and the
# trade of perigee arcs from the GTO (1 N on 1,000 kg, three Isp, to C3 = 0, coasting
# only while the apoapsis is below the Moon's distance), with a time limit of a year.
STRATEGY_EPS = (1e-4, 0.5)
STRATEGY_LAWS = {
    "circumferential": Circumferential(),
    "fixed angle 0.3 rad (17 deg)": FixedAngle(0.3),
    "fixed angle 1.0 rad (57 deg)": FixedAngle(1.0),
    "radial (escapes above eps = 1/8)": Radial(),
}
TRADE_A, TRADE_ISP = 1e-3, (1000.0, 1600.0, 3000.0)
TRADE_MAX_APOAPSIS, TRADE_TIME_LIMIT = 384.4e6, 365.25 * 86400.0


def seed_case() -> Comparison:
    """The seed's case, numeric against the closed forms."""
    return compare(SEED_A, SEED_R0, MU_EARTH)


def sweep_over_a(points: int) -> Comparison:
    """The thrust at r0 = 7000 km, from 1e-4 m/s^2 up to where Battin's forms stop."""
    a_max = 0.999 * EPS_BATTIN_MAX * MU_EARTH / SEED_R0**2
    return compare(np.geomspace(1e-4, a_max, points), SEED_R0, MU_EARTH, with_corrected=False)


def boundaries(eps_min: float, points_per_decade: int) -> dict[tuple[str, float], Applicability]:
    """Where each quantity (and all at once) is within 1%, 5% and 10%."""
    return applicability_table(
        CHOICES, TOLERANCES, (eps_min, EPS_BATTIN_MAX), points_per_decade=points_per_decade
    )


def grid_sweep(points: int) -> Comparison:
    """A `points x points` grid over (a, r0) about Earth, for the heat map."""
    a = np.geomspace(*GRID_A, points)[:, None]
    r0 = np.geomspace(*GRID_R0, points)[None, :]
    return compare(a, r0, MU_EARTH, with_corrected=False)


def real_spacecraft(points: int) -> dict:
    """Thrust sweeps (`points` values of a, 1e-4 to 1e-1 m/s^2) of the generalised problem.

    **Returns:** a dict with `a` (the thrust values), `isp` (Isp -> `EscapeResult` at
    r0 = 7000 km; Isp = inf is constant acceleration), `v_inf` (v_inf -> result at
    7000 km, constant acceleration), `starts` (`"GTO"` and `"circular"` -> result from
    r0 = 6678 km, the GTO at its perigee, over `a_starts`: `5 * points` values), and
    `a_zoom` and `zoom` (the two starts over `8 * points` values of a from 1.0e-3 to
    1.3e-3 m/s^2, where the GTO's wiggles are narrow), and `seed` (the same cases at the
    seed's a = 0.005 m/s^2, for the summary).
    """
    a = np.geomspace(*REAL_A, points)
    # From the GTO, delta-v wiggles with the phase on the orbit where the energy reaches
    # zero (thrust adds energy fastest at perigee), a wiggle each time the spiral takes
    # one revolution less. A wiggle spans 23% of a at a = 1e-2 m/s^2, 3.3% at 1e-3 and
    # 0.3% at 1e-4: 5x the points (3.5% apart) resolve them above about 6e-3, and the
    # zoom's 8x the points over a = 1.0e-3 to 1.3e-3 (0.08% apart) those there, about 40
    # points a wiggle; elsewhere below 6e-3 they are aliased.
    a_starts = np.geomspace(*REAL_A, 5 * points)
    a_zoom = np.geomspace(*GTO_ZOOM_A, 8 * points)

    def cases(a, a_starts):
        isp = {
            i: solve(a, SEED_R0, MU_EARTH, exhaust_velocity=i * G0, throw=False) for i in REAL_ISP
        }
        v_inf = {v: solve(a, SEED_R0, MU_EARTH, v_inf=v, throw=False) for v in REAL_V_INF}
        gto = {"eccentricity": GTO_ECCENTRICITY, "true_anomaly": 0.0}
        starts = {
            "GTO": solve(a_starts, GTO_PERIGEE, MU_EARTH, throw=False, **gto),
            "circular": solve(a_starts, GTO_PERIGEE, MU_EARTH, throw=False),
        }
        return {"isp": isp, "v_inf": v_inf, "starts": starts}

    seed = np.array([SEED_A])
    zoom = cases(seed, a_zoom)["starts"]
    return {
        "a": a,
        "a_starts": a_starts,
        **cases(a, a_starts),
        "a_zoom": a_zoom,
        "zoom": zoom,
        "seed": cases(seed, seed),
    }


def thrust_strategies(points: int) -> dict:
    """The steering laws against tangential thrust over `points` values of eps from the
    seed's circular orbit (7000 km; eps 1e-4 to 0.5; radial thrust only above its
    critical 1/8, below which it never escapes), and the propellant-time trade of
    perigee arcs from the GTO.

    **Returns:** a dict with `eps`, `tangential` (its `EscapeResult`), `laws` (label ->
    result; radial's NaN below 1/8) and `trade` (Isp -> `Tradeoff`, the least propellant
    within `TRADE_TIME_LIMIT`, with its front over 12 half-widths; below 8 `points`, a
    quick look: `points // 2 + 1` half-widths, and no polish).
    """
    eps = np.geomspace(*STRATEGY_EPS, points)
    a = eps * MU_EARTH / SEED_R0**2  # from the seed's orbit, 7000 km
    laws = {}
    for label, law in STRATEGY_LAWS.items():
        use = eps > 0.125 if isinstance(law, Radial) else np.ones(eps.shape, bool)
        stand_in = 0.5 * MU_EARTH / SEED_R0**2
        laws[label] = solve(np.where(use, a, stand_in), SEED_R0, MU_EARTH, steering=law,
                            throw=False)  # fmt: skip
        if not use.all():  # (solved at a stand-in, then set aside)
            laws[label] = without_answer(laws[label], ~use, Status.no_escape)
    gto = {"eccentricity": GTO_ECCENTRICITY, "true_anomaly": 0.0}
    isp = np.asarray(TRADE_ISP)
    found = tradeoff(
        TRADE_A, r0=GTO_PERIGEE, mu=MU_EARTH, isp=isp, **gto, time_limit=TRADE_TIME_LIMIT,
        max_apoapsis=TRADE_MAX_APOAPSIS, **_trade_sizes(points),
    )  # fmt: skip
    trade = {float(i): _element(found, k) for k, i in enumerate(isp)}
    tangential = solve(a, SEED_R0, MU_EARTH)
    return {"eps": eps, "tangential": tangential, "laws": laws, "trade": trade}


def _trade_sizes(points: int) -> dict:
    if points >= 8:
        return {"samples": 12, "refine": 6}
    return {"samples": points // 2 + 1, "refine": 2, "teeth": 1, "polish_steps": 0}


def _element(t: Tradeoff, k: int) -> Tradeoff:
    """Element `k` of a one-dimensional `Tradeoff`."""
    front = dataclasses.replace(t.front, **{
        f.name: getattr(t.front, f.name)[k]
        for f in dataclasses.fields(t.front) if f.name != "half_width"
    })  # fmt: skip
    parts = {n: getattr(t, n)[k] for n in ("half_width", "status", "at_bound", "evaluations")}
    solution = jax.tree_util.tree_map(lambda x: x[k], t.solution)
    return dataclasses.replace(t, front=front, solution=solution, limit=t.limit[k], **parts)


def strategy_tables(strategies: dict) -> dict[str, dict[str, np.ndarray]]:
    """The thrust strategies stage as two tables: the laws over eps, the trade's fronts."""
    eps = strategies["eps"]
    parts = [("tangential", strategies["tangential"]), *strategies["laws"].items()]
    laws = {
        "steering": np.repeat([label for label, _ in parts], eps.size),
        "eps": np.tile(eps, len(parts)),
        "a": np.tile(eps * MU_EARTH / SEED_R0**2, len(parts)),
        "r0": np.full(eps.size * len(parts), SEED_R0),
        "status": np.concatenate([np.asarray(r.status) for _, r in parts]),
        **{k: np.concatenate([np.asarray(getattr(r, k)) for _, r in parts]) for k in OUTPUTS},
    }
    fronts = {"isp": [], "half_width": [], "delta_v": [], "propellant_fraction": [],
              "time": [], "revolutions": [], "pareto": [], "status": []}  # fmt: skip
    for isp, t in strategies["trade"].items():
        f = t.front
        fronts["isp"].append(np.full(f.half_width.size, isp))
        fronts["half_width"].append(f.half_width)
        for k in ("delta_v", "propellant_fraction", "time", "revolutions", "pareto", "status"):
            fronts[k].append(np.asarray(getattr(f, k)))
    return {
        "strategies_steering.csv": laws,
        "strategies_front.csv": {k: np.concatenate(v) for k, v in fronts.items()},
    }


def _trade_summary(trade: dict[float, Tradeoff]) -> dict:
    out = {
        "a": TRADE_A,
        "perigee": GTO_PERIGEE,
        "apogee": GTO_APOGEE,
        "max_apoapsis": TRADE_MAX_APOAPSIS,
        "time_limit": TRADE_TIME_LIMIT,
    }
    picked = ("time", "delta_v", "propellant_fraction")
    for isp, t in trade.items():
        r = t.solution
        out[f"{isp:g}"] = {
            "status": int(t.status),
            "half_width": float(t.half_width),
            **{k: float(getattr(r, k)) for k in picked},
            "continuous": {
                k: float(getattr(t.front, k)[-1])
                for k in ("time", "delta_v", "propellant_fraction")
            },
        }
    return out


def real_spacecraft_tables(real: dict) -> dict[str, dict[str, np.ndarray]]:
    """The real spacecraft stage as three long tables (a row per case and thrust)."""

    def rows(results: dict, r0: float, settings, a=real["a"]) -> dict[str, np.ndarray]:
        parts = []
        for key, r in results.items():
            columns = {**settings(key), "a": a, "r0": r0, "mu": MU_EARTH}
            columns.update({"eps": r.eps, "status": r.status})
            columns.update({k: getattr(r, k) for k in OUTPUTS})
            columns["num_steps"] = r.num_steps
            n = np.size(a)
            parts.append({k: np.broadcast_to(np.asarray(v), (n,)) for k, v in columns.items()})
        return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}

    return {
        "real_spacecraft_isp.csv": rows(
            real["isp"], SEED_R0, lambda i: {"isp": i, "exhaust_velocity": i * G0}
        ),
        "real_spacecraft_v_inf.csv": rows(real["v_inf"], SEED_R0, lambda v: {"v_inf": v}),
        "real_spacecraft_gto.csv": rows(
            real["starts"],
            GTO_PERIGEE,
            lambda start: {"eccentricity": GTO_ECCENTRICITY if start == "GTO" else 0.0},
            real["a_starts"],
        ),
    }


def boundary_rows(found: dict[tuple[str, float], Applicability]) -> dict[str, list]:
    """The boundaries as table columns, with the thrust at r0 = 7000 km."""
    k = MU_EARTH / SEED_R0**2
    rows = [
        (q, tol, lo, hi, lo * k, hi * k)
        for (q, tol), res in found.items()
        for lo, hi in res.intervals or [(np.nan, np.nan)]
    ]
    names = ("quantity", "tol", "eps_lo", "eps_hi", "a_lo_at_7000km", "a_hi_at_7000km")
    return {name: list(column) for name, column in zip(names, zip(*rows))}


def figures(
    out: Path,
    fmt: str,
    seed,
    sweep_a,
    found,
    grid,
    eps_min: float,
    real: dict | None = None,
    strategies: dict | None = None,
) -> list[str]:
    """Every figure of the study, written to `out`; returns the file names."""
    import matplotlib.pyplot as plt  # matplotlib loads only when figures are drawn

    from .. import plots

    files = []

    def save(fig, name):
        path = out / f"{name}.{fmt}"
        fig.savefig(path, dpi=130, bbox_inches="tight")
        plt.close(fig)
        files.append(path.name)

    revolutions = float(seed.numeric.revolutions)
    title = (
        f"Escape spiral: a = {SEED_A} m/s$^2$ from r$_0$ = 7000 km (Earth), "
        f"{revolutions:.1f} revolutions"
    )
    save(plots.plot_trajectory(trajectory(SEED_A, SEED_R0, MU_EARTH), title=title), "01_trajectory")
    a = np.asarray(sweep_a.a)
    save(plots.plot_revolutions(a, sweep_a.numeric, sweep_a.battin), "02_revolutions")
    for i, q in enumerate(("path", "time", "delta_v", "radius", "revolutions")):
        save(plots.plot_quantity(q, a, sweep_a.numeric, sweep_a.battin), f"{3 + i:02d}_{q}")
    eps_line = np.geomspace(1e-6, 0.999 * EPS_BATTIN_MAX, 300)
    save(
        plots.plot_relative_errors(
            eps_line,
            solve(eps_line, 1.0, 1.0),
            {"Battin": battin(eps_line, 1.0, 1.0), "corrected": corrected(eps_line, 1.0, 1.0)},
        ),
        "08_relative_errors",
    )
    ranges = {"earth": np.geomspace(6.6e6, 4.2e8, 50), "mars": np.geomspace(3.6e6, 2.0e8, 50)}
    curves = {
        f"{'delta_v (= time)' if q == 'delta_v' else q} {tol:.0%}": found[(q, tol)].intervals
        for q in ("delta_v", "revolutions")
        for tol in TOLERANCES
    }
    for body, r0_body in ranges.items():
        fig = plots.plot_boundary(
            r0_body, curves, body=body.capitalize(), mu=BODIES[body], eps_min=eps_min
        )
        save(fig, f"09_boundary_{body}")
    save(
        plots.plot_sweep_heatmap(
            np.asarray(grid.a)[:, 0],
            np.asarray(grid.r0)[0, :],
            grid.relative_error["delta_v"],
            label="|relative error| of Battin's delta-v",
            title="Battin's delta-v error over (r0, a); white: eps >= 1/sqrt(20), undefined",
        ),
        "10_heatmap_delta_v",
    )
    if real is not None:
        a = real["a"]
        isp = {_isp_label(i): r for i, r in real["isp"].items()}
        save(plots.plot_isp_study(a, SEED_R0, MU_EARTH, isp), "11_real_isp")
        v_inf = {_v_inf_label(v): r for v, r in real["v_inf"].items()}
        save(plots.plot_v_inf_study(a, SEED_R0, MU_EARTH, v_inf), "12_real_v_inf")
        labels = {
            "GTO": f"GTO {GTO_PERIGEE / 1e3:.0f} x {GTO_APOGEE / 1e3:.0f} km, from perigee",
            "circular": f"circular, r$_0$ = {GTO_PERIGEE / 1e3:.0f} km",
        }
        starts = {labels[k]: r for k, r in real["starts"].items()}
        zoom = (real["a_zoom"], {labels[k]: r for k, r in real["zoom"].items()})
        save(plots.plot_start_comparison(real["a_starts"], starts, zoom=zoom), "13_real_gto")
    if strategies is not None:
        fig = plots.plot_steering_costs(
            strategies["eps"], strategies["laws"], strategies["tangential"]
        )
        save(fig, "14_steering_delta_v")
        fronts, optima = {}, {}
        for isp, t in strategies["trade"].items():
            label = _isp_label(isp)
            f = t.front
            fronts[label] = (f.half_width, f.propellant_fraction, f.time, f.pareto)
            if int(t.status) == 0:
                optima[label] = (float(t.solution.propellant_fraction), float(t.solution.time))
        fig = plots.plot_tradeoff(fronts, optima=optima, limit=TRADE_TIME_LIMIT)
        fig.axes[0].set_title(
            f"Perigee arcs from a GTO {GTO_PERIGEE / 1e3:.0f} x {GTO_APOGEE / 1e3:.0f} km, "
            f"a = {TRADE_A:g} m/s$^2$, to C$_3$ = 0, coasting while the apoapsis is below "
            f"{TRADE_MAX_APOAPSIS / 1e3:,.0f} km\n(dots: half-widths sampled, 11° to 180°; "
            "lines: their Pareto front; stars: the least propellant within a year)",
            fontsize=9,
        )
        save(fig, "15_tradeoff_front")
    return files


def _isp_label(isp: float) -> str:
    return "constant acceleration" if math.isinf(isp) else f"$I_{{sp}}$ = {isp:.0f} s"


def _v_inf_label(v_inf: float) -> str:
    c3 = (v_inf / 1e3) ** 2
    return f"$v_\\infty$ = {v_inf / 1e3:g} km/s (C$_3$ = {c3:g} km$^2$/s$^2$)"


def check_study_arguments(out: Path, *, fmt: str, boundary_eps_min: float, **counts) -> None:
    """Refuse what `run_study` could not finish, before it starts: `ValueError` naming
    the argument (and its `escape-jax study` option) and its value."""
    for name, value in counts.items():
        least = 1 if name == "points_per_decade" else 2
        whole = isinstance(value, (int, np.integer)) and not isinstance(value, bool)
        if not whole or value < least:
            why = "" if name == "points_per_decade" else " (a curve needs two points)"
            raise ValueError(
                f"{name} must be an integer of at least {least}{why}, got {name}={value!r}"
                + _cli_option(name, value)
            )
    eps = boundary_eps_min
    real = isinstance(eps, (int, float, np.floating)) and not isinstance(eps, bool)
    if not (real and math.isfinite(eps) and 0 < eps < EPS_BATTIN_MAX):
        raise ValueError(
            f"boundary_eps_min must be a number in (0, 1/sqrt(20) = {EPS_BATTIN_MAX:.6g}), the "
            f"lower end of the boundary search, got boundary_eps_min={eps!r}"
            + _cli_option("boundary_eps_min", eps)
        )
    steps = float(estimated_cost(float(eps), 1.0, 1.0)[()])
    if steps > DEFAULT_MAX_STEPS:
        raise ValueError(
            f"boundary_eps_min={eps!r} needs about {steps:,.0f} integrator steps, over the "
            f"step budget max_steps={DEFAULT_MAX_STEPS:,}; give a larger one"
            + _cli_option("boundary_eps_min", eps)
        )
    from matplotlib.backend_bases import FigureCanvasBase

    formats = FigureCanvasBase.get_supported_filetypes()
    if fmt not in formats:
        raise ValueError(f"fmt must be one of {', '.join(sorted(formats))}, got fmt={fmt!r}")
    if out.exists() and not out.is_dir():
        raise ValueError(f"out {out}: is not a folder; give a folder to write the study in")


_CLI_OPTIONS = {
    "a_points": "--a-points",
    "grid_points": "--grid-points",
    "real_points": "--real-points",
    "strategy_points": "--strategy-points",
    "boundary_eps_min": "--eps-min",
}


def _cli_option(name: str, value) -> str:
    option = _CLI_OPTIONS.get(name)
    return f" (CLI: {option} {value})" if option else ""


def run_study(
    out: str | Path = "escape-study",
    *,
    a_points: int = DEFAULT_STUDY_A_POINTS,
    grid_points: int = DEFAULT_STUDY_GRID_POINTS,
    boundary_eps_min: float = DEFAULT_EPS_MIN,
    points_per_decade: int = 8,
    real_points: int = DEFAULT_STUDY_REAL_POINTS,
    strategy_points: int = DEFAULT_STUDY_STRATEGY_POINTS,
    fmt: str = "png",
    tables: bool = True,
    progress: bool = True,
) -> dict:
    """Run the study and write it to `out`. Returns a summary (also saved as JSON).

    The stages, in order: `seed_case`, `sweep_over_a`, `boundaries`, `grid_sweep`,
    `real_spacecraft` (`real_points` thrust values), `thrust_strategies`
    (`strategy_points` values of eps) and `figures`; then the tables
    (CSV, headers with units) and `summary.json`.
    `tables=False` writes the figures only (`escape-jax figures`).

    Every argument is checked before any work (`ValueError` naming it and its value), so
    a bad one leaves nothing behind: the counts are integers of at least 2 (a curve
    needs two points; `points_per_decade` at least 1), `boundary_eps_min` lies in
    `(0, 1/sqrt(20))` within the step budget, `fmt` is a format matplotlib writes, and
    `out` is a folder or does not exist yet.
    """
    out = Path(out)
    check_study_arguments(
        out,
        a_points=a_points,
        grid_points=grid_points,
        boundary_eps_min=boundary_eps_min,
        points_per_decade=points_per_decade,
        real_points=real_points,
        strategy_points=strategy_points,
        fmt=fmt,
    )
    out.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    stages = {
        "seed case": seed_case,
        "sweep over a": lambda: sweep_over_a(a_points),
        "boundaries": lambda: boundaries(boundary_eps_min, points_per_decade),
        "grid sweep": lambda: grid_sweep(grid_points),
        "real spacecraft": lambda: real_spacecraft(real_points),
        "thrust strategies": lambda: thrust_strategies(strategy_points),
    }
    data = {}
    with progress_bar(progress, total=len(stages) + 1, desc="study", unit=" stage") as bar:
        for label, stage in stages.items():
            started = time.perf_counter()
            data[label] = stage()
            logger.info("study: %s in %.1f s", label, time.perf_counter() - started)
            bar.set_postfix_str(label)
            bar.update(1)
        seed, sweep_a, found, grid, real, strategies = data.values()
        files = figures(out, fmt, seed, sweep_a, found, grid, boundary_eps_min, real, strategies)
        bar.set_postfix_str("figures")
        bar.update(1)
    if tables:
        for name, columns in (
            ("seed_case.csv", seed.columns()),
            ("sweep_a.csv", sweep_a.columns()),
            ("boundaries.csv", boundary_rows(found)),
            ("sweep_grid.csv", grid.columns()),
            *real_spacecraft_tables(real).items(),
            *strategy_tables(strategies).items(),
        ):
            write_csv(out / name, columns)
            files.append(name)

    summary = document(
        {
            "out": str(out),
            "seconds": time.perf_counter() - t_start,
            "seed_case": _seed_summary(seed),
            "real_spacecraft": _real_summary(real),
            "tradeoff": _trade_summary(strategies["trade"]),
            "boundaries": {
                f"{q} {tol:g}": found[(q, tol)].intervals for q in CHOICES for tol in TOLERANCES
            },
            "files": files + ["summary.json"],
        },
        names=("a", "r0", "mu", "eps", *OUTPUTS, "isp", "v_inf", "eccentricity"),
        settings={
            "a_points": a_points,
            "grid_points": grid_points,
            "boundary_eps_min": boundary_eps_min,
            "points_per_decade": points_per_decade,
            "real_points": real_points,
            "strategy_points": strategy_points,
            "rtol": DEFAULT_RTOL,
            "atol": DEFAULT_ATOL,
            "max_steps": DEFAULT_MAX_STEPS,
        },
    )
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    return summary


def _seed_summary(seed: Comparison) -> dict:
    return {
        "a": SEED_A,
        "r0": SEED_R0,
        "mu": MU_EARTH,
        "eps": float(seed.numeric.eps),
        "numeric": {k: float(getattr(seed.numeric, k)) for k in FIELDS},
        "battin": {k: float(getattr(seed.battin, k)) for k in QUANTITIES},
        "corrected": {k: float(getattr(seed.corrected, k)) for k in QUANTITIES},
        "relative_error": {k: float(seed.relative_error[k]) for k in QUANTITIES},
    }


def _real_summary(real: dict) -> dict:
    """The real spacecraft stage at the seed's a = 0.005 m/s^2, SI units."""
    seed = real["seed"]

    def values(r, names):
        return {k: float(np.asarray(getattr(r, k))[0]) for k in names}

    picked = ("time", "delta_v", "propellant_fraction", "revolutions")
    return {
        "a": SEED_A,
        "r0": SEED_R0,
        "isp": {
            ("inf" if math.isinf(i) else f"{i:g}"): values(r, picked)
            for i, r in seed["isp"].items()
        },
        "v_inf": {f"{v:g}": values(r, ("time", "delta_v")) for v, r in seed["v_inf"].items()},
        "gto": {
            "perigee": GTO_PERIGEE,
            "apogee": GTO_APOGEE,
            "eccentricity": GTO_ECCENTRICITY,
            **{k: values(r, ("time", "delta_v")) for k, r in seed["starts"].items()},
        },
    }
