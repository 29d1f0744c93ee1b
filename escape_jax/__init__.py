"""escape_jax: when does a spacecraft under small tangential thrust reach escape speed?

64-bit floats: escape_jax switches JAX to 64-bit floats (`jax_enable_x64`) for the whole
process, and every result is float64. `import escape_jax` does it at once if JAX is
loaded already; otherwise it sets the environment variable JAX_ENABLE_X64=1 (unless you
set JAX_ENABLE_X64 yourself), which JAX reads when it is first imported, and the first
use of a name that needs JAX switches it on as well (escape_jax._x64, once per process).
There is no opting out: escape_jax results cannot be computed in float32. With
JAX_ENABLE_X64=0 in the environment, or x64 switched off with `jax.config.update` once
escape_jax is in use, `solve` refuses to run, with a RuntimeError.

The package loads lazily: `import escape_jax` imports neither JAX nor NumPy; each public
name loads its module on first use (`escape_jax.solve`, `from escape_jax import solve`).
"""

import importlib
import importlib.metadata
import os
import sys


if "jax" in sys.modules:
    from . import _x64  # noqa: F401 (switches JAX to 64-bit floats now)
else:
    os.environ.setdefault("JAX_ENABLE_X64", "1")  # read by JAX when it is imported

# Each public name and the private module that defines it.
_MODULES = {
    "battin": "_battin",
    "EPS_BATTIN_MAX": "_battin",
    "BODIES": "_bodies",
    "body_mu": "_bodies",
    "body_radius": "_bodies",
    "MU_EARTH": "_bodies",
    "RADII": "_bodies",
    "Applicability": "_boundary",
    "applicability": "_boundary",
    "applicability_table": "_boundary",
    "Crossing": "_boundary",
    "DEFAULT_MAX_STEPS": "_defaults",
    "corrected": "_fit",
    "Corrections": "_fit",
    "default_corrections": "_fit",
    "fit_corrections": "_fit",
    "FitResult": "_fit",
    "as_si": "_inputs",
    "SI_UNITS": "_inputs",
    "AbstractFormulation": "_model",
    "ArcLength": "_model",
    "Cartesian": "_model",
    "EscapeResult": "_result",
    "FIELDS": "_result",
    "QUANTITIES": "_result",
    "relative_error": "_result",
    "Status": "_result",
    "EscapeSolveError": "_solve",
    "estimated_revolutions": "_solve",
    "estimated_steps": "_solve",
    "solve": "_solve",
    "run_sweep": "_sweep",
    "Sweep": "_sweep",
    "trajectory": "_trajectory",
}

__all__ = [*_MODULES, "__version__"]


def __getattr__(name: str):
    module = _MODULES.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value  # found directly from now on
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})


try:
    __version__ = importlib.metadata.version("escape_jax")
except importlib.metadata.PackageNotFoundError:  # running from a source tree
    __version__ = "0.0.0"
