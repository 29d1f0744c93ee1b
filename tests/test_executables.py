"""The cache of compiled bucket solves on disk (`escape_jax._core.executables`).

The round trip of real bucket solves between two processes is in `test_config.py`
(its cold and warm interpreters share a cache directory); here, in this process, on a
function that compiles in milliseconds: what an entry is keyed on, and that a corrupt,
stale or foreign entry is ignored.
"""

import logging
import os
import time

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.experimental.compilation_cache.compilation_cache import reset_cache

from escape_jax._core import config, executables
from escape_jax._engines.derivative import OnRows
from escape_jax._engines.fast import FastEngine
from escape_jax._engines.schedule import run_bucket


def scaled(x, scale):
    """The function cached below: `x * scale + 1`, one array."""
    return x * scale + 1.0


X = np.array([1.0, 2.0, 3.0])
SCALE = jnp.asarray(2.0)
EXPECTED = np.array([3.0, 5.0, 7.0])  # 2 x + 1


@pytest.fixture
def cache(monkeypatch, tmp_path):
    """An empty cache directory, this process's executables forgotten, and JAX's own
    persistent cache off (what it supplies is not written: see `_compile`)."""
    monkeypatch.setenv("ESCAPE_JAX_CACHE_DIR", str(tmp_path))
    monkeypatch.delenv("ESCAPE_JAX_NO_CACHE", raising=False)
    monkeypatch.delenv("ESCAPE_JAX_NO_EXECUTABLE_CACHE", raising=False)
    monkeypatch.setattr(executables, "_MEMORY", {})
    before = jax.config.jax_enable_compilation_cache
    jax.config.update("jax_enable_compilation_cache", False)
    reset_cache()
    yield tmp_path / "executables"
    jax.config.update("jax_enable_compilation_cache", before)
    reset_cache()


def _entries(folder):
    return sorted(folder.glob("*.bin"))


def _fresh(monkeypatch):
    # As a new process finds it: nothing compiled in memory.
    monkeypatch.setattr(executables, "_MEMORY", {})


def test_entry_written_then_loaded_without_tracing(cache, monkeypatch):
    np.testing.assert_array_equal(np.asarray(executables.call(scaled, X, SCALE)), EXPECTED)
    (entry,) = _entries(cache)
    assert entry.read_bytes().startswith(executables.MAGIC)
    _fresh(monkeypatch)
    traced = []
    monkeypatch.setattr(executables, "_compile", lambda *a: traced.append(a))
    np.testing.assert_array_equal(np.asarray(executables.call(scaled, X, SCALE)), EXPECTED)
    assert not traced  # loaded from the entry


@pytest.mark.parametrize("damage", ["payload", "truncated", "magic", "key", "not_executable"])
def test_a_bad_entry_is_ignored_and_replaced(cache, monkeypatch, caplog, damage):
    executables.call(scaled, X, SCALE)
    (entry,) = _entries(cache)
    data = bytearray(entry.read_bytes())
    head = len(executables.MAGIC) + 64
    if damage == "payload":
        data[-5] ^= 0xFF
    elif damage == "truncated":
        data = data[: head + 10]
    elif damage == "magic":
        data[0] ^= 0xFF
    elif damage == "key":  # another key's entry at this path
        data[len(executables.MAGIC)] ^= 0xFF
    else:  # header and checksum right, the payload no executable
        key = entry.stem
        executables._write(entry, key, b"not a serialized executable")
        data = entry.read_bytes()
    entry.write_bytes(bytes(data))
    _fresh(monkeypatch)
    with caplog.at_level(logging.INFO, logger="escape_jax"):
        out = executables.call(scaled, X, SCALE)
    np.testing.assert_array_equal(np.asarray(out), EXPECTED)
    assert "ignoring the executable cache entry" in caplog.text
    # Compiled again, and a good entry written in its place.
    assert executables._read(entry, entry.stem) is not None


def test_key_follows_shapes_static_fields_and_fusion():
    device = executables._default_device()

    def key(*args):
        leaves, treedef = jax.tree.flatten(args)
        return executables.key_of(run_bucket, leaves, treedef, device)

    eps = np.full(4, 0.1)
    engine = OnRows(FastEngine(1e-10, 1e-10, 1000), layout=None)
    base = key(eps, engine)
    assert base is not None and base == key(eps, OnRows(FastEngine(1e-12, 1e-9, 1000), None))
    assert key(np.full(8, 0.1), engine) != base  # shape
    assert key(eps, OnRows(FastEngine(1e-10, 1e-10, 2000), None)) != base  # static field
    assert key(eps, OnRows(FastEngine(1e-10, 1e-10, 1000, "vern9"), None)) != base
    with config.fused_compilation() as on:
        assert not on or key(eps, engine) != base


class Mine(eqx.Module):  # an engine of the user's own: its code is no part of a key
    scale: float = eqx.field(static=True)

    def __call__(self, eps):
        return eps[:, None] * self.scale


def test_what_is_not_cached(cache, monkeypatch):
    leaves, treedef = jax.tree.flatten((X, Mine(2.0)))
    assert executables.key_of(run_bucket, leaves, treedef, executables._default_device()) is None
    assert executables.call(run_bucket, X, Mine(2.0)) is None
    assert executables.call(lambda x: x, X) is None  # a closure
    monkeypatch.setenv("ESCAPE_JAX_NO_EXECUTABLE_CACHE", "1")
    assert executables.call(scaled, X, SCALE) is None
    assert not cache.exists()


def test_compiled_in_the_callers_context(cache, monkeypatch):
    # The bucket solves are compiled inside `fused_compilation`, which their trace reads.
    seen = []

    def spy(x, scale):
        seen.append(config.fused())
        return scaled(x, scale)

    spy.__qualname__ = "spy"  # a module-level name, as the cache asks
    with config.fused_compilation() as on:
        executables.call(spy, X, SCALE)
    assert seen == [on]


def test_eviction_keeps_the_folder_under_its_limit(tmp_path):
    now = time.time()
    for i in range(6):
        path = tmp_path / f"{i}.bin"
        path.write_bytes(b"x" * 100)
        os.utime(path, (now + i, now + i))  # 0 is the least recently used
    executables._evict(tmp_path, limit=600)  # 600 bytes: within it
    assert len(_entries(tmp_path)) == 6
    executables._evict(tmp_path, limit=500)  # over it: down to 250, oldest first
    assert [p.name for p in _entries(tmp_path)] == ["4.bin", "5.bin"]


def test_an_executable_from_jaxs_cache_is_used_not_written(cache, monkeypatch, tmp_path):
    # Serialized again, such an executable would fail when called (jaxlib 0.10.2, CPU).
    before = jax.config.jax_compilation_cache_dir
    jax.config.update("jax_compilation_cache_dir", str(tmp_path / "jax"))
    jax.config.update("jax_enable_compilation_cache", True)
    reset_cache()
    try:
        executables.call(scaled, X, SCALE)  # compiled: written to both caches
        (entry,) = _entries(cache)
        entry.unlink()
        _fresh(monkeypatch)
        out = executables.call(scaled, X, SCALE)  # from JAX's cache
    finally:
        jax.config.update("jax_compilation_cache_dir", before)
    np.testing.assert_array_equal(np.asarray(out), EXPECTED)
    assert not _entries(cache)
