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
It also appends an XLA:CPU option to `XLA_FLAGS` (unless the user's flags already carry
`xla_backend_extra_options`, a backend is already running, or `ESCAPE_JAX_NO_XLA_TUNING=1`)
and, once JAX is loaded, points JAX's persistent compilation cache at the user cache
directory (unless the user configured one, or `ESCAPE_JAX_NO_CACHE=1`;
`ESCAPE_JAX_CACHE_DIR` picks the directory). See `escape_jax/_config.py`.

"""

import importlib
import importlib.metadata
import os
import sys
from typing import TYPE_CHECKING

from ._config import tune_xla as _tune_xla


_tune_xla()  # before anything creates a JAX backend: XLA reads XLA_FLAGS once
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
    "compare": "_compare",
    "Comparison": "_compare",
    "DEFAULT_MAX_STEPS": "_defaults",
    "design": "_design",
    "DesignResult": "_design",
    "corrected": "_fit",
    "Corrections": "_fit",
    "default_corrections": "_fit",
    "fit_corrections": "_fit",
    "FitResult": "_fit",
    "default_kappa_corrections": "_fit_kappa",
    "fit_kappa_corrections": "_fit_kappa",
    "KappaCorrections": "_fit_kappa",
    "KappaFitResult": "_fit_kappa",
    "fit_model": "_fit_model",
    "ModelFit": "_fit_model",
    "as_si": "_inputs",
    "SI_UNITS": "_fields",
    "AbstractFormulation": "_model",
    "ArcLength": "_model",
    "Cartesian": "_model",
    "EscapeResult": "_result",
    "FIELDS": "_result",
    "QUANTITIES": "_result",
    "relative_error": "_result",
    "Status": "_result",
    "sensitivities": "_sensitivity",
    "Sensitivities": "_sensitivity",
    "AbstractEngine": "_solve",
    "EscapeSolveError": "_solve",
    "estimated_revolutions": "_solve",
    "estimated_steps": "_solve",
    "solve": "_solve",
    "tolerance_for_accuracy": "_solve",
    "run_sweep": "_sweep",
    "Sweep": "_sweep",
    "trajectory": "_trajectory",
    "Vern9": "_tableaus",
}

if TYPE_CHECKING:  # what the lazy names are, for type checkers and documentation tools
    from ._battin import (
        battin as battin,
        EPS_BATTIN_MAX as EPS_BATTIN_MAX,
    )
    from ._bodies import (
        BODIES as BODIES,
        body_mu as body_mu,
        body_radius as body_radius,
        MU_EARTH as MU_EARTH,
        RADII as RADII,
    )
    from ._boundary import (
        Applicability as Applicability,
        applicability as applicability,
        applicability_table as applicability_table,
        Crossing as Crossing,
    )
    from ._compare import (
        compare as compare,
        Comparison as Comparison,
    )
    from ._defaults import (
        DEFAULT_MAX_STEPS as DEFAULT_MAX_STEPS,
    )
    from ._design import (
        design as design,
        DesignResult as DesignResult,
    )
    from ._fields import (
        SI_UNITS as SI_UNITS,
    )
    from ._fit import (
        corrected as corrected,
        Corrections as Corrections,
        default_corrections as default_corrections,
        fit_corrections as fit_corrections,
        FitResult as FitResult,
    )
    from ._fit_kappa import (
        default_kappa_corrections as default_kappa_corrections,
        fit_kappa_corrections as fit_kappa_corrections,
        KappaCorrections as KappaCorrections,
        KappaFitResult as KappaFitResult,
    )
    from ._fit_model import (
        fit_model as fit_model,
        ModelFit as ModelFit,
    )
    from ._inputs import (
        as_si as as_si,
    )
    from ._model import (
        AbstractFormulation as AbstractFormulation,
        ArcLength as ArcLength,
        Cartesian as Cartesian,
    )
    from ._result import (
        EscapeResult as EscapeResult,
        FIELDS as FIELDS,
        QUANTITIES as QUANTITIES,
        relative_error as relative_error,
        Status as Status,
    )
    from ._sensitivity import (
        Sensitivities as Sensitivities,
        sensitivities as sensitivities,
    )
    from ._solve import (
        AbstractEngine as AbstractEngine,
        EscapeSolveError as EscapeSolveError,
        estimated_revolutions as estimated_revolutions,
        estimated_steps as estimated_steps,
        solve as solve,
        tolerance_for_accuracy as tolerance_for_accuracy,
    )
    from ._sweep import (
        run_sweep as run_sweep,
        Sweep as Sweep,
    )
    from ._tableaus import (
        Vern9 as Vern9,
    )
    from ._trajectory import (
        trajectory as trajectory,
    )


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
