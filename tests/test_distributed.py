"""Sharding: two host CPU devices in one process, and two processes joined by
jax.distributed, each give the same results as one device."""

import json
import os
import socket
import subprocess
import sys

import numpy as np
import pytest

import escape_jax as ej


EPS = np.geomspace(1e-3, 3.0, 300)

SCRIPT = """
import json, sys
import jax
if len(sys.argv) > 1:
    jax.config.update("jax_cpu_collectives_implementation", "gloo")
    jax.distributed.initialize(sys.argv[1], int(sys.argv[2]), int(sys.argv[3]))
import numpy as np
import escape_jax as ej
eps = np.geomspace(1e-3, 3.0, 300)
r = ej.solve(eps, 1.0, 1.0, bucket_size=16)
radius = lambda e: ej.solve(e, 1.0, 1.0, bucket_size=16).radius
g = jax.grad(lambda e: radius(e).sum())(eps[::50])  # split too (top-level solve)
_, t = jax.jvp(radius, (eps[::50],), (np.ones(6),))  # split between processes
print(json.dumps({"devices": len(jax.devices()), "local": len(jax.local_devices()),
                  "processes": jax.process_count(), "radius": np.asarray(r.radius).tolist(),
                  "status": np.asarray(r.status).tolist(), "grad": np.asarray(g).tolist(),
                  "jvp": np.asarray(t).tolist()}))
"""


def _env(devices):
    env = dict(os.environ)
    env["XLA_FLAGS"] = f"--xla_force_host_platform_device_count={devices}"
    env["JAX_PLATFORMS"] = "cpu"
    return env


def _reference():
    r = ej.solve(EPS, 1.0, 1.0, bucket_size=16)
    import jax

    g = jax.grad(lambda e: ej.solve(e, 1.0, 1.0, bucket_size=16).radius.sum())(EPS[::50])
    return np.asarray(r.radius), np.asarray(g)


def test_two_host_devices_match_one():
    out = subprocess.run(
        [sys.executable, "-c", SCRIPT],
        env=_env(2),
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    res = json.loads(out.stdout.strip().splitlines()[-1])
    assert res["devices"] == 2 and res["local"] == 2
    radius, grad = _reference()
    np.testing.assert_allclose(res["radius"], radius, rtol=1e-13)
    np.testing.assert_allclose(res["grad"], grad, rtol=1e-12)
    np.testing.assert_allclose(res["jvp"], grad, rtol=1e-12)
    assert all(s == 0 for s in res["status"])


def _two_processes(script, *args):
    """Run `script` as processes 0 and 1 of a jax.distributed job; their last lines."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    coordinator = f"127.0.0.1:{port}"
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", script, coordinator, "2", str(i), *args],
            env=_env(1),
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for i in range(2)
    ]
    try:
        outs = [p.communicate(timeout=300) for p in procs]
    finally:
        for p in procs:
            p.kill()
    for p, (_, err) in zip(procs, outs):
        assert p.returncode == 0, err[-2000:]
    return [json.loads(o.strip().splitlines()[-1]) for o, _ in outs]


def test_two_processes_jax_distributed_match_one():
    results = _two_processes(SCRIPT)
    radius, grad = _reference()
    for res in results:
        assert res["processes"] == 2 and res["devices"] == 2 and res["local"] == 1
        np.testing.assert_allclose(res["radius"], radius, rtol=1e-13)
        np.testing.assert_allclose(res["grad"], grad, rtol=1e-12)
        np.testing.assert_allclose(res["jvp"], grad, rtol=1e-12)


# The same sweep as the test's (a resume of another sweep would be refused).
SWEEP_SCRIPT = """
import json, sys
import jax
jax.config.update("jax_cpu_collectives_implementation", "gloo")
jax.distributed.initialize(sys.argv[1], int(sys.argv[2]), int(sys.argv[3]))
import numpy as np
from escape_jax._workflows.sweep import run_sweep, Sweep
outs = sys.argv[4:]
sweep = Sweep.from_grid(np.geomspace(1e-3, 1e-1, 4), np.array([1.0, 1.5, 2.0]), 1.0, chunk_size=4)
table = run_sweep(sweep, outs[jax.process_index()], resume=True, progress=False)
print(json.dumps({"radius": np.asarray(table["radius"]).tolist()}))
"""


def test_processes_interrupted_at_different_chunks_resume_together(tmp_path, monkeypatch):
    # Process 0 stopped after one of three chunks, process 1 after two: on resume both
    # must solve the same chunks (each `solve` is split between them), so process 1
    # redoes the chunk that process 0 lacks.
    import escape_jax._workflows.sweep as sw
    from escape_jax._workflows.sweep import run_sweep, Sweep

    grid = np.geomspace(1e-3, 1e-1, 4), np.array([1.0, 1.5, 2.0])
    sweep = Sweep.from_grid(*grid, 1.0, chunk_size=4)
    real = sw.solve
    outs = [tmp_path / "p0.csv", tmp_path / "p1.csv"]
    for out, chunks in zip(outs, (1, 2)):
        calls = []

        def stop_after(*args, chunks=chunks, calls=calls, **kwargs):
            if len(calls) == chunks:
                raise KeyboardInterrupt
            calls.append(1)
            return real(*args, **kwargs)

        monkeypatch.setattr(sw, "solve", stop_after)
        with pytest.raises(KeyboardInterrupt, match=f"{chunks} of 3 chunks are saved"):
            run_sweep(sweep, out, progress=False)
    monkeypatch.setattr(sw, "solve", real)
    reference = run_sweep(sweep, tmp_path / "one.csv", progress=False)["radius"]
    for res in _two_processes(SWEEP_SCRIPT, *map(str, outs)):
        np.testing.assert_allclose(res["radius"], reference, rtol=1e-13)
