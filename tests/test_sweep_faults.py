"""Fault injection for sweeps: SIGKILL at random points, damaged checkpoints, two writers.

Every test compares the final files with one uninterrupted run of the same sweep (the
`reference` fixture): the CSV byte for byte, the NetCDF file's variables and attributes.

The random points come from seeded `random.Random`s, so a failure repeats. Each test
runs once by default (a few subprocesses in all, each paying JAX's start-up); set
`ESCAPE_JAX_FAULT_RUNS=N` to run each N times with other random points, for example
`ESCAPE_JAX_FAULT_RUNS=20 pytest tests/test_sweep_faults.py`.
"""

import hashlib
import os
import random
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import xarray as xr

import escape_jax._workflows.sweep as sw
from escape_jax._workflows.sweep import run_sweep, Sweep, SweepWarning
from escape_jax.cli import main


RUNS = int(os.environ.get("ESCAPE_JAX_FAULT_RUNS", "1"))
KILLS = 2  # SIGKILLs per run before the last --resume finishes the sweep
CHUNKS = 50
GRID = ["--a-log", "1e-4", "1e-2", "40", "--r0-lin", "1", "2", "5", "--mu", "1"]
OPTIONS = ["--chunk-size", "4", "--no-progress"]


def cli(out):
    return [sys.executable, "-m", "escape_jax.cli", "sweep", *GRID, *OPTIONS, "--out", str(out)]


def library_sweep():
    """The CLI's sweep, built as `escape-jax sweep` builds it."""
    a, r0 = np.geomspace(1e-4, 1e-2, 40), np.linspace(1.0, 2.0, 5)
    return Sweep.from_grid(a, r0, 1.0, chunk_size=4, meta={"body": "mu given"})


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    out = tmp_path_factory.mktemp("reference") / "ref.csv"
    assert main(["sweep", *GRID, *OPTIONS, "--out", str(out)]) == 0
    return out


def assert_same_files(out, reference):
    assert out.read_bytes() == reference.read_bytes()
    with (
        xr.open_dataset(out.with_suffix(".nc"), engine="h5netcdf") as ds,
        xr.open_dataset(reference.with_suffix(".nc"), engine="h5netcdf") as ref,
    ):
        xr.testing.assert_identical(ds, ref)  # variables, coordinates and attributes
    folder = out.parent
    assert not out.with_name(out.name + ".parts").exists()
    assert not [p.name for p in folder.iterdir() if p.name.endswith((".tmp", ".trash"))]


def saved_chunks(parts):
    return len(list(parts.glob("chunk_*.sha256")))


def wait_for(condition, proc, timeout=120.0):
    deadline = time.monotonic() + timeout
    while not condition() and proc.poll() is None:
        assert time.monotonic() < deadline, "the sweep made no progress"
        time.sleep(0.002)


@pytest.mark.parametrize("run", range(RUNS))
def test_sigkill_at_random_points_then_resume(tmp_path, reference, run):
    rng = random.Random(f"sigkill {run}")
    out = tmp_path / "k.csv"
    parts, lock = tmp_path / "k.csv.parts", tmp_path / "k.csv.lock"
    killed = 0
    for attempt in range(KILLS + 1):
        cmd = cli(out) + (["--resume"] if attempt else [])
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        if attempt == KILLS:
            _, err = proc.communicate(timeout=300)
            assert proc.returncode == 0, err
            break
        target = saved_chunks(parts) + rng.randint(0, 20)
        wait_for(lambda: parts.exists() and saved_chunks(parts) >= target, proc)
        time.sleep(rng.uniform(0.0, 0.08))  # anywhere in a chunk, saving it included
        proc.kill()
        _, err = proc.communicate(timeout=60)
        if proc.returncode == 0:  # it finished before the kill
            break
        assert proc.returncode == -signal.SIGKILL, err
        assert lock.exists()  # left by the killed process; must not block the next one
        killed += 1
    assert killed >= 1
    assert_same_files(out, reference)


MODES = {
    "truncate": "does not match its checksum",
    "flip a byte": "does not match its checksum",
    "garbage": "does not match its checksum",
    "garbage checksum": "does not match its checksum",
    "delete the checksum": "has no checksum file",
    "delete the chunk": "is missing, though its checksum file",
    "garbage with its checksum": "cannot be read",
}


def damage(chunk, mode, rng):
    checksum = chunk.with_suffix(".sha256")
    data = chunk.read_bytes()
    if mode == "truncate":
        chunk.write_bytes(data[: rng.randrange(len(data))])
    elif mode == "flip a byte":
        at = rng.randrange(len(data))
        chunk.write_bytes(data[:at] + bytes([data[at] ^ rng.randint(1, 255)]) + data[at + 1 :])
    elif mode == "garbage":
        chunk.write_bytes(rng.randbytes(rng.randint(0, 2 * len(data))))
    elif mode == "garbage checksum":
        checksum.write_bytes(rng.randbytes(rng.randint(0, 100)))
    elif mode == "delete the checksum":
        checksum.unlink()
    elif mode == "delete the chunk":
        chunk.unlink()
    else:
        junk = rng.randbytes(rng.randint(1, 2 * len(data)))
        chunk.write_bytes(junk)
        checksum.write_text(f"{hashlib.sha256(junk).hexdigest()}  {chunk.name}\n")


@pytest.mark.parametrize("run", range(RUNS))
def test_damaged_chunks_are_solved_again(tmp_path, reference, monkeypatch, run):
    rng = random.Random(f"damage {run}")
    out, nc = tmp_path / "d.csv", tmp_path / "d.nc"
    parts = tmp_path / "d.csv.parts"
    saved = rng.randint(len(MODES), CHUNKS - 1)
    real, calls = sw.solve, []

    def stop_after_saved(*args, **kwargs):
        if len(calls) == saved:
            raise KeyboardInterrupt
        calls.append(1)
        return real(*args, **kwargs)

    monkeypatch.setattr(sw, "solve", stop_after_saved)
    with pytest.raises(KeyboardInterrupt, match=f"{saved} of {CHUNKS} chunks are saved"):
        run_sweep(library_sweep(), out, netcdf=nc, progress=False)
    damaged = dict(zip(rng.sample(range(saved), len(MODES)), rng.sample(list(MODES), len(MODES))))
    for i, mode in damaged.items():
        damage(parts / f"chunk_{i:06d}.npz", mode, rng)
    solved = []
    monkeypatch.setattr(sw, "solve", lambda *a, **k: solved.append(1) or real(*a, **k))
    with pytest.warns(SweepWarning) as record:
        run_sweep(library_sweep(), out, netcdf=nc, progress=False, resume=True)
    messages = [str(w.message) for w in record]
    assert len(messages) == len(damaged)
    for i, mode in damaged.items():
        name = str(parts / f"chunk_{i:06d}.npz")
        assert any(name in m and MODES[mode] in m for m in messages), (mode, messages)
    assert len(solved) == CHUNKS - saved + len(damaged)
    assert_same_files(out, reference)


@pytest.mark.parametrize("run", range(RUNS))
def test_two_writers_one_succeeds_the_other_fails_at_once(tmp_path, reference, capsys, run):
    rng = random.Random(f"writers {run}")
    out = tmp_path / "w.csv"
    parts, lock = tmp_path / "w.csv.parts", tmp_path / "w.csv.lock"
    first = subprocess.Popen(cli(out), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        target = rng.randint(1, 20)
        wait_for(lambda: saved_chunks(parts) >= target, first)
        first.send_signal(signal.SIGSTOP)  # it holds the lock, frozen mid-sweep
        before = sorted(p.name for p in tmp_path.iterdir()), sorted(os.listdir(parts))
        # A waiting second writer would hang here until the timeout: it must fail at once.
        second = subprocess.run(cli(out), capture_output=True, text=True, timeout=120)
        assert second.returncode == 2, second.stderr
        message = f"another process is writing this sweep: its lock file {lock} is held"
        assert message in second.stderr
        assert "Traceback" not in second.stderr and "resume" not in second.stderr
        assert main(["sweep", *GRID, *OPTIONS, "--out", str(out), "--resume"]) == 2
        assert message in capsys.readouterr().err
        assert (sorted(p.name for p in tmp_path.iterdir()), sorted(os.listdir(parts))) == before
    finally:
        first.send_signal(signal.SIGCONT)
    _, err = first.communicate(timeout=300)
    assert first.returncode == 0, err
    assert_same_files(out, reference)


def test_lock_of_a_killed_process_does_not_block(tmp_path, reference):
    out = tmp_path / "s.csv"
    lock = tmp_path / "s.csv.lock"
    script = (
        "import os, signal, sys; from filelock import FileLock; "
        "FileLock(sys.argv[1], timeout=0).acquire(); os.kill(os.getpid(), signal.SIGKILL)"
    )
    killed = subprocess.run([sys.executable, "-c", script, str(lock)], timeout=60)
    assert killed.returncode == -signal.SIGKILL and lock.exists()
    assert main(["sweep", *GRID, *OPTIONS, "--out", str(out)]) == 0
    assert_same_files(out, reference)
