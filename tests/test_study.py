"""The main job and the figures, at reduced size."""

import json

import matplotlib


matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

import escape_jax as ej  # noqa: E402
from escape_jax import plots  # noqa: E402
from escape_jax._workflows.study import run_study  # noqa: E402
from escape_jax.cli import main  # noqa: E402


SMALL = {
    "a_points": 10,
    "grid_points": 5,
    "boundary_eps_min": 1e-4,
    "points_per_decade": 2,
    "real_points": 8,
    "strategy_points": 4,
}
G0 = 9.80665  # m/s^2, standard gravity: exhaust velocity = Isp * G0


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
    import escape_jax._workflows.study as st

    real = st.run_study
    monkeypatch.setattr(st, "run_study", lambda out, **kw: real(out, **{**kw, **SMALL}))
    assert main(["figures", "--out", str(tmp_path), "--format", "svg", "--no-progress"]) == 0
    assert "figures" in capsys.readouterr().out
    svgs = list(tmp_path.glob("*.svg"))
    assert len(svgs) >= 7 and not list(tmp_path.glob("*.csv"))


def read_table(path):
    """An escape_jax CSV as {name: float array} (headers carry units; empty cells NaN)."""
    import csv

    from escape_jax._core.fields import header_name

    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    names = {k: header_name(k)[0] for k in rows[0]}
    words = {"True": 1.0, "False": 0.0}
    return {
        names[k]: np.array([words[r[k]] if r[k] in words else float(r[k] or "nan") for r in rows])
        for k in rows[0]
        if k not in ("status_name", "steering")
    }


def test_real_spacecraft_stage(study):
    out, summary = study
    for name in ("11_real_isp.png", "12_real_v_inf.png", "13_real_gto.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    isp = read_table(out / "real_spacecraft_isp.csv")
    assert np.all(isp["status"] == 0) and isp["a"].size == 4 * 8
    np.testing.assert_array_equal(np.unique(isp["isp"]), [1000.0, 1600.0, 3000.0, np.inf])
    np.testing.assert_allclose(isp["a"][:8], np.geomspace(1e-4, 1e-1, 8), rtol=1e-15)
    np.testing.assert_allclose(isp["eps"], isp["a"] * 7.0e6**2 / ej.MU_EARTH, rtol=1e-15)
    # The rocket equation holds in the table: delta_v = c ln(1/(1 - propellant)).
    finite = np.isfinite(isp["isp"])
    c, fraction = isp["exhaust_velocity"][finite], isp["propellant_fraction"][finite]
    np.testing.assert_allclose(c, isp["isp"][finite] * G0, rtol=1e-15)
    np.testing.assert_allclose(isp["delta_v"][finite], c * np.log(1 / (1 - fraction)), rtol=1e-9)
    assert np.all(isp["propellant_fraction"][~finite] == 0)
    # As Isp grows the curves approach constant acceleration (from below: the
    # acceleration grows as mass is spent), at every thrust, for time and delta-v.
    by = {i: {q: isp[q][isp["isp"] == i] for q in ("time", "delta_v")} for i in (1000, 1600, 3000)}
    for q in ("time", "delta_v"):
        gaps = [isp[q][~finite] - by[i][q] for i in (1000, 1600, 3000)]
        assert np.all(gaps[0] > gaps[1]) and np.all(gaps[1] > gaps[2]) and np.all(gaps[2] > 0)
    # More propellant for a lower Isp: at a = 1e-4 m/s^2, Isp 1000 s spends 0.52 of the mass
    # (delta-v 7.12 km/s, `escape_jax.solve`), Isp 3000 s 0.22.
    first = isp["a"] == 1e-4
    np.testing.assert_allclose(
        isp["propellant_fraction"][first & (isp["isp"] == 1000)], 0.516, atol=0.002
    )
    np.testing.assert_allclose(
        isp["propellant_fraction"][first & (isp["isp"] == 3000)], 0.217, atol=0.002
    )

    v_inf = read_table(out / "real_spacecraft_v_inf.csv")
    dv = {v: v_inf["delta_v"][v_inf["v_inf"] == v] for v in (0.0, 1000.0, 2000.0, 3000.0)}
    np.testing.assert_array_equal(dv[0.0], isp["delta_v"][~finite])  # the same solve
    assert np.all(dv[0.0] < dv[1000.0]) and np.all(dv[1000.0] < dv[2000.0])
    assert np.all(dv[2000.0] < dv[3000.0])

    gto = read_table(out / "real_spacecraft_gto.csv")
    e0 = (42164e3 - 6678e3) / (42164e3 + 6678e3)
    from_gto, circular = gto["eccentricity"] == e0, gto["eccentricity"] == 0
    assert from_gto.sum() == circular.sum() == 5 * 8 and np.all(gto["r0"] == 6678e3)
    # A GTO from perigee starts with energy -mu/(rp + ra) instead of -mu/(2 rp): less to add.
    assert np.all(gto["delta_v"][from_gto] < gto["delta_v"][circular])
    assert np.all(gto["time"][from_gto] < gto["time"][circular])

    real = json.loads((out / "summary.json").read_text())["real_spacecraft"]
    direct = ej.solve(0.005, 7.0e6, exhaust_velocity=1600 * G0)
    for q in ("time", "delta_v", "propellant_fraction"):
        np.testing.assert_allclose(real["isp"]["1600"][q], float(getattr(direct, q)), rtol=1e-12)
    np.testing.assert_allclose(real["isp"]["1600"]["propellant_fraction"], 0.3388, atol=1e-4)
    np.testing.assert_allclose(
        real["v_inf"]["1000"]["delta_v"],
        float(ej.solve(0.005, 7.0e6, v_inf=1000.0).delta_v),
        rtol=1e-12,
    )
    gto_dv, circular_dv = real["gto"]["GTO"]["delta_v"], real["gto"]["circular"]["delta_v"]
    np.testing.assert_allclose(
        gto_dv, float(ej.solve(0.005, 6678e3, eccentricity=e0).delta_v), rtol=1e-12
    )
    assert gto_dv < 0.55 * circular_dv  # 3.29 km/s against 6.77 km/s


def test_thrust_strategies_stage(study):
    out, summary = study
    for name in ("14_steering_delta_v.png", "15_tradeoff_front.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    laws = read_table(out / "strategies_steering.csv")
    steering = np.loadtxt(out / "strategies_steering.csv", delimiter=",", skiprows=1,
                          usecols=0, dtype=str)  # fmt: skip
    radial = np.char.startswith(steering, "radial")
    # Radial thrust escapes only above eps = 1/8 (Tsien): no_escape below, solved above.
    below = radial & (laws["eps"] <= 0.125)
    assert below.any() and np.all(laws["status"][below] == ej.Status.no_escape)
    assert np.all(laws["status"][radial & ~below] == 0)
    # The trade: within the year, for less propellant than continuous thrust.
    trade = summary["tradeoff"]
    for isp in ("1000", "1600", "3000"):
        x = trade[isp]
        assert x["status"] == 0 and x["time"] <= trade["time_limit"]
        assert x["propellant_fraction"] < x["continuous"]["propellant_fraction"]
    front = read_table(out / "strategies_front.csv")
    assert set(np.unique(front["isp"])) == {1000.0, 1600.0, 3000.0}


def test_real_spacecraft_plots_take_axes():
    a = np.geomspace(1e-3, 1e-2, 3)
    results = {"Isp 1600 s": ej.solve(a, 7e6, exhaust_velocity=1600 * G0), "c.a.": ej.solve(a, 7e6)}
    fig, axes = plt.subplots(1, 3)
    assert plots.plot_isp_study(a, 7e6, ej.MU_EARTH, results, axes=axes) is fig
    assert axes[2].get_ylabel() == "propellant fraction $1 - m/m_0$"
    fig, ax = plt.subplots()
    assert plots.plot_v_inf_study(a, 7e6, ej.MU_EARTH, results, ax=ax) is fig
    fig, axes = plt.subplots(1, 2)
    assert plots.plot_start_comparison(a, results, axes=axes) is fig
    assert axes[1].get_yscale() == "log"
    plt.close("all")
