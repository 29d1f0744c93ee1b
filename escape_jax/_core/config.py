"""Process settings made at `import escape_jax` (an XLA CPU option and the compilation
cache), and the compile options of escape_jax's own batch solves (`fused_compilation`).

The two process settings are opt-out and never override what the user configured:

- `tune_xla`: appends `--xla_backend_extra_options=xla_cpu_small_while_loop_byte_threshold=...`
  to `XLA_FLAGS`. XLA:CPU otherwise runs the body of a "small" while loop (the
  integrator's step loop is one) as one kernel per operation, called from the loop's
  interpreter; above the threshold the body is compiled as a whole. Measured on this
  project's 2-core CPU machine: a single-trajectory solve about 2x faster, its `jax.grad`
  about 4x (docs/performance.md). XLA reads `XLA_FLAGS` once, when the first backend is
  created, so this must run before anything initialises one; if a backend already
  exists it logs that and does nothing. Skipped when the user's `XLA_FLAGS` already set
  `xla_backend_extra_options` (the flag takes one list; merging into a user's list could
  change what they meant), or with `ESCAPE_JAX_NO_XLA_TUNING=1`.
- `enable_compilation_cache`: points JAX's persistent compilation cache at
  `ESCAPE_JAX_CACHE_DIR` or the user cache directory (`platformdirs`, else
  `$XDG_CACHE_HOME` or `~/.cache`, then `escape_jax/xla`) unless the user set
  `jax_compilation_cache_dir` (or `JAX_COMPILATION_CACHE_DIR`) themselves; opt-out with
  `ESCAPE_JAX_NO_CACHE=1`. A directory that cannot be created or written leaves the cache
  off, with one message on the `escape_jax` logger. Unless the user changed it, the
  minimum compile time for an entry to be written drops from JAX's 1 s to 0: every
  compilation of the process is cached, the small ones too.

`fused_compilation` is not a process setting: it adds XLA:CPU's multi-output fusion and
512-bit vectors to the compile options of escape_jax's own eager bucket solves, and to
nothing else (opt-out `ESCAPE_JAX_NO_FUSION=1`).
"""

import contextlib
import contextvars
import functools
import inspect
import logging
import os
import sys
import tempfile
from pathlib import Path


logger = logging.getLogger("escape_jax")

XLA_CPU_OPTION = "xla_cpu_small_while_loop_byte_threshold=1000000000"
_EXTRA_OPTIONS = "xla_backend_extra_options"
# Entries compiled faster than this are not written. JAX's default, 1 s, leaves out all
# but 2 of the 88 compilations of a first standard-sweep solve (the many small eager
# ops around the solve: 2.7 s of compiling together); with 0 the 88 entries take 0.5 MB
# and a warm first call falls from 5.3-5.6 s to 3.5-3.9 s (benchmarks/README.md).
MIN_COMPILE_TIME_S = 0.0


def env_flag(name: str) -> bool:
    """Whether the environment variable `name` is set to something other than empty, 0,
    false or no."""
    return os.environ.get(name, "").strip().lower() not in ("", "0", "false", "no")


def _backends_initialized() -> bool:
    if "jax" not in sys.modules:  # no JAX, no backend (and nothing imported to ask)
        return False
    try:
        from jax._src import xla_bridge

        return bool(xla_bridge.backends_are_initialized())
    except (ImportError, AttributeError):  # private API moved: assume not yet
        return False


def tune_xla() -> bool:
    """Add the XLA:CPU loop option to `XLA_FLAGS`; whether it was added."""
    if env_flag("ESCAPE_JAX_NO_XLA_TUNING"):
        return False
    flags = os.environ.get("XLA_FLAGS", "")
    if _EXTRA_OPTIONS in flags:
        return False
    if _backends_initialized():
        logger.info(
            "escape_jax: a JAX backend was initialised before `import escape_jax`, so "
            "XLA_FLAGS can no longer change; the loop option %s is not applied (set "
            "XLA_FLAGS=--%s=%s yourself to have it)",
            XLA_CPU_OPTION,
            _EXTRA_OPTIONS,
            XLA_CPU_OPTION,
        )
        return False
    os.environ["XLA_FLAGS"] = f"{flags} --{_EXTRA_OPTIONS}={XLA_CPU_OPTION}".strip()
    return True


# XLA:CPU options for escape_jax's own batch solves only, set per compilation
# (`fused_compilation`): multi-output fusion lets a stage of the lean stepper, written
# on a tuple of `[B]` components, fuse into kernels that share the field's divisions and
# roots (1.6x fewer nanoseconds a trajectory-step on this project's CPU machine,
# benchmarks/README.md). Process-wide (in `XLA_FLAGS`) it would be unsafe: XLA then
# compiles some stacked computations, diffrax's vmapped solve among them, into kernels
# that exhaust memory.
FUSED_OPTIONS = {
    "xla_cpu_use_multi_output_fusion": "true",
    "xla_cpu_small_while_loop_byte_threshold": "1000000000",
}
# And, through JAX's own per-compilation overrides, vectors of 512 bits where the CPU has
# them (XLA:CPU prefers 256 by default; a hint, so a CPU without AVX-512 keeps its own):
# the generalised problem's fast engine, whose stages carry more live values, then takes
# 1.15-1.2x fewer nanoseconds a lane-step; the seed's engine is unchanged
# (benchmarks/README.md).
FUSED_OVERRIDES = {"xla_cpu_prefer_vector_width": "512"}
_FUSED = contextvars.ContextVar("escape_jax_fused", default=False)


def _proto_field(number: int, payload: bytes) -> bytes:  # a length-delimited field
    def varint(n):
        out = bytearray()
        while True:
            out.append((n & 0x7F) | (0x80 if n > 0x7F else 0))
            n >>= 7
            if not n:
                return bytes(out)

    return varint(number << 3 | 2) + varint(len(payload)) + payload


# The options as serialized `CompileOptionsProto` fields: executable_build_options (3),
# its debug_options (3), their map xla_backend_extra_options (500) of key (1) and value
# (2). Appended to a serialized message, protobuf merges them into it.
_FUSED_PROTO = b"".join(
    _proto_field(3, _proto_field(3, _proto_field(500, _proto_field(1, k) + _proto_field(2, v))))
    for k, v in ((k.encode(), v.encode()) for k, v in FUSED_OPTIONS.items())
)


@functools.cache
def _install_compile_options_hook() -> bool:
    """Wrap JAX's `get_compile_options` so that `fused_compilation` can add options.

    JAX's `compiler_options=` takes no entries of a map-valued XLA option such as
    `xla_backend_extra_options`, so the options go in through the serialized compile
    options. Private JAX API: where it is missing or has changed, this returns False and
    batch solves compile as they would without it (the stacked state layout).
    """
    try:
        from jax._src import compiler
        from jax._src.lib import xla_client

        original = compiler.get_compile_options
        signature = inspect.signature(original)
        signature.bind(1, 1, env_options_overrides=FUSED_OVERRIDES)
        probe = xla_client.CompileOptions()
        xla_client.CompileOptions.ParseFromString(probe.SerializeAsString() + _FUSED_PROTO)
    except Exception:  # noqa: BLE001 (any failure: go without)
        logger.info("escape_jax: fused compilation unavailable in this JAX version")
        return False

    @functools.wraps(original)
    def get_compile_options(*args, **kwargs):
        if not _FUSED.get():
            return original(*args, **kwargs)
        bound = signature.bind(*args, **kwargs)
        own = bound.arguments.get("env_options_overrides") or {}
        bound.arguments["env_options_overrides"] = {**FUSED_OVERRIDES, **own}
        options = original(*bound.args, **bound.kwargs)
        serialized = options.SerializeAsString() + _FUSED_PROTO
        return xla_client.CompileOptions.ParseFromString(serialized)

    compiler.get_compile_options = get_compile_options
    return True


@contextlib.contextmanager
def fused_compilation():
    """Within it, computations compile with `FUSED_OPTIONS`, and `fused()` is True.

    Off (the stacked layout, JAX's own compile options) with `ESCAPE_JAX_NO_FUSION=1`.
    `schedule` runs escape_jax's own bucket solves in it, when it compiles them itself
    (concrete inputs: not inside a user's `jax.jit`). The computations traced in it pick
    the tuple state layout (`rk._layout`). JAX caches traces and compilations by
    function, not by this context: what is called in it must be a function of its own,
    never also called outside it (`schedule._solve_bucket_fused`).
    """
    if env_flag("ESCAPE_JAX_NO_FUSION") or not _install_compile_options_hook():
        yield False
        return
    token = _FUSED.set(True)
    try:
        yield True
    finally:
        _FUSED.reset(token)


def fused() -> bool:
    """Whether the computation being traced will compile with `FUSED_OPTIONS`."""
    return _FUSED.get()


def default_cache_dir() -> Path:
    """`ESCAPE_JAX_CACHE_DIR`, else the user cache directory's `escape_jax/xla`."""
    explicit = os.environ.get("ESCAPE_JAX_CACHE_DIR")
    if explicit:
        return Path(explicit).expanduser()
    try:
        import platformdirs

        base = Path(platformdirs.user_cache_dir("escape_jax"))
    except ImportError:
        root = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
        base = Path(root) / "escape_jax"
    return base / "xla"


def _writable(path: Path) -> bool:
    try:
        path.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=path, prefix=".probe-"):
            pass
        return True
    except OSError:
        return False


def enable_compilation_cache() -> Path | None:
    """Use JAX's persistent compilation cache; the directory, or None if off or the user's."""
    import jax

    if env_flag("ESCAPE_JAX_NO_CACHE") or jax.config.jax_compilation_cache_dir is not None:
        return None
    path = default_cache_dir()
    if not _writable(path):
        logger.info(
            "escape_jax: the compilation cache directory %s cannot be written; "
            "compiling without a persistent cache",
            path,
        )
        return None
    jax.config.update("jax_compilation_cache_dir", str(path))
    if jax.config.jax_persistent_cache_min_compile_time_secs == 1.0:  # JAX's default
        jax.config.update("jax_persistent_cache_min_compile_time_secs", MIN_COMPILE_TIME_S)
    return path
