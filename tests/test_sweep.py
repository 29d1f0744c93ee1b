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
from escape_jax._core.fields import header_name
from escape_jax._workflows.sweep import run_sweep, Sweep, SweepExistsError, SweepWarning
from escape_jax.cli import main


A = np.geomspace(1e-3, 1e-1, 4)
R0 = np.array([1.0, 1.5, 2.0])


def small_grid(**kwargs):
    return Sweep.from_grid(A, R0, 1.0, chunk_size=4, **kwargs)


def read_csv(path):
    """The rows of an escape_jax CSV, keyed by name (headers carry units: `radius [m]`)."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    return [{header_name(k)[0]: v for k, v in row.items()} for row in rows]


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
    import escape_jax._workflows.sweep as sw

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
        "2",
        "--out",
        str(out),
        "--no-progress",
    ]
    # 100 chunks: the signal lands mid-sweep, not after the last one (a warm compilation
    # cache makes small sweeps finish in a moment).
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
    assert 2 <= saved < 100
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


def interrupted(monkeypatch, sweep, out, chunks, **kwargs):
    """Run `sweep` into `out` and stop it (Ctrl-C) after `chunks` chunks are saved."""
    import escape_jax._workflows.sweep as sw

    real, calls = sw.solve, []

    def stop_after(*args, **kw):
        if len(calls) == chunks:
            raise KeyboardInterrupt
        calls.append(1)
        return real(*args, **kw)

    monkeypatch.setattr(sw, "solve", stop_after)
    with pytest.raises(KeyboardInterrupt, match=f"{chunks} of .* chunks are saved"):
        run_sweep(sweep, out, progress=False, **kwargs)
    monkeypatch.setattr(sw, "solve", real)


def forbid_solving(monkeypatch):
    import escape_jax._workflows.sweep as sw

    def must_not_run(*args, **kwargs):
        raise AssertionError("solve ran before the sweep's settings were checked")

    monkeypatch.setattr(sw, "solve", must_not_run)


GRID = ["sweep", "--a-log", "1e-3", "1e-1", "4", "--r0-lin", "1", "2", "3", "--mu", "1"]


def one_line_error(capsys, argv, *messages):
    assert main(argv) == 2
    err = capsys.readouterr().err
    for message in messages:
        assert message in err
    assert err.count("\n") == 1 and "Traceback" not in err and "--resume" not in err
    return err


def test_cli_refuses_coinciding_outputs_before_solving(tmp_path, capsys, monkeypatch):
    forbid_solving(monkeypatch)
    nc = tmp_path / "x.nc"
    one_line_error(capsys, [*GRID, "--out", str(nc)], f"--nc {nc} (the default", "--out file")
    same = tmp_path / "y.csv"
    one_line_error(capsys, [*GRID, "--out", str(same), "--nc", str(same)], f"--nc {same} is")
    dotted = str(tmp_path / "sub" / ".." / "y.csv")  # the same file, spelt otherwise
    one_line_error(capsys, [*GRID, "--out", str(same), "--nc", dotted], "is the --out file")
    with pytest.raises(ValueError, match="is the same file as out"):
        run_sweep(small_grid(), same, netcdf=same, progress=False)
    with pytest.raises(ValueError, match="the same file as the lock"):
        run_sweep(small_grid(), same, netcdf=tmp_path / "y.csv.lock", progress=False)
    assert list(tmp_path.iterdir()) == []


def test_resume_refuses_other_settings_naming_them(tmp_path, capsys, monkeypatch):
    out = tmp_path / "r.csv"
    interrupted(monkeypatch, small_grid(), out, 1, solve_kwargs={"max_steps": 2**24})
    saved = json.loads((tmp_path / "r.csv.parts" / "sweep.json").read_text())
    assert saved["settings"] == small_grid().settings({"max_steps": 2**24})
    assert saved["settings"]["version"] == ej.__version__
    assert saved["fingerprint"] == small_grid().fingerprint()  # max_steps: the default
    forbid_solving(monkeypatch)
    other_pairs = Sweep.from_grid(A, R0 * 1.01, 1.0, chunk_size=4)
    cases = [
        (small_grid(), {"max_steps": 1024}, "max_steps=16777216, now max_steps=1024"),
        (small_grid(), {"bucket_size": 16}, "no bucket_size, now bucket_size=16"),
        (small_grid(), {"engine": "diffrax"}, "no engine, now engine=diffrax"),
        (small_grid(rtol=1e-12), None, "rtol=1e-13, now rtol=1e-12"),
        (small_grid(atol=1e-12), None, "atol=1e-13, now atol=1e-12"),
        (Sweep.from_grid(A, R0, 2.0, chunk_size=4), None, "mu=1.0, now mu=2.0"),
        (Sweep.from_grid(A, R0, 1.0, chunk_size=5), None, "chunk_size=4, now chunk_size=5"),
        (other_pairs, None, f"pairs_sha256={saved['settings']['pairs_sha256']}, now"),
    ]
    for sweep, kwargs, message in cases:
        assert sweep.fingerprint(kwargs) != saved["fingerprint"]
        with pytest.raises(
            SweepExistsError, match=f"different sweep: it was started with {message}"
        ):
            run_sweep(sweep, out, resume=True, progress=False, solve_kwargs=kwargs)
    import escape_jax._workflows.sweep as sweep_module

    monkeypatch.setattr(sweep_module, "VERSION", "99.0")  # the package's version, as read
    assert small_grid().fingerprint() != saved["fingerprint"]
    with pytest.raises(
        SweepExistsError, match=rf"version={saved['settings']['version']}, now version=99.0"
    ):
        run_sweep(small_grid(), out, resume=True, progress=False)
    monkeypatch.undo()
    with pytest.raises(ValueError, match="solve_kwargs: solve has no option 'bucket'"):
        run_sweep(small_grid(), out, resume=True, progress=False, solve_kwargs={"bucket": 1})
    with pytest.raises(ValueError, match="solve_kwargs: throw is set by run_sweep"):
        run_sweep(small_grid(), out, resume=True, progress=False, solve_kwargs={"throw": True})
    cli = [*GRID, "--chunk-size", "4", "--out", str(out), "--no-netcdf", "--resume"]
    one_line_error(capsys, [*cli, "--max-steps", "1024"], "max_steps=16777216, now max_steps=1024")
    table = run_sweep(small_grid(), out, resume=True, progress=False)
    full = run_sweep(small_grid(), tmp_path / "full.csv", progress=False)
    assert (tmp_path / "full.csv").read_bytes() == out.read_bytes()
    np.testing.assert_array_equal(table["radius"], full["radius"])


def test_chunks_carry_checksums_and_a_damaged_one_is_solved_again(tmp_path, monkeypatch):
    import hashlib

    import escape_jax._workflows.sweep as sw

    out = tmp_path / "c.csv"
    interrupted(monkeypatch, small_grid(), out, 2)
    parts = tmp_path / "c.csv.parts"
    for chunk in sorted(parts.glob("chunk_*.npz")):
        digest, name = chunk.with_suffix(".sha256").read_text().split()
        assert name == chunk.name and digest == hashlib.sha256(chunk.read_bytes()).hexdigest()
    data = bytearray((parts / "chunk_000001.npz").read_bytes())
    data[len(data) // 2] ^= 0xFF
    (parts / "chunk_000001.npz").write_bytes(bytes(data))
    real, solved = sw.solve, []
    monkeypatch.setattr(sw, "solve", lambda *a, **k: solved.append(1) or real(*a, **k))
    with pytest.warns(SweepWarning, match=r"chunk_000001.npz does not match its checksum"):
        run_sweep(small_grid(), out, resume=True, progress=False)
    assert len(solved) == 2  # the damaged chunk and the one never saved
    run_sweep(small_grid(), tmp_path / "full.csv", progress=False)
    assert (tmp_path / "full.csv").read_bytes() == out.read_bytes()


def test_lock_refuses_a_second_writer_and_is_released_on_every_exit(tmp_path, capsys, monkeypatch):
    from filelock import FileLock

    import escape_jax._workflows.sweep as sw
    from escape_jax._workflows.sweep import SweepLockedError

    out = tmp_path / "l.csv"
    lock = tmp_path / "l.csv.lock"
    real = sw.solve
    with FileLock(lock, timeout=0):
        forbid_solving(monkeypatch)
        with pytest.raises(
            SweepLockedError, match=f"another process is writing this sweep: .*{lock}"
        ):
            run_sweep(small_grid(), out, progress=False)
        argv = [*GRID, "--out", str(out), "--resume"]
        one_line_error(capsys, argv, f"another process is writing this sweep: its lock file {lock}")
        assert not (tmp_path / "l.csv.parts").exists()

    def fail(*args, **kwargs):
        raise RuntimeError("a solver bug")

    def sigterm(*args, **kwargs):
        os.kill(os.getpid(), signal.SIGTERM)
        return real(*args, **kwargs)

    monkeypatch.setattr(sw, "solve", fail)
    with pytest.raises(RuntimeError, match="a solver bug"):
        run_sweep(small_grid(), out, progress=False)
    assert not (tmp_path / "l.csv.parts").exists()  # nothing saved: nothing to resume
    monkeypatch.setattr(sw, "solve", sigterm)
    with pytest.raises(KeyboardInterrupt, match="0 of 3 chunks are saved"):
        run_sweep(small_grid(), out, progress=False)
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL
    with FileLock(lock, timeout=0):  # free again after an error and after SIGTERM
        pass
    monkeypatch.setattr(sw, "solve", real)
    run_sweep(small_grid(), out, resume=True, progress=False)
    run_sweep(small_grid(), tmp_path / "full.csv", progress=False)
    assert (tmp_path / "full.csv").read_bytes() == out.read_bytes()


def test_unwritable_outputs_fail_before_solving(tmp_path, capsys, monkeypatch):
    forbid_solving(monkeypatch)
    (tmp_path / "folder").mkdir()
    (tmp_path / "file").write_text("")
    folder, under_file = tmp_path / "folder", tmp_path / "file" / "x.csv"
    one_line_error(capsys, [*GRID, "--out", str(folder)], f"--out {folder}: is a folder")
    argv = [*GRID, "--out", str(tmp_path / "o.csv"), "--nc", str(folder)]
    one_line_error(capsys, argv, f"--nc {folder}: is a folder")
    argv = [*GRID, "--out", str(under_file)]
    one_line_error(capsys, argv, f"out {under_file}: cannot write in the folder", "not a folder")
    deeper = tmp_path / "file" / "sub" / "x.nc"
    argv = [*GRID, "--out", str(tmp_path / "o.csv"), "--nc", str(deeper)]
    one_line_error(capsys, argv, f"netcdf {deeper}: cannot write in the folder")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file", "folder"]


def test_missing_output_folders_are_made(tmp_path):
    out, nc = tmp_path / "new" / "deeper" / "s.csv", tmp_path / "other" / "s.nc"
    table = run_sweep(small_grid(), out, netcdf=nc, progress=False)
    assert out.is_file() and nc.is_file()
    np.testing.assert_array_equal([float(r["radius"]) for r in read_csv(out)], table["radius"])


@pytest.mark.parametrize("size", [0, -4, 2.5, True, "4"])
def test_chunk_size_must_be_a_positive_integer(size):
    message = rf"chunk_size must be a positive integer, got chunk_size={size!r}"
    with pytest.raises(ValueError, match=message):
        Sweep.from_grid(A, R0, 1.0, chunk_size=size)


def test_cli_bad_chunk_size_or_budget_leaves_nothing_behind(tmp_path, capsys):
    out = tmp_path / "z.csv"
    argv = [*GRID, "--out", str(out), "--no-progress"]
    for size in ("0", "-3"):
        one_line_error(capsys, [*argv, "--chunk-size", size], f"got chunk_size={size}")
        assert list(tmp_path.iterdir()) == []
    one_line_error(capsys, [*argv, "--max-steps", "0"], "max_steps must be a positive integer")
    assert not (tmp_path / "z.csv.parts").exists()
    assert main([*argv, "--json"]) == 0  # not "pass --resume"
    assert json.loads(capsys.readouterr().out)["ok"] == A.size * R0.size


@pytest.mark.parametrize(
    "text, message",
    [
        ("a,r0,a\n0.005,7000km,1\n", "line 1: the header names column 'a' more than once"),
        ("a,r0\n1,5,7000km\n", "line 2: 3 cells, but the header has 2 columns (a decimal comma?"),
        ("a,r0\n0.005,7000km\n0.01\n", "line 3: 1 cell, but the header has 2 columns"),
        ("a,r0\n0.005,\n", "line 2: the r0 cell is empty"),
        ("a,r0,\n0.005,7000km,\n", "line 1: column 3 of the header has no name"),
        ("0.005,7000km\n", "line 1: needs a header with columns 'a' and 'r0', got '0.005'"),
        ('a,r0\n"0.005,7000km\n', "line 2: unexpected end of data"),
        (b"a,r0\n0.005,7000\xffkm\n", "not UTF-8 text"),
        ("a,r0\n\n", "no pairs"),
    ],
)
def test_pairs_csv_is_read_strictly(tmp_path, capsys, monkeypatch, text, message):
    forbid_solving(monkeypatch)
    pairs = tmp_path / "pairs.csv"
    pairs.write_bytes(text if isinstance(text, bytes) else text.encode())
    one_line_error(capsys, ["sweep", "--pairs", str(pairs)], f"--pairs {pairs}", message)


def test_pairs_csv_with_bom_blank_lines_and_extra_columns(tmp_path, capsys):
    plain, fancy = tmp_path / "plain.csv", tmp_path / "fancy.csv"
    plain.write_text("a,r0\n0.005,7000km\n0.01,42164km\n")
    fancy.write_bytes("\ufeffname, r0 ,a\n\nLEO,7000km,0.005\n \nGEO,42164km,0.01\n\n".encode())
    for pairs in (plain, fancy):
        argv = ["sweep", "--pairs", str(pairs), "--out", str(pairs.with_suffix(".out.csv"))]
        assert main([*argv, "--no-progress", "--json"]) == 0
        assert json.loads(capsys.readouterr().out)["ok"] == 2
    assert plain.with_suffix(".out.csv").read_bytes() == fancy.with_suffix(".out.csv").read_bytes()


def test_cli_exits_3_when_pairs_fail_and_says_why(tmp_path, capsys):
    argv = ["sweep", "--a-log", "1e-4", "1e-1", "7", "--r0-lin", "1", "2", "2", "--mu", "1"]
    argv += ["--max-steps", "3000", "--out", str(tmp_path / "f.csv"), "--no-progress"]
    a = np.geomspace(1e-4, 1e-1, 7)[:, None]
    direct = ej.solve(a, np.array([1.0, 2.0]), 1.0, max_steps=3000, throw=False)
    codes, counts = np.unique(np.asarray(direct.status), return_counts=True)
    expected = {ej.Status(c).name: int(n) for c, n in zip(codes, counts) if c != 0}
    assert expected and sum(expected.values()) < direct.status.size  # some fail, some solve
    failed = sum(expected.values())
    for extra in ([], ["--json"]):
        assert main([*argv, *extra]) == 3
        captured = capsys.readouterr()
        assert f"{failed} of 14 pairs failed: " in captured.err
        for name, n in expected.items():
            assert f"{n} x {name} ({ej.Status[name].message})" in captured.err
        if extra:
            summary = json.loads(captured.out)
            assert summary["failures"] == expected and summary["failed"] == failed
    assert (
        main(
            [
                "sweep",
                "--a-log",
                "1e-2",
                "1e-1",
                "2",
                "--r0-lin",
                "1",
                "2",
                "2",
                "--mu",
                "1",
                "--out",
                str(tmp_path / "ok.csv"),
                "--no-progress",
                "--json",
            ]
        )
        == 0
    )
    assert json.loads(capsys.readouterr().out)["failures"] == {}


def test_a_signal_surfacing_inside_c_code_still_counts_as_an_interrupt(tmp_path, monkeypatch):
    # SIGTERM's exception can come out of C code as a SystemError caused by it (seen
    # when the signal landed in NumPy's dtype hashing): still an interrupt, exit 130.
    import escape_jax._workflows.sweep as sw

    def hit(*args, **kwargs):
        try:
            sw._raise_terminated(None, None)
        except sw._Terminated as exc:
            raise SystemError("returned a result with an exception set") from exc

    monkeypatch.setattr(sw, "solve", hit)
    with pytest.raises(KeyboardInterrupt, match="0 of 3 chunks are saved"):
        run_sweep(small_grid(), tmp_path / "t.csv", progress=False)
