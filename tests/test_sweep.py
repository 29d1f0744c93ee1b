"""Sweeps: CSV and NetCDF output, interruption, resume, atomic files; the CLI."""

import csv
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import xarray as xr

import escape_jax as ej
from escape_jax._sweep import run_sweep, Sweep, SweepExistsError, SweepWarning
from escape_jax.cli import main


A = np.geomspace(1e-3, 1e-1, 4)
R0 = np.array([1.0, 1.5, 2.0])


def small_grid(**kwargs):
    return Sweep.from_grid(A, R0, 1.0, chunk_size=4, **kwargs)


def read_csv(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_grid_sweep_writes_csv_and_netcdf(tmp_path):
    out, nc = tmp_path / "s.csv", tmp_path / "s.nc"
    table = run_sweep(small_grid(), out, netcdf=nc, progress=False)
    rows = read_csv(out)
    assert len(rows) == A.size * R0.size
    direct = ej.solve(A[:, None], R0[None, :], 1.0)
    np.testing.assert_allclose(table["radius"].reshape(4, 3), direct.radius, rtol=1e-12)
    np.testing.assert_allclose([float(r["radius"]) for r in rows], table["radius"], rtol=1e-15)
    assert {
        "battin_radius",
        "relative_error_delta_v",
        "corrected_radius",
        "status",
        "status_name",
    } <= set(rows[0])
    np.testing.assert_allclose(
        table["corrected_radius"].reshape(4, 3),
        ej.corrected(A[:, None], R0[None, :], 1.0).radius,
        rtol=1e-14,
    )
    ds = xr.open_dataset(nc, engine="h5netcdf")
    assert ds["radius"].dims == ("a", "r0") and ds["radius"].attrs["units"] == "m"
    np.testing.assert_allclose(ds["revolutions"].values, direct.revolutions, rtol=1e-12)
    np.testing.assert_allclose(ds["a"].values, A)
    ds.close()
    assert not (tmp_path / "s.csv.parts").exists()
    # Ordinary files, as open() would make them (not mkstemp's private 0600).
    mask = os.umask(0)
    os.umask(mask)
    assert {out.stat().st_mode & 0o777, nc.stat().st_mode & 0o777} == {0o666 & ~mask}


def test_pairs_with_bad_element_keep_the_others(tmp_path):
    sweep = Sweep(np.array([0.01, -1.0, 0.02]), np.ones(3), 1.0, chunk_size=2)
    table = run_sweep(sweep, tmp_path / "p.csv", progress=False)
    assert list(table["status"]) == [0, ej.Status.invalid_input, 0]
    rows = read_csv(tmp_path / "p.csv")
    assert rows[1]["radius"] == "" and rows[1]["status_name"] == "invalid_input"
    np.testing.assert_allclose(
        float(rows[2]["radius"]), float(ej.solve(0.02, 1.0, 1.0).radius), rtol=1e-12
    )


def test_interrupt_keeps_chunks_and_resume_finishes(tmp_path, monkeypatch):
    import escape_jax._sweep as sw

    out = tmp_path / "i.csv"
    calls = {"n": 0}
    real = sw.solve

    def flaky(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 2:
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    monkeypatch.setattr(sw, "solve", flaky)
    with pytest.raises(KeyboardInterrupt, match=r"1 of 3 chunks are saved"):
        run_sweep(small_grid(), out, progress=False)
    assert not out.exists()  # no partial file at the final name
    assert len(list((tmp_path / "i.csv.parts").glob("chunk_*.npz"))) == 1
    with pytest.raises(SweepExistsError, match="pass resume=True"):
        run_sweep(small_grid(), out, progress=False)
    with pytest.raises(SweepExistsError, match="different sweep"):
        run_sweep(small_grid(rtol=1e-12), out, resume=True, progress=False)
    monkeypatch.setattr(sw, "solve", real)
    calls["n"] = 0
    counting = []
    monkeypatch.setattr(sw, "solve", lambda *a, **k: counting.append(1) or real(*a, **k))
    table = run_sweep(small_grid(), out, resume=True, progress=False)
    assert len(counting) == 2  # only the unfinished chunks
    full = run_sweep(small_grid(), tmp_path / "full.csv", progress=False)
    np.testing.assert_array_equal(table["radius"], full["radius"])
    with pytest.warns(SweepWarning, match=r"nothing to resume: .*i.csv is a finished one"):
        run_sweep(small_grid(), out, resume=True, progress=False)


def test_cli_sweep_killed_then_resumed(tmp_path):
    # A real process, stopped by SIGTERM mid-sweep, then finished with --resume.
    out = tmp_path / "k.csv"
    cmd = [
        sys.executable,
        "-m",
        "escape_jax.cli",
        "sweep",
        "--a-log",
        "1e-4",
        "1e-2",
        "40",
        "--r0-lin",
        "1",
        "2",
        "5",
        "--mu",
        "1",
        "--chunk-size",
        "8",
        "--out",
        str(out),
        "--no-progress",
    ]
    proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True)
    parts = tmp_path / "k.csv.parts"
    deadline = time.time() + 120
    while time.time() < deadline and len(list(parts.glob("chunk_*.npz"))) < 2:
        time.sleep(0.05)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "--resume" in err and not out.exists()
    saved = len(list(parts.glob("chunk_*.npz")))
    assert 2 <= saved < 25
    done = subprocess.run(cmd + ["--resume", "--json"], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout)
    assert summary["pairs"] == 200 and summary["ok"] == 200
    ds = xr.open_dataset(tmp_path / "k.nc", engine="h5netcdf")
    direct = ej.solve(np.geomspace(1e-4, 1e-2, 40)[:, None], np.linspace(1, 2, 5)[None, :], 1.0)
    np.testing.assert_allclose(ds["radius"].values, direct.radius, rtol=1e-12)
    ds.close()


def test_cli_sweep_pairs_csv_and_errors(tmp_path, capsys):
    pairs = tmp_path / "pairs.csv"
    pairs.write_text("a,r0\n0.005,7000km\n0.01,42164km\n")
    out = tmp_path / "o.csv"
    assert main(["sweep", "--pairs", str(pairs), "--out", str(out), "--no-progress", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["ok"] == 2 and summary["netcdf"] is None
    rows = read_csv(out)
    assert float(rows[0]["r0"]) == 7.0e6
    np.testing.assert_allclose(
        float(rows[0]["radius"]), float(ej.solve(0.005, 7e6).radius), rtol=1e-12
    )
    assert main(["sweep", "--a-log", "1e-4", "1e-2", "x", "--r0-log", "1", "2", "3"]) == 2
    assert "number of grid points must be a positive integer, got 'x'" in capsys.readouterr().err
    assert main(["sweep", "--a-log", "1e-4", "1e-2", "3"]) == 2
    assert "give exactly one of --r0-log and --r0-lin" in capsys.readouterr().err
    assert main(["sweep", "--pairs", str(tmp_path / "none.csv")]) == 2
    assert f"--pairs {tmp_path / 'none.csv'}: no such file" in capsys.readouterr().err
    assert main(["sweep", "--pairs", str(pairs), "--out", str(pairs)]) == 2
    assert "is the --pairs input; give another file" in capsys.readouterr().err
    bad = tmp_path / "bad.csv"
    bad.write_text("a,r0\n-1,7000km\n")
    assert main(["sweep", "--pairs", str(bad)]) == 2
    assert f"a must be positive and finite, got a='-1' (--pairs {bad} line 2)" in (
        capsys.readouterr().err
    )
