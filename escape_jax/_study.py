"""The main job: the seed's study end to end, on built-in defaults.

Okhitina & Mirer (MIPT, 2016) solve one case numerically (a = 0.005 m/s^2 from a
7000 km circular Earth orbit), sweep the thrust, and compare five quantities with
Battin's closed forms. This reproduces that, adds the applicability boundaries for 1%, 5%
and 10%, and writes every figure and table to one folder.
"""

import csv
import json
import time
from pathlib import Path

import numpy as np

from ._battin import battin, EPS_BATTIN_MAX
from ._bodies import BODIES, MU_EARTH
from ._boundary import applicability_table, CHOICES
from ._defaults import DEFAULT_EPS_MIN, DEFAULT_STUDY_A_POINTS, DEFAULT_STUDY_GRID_POINTS
from ._fit import corrected
from ._result import FIELDS, QUANTITIES, relative_error
from ._solve import solve
from ._trajectory import trajectory


SEED_A, SEED_R0 = 0.005, 7.0e6
TOLERANCES = (0.01, 0.05, 0.10)


def _cell(x) -> str:
    if isinstance(x, str):
        return x
    x = float(x)
    return repr(x) if np.isfinite(x) else ""


def _write_table(path: Path | None, columns: dict) -> None:
    if path is None:
        return
    names = list(columns)
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(names)
        for row in zip(*(np.asarray(columns[k]).reshape(-1) for k in names)):
            w.writerow([_cell(x) for x in row])


def run_study(
    out: str | Path = "escape-study",
    *,
    a_points: int = DEFAULT_STUDY_A_POINTS,
    grid_points: int = DEFAULT_STUDY_GRID_POINTS,
    boundary_eps_min: float = DEFAULT_EPS_MIN,
    points_per_decade: int = 8,
    fmt: str = "png",
    tables: bool = True,
    progress: bool = True,
    log=print,
) -> dict:
    """Run the study and write it to `out`. Returns a summary (also saved as JSON).

    `tables=False` writes the figures only (`escape-jax figures`).
    """
    import matplotlib.pyplot as plt

    from . import plots

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    steps = [
        "seed case",
        "sweep over a",
        "boundaries",
        "grid sweep",
        "figures",
    ]
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(steps), desc="study", unit=" step", dynamic_ncols=True)

    def advance(label):
        if bar is not None:
            bar.set_postfix_str(label)
            bar.update(1)

    files: list[str] = []

    def table_path(name):
        if not tables:
            return None
        files.append(name)
        return out / name

    # 1. The seed's case.
    num = solve(SEED_A, SEED_R0, MU_EARTH)
    bat = battin(SEED_A, SEED_R0, MU_EARTH)
    cor = corrected(SEED_A, SEED_R0, MU_EARTH)
    rel = relative_error(num, bat)
    seed = {
        "a": SEED_A,
        "r0": SEED_R0,
        "mu": MU_EARTH,
        "eps": float(num.eps),
        "numeric": {k: float(getattr(num, k)) for k in FIELDS},
        "battin": {k: float(getattr(bat, k)) for k in QUANTITIES},
        "corrected": {k: float(getattr(cor, k)) for k in QUANTITIES},
        "relative_error": {k: float(rel[k]) for k in QUANTITIES},
    }
    _write_table(
        table_path("seed_case.csv"),
        {
            "a": [SEED_A],
            "r0": [SEED_R0],
            "eps": [seed["eps"]],
            **{k: [seed["numeric"][k]] for k in FIELDS},
            **{f"battin_{k}": [seed["battin"][k]] for k in QUANTITIES},
            **{f"relative_error_{k}": [seed["relative_error"][k]] for k in QUANTITIES},
        },
    )
    traj = trajectory(SEED_A, SEED_R0, MU_EARTH)
    advance("seed case")

    # 2. The sweep over a at r0 = 7000 km, up to where Battin's forms stop.
    a_max = 0.999 * EPS_BATTIN_MAX * MU_EARTH / SEED_R0**2
    a = np.geomspace(1e-4, a_max, a_points)
    num_a = solve(a, SEED_R0, MU_EARTH)
    bat_a = battin(a, SEED_R0, MU_EARTH)
    rel_a = relative_error(num_a, bat_a)
    _write_table(
        table_path("sweep_a.csv"),
        {
            "a": a,
            "r0": np.full_like(a, SEED_R0),
            "eps": num_a.eps,
            **{k: getattr(num_a, k) for k in FIELDS},
            **{f"battin_{k}": getattr(bat_a, k) for k in QUANTITIES},
            **{f"relative_error_{k}": rel_a[k] for k in QUANTITIES},
        },
    )
    advance("sweep over a")

    # 3. Applicability boundaries for 1%, 5%, 10%.
    boundaries = applicability_table(
        CHOICES,
        TOLERANCES,
        (boundary_eps_min, EPS_BATTIN_MAX),
        points_per_decade=points_per_decade,
    )
    k = MU_EARTH / SEED_R0**2
    rows = [
        (q, tol, lo, hi, lo * k, hi * k)
        for (q, tol), res in boundaries.items()
        for lo, hi in res.intervals or [(np.nan, np.nan)]
    ]
    _write_table(
        table_path("boundaries.csv"),
        dict(
            zip(
                ("quantity", "tol", "eps_lo", "eps_hi", "a_lo_at_7000km", "a_hi_at_7000km"),
                zip(*rows),
            )
        ),
    )
    advance("boundaries")

    # 4. A grid sweep over (a, r0) for the heat map.
    a_g = np.geomspace(1e-4, 1e-1, grid_points)
    r0_g = np.geomspace(6.6e6, 4.2e7, grid_points)
    num_g = solve(a_g[:, None], r0_g[None, :], MU_EARTH)
    rel_g = relative_error(num_g, battin(a_g[:, None], r0_g[None, :], MU_EARTH))
    aa, rr = np.meshgrid(a_g, r0_g, indexing="ij")
    _write_table(
        table_path("sweep_grid.csv"),
        {
            "a": aa,
            "r0": rr,
            "eps": num_g.eps,
            **{k: getattr(num_g, k) for k in FIELDS},
            **{f"relative_error_{k}": rel_g[k] for k in QUANTITIES},
        },
    )
    advance("grid sweep")

    # 5. Figures.
    def save(fig, name):
        path = out / f"{name}.{fmt}"
        fig.savefig(path, dpi=130, bbox_inches="tight")
        plt.close(fig)
        files.append(path.name)

    save(
        plots.plot_trajectory(
            traj,
            title=(
                f"Escape spiral: a = {SEED_A} m/s$^2$ from r$_0$ = 7000 km (Earth), "
                f"{seed['numeric']['revolutions']:.1f} revolutions"
            ),
        ),
        "01_trajectory",
    )
    save(plots.plot_revolutions(a, num_a, bat_a), "02_revolutions")
    for i, q in enumerate(("path", "time", "delta_v", "radius", "revolutions")):
        save(plots.plot_quantity(q, a, num_a, bat_a), f"{3 + i:02d}_{q}")
    eps_line = np.geomspace(1e-6, 0.999 * EPS_BATTIN_MAX, 300)
    save(
        plots.plot_relative_errors(
            eps_line,
            solve(eps_line, 1.0, 1.0),
            {"Battin": battin(eps_line, 1.0, 1.0), "corrected": corrected(eps_line, 1.0, 1.0)},
        ),
        "08_relative_errors",
    )
    r0_line = np.geomspace(6.6e6, 4.2e8, 50)
    for body, r0_body in (("earth", r0_line), ("mars", np.geomspace(3.6e6, 2.0e8, 50))):
        curves = {
            f"{'delta_v (= time)' if q == 'delta_v' else q} {tol:.0%}": boundaries[
                (q, tol)
            ].intervals
            for q in ("delta_v", "revolutions")
            for tol in TOLERANCES
        }
        save(
            plots.plot_boundary(
                r0_body, curves, body=body.capitalize(), mu=BODIES[body], eps_min=boundary_eps_min
            ),
            f"09_boundary_{body}",
        )
    save(
        plots.plot_sweep_heatmap(
            a_g,
            r0_g,
            rel_g["delta_v"],
            label="|relative error| of Battin's delta-v",
            title="Battin's delta-v error over (r0, a); white: eps >= 1/sqrt(20), undefined",
        ),
        "10_heatmap_delta_v",
    )
    advance("figures")
    if bar is not None:
        bar.close()

    summary = {
        "out": str(out),
        "seconds": time.perf_counter() - t_start,
        "seed_case": seed,
        "boundaries": {
            f"{q} {tol:g}": boundaries[(q, tol)].intervals for q in CHOICES for tol in TOLERANCES
        },
        "files": files,
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    files.append("summary.json")
    return summary
