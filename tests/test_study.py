"""The main job and the figures, at reduced size."""

import json

import matplotlib


matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

import escape_jax as ej  # noqa: E402
from escape_jax import plots  # noqa: E402
from escape_jax._study import run_study  # noqa: E402
from escape_jax.cli import main  # noqa: E402


SMALL = {"a_points": 10, "grid_points": 5, "boundary_eps_min": 1e-4, "points_per_decade": 2}


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    out = tmp_path_factory.mktemp("study")
    return out, run_study(out, progress=False, **SMALL)


def test_study_writes_figures_tables_and_summary(study):
    out, summary = study
    pngs = sorted(p.name for p in out.glob("*.png"))
    assert len(pngs) >= 7
    for name in ("seed_case.csv", "sweep_a.csv", "boundaries.csv", "sweep_grid.csv"):
        assert (out / name).stat().st_size > 0
    saved = json.loads((out / "summary.json").read_text())
    seed = ej.solve(0.005, 7.0e6)
    assert saved["seed_case"]["numeric"]["radius"] == float(seed.radius)
    # The path boundary is analytic: tol^2 / sqrt(20).
    ((lo, hi),) = saved["boundaries"]["path 0.05"]
    np.testing.assert_allclose(hi, 0.05**2 / np.sqrt(20), rtol=1e-10)
    assert saved["boundaries"]["radius 0.1"] == []
    # Every PNG is a real image.
    assert all((out / p).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for p in pngs)


def test_plot_functions_return_figures_and_take_axes():
    a = np.geomspace(1e-3, 0.5, 6)
    num, bat = ej.solve(a, 7.0e6), ej.battin(a, 7.0e6)
    fig, ax = plt.subplots()
    assert plots.plot_revolutions(a, num, bat, ax=ax) is fig
    fig2 = plots.plot_quantity("delta_v", a, num, bat)
    assert len(fig2.axes) == 2
    fig3 = plots.plot_boundary(
        np.geomspace(7e6, 4e7, 5), {"path 5%": [(1e-6, 5.6e-4)]}, mu=ej.MU_EARTH, eps_min=1e-6
    )
    assert fig3.axes[0].get_xscale() == "log"
    plt.close("all")


def test_cli_figures_svg(tmp_path, monkeypatch, capsys):
    import escape_jax._study as st

    real = st.run_study
    monkeypatch.setattr(st, "run_study", lambda out, **kw: real(out, **{**kw, **SMALL}))
    assert main(["figures", "--out", str(tmp_path), "--format", "svg", "--no-progress"]) == 0
    assert "figures" in capsys.readouterr().out
    svgs = list(tmp_path.glob("*.svg"))
    assert len(svgs) >= 7 and not list(tmp_path.glob("*.csv"))
