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
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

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


# ---- outputs that are not regular files, and a full disk ----------------------------

TINY = ["--a-lin", "0.01", "0.02", "2", "--r0-lin", "1", "1", "1", "--mu", "1"]
TINY += ["--chunk-size", "1", "--no-progress"]


def tiny_sweep():
    """`escape-jax sweep` with TINY, built as the CLI builds it (two chunks)."""
    return Sweep.from_grid([0.01, 0.02], [1.0], 1.0, chunk_size=1, meta={"body": "mu given"})


@pytest.fixture(scope="module")
def tiny_reference(tmp_path_factory):
    out = tmp_path_factory.mktemp("tiny") / "ref.csv"
    assert main(["sweep", *TINY, "--out", str(out)]) == 0
    return out


# Things an output path may be that a rename would replace. Never /dev/null itself:
# were the check missing, the test would replace the machine's /dev/null (as root).
REGULAR = "not a regular file; give a regular file's name"
NON_REGULAR = {
    "a named pipe": (lambda p: os.mkfifo(p), f"is a named pipe (FIFO), {REGULAR}"),
    "a link to a device": (
        lambda p: os.symlink(os.devnull, p),
        f"is a link to {os.devnull}, a character device, {REGULAR}",
    ),
    "a folder": (lambda p: p.mkdir(), "is a folder, not a regular file; give a file name"),
    "a link to a folder": (
        lambda p: os.symlink(p.parent / "target", p, target_is_directory=True),
        "is a link to {target}, a folder, not a regular file; give a file name",
    ),
}


def kind_of(path):
    st = os.lstat(path)
    return st.st_mode & 0o170000, os.readlink(path) if os.path.islink(path) else None


@pytest.mark.parametrize("which", ["--out", "--nc"])
@pytest.mark.parametrize("thing", sorted(NON_REGULAR))
def test_non_regular_outputs_are_refused_before_any_work(
    tmp_path, capsys, monkeypatch, which, thing
):
    make, message = NON_REGULAR[thing]
    (tmp_path / "target").mkdir()
    path = tmp_path / "x.csv"
    make(path)
    before = kind_of(path), sorted(os.listdir(tmp_path))
    monkeypatch.setattr(sw, "solve", lambda *a, **k: pytest.fail("solved before refusing"))
    out = path if which == "--out" else tmp_path / "s.csv"
    argv = ["sweep", *TINY, "--out", str(out)] + (["--nc", str(path)] if which == "--nc" else [])
    assert main(argv) == 2
    err = capsys.readouterr().err
    message = message.format(target=tmp_path / "target")
    assert err == f"escape-jax sweep: error: {which} {path}: {message}\n"
    # The library refuses it too, naming the argument.
    netcdf = None if which == "--out" else path
    with pytest.raises(ValueError, match=f"{'out' if which == '--out' else 'netcdf'} {path}: is"):
        run_sweep(tiny_sweep(), out, netcdf=netcdf, progress=False)
    assert (kind_of(path), sorted(os.listdir(tmp_path))) == before  # nothing made or replaced


def test_a_lock_that_is_not_a_file_is_refused(tmp_path):
    out = tmp_path / "s.csv"
    os.mkfifo(tmp_path / "s.csv.lock")
    with pytest.raises(ValueError, match=f"the lock {out}.lock: is a named pipe"):
        run_sweep(tiny_sweep(), out, progress=False)
    assert sorted(os.listdir(tmp_path)) == ["s.csv.lock"]


def test_an_output_that_becomes_a_pipe_is_not_renamed_over(tmp_path, tiny_reference, monkeypatch):
    out = tmp_path / "s.csv"
    real = sw.solve

    def solve_then_make_a_pipe(*args, **kwargs):
        if not out.exists():  # after the checks, before the final rename
            os.mkfifo(out)
        return real(*args, **kwargs)

    monkeypatch.setattr(sw, "solve", solve_then_make_a_pipe)
    with pytest.raises(ValueError, match=f"output {out}: is a named pipe"):
        run_sweep(tiny_sweep(), out, netcdf=tmp_path / "s.nc", progress=False)
    assert kind_of(out)[0] == 0o010000  # still the pipe
    assert not [p for p in os.listdir(tmp_path) if p.endswith(".tmp")]
    assert saved_chunks(tmp_path / "s.csv.parts") == 2  # the work is kept
    out.unlink()
    monkeypatch.setattr(sw, "solve", real)
    run_sweep(tiny_sweep(), out, netcdf=tmp_path / "s.nc", progress=False, resume=True)
    assert_same_files(out, tiny_reference)


def test_a_full_disk_names_the_file_and_keeps_the_chunks(
    tmp_path, tiny_reference, capsys, monkeypatch
):
    import errno

    out, parts = tmp_path / "s.csv", tmp_path / "s.csv.parts"
    full = OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))  # as write() raises it: no file

    def write_until_full(path, columns):
        path.write_text("a [m/s^2],r0 [m]\n")
        raise full

    monkeypatch.setattr(sw, "write_csv", write_until_full)
    assert main(["sweep", *TINY, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err == (
        f"escape-jax sweep: error: No space left on device: {out}; 2 of 2 chunks are saved "
        f"in {parts}; rerun with resume=True (CLI: --resume) to finish\n"
    )
    assert not out.exists() and saved_chunks(parts) == 2
    assert not [p for p in os.listdir(tmp_path) if p.endswith(".tmp")]
    # The library raises the OSError itself, its errno and the file kept.
    with pytest.raises(OSError) as raised:
        run_sweep(tiny_sweep(), out, progress=False, resume=True)
    assert (raised.value.errno, raised.value.filename) == (errno.ENOSPC, str(out))

    # Full while a chunk is saved: that chunk's file is named, the one before it kept.
    monkeypatch.undo()
    shutil.rmtree(parts)
    real_write_bytes = Path.write_bytes

    def full_at_the_second_chunk(self, data):
        if self.name.startswith(".chunk_000001.npz."):
            real_write_bytes(self, data[:10])
            raise full
        return real_write_bytes(self, data)

    monkeypatch.setattr(Path, "write_bytes", full_at_the_second_chunk)
    assert main(["sweep", *TINY, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(
        f"escape-jax sweep: error: No space left on device: {parts}/chunk_000001.npz;"
    )
    assert "1 of 2 chunks are saved" in err
    monkeypatch.undo()
    assert main(["sweep", *TINY, "--out", str(out), "--resume"]) == 0
    capsys.readouterr()
    assert_same_files(out, tiny_reference)
