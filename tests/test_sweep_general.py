"""Sweeps over the generalised problem: exhaust velocity, v_inf, an elliptic start."""

import csv
import json
import math

import numpy as np
import pytest
import xarray as xr

import escape_jax as ej
from escape_jax._core.fields import header_name
from escape_jax._workflows.sweep import run_sweep, Sweep
from escape_jax.cli import main


A = np.geomspace(1e-3, 1e-2, 3)  # m/s^2
R0 = np.array([7.0e6, 9.0e6])  # m, about Earth
ISP = 1600.0  # s
C = ISP * 9.80665  # m/s: the CLI's --isp, with standard gravity
GRID = ["sweep", "--a-log", "1e-3", "1e-2", "3", "--r0-lin", "7000km", "9000km", "2"]


def read_csv(path):
    with open(path, newline="") as f:
        return [{header_name(k)[0]: v for k, v in row.items()} for row in csv.DictReader(f)]


def column(rows, name):
    return np.array([float(r[name]) if r[name] else np.nan for r in rows])


def test_cli_isp_sweep_equals_solve_bit_for_bit(tmp_path, capsys):
    out, nc = tmp_path / "isp.csv", tmp_path / "isp.nc"
    argv = [*GRID, "--isp", "1600s", "--chunk-size", "4", "--out", str(out), "--nc", str(nc)]
    assert main([*argv, "--no-progress"]) == 0
    capsys.readouterr()
    rows = read_csv(out)
    direct = ej.solve(A[:, None], R0[None, :], exhaust_velocity=C)
    assert np.all(np.asarray(direct.status) == 0)
    # The CSV writes every float to its last digit: the cells read back bit for bit.
    for name in (*ej.FIELDS, "propellant_fraction", "eps"):
        np.testing.assert_array_equal(
            column(rows, name), np.asarray(getattr(direct, name)).ravel(), err_msg=name
        )
    fraction = column(rows, "propellant_fraction")
    # The rocket equation: delta_v = c ln(1/(1 - propellant)), c = 1600 s * g0.
    np.testing.assert_allclose(column(rows, "delta_v"), C * np.log(1 / (1 - fraction)), rtol=1e-9)
    assert np.all((fraction > 0.1) & (fraction < 0.5))
    # Battin's forms are for constant acceleration: not applicable here (empty cells).
    assert all(r["battin_delta_v"] == "" for r in rows)
    # The corrected forms cover a finite exhaust velocity (kappa = v0/c = 0.42 to 0.48,
    # eps = 1.2e-4 to 2.0e-3 here), within 1e-3 of the numeric time.
    np.testing.assert_allclose(column(rows, "corrected_time"), column(rows, "time"), rtol=1e-3)
    with xr.open_dataset(nc, engine="h5netcdf") as ds:
        np.testing.assert_array_equal(ds["propellant_fraction"].values, direct.propellant_fraction)
        assert "exhaust_velocity=15690.64" in ds.attrs["history"]

    # A partial sweep with --isp 1600s is refused with another --isp, naming it.
    import escape_jax._workflows.sweep as sw

    real, calls = sw.solve, []

    def stop_after_one(*args, **kwargs):
        if calls:
            raise KeyboardInterrupt
        calls.append(kwargs)
        return real(*args, **kwargs)

    sw.solve = stop_after_one
    try:
        part = tmp_path / "part.csv"
        assert main([*argv[:-4], "--out", str(part), "--no-netcdf", "--no-progress"]) == 130
    finally:
        sw.solve = real
    assert calls[0]["exhaust_velocity"] == C  # passed to every chunk's solve
    assert "1 of 2 chunks are saved" in capsys.readouterr().err
    saved = json.loads((tmp_path / "part.csv.parts" / "sweep.json").read_text())
    assert saved["settings"]["exhaust_velocity"] == C
    cli = [*GRID, "--chunk-size", "4", "--out", str(part), "--no-netcdf", "--resume"]
    assert main([*cli, "--isp", "3000s", "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert f"exhaust_velocity={C}, now exhaust_velocity={3000 * 9.80665}" in err
    assert main([*cli, "--no-progress"]) == 2  # and without --isp (constant acceleration)
    assert "now exhaust_velocity=inf" in capsys.readouterr().err
    assert main([*cli, "--isp", "1600s", "--no-progress", "--no-netcdf"]) == 0
    assert part.read_bytes() == out.read_bytes()


def test_default_sweep_has_zero_propellant_and_records_the_seed_case(tmp_path):
    sweep = Sweep.from_grid(A, R0, ej.MU_EARTH, chunk_size=4)
    settings = sweep.settings()
    assert (settings["exhaust_velocity"], settings["v_inf"]) == ("inf", 0.0)
    assert (settings["eccentricity"], settings["true_anomaly"]) == (0.0, 0.0)
    table = run_sweep(sweep, tmp_path / "d.csv", progress=False)
    assert list(table)[list(table).index("flight_path_angle") + 1] == "propellant_fraction"
    np.testing.assert_array_equal(table["propellant_fraction"], np.zeros(A.size * R0.size))
    assert np.all(np.isfinite(table["battin_delta_v"]))  # the closed forms apply


def test_sweep_v_inf_and_elliptic_start_equal_solve(tmp_path):
    e0 = (42164e3 - 6678e3) / (42164e3 + 6678e3)  # a GTO, from perigee
    settings = {"v_inf": 1000.0, "eccentricity": e0, "true_anomaly": 0.0}
    sweep = Sweep(A, np.full(A.size, 6678e3), ej.MU_EARTH, chunk_size=2, **settings)
    table = run_sweep(sweep, tmp_path / "g.csv", progress=False)
    direct = ej.solve(A, 6678e3, **settings)
    np.testing.assert_array_equal(table["delta_v"], direct.delta_v)
    np.testing.assert_array_equal(table["time"], direct.time)
    assert np.all(np.isnan(table["battin_delta_v"]))
    other = Sweep(A, np.full(A.size, 6678e3), ej.MU_EARTH, chunk_size=2, **settings)
    assert other.fingerprint() == sweep.fingerprint()
    other.v_inf = 2000.0
    assert other.fingerprint() != sweep.fingerprint()
    with pytest.raises(ValueError, match="v_inf is set by Sweep"):
        run_sweep(sweep, tmp_path / "h.csv", progress=False, solve_kwargs={"v_inf": 1.0})
    with pytest.raises(ValueError, match="eccentricity must be a scalar"):
        Sweep(A, A, 1.0, eccentricity=np.array([0.1, 0.2]))
    assert math.isinf(Sweep(A, A, 1.0).exhaust_velocity)


def test_cli_defaults_are_the_library_defaults():
    import inspect

    from escape_jax._workflows.study import run_study
    from escape_jax.cli import build_parser
    from escape_jax.cli.args import problem_args

    fields = ej.Sweep.__dataclass_fields__
    given = problem_args(build_parser().parse_args(["sweep"]))
    assert given == {k: fields[k].default for k in given}
    assert given["exhaust_velocity"] == math.inf
    deg = problem_args(build_parser().parse_args(["sweep", "--true-anomaly", "90deg"]))
    assert deg["true_anomaly"] == math.pi / 2
    args = build_parser().parse_args(["study"])
    assert args.real_points == inspect.signature(run_study).parameters["real_points"].default


def test_a_generalised_sweep_records_its_settings_as_data(tmp_path, capsys):
    # Read alone, each file says what was solved: every setting as typed, in SI.
    out, nc = tmp_path / "g.csv", tmp_path / "g.nc"
    typed = ["--isp", "1600s", "--ecc", "0.05", "--true-anomaly", "90deg", "--v-inf", "1km/s"]
    assert main([*GRID, *typed, "--out", str(out), "--nc", str(nc), "--no-progress"]) == 0
    capsys.readouterr()
    # The CLI's conversions: isp * g0, degrees * pi/180, km/s * 1000.
    expected = {"exhaust_velocity": C, "v_inf": 1000.0, "eccentricity": 0.05}
    expected["true_anomaly"] = 90 * math.pi / 180
    units = {"exhaust_velocity": "m/s", "v_inf": "m/s", "eccentricity": "1", "true_anomaly": "rad"}
    with open(out, newline="") as f:
        header = next(csv.reader(f))
    # Beside the inputs, after mu.
    assert header[2:8] == ["mu [m^3/s^2]", *(f"{k} [{units[k]}]" for k in expected), "eps [1]"]
    rows = read_csv(out)
    assert len(rows) == A.size * R0.size
    for k, v in expected.items():
        np.testing.assert_array_equal(column(rows, k), np.full(len(rows), v), err_msg=k)
    direct = ej.solve(A[:, None], R0[None, :], **expected)
    assert np.all(np.asarray(direct.status) == 0)
    np.testing.assert_array_equal(column(rows, "delta_v"), np.asarray(direct.delta_v).ravel())
    with xr.open_dataset(nc, engine="h5netcdf") as ds:
        for k, v in expected.items():  # CF scalar coordinates, with units and long_name
            assert ds[k].shape == () and float(ds[k]) == v, k
            assert ds[k].attrs["units"] == units[k] and ds[k].attrs["long_name"], k
        assert "circular" not in ds.attrs["title"]
        assert ds.attrs["title"] == (
            "Escape to v_inf = 1000 m/s from an orbit of eccentricity 0.05 at true anomaly "
            f"{math.pi / 2:.10g} rad under tangential thrust with exhaust velocity "
            f"{C:.10g} m/s (escape_jax)"
        )
        rtol = Sweep.__dataclass_fields__["rtol"].default  # the CLI's default too
        assert (ds.attrs["rtol"], ds.attrs["max_steps"]) == (rtol, ej.DEFAULT_MAX_STEPS)
        assert ds["delta_v"].dims == ("a", "r0") and "eccentricity" not in ds.data_vars


def test_the_seed_case_sweep_records_its_settings_too(tmp_path):
    table = run_sweep(
        Sweep(A, np.full(A.size, 7e6), ej.MU_EARTH), tmp_path / "s.csv", progress=False
    )
    rows = read_csv(tmp_path / "s.csv")
    for k, v in {"exhaust_velocity": math.inf, "v_inf": 0.0, "eccentricity": 0.0}.items():
        np.testing.assert_array_equal(column(rows, k), np.full(A.size, v), err_msg=k)
        np.testing.assert_array_equal(table[k], np.full(A.size, v), err_msg=k)
    np.testing.assert_array_equal(column(rows, "true_anomaly"), np.zeros(A.size))
    sweep = Sweep.from_grid(A, R0, ej.MU_EARTH, chunk_size=4)
    run_sweep(sweep, tmp_path / "g.csv", netcdf=tmp_path / "g.nc", progress=False)
    with xr.open_dataset(tmp_path / "g.nc", engine="h5netcdf") as ds:
        assert (
            ds.attrs["title"] == "Escape from a circular orbit under tangential thrust (escape_jax)"
        )
        assert math.isinf(float(ds["exhaust_velocity"])) and float(ds["v_inf"]) == 0.0


def test_a_sweep_with_a_steering_law_records_and_names_it(tmp_path):

    a, r0 = np.array([0.01, 0.02]), np.array([7e6, 8e6])
    law = ej.FixedAngle(0.3)
    sweep = ej.Sweep.from_grid(a, r0, ej.MU_EARTH)
    table = ej.run_sweep(
        sweep, tmp_path / "s.csv", netcdf=tmp_path / "s.nc", solve_kwargs={"steering": law},
        progress=False,
    )  # fmt: skip
    aa, rr = np.meshgrid(a, r0, indexing="ij")
    direct = ej.solve(aa.ravel(), rr.ravel(), steering=law)
    np.testing.assert_array_equal(np.asarray(table["delta_v"]), np.asarray(direct.delta_v))
    ds = xr.open_dataset(tmp_path / "s.nc")
    assert ds.attrs["steering"] == "FixedAngle(alpha=0.3)"
    assert "thrust steered by FixedAngle(alpha=0.3)" in ds.attrs["title"]
