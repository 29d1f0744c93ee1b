"""Process settings made at `import escape_jax`: an XLA CPU option and the compilation cache.

Both are opt-out and never override what the user configured:

- `tune_xla`: appends `--xla_backend_extra_options=xla_cpu_small_while_loop_byte_threshold=...`
  to `XLA_FLAGS`. XLA:CPU otherwise runs the body of a "small" while loop (the
  integrator's step loop is one) as one kernel per operation, called from the loop's
  interpreter; above the threshold the body is compiled as a whole. Measured on this
  project's 2-core CPU machine: a single-trajectory solve about 2x faster, its `jax.grad`
  about 4x (README, Performance). XLA reads `XLA_FLAGS` once, when the first backend is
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
"""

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


def _set(name: str) -> bool:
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
    if _set("ESCAPE_JAX_NO_XLA_TUNING"):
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

    if _set("ESCAPE_JAX_NO_CACHE") or jax.config.jax_compilation_cache_dir is not None:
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
