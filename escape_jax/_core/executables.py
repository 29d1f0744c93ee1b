"""Compiled bucket solves kept on disk, so that a fresh process neither traces nor
lowers them.

JAX's persistent compilation cache (`config.enable_compilation_cache`) saves XLA's
compilation only: a fresh process still traces each bucket function to a jaxpr and
lowers it to StableHLO before that cache can be asked (its key is the lowered module's
hash). For the seed's standard sweep that was 1.2 s of a warm first call's 1.5 s of
overhead (`benchmarks/bench_first_call.py`). This cache keys the *compiled executable*
on what the computation is made of, without tracing it:

- the function (module and name) and the tree structure of its arguments, every static
  field included (engines, layouts, laws: only escape_jax's own classes and plain
  values; anything else, a law or an engine of the user's own, is not cached, since
  its code is no part of the key), and the shape and dtype of every array leaf;
- whether it compiles with `config.fused_compilation` (and its options), `XLA_FLAGS`,
  and the JAX settings that change tracing (`jax._src.config.trace_context`);
- the versions of JAX, jaxlib, equinox, diffrax and NumPy, escape_jax's version and a
  hash of the source files of its engines and the layers below them (`_TRACED`);
- the device (platform, its version, kind, id) and, on a CPU, the processor's model
  and feature flags (XLA compiles for the host's features).

The source, not the objects in memory: a module's constant or function replaced at
run time (a test's monkeypatch, an experiment with `multirev.MICRO_STEPS`) is traced
into the program but is no part of the key. Turn the cache off around such a change
(`ESCAPE_JAX_NO_EXECUTABLE_CACHE=1`), or an entry of the changed program could be
stored, or read, under the key of the unchanged one.

An entry is the executable as `jax.experimental.serialize_executable` writes it,
compressed, after a header of the key's hash and the payload's SHA-256. One that JAX's
persistent cache supplied is not written (see `_compile`). An entry whose header,
checksum or deserialization fails, or whose argument shapes differ from the call's, is
ignored: the call compiles as it would without this cache, and writes a good entry in
its place. Entries are written to a temporary file in the same folder and renamed, so
that a concurrent reader sees a whole entry or none. The folder is `executables` inside
the compilation cache directory (`config.default_cache_dir`), at most `MAX_BYTES`;
`ESCAPE_JAX_NO_CACHE=1` or `ESCAPE_JAX_NO_EXECUTABLE_CACHE=1` turn it off, and a folder
that cannot be written leaves entries unwritten. Loading an executable runs the code it
holds: like JAX's own cache, this one trusts its folder (the user's cache directory).
"""

import enum
import functools
import hashlib
import logging
import os
import platform
import sys
import tempfile
import threading
import zlib
from collections.abc import Callable
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

import jax
import numpy as np

from .config import default_cache_dir, env_flag, fused, FUSED_OPTIONS, FUSED_OVERRIDES
from .fields import VERSION


logger = logging.getLogger("escape_jax")

MAGIC = b"escape_jax executable 1\n"
MAX_BYTES = 512 * 2**20
"""The most the folder holds: past it, a write removes the entries least recently used
(by their access time, else their modification time) down to half of it. Every change
of escape_jax's source files makes new keys, so old entries are never read again."""
_DIGEST = 32  # bytes of a SHA-256
_PACKAGE = Path(__file__).resolve().parents[1]
_PACKAGES = ("jax", "jaxlib", "equinox", "diffrax", "numpy")

# Executables of this process by key; a lock so that threads compile each once.
_MEMORY: dict[str, jax.stages.Compiled] = {}
_LOCK = threading.Lock()
# What each argument structure is, as text (None: not cacheable).
_DESCRIBED: dict = {}


class _Unknown(Exception):
    """A part of the arguments that the key cannot describe."""


def enabled() -> bool:
    """Whether compiled bucket solves are kept on disk."""
    return not (env_flag("ESCAPE_JAX_NO_CACHE") or env_flag("ESCAPE_JAX_NO_EXECUTABLE_CACHE"))


def cache_dir() -> Path:
    """The folder of the entries: `executables` in `config.default_cache_dir()`."""
    return default_cache_dir() / "executables"


# What a bucket solve is made of: the engines and the layers below them, which alone they
# may import (the layers are checked by import-linter, pyproject.toml). An edit of the
# front door, the workflows, the CLI or the plots leaves every entry valid.
_TRACED = ("_core", "_io", "_physics", "_engines")


@functools.cache
def source_hash() -> str:
    """SHA-256 over the source files of the engines and the layers below them, by
    relative path."""
    digest = hashlib.sha256()
    for layer in _TRACED:
        for path in sorted((_PACKAGE / layer).rglob("*.py")):
            digest.update(str(path.relative_to(_PACKAGE)).encode() + b"\0")
            digest.update(path.read_bytes() + b"\0")
    return digest.hexdigest()


def _version(name: str) -> str:
    try:
        return version(name)
    except PackageNotFoundError:
        return "none"


def _processor() -> str:
    """The host processor's model and feature flags (Linux), else what Python knows."""
    try:
        with open("/proc/cpuinfo") as f:
            lines = [line for line in f if line.startswith(("model name", "flags"))]
        return "".join(sorted(set(lines)))
    except OSError:
        return f"{platform.machine()} {platform.processor()}"


@functools.cache
def _environment(device: jax.Device) -> str:
    """What every key of this process shares, for executables on `device`."""
    parts = [
        f"escape_jax {VERSION} {source_hash()}",
        *(f"{name} {_version(name)}" for name in _PACKAGES),
        f"python {sys.version_info[:2]}",
        f"device {device.platform} {device.client.platform_version} {device.device_kind} "
        f"{device.id} of {device.client.device_count()}",
    ]
    if device.platform == "cpu":
        parts.append(_processor())
    return "\n".join(parts)


def _describe_value(x) -> str:
    """A static value as text that names it exactly, or `_Unknown`."""
    if x is None or isinstance(x, (bool, int, float, str)):
        return f"{type(x).__name__}:{x!r}"
    if isinstance(x, enum.Enum) and _ours(type(x)):
        return f"{type(x).__qualname__}.{x.name}"
    if isinstance(x, jax.tree_util.PyTreeDef):
        return _describe_tree(x)
    if isinstance(x, tuple):  # a NamedTuple of ours too (`Layout`)
        kind = type(x)
        if kind is not tuple and not _ours(kind):
            raise _Unknown(kind)
        return f"{kind.__module__}.{kind.__qualname__}({','.join(map(_describe_value, x))})"
    if type(x).__module__.startswith("equinox") and repr(x) == "Missing":  # eqx's marker
        return "Missing"
    raise _Unknown(type(x))


def _ours(kind: type) -> bool:
    return kind.__module__ == "escape_jax" or kind.__module__.startswith("escape_jax.")


_CONTAINERS = (tuple, list, dict, type(None))


def _describe_tree(treedef) -> str:
    data = treedef.node_data()
    if data is None:
        return "*"
    kind, aux = data
    if kind not in _CONTAINERS and not _ours(kind):
        raise _Unknown(kind)
    children = ",".join(_describe_tree(c) for c in treedef.children())
    return f"{kind.__module__}.{kind.__qualname__}[{_describe_value(aux)}]({children})"


def _described(treedef) -> str | None:
    try:
        known = _DESCRIBED.get(treedef)
    except TypeError:  # unhashable static data
        known = None
    if known is not None:
        return known or None
    try:
        text = _describe_tree(treedef)
    except _Unknown:
        text = ""
    try:
        _DESCRIBED[treedef] = text
    except TypeError:
        pass
    return text or None


def _simple(x):
    # A setting of `trace_context` as text, without addresses (an axis environment).
    if x is None or isinstance(x, (bool, int, float, str, enum.Enum)):
        return repr(x)
    if isinstance(x, tuple):
        return f"({','.join(map(_simple, x))})"
    return type(x).__name__


def _trace_context() -> str:
    try:
        from jax._src.config import trace_context

        return _simple(trace_context())
    except (ImportError, AttributeError):  # private API moved: the settings we know
        names = ("jax_enable_x64", "jax_default_matmul_precision", "jax_numpy_rank_promotion")
        return repr([getattr(jax.config, n, None) for n in names])


def key_of(function: Callable, leaves, treedef, device) -> str | None:
    """The hex key of `function` on arguments of these leaves and structure, on
    `device`; None where the arguments cannot be described."""
    tree = _described(treedef)
    if tree is None:
        return None
    avals = []
    for x in leaves:
        if not isinstance(x, (np.ndarray, jax.Array)) or isinstance(x, jax.core.Tracer):
            return None
        weak = bool(getattr(x, "weak_type", False))
        avals.append(f"{x.dtype}{list(x.shape)}{'w' if weak else ''}")
    fusion = repr((sorted(FUSED_OPTIONS.items()), sorted(FUSED_OVERRIDES.items())))
    text = "\n".join(
        [
            f"{function.__module__}.{function.__qualname__}",
            tree,
            " ".join(avals),
            f"fused {fusion}" if fused() else "plain",
            f"XLA_FLAGS={os.environ.get('XLA_FLAGS', '')}",
            _trace_context(),
            _environment(device),
        ]
    )
    return hashlib.sha256(text.encode()).hexdigest()


def _read(path: Path, key: str) -> bytes | None:
    """The payload of the entry at `path` if its header and checksum hold, else None."""
    try:
        data = path.read_bytes()
    except OSError:
        return None
    head = len(MAGIC) + 2 * _DIGEST
    if (
        len(data) <= head
        or not data.startswith(MAGIC)
        or data[len(MAGIC) : len(MAGIC) + _DIGEST] != bytes.fromhex(key)
    ):
        logger.info("escape_jax: ignoring the executable cache entry %s (not this key)", path)
        return None
    payload = data[head:]
    if hashlib.sha256(payload).digest() != data[len(MAGIC) + _DIGEST : head]:
        logger.info("escape_jax: ignoring the executable cache entry %s (corrupt)", path)
        return None
    try:
        return zlib.decompress(payload)
    except zlib.error:
        logger.info("escape_jax: ignoring the executable cache entry %s (corrupt)", path)
        return None


def _write(path: Path, key: str, payload: bytes) -> None:
    """Write an entry atomically (a temporary file renamed); failures only logged."""
    payload = zlib.compress(payload, 1)  # a quarter of the size, for about 10 ms
    header = MAGIC + bytes.fromhex(key) + hashlib.sha256(payload).digest()
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".tmp-")
        try:
            with os.fdopen(fd, "wb") as f:
                f.write(header + payload)
            os.replace(tmp, path)
        except BaseException:
            os.unlink(tmp)
            raise
        _evict(path.parent)
    except OSError as error:
        logger.debug("escape_jax: executable cache entry %s not written: %s", path, error)


def _evict(folder: Path, limit: int = MAX_BYTES) -> None:
    """Remove the least recently used entries while the folder holds more than
    `limit`, down to half of it."""
    entries = []
    for path in folder.glob("*.bin"):
        try:
            stat = path.stat()
        except OSError:  # removed by another process meanwhile
            continue
        entries.append((max(stat.st_atime, stat.st_mtime), stat.st_size, path))
    total = sum(size for _, size, _ in entries)
    if total <= limit:
        return
    for _, size, path in sorted(entries):
        if total <= limit // 2:
            break
        try:
            path.unlink()
        except OSError:
            continue
        total -= size


def _load(path, key, leaves, in_tree, out_tree, device):
    payload = _read(path, key)
    if payload is None:
        return None
    from jax.experimental import serialize_executable

    try:
        compiled = serialize_executable.deserialize_and_load(
            payload, in_tree, out_tree, backend=device.client, execution_devices=[device]
        )
        expected = [jax.ShapeDtypeStruct(x.shape, x.dtype) for x in leaves]
        got = [jax.ShapeDtypeStruct(a.shape, a.dtype) for a in jax.tree.leaves(compiled.in_avals)]
        if got != expected:
            raise ValueError(f"arguments {got}, expected {expected}")
    except Exception as error:  # noqa: BLE001 (any failure: compile instead)
        logger.info("escape_jax: ignoring the executable cache entry %s (%s)", path, error)
        return None
    return compiled


_HITS = threading.local()


def _count_hits(event: str, **kwargs) -> None:
    if event == "/jax/compilation_cache/cache_hits":
        _HITS.count = getattr(_HITS, "count", 0) + 1


@functools.cache
def _listening() -> bool:
    jax.monitoring.register_event_listener(_count_hits)
    return True


def _compile(function, leaves, treedef, path, key):
    def flat(*leaves):
        return function(*jax.tree.unflatten(treedef, leaves))

    flat.__name__ = flat.__qualname__ = function.__name__  # jit_run_bucket in JAX's logs
    _listening()
    before = getattr(_HITS, "count", 0)
    compiled = jax.jit(flat).lower(*leaves).compile()
    # An executable that JAX's persistent cache loaded cannot be serialized again: in
    # jaxlib 0.10.2 on a CPU the copy lacks its kernels, and a call of it fails
    # ("Function ... not found"). Such a one is used, not written: the next process
    # finds it in JAX's cache as this one did (no slower than without this cache).
    loaded = getattr(_HITS, "count", 0) != before
    if loaded or compiled.out_tree != jax.tree.structure(0):
        return compiled
    from jax.experimental import serialize_executable

    try:
        payload, _, _ = serialize_executable.serialize(compiled)
    except Exception as error:  # noqa: BLE001 (not serializable here: keep it in memory)
        logger.debug("escape_jax: executable not serialized: %s", error)
        return compiled
    _write(path, key, payload)
    return compiled


def _default_device():
    if jax.config.jax_default_device is not None:
        return None
    return jax.devices()[0]


def call(function: Callable, *args):
    """`function(*args)`, compiled once per key and kept on disk; None where the cache
    does not apply (off, arguments it cannot describe, a device set by the user), for
    the caller to call `function` its own way.

    `function` must return one array. It is compiled for the default device, as
    `jax.jit` of it would be, inside whatever compile context the caller has entered
    (`config.fused_compilation`). Call it with concrete arguments only.
    """
    if not enabled() or "<" in function.__qualname__:  # a closure's state is no part of a key
        return None
    device = _default_device()
    if device is None:
        return None
    leaves, treedef = jax.tree.flatten(args)
    key = key_of(function, leaves, treedef, device)
    if key is None:
        return None
    compiled = _MEMORY.get(key)
    if compiled is None:
        with _LOCK:
            compiled = _MEMORY.get(key)
            if compiled is None:
                compiled = _find(function, leaves, treedef, key, device)
                _MEMORY[key] = compiled
    return compiled(*leaves)


def _find(function, leaves, treedef, key, device):
    path = cache_dir() / f"{key}.bin"
    in_tree = jax.tree.structure((tuple(leaves), {}))
    compiled = _load(path, key, leaves, in_tree, jax.tree.structure(0), device)
    if compiled is None:
        compiled = _compile(function, leaves, treedef, path, key)
    return compiled
