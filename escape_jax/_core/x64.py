"""Switch JAX to 64-bit floats, once per process, as `import escape_jax` promises, and
turn on the persistent compilation cache (`config.enable_compilation_cache`).

Every module of escape_jax that imports JAX imports this one first; its body runs once,
either at `import escape_jax` (when JAX is loaded already) or when the first of those
modules is loaded. It leaves JAX alone only where the user set JAX_ENABLE_X64 to a false
value: then `escape_jax.solve` refuses to run (`inputs.require_x64`).
"""

import os

import jax

from .config import enable_compilation_cache


# The values JAX itself reads as false (jax._src.config.bool_env).
_FALSE = ("n", "no", "f", "false", "off", "0")


def opted_out() -> bool:
    """Whether the environment switches 64-bit floats off (JAX_ENABLE_X64=0 and the like)."""
    return os.environ.get("JAX_ENABLE_X64", "").strip().lower() in _FALSE


if not opted_out():
    jax.config.update("jax_enable_x64", True)
enable_compilation_cache()
