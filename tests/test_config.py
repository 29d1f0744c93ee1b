"""Settings made at import: the XLA:CPU loop option and the persistent compilation cache.

Each case runs in a fresh interpreter, since both settings are taken once per process.
"""

import json
import logging
import os
import subprocess
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from escape_jax._core import config as _config
from escape_jax._core.config import XLA_CPU_OPTION


ROOT = Path(__file__).resolve().parents[1]
OPTION = f"--xla_backend_extra_options={XLA_CPU_OPTION}"
OTHER = "--xla_force_host_platform_device_count=2"
USERS = "--xla_backend_extra_options=xla_cpu_use_thunk_runtime=true"

# Prints the environment and settings escape_jax leaves, and, when asked, solves a small
# batch and counts persistent-cache hits.
SCRIPT = """
import json, logging, os, sys
import jax, jax.monitoring
hits, traced = [], []
jax.monitoring.register_event_listener(
    lambda name, **kw: hits.append(name) if name == "/jax/compilation_cache/cache_hits" else None
)
jax.monitoring.register_event_duration_secs_listener(  # bucket solves traced
    lambda name, _, fun_name="", **kw: traced.append(fun_name)
    if name == "/jax/core/compile/jaxpr_trace_duration" and "bucket" in fun_name else None
)
logging.basicConfig(level=logging.INFO, stream=sys.stderr)
import numpy as np
import escape_jax as ej
out = {
    "XLA_FLAGS": os.environ.get("XLA_FLAGS"),
    "cache_dir": jax.config.jax_compilation_cache_dir,
}
if "solve" in sys.argv:
    eps = np.array([0.02, 0.05, 0.1, 0.3])
    r = ej.solve(eps, 1.0, 1.0)
    out["values"] = [np.asarray(r.radius).tolist(), np.asarray(r.time).tolist(),
                     np.asarray(r.num_steps).tolist()]
    out["hits"] = len(hits)
    out["traced"] = len(traced)
print(json.dumps(out))
"""


def _start(env_extra: dict, *args: str) -> subprocess.Popen:
    env = {
        k: v
        for k, v in os.environ.items()
        if not (k.startswith("ESCAPE_JAX_") or k in ("XLA_FLAGS", "JAX_COMPILATION_CACHE_DIR"))
    }
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    env["JAX_PLATFORMS"] = "cpu"
    env.update(env_extra)
    cmd = [sys.executable, "-c", SCRIPT, *args]
    return subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _result(proc: subprocess.Popen) -> tuple[dict, str]:
    stdout, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 0, stderr[-3000:]
    return json.loads(stdout.strip().splitlines()[-1]), stderr


def _run(env: dict, *args: str) -> tuple[dict, str]:
    return _result(_start(env, *args))


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """The interpreters of this module, started side by side (then the warm-cache one)."""
    tmp = tmp_path_factory.mktemp("config")
    blocker = tmp / "file"
    blocker.write_text("not a directory")  # mkdir under a file fails, even as root
    cache = {"ESCAPE_JAX_CACHE_DIR": str(tmp / "xla")}
    untuned = {"ESCAPE_JAX_NO_CACHE": "1", "ESCAPE_JAX_NO_XLA_TUNING": "1"}
    procs = {
        "cold": _start(cache, "solve"),  # tuned, and the first user of the cache
        "untuned": _start(untuned, "solve"),
        "unwritable": _start({"ESCAPE_JAX_CACHE_DIR": str(blocker / "xla")}, "solve"),
    }
    out = {name: _result(proc) for name, proc in procs.items()}
    out["entries"] = [p.name for p in (tmp / "xla").iterdir() if not p.name.startswith(".")]
    out["warm"] = _run(cache, "solve")
    out["tmp"] = tmp
    return out


@pytest.fixture
def fresh_process(monkeypatch):
    """`_config` as a process that has no JAX backend yet sees it."""
    monkeypatch.setattr(_config, "_backends_initialized", lambda: False)
    for name in ("XLA_FLAGS", "ESCAPE_JAX_NO_XLA_TUNING"):
        monkeypatch.delenv(name, raising=False)
    return monkeypatch


@pytest.mark.parametrize(
    "before, after",
    [(None, OPTION), (OTHER, f"{OTHER} {OPTION}"), (USERS, USERS)],
    ids=["unset", "merged", "users-extra-options-kept"],
)
def test_xla_flags(fresh_process, before, after):
    if before is not None:
        fresh_process.setenv("XLA_FLAGS", before)
    assert _config.tune_xla() == (after != before)
    assert os.environ["XLA_FLAGS"] == after


def test_xla_flags_opt_out(fresh_process):
    fresh_process.setenv("ESCAPE_JAX_NO_XLA_TUNING", "1")
    assert not _config.tune_xla() and "XLA_FLAGS" not in os.environ


def test_xla_flags_not_changed_once_a_backend_runs(monkeypatch, caplog):
    jax.devices()  # this process's backend exists
    monkeypatch.delenv("XLA_FLAGS", raising=False)
    monkeypatch.delenv("ESCAPE_JAX_NO_XLA_TUNING", raising=False)
    with caplog.at_level(logging.INFO, logger="escape_jax"):
        assert not _config.tune_xla()
    assert "XLA_FLAGS" not in os.environ
    assert "initialised before" in caplog.text


def test_import_applies_the_option(runs):
    assert runs["cold"][0]["XLA_FLAGS"] == OPTION
    assert runs["untuned"][0]["XLA_FLAGS"] is None


def test_xla_option_gives_bit_identical_results(runs):
    tuned, untuned = runs["cold"][0], runs["untuned"][0]
    assert tuned["XLA_FLAGS"] == OPTION and untuned["XLA_FLAGS"] is None
    # Bit-identical here and over the standard sweep (measured), but not guaranteed: the
    # option changes how XLA fuses, so rounding may differ (measured: eps = 1e-6 alone,
    # 285,285 vs 285,283 steps, 2e-14 relative; a tangent solve, 1 ulp).
    for a, b in zip(tuned["values"], untuned["values"]):
        np.testing.assert_array_equal(np.array(a), np.array(b))


def test_compilation_cache_reused_by_a_second_process(runs):
    first, second = runs["cold"][0], runs["warm"][0]
    assert first["cache_dir"] == str(runs["tmp"] / "xla")
    assert runs["entries"], "the first process wrote no cache entries"
    assert first["hits"] == 0 and second["hits"] >= 1
    assert second["values"] == first["values"]


def test_executables_reused_by_a_second_process(runs):
    # The bucket solves' executables (escape_jax._core.executables): the second process
    # loads them, tracing none, and gets the same bits.
    first, second = runs["cold"][0], runs["warm"][0]
    assert list((runs["tmp"] / "xla" / "executables").glob("*.bin"))
    assert first["traced"] >= 1 and second["traced"] == 0
    assert second["values"] == first["values"] == runs["untuned"][0]["values"]


def test_unwritable_cache_directory_still_solves(runs):
    out, stderr = runs["unwritable"]
    assert out["cache_dir"] is None
    assert "cannot be written" in stderr
    assert all(np.isfinite(out["values"][0]))


def test_cache_opt_out_and_user_setting_respected(monkeypatch, tmp_path):
    monkeypatch.setenv("ESCAPE_JAX_CACHE_DIR", str(tmp_path / "ours"))
    monkeypatch.setenv("ESCAPE_JAX_NO_CACHE", "1")
    assert _config.enable_compilation_cache() is None
    monkeypatch.delenv("ESCAPE_JAX_NO_CACHE")
    before = jax.config.jax_compilation_cache_dir
    try:
        jax.config.update("jax_compilation_cache_dir", str(tmp_path / "user"))
        assert _config.enable_compilation_cache() is None
        assert jax.config.jax_compilation_cache_dir == str(tmp_path / "user")
    finally:
        jax.config.update("jax_compilation_cache_dir", before)
    assert not (tmp_path / "ours").exists()


def _fused_kernels(compiled) -> int:
    # Fusions with several outputs, in the optimised HLO: `%name = (f64[..], ..) fusion(`.
    return sum(") fusion(" in line for line in compiled.as_text().splitlines())


def test_fused_compilation_sets_the_option_for_its_own_compilations_only():
    # Multi-output fusion goes in through the serialized compile options, for what is
    # compiled inside `fused_compilation` alone; `fused()` tells the trace.
    from escape_jax._engines.fast import fast_solve

    def f(eps):
        return fast_solve(eps, 1e-10, 1e-10, 10_000)

    def g(eps):  # a function of its own: JAX caches compilations by function, not context
        return f(eps)

    eps = jnp.geomspace(0.1, 0.2, 8)
    plain = jax.jit(f).lower(eps).compile()
    with _config.fused_compilation() as on:
        assert on and _config.fused()
        fused = jax.jit(g).lower(eps).compile()
    assert not _config.fused()
    assert _fused_kernels(plain) == 0 and _fused_kernels(fused) > 0
    # The two layouts, one method: the same steps and results, to rounding.
    a, b = np.asarray(plain(eps)), np.asarray(fused(eps))
    np.testing.assert_array_equal(a[:, 5], b[:, 5])
    np.testing.assert_allclose(a, b, rtol=1e-13, atol=0)


def test_fused_compilation_asks_for_wide_vectors_and_keeps_a_users_overrides():
    # 512-bit vectors go in through JAX's own per-compilation overrides, inside the
    # context only; a compilation's own `compiler_options=` win over them.
    from jax._src import compiler

    with _config.fused_compilation():
        ours = compiler.get_compile_options(1, 1)
        theirs = compiler.get_compile_options(
            1, 1, env_options_overrides={"xla_cpu_prefer_vector_width": "256"}
        )
    outside = compiler.get_compile_options(1, 1)
    assert list(ours.env_option_overrides) == [("xla_cpu_prefer_vector_width", "512")]
    assert list(theirs.env_option_overrides) == [("xla_cpu_prefer_vector_width", "256")]
    assert list(outside.env_option_overrides) == []


def test_solve_is_fused_eagerly_and_plain_inside_a_users_jit(monkeypatch):
    # Traced as this test sees it, not loaded from the executable cache.
    monkeypatch.setenv("ESCAPE_JAX_NO_EXECUTABLE_CACHE", "1")
    import escape_jax as ej
    from escape_jax._engines import schedule as _schedule

    seen = []
    real_fused, real_plain = _schedule._solve_bucket_fused, _schedule.solve_bucket

    def spy(name, real):
        def call(eps, run):
            seen.append((name, _config.fused()))
            return real(eps, run)

        return call

    eps = np.array([0.11, 0.13, 0.17])
    try:
        _schedule._solve_bucket_fused = spy("fused", real_fused)
        _schedule.solve_bucket = spy("plain", real_plain)
        eager = ej.solve(eps, 1.0, 1.0).radius
        jitted = jax.jit(lambda e: ej.solve(e, 1.0, 1.0).radius)(eps)
        ej.solve(eps, 1.0, 1.0, engine="diffrax")  # not written for it: plain
    finally:
        _schedule._solve_bucket_fused, _schedule.solve_bucket = real_fused, real_plain
    assert seen == [("fused", True), ("plain", False), ("plain", False)]
    np.testing.assert_allclose(np.asarray(jitted), np.asarray(eager), rtol=1e-13)


def test_fusion_opt_out(monkeypatch):
    monkeypatch.setenv("ESCAPE_JAX_NO_FUSION", "1")
    with _config.fused_compilation() as on:
        assert not on and not _config.fused()
