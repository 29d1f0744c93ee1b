"""escape_jax: when does a spacecraft under small tangential thrust reach escape speed?

64-bit floats: escape_jax switches JAX to 64-bit floats (`jax_enable_x64`) for the whole
process, and every result is float64. `import escape_jax` does it at once if JAX is
loaded already; otherwise it sets the environment variable JAX_ENABLE_X64=1 (unless you
set JAX_ENABLE_X64 yourself), which JAX reads when it is first imported, and the first
use of a name that needs JAX switches it on as well (escape_jax._core.x64, once per process).
There is no opting out: escape_jax results cannot be computed in float32. With
JAX_ENABLE_X64=0 in the environment, or x64 switched off with `jax.config.update` once
escape_jax is in use, `solve` refuses to run, with a RuntimeError.

The package loads lazily: `import escape_jax` imports neither JAX nor NumPy; each public
name loads its module on first use (`escape_jax.solve`, `from escape_jax import solve`).
It also appends an XLA:CPU option to `XLA_FLAGS` (unless the user's flags already carry
`xla_backend_extra_options`, a backend is already running, or `ESCAPE_JAX_NO_XLA_TUNING=1`)
and, once JAX is loaded, points JAX's persistent compilation cache at the user cache
directory (unless the user configured one, or `ESCAPE_JAX_NO_CACHE=1`;
`ESCAPE_JAX_CACHE_DIR` picks the directory). See `escape_jax/_core/config.py`.

"""

import importlib
import os
import sys
from typing import TYPE_CHECKING

from ._core.config import tune_xla as _tune_xla
from ._core.fields import VERSION as _VERSION


_tune_xla()  # before anything creates a JAX backend: XLA reads XLA_FLAGS once
if "jax" in sys.modules:
    from ._core import x64 as _x64  # noqa: F401 (switches JAX to 64-bit floats now)
else:
    os.environ.setdefault("JAX_ENABLE_X64", "1")  # read by JAX when it is imported

# Each public name and the private module that defines it.
_MODULES = {
    "battin": "_physics.battin",
    "EPS_BATTIN_MAX": "_physics.battin",
    "BODIES": "_core.bodies",
    "body_mu": "_core.bodies",
    "body_radius": "_core.bodies",
    "MU_EARTH": "_core.bodies",
    "RADII": "_core.bodies",
    "sphere_of_influence": "_core.bodies",
    "Applicability": "_workflows.boundary",
    "applicability": "_workflows.boundary",
    "applicability_table": "_workflows.boundary",
    "Crossing": "_workflows.boundary",
    "compare": "_workflows.compare",
    "Comparison": "_workflows.compare",
    "DEFAULT_MAX_STEPS": "_core.defaults",
    "design": "_workflows.design",
    "DesignResult": "_workflows.design",
    "corrected": "_workflows.fit",
    "Corrections": "_workflows.forms",
    "default_corrections": "_workflows.corrections",
    "fit_corrections": "_workflows.fit",
    "FitResult": "_workflows.fit",
    "default_kappa_corrections": "_workflows.corrections",
    "fit_kappa_corrections": "_workflows.fit_kappa",
    "KappaCorrections": "_workflows.forms",
    "KappaFitResult": "_workflows.fit_kappa",
    "fit_model": "_workflows.fit_model",
    "ModelFit": "_workflows.fit_model",
    "as_si": "_core.inputs",
    "Orbit": "_core.inputs",
    "SI_UNITS": "_core.fields",
    "AbstractFormulation": "_physics.formulation",
    "ArcLength": "_physics.arclength",
    "Cartesian": "_physics.cartesian",
    "Energy": "_physics.energy",
    "Problem": "_core.problem",
    "AbstractSteering": "_core.steering",
    "Tangential": "_core.steering",
    "Circumferential": "_core.steering",
    "Radial": "_core.steering",
    "FixedAngle": "_core.steering",
    "AbstractThrottle": "_core.throttle",
    "Continuous": "_core.throttle",
    "PerigeeArcs": "_core.throttle",
    "EscapeResult": "_core.result",
    "FIELDS": "_core.result",
    "QUANTITIES": "_core.result",
    "relative_error": "_core.result",
    "Status": "_core.result",
    "sensitivities": "_workflows.sensitivity",
    "Sensitivities": "_workflows.sensitivity",
    "AbstractEngine": "_engines.base",
    "EpsEngine": "_engines.base",
    "EscapeSolveError": "_core.result",
    "estimated_revolutions": "_physics.estimates",
    "estimated_steps": "_physics.estimates",
    "solve": "_solve",
    "tolerance_for_accuracy": "_physics.estimates",
    "run_sweep": "_workflows.sweep",
    "Sweep": "_workflows.sweep",
    "trajectory": "_workflows.trajectory",
    "tradeoff": "_workflows.tradeoff",
    "Tradeoff": "_workflows.tradeoff",
    "TradeFront": "_workflows.tradeoff",
    "Vern9": "_physics.tableaus",
}

if TYPE_CHECKING:  # what the lazy names are, for type checkers and documentation tools
    from ._core.bodies import (
        BODIES as BODIES,
        body_mu as body_mu,
        body_radius as body_radius,
        MU_EARTH as MU_EARTH,
        RADII as RADII,
        sphere_of_influence as sphere_of_influence,
    )
    from ._core.defaults import (
        DEFAULT_MAX_STEPS as DEFAULT_MAX_STEPS,
    )
    from ._core.fields import (
        SI_UNITS as SI_UNITS,
    )
    from ._core.inputs import (
        as_si as as_si,
        Orbit as Orbit,
    )
    from ._core.problem import Problem as Problem
    from ._core.result import (
        EscapeResult as EscapeResult,
        EscapeSolveError as EscapeSolveError,
        FIELDS as FIELDS,
        QUANTITIES as QUANTITIES,
        relative_error as relative_error,
        Status as Status,
    )
    from ._core.steering import (
        AbstractSteering as AbstractSteering,
        Circumferential as Circumferential,
        FixedAngle as FixedAngle,
        Radial as Radial,
        Tangential as Tangential,
    )
    from ._core.throttle import (
        AbstractThrottle as AbstractThrottle,
        Continuous as Continuous,
        PerigeeArcs as PerigeeArcs,
    )
    from ._engines.base import AbstractEngine as AbstractEngine, EpsEngine as EpsEngine
    from ._physics.arclength import ArcLength as ArcLength
    from ._physics.battin import (
        battin as battin,
        EPS_BATTIN_MAX as EPS_BATTIN_MAX,
    )
    from ._physics.cartesian import Cartesian as Cartesian
    from ._physics.energy import Energy as Energy
    from ._physics.estimates import (
        estimated_revolutions as estimated_revolutions,
        estimated_steps as estimated_steps,
        tolerance_for_accuracy as tolerance_for_accuracy,
    )
    from ._physics.formulation import AbstractFormulation as AbstractFormulation
    from ._physics.tableaus import (
        Vern9 as Vern9,
    )
    from ._solve import solve as solve
    from ._workflows.boundary import (
        Applicability as Applicability,
        applicability as applicability,
        applicability_table as applicability_table,
        Crossing as Crossing,
    )
    from ._workflows.compare import (
        compare as compare,
        Comparison as Comparison,
    )
    from ._workflows.corrections import (
        default_corrections as default_corrections,
        default_kappa_corrections as default_kappa_corrections,
    )
    from ._workflows.design import (
        design as design,
        DesignResult as DesignResult,
    )
    from ._workflows.fit import (
        corrected as corrected,
        fit_corrections as fit_corrections,
        FitResult as FitResult,
    )
    from ._workflows.fit_kappa import (
        fit_kappa_corrections as fit_kappa_corrections,
        KappaFitResult as KappaFitResult,
    )
    from ._workflows.fit_model import (
        fit_model as fit_model,
        ModelFit as ModelFit,
    )
    from ._workflows.forms import (
        Corrections as Corrections,
        KappaCorrections as KappaCorrections,
    )
    from ._workflows.sensitivity import (
        Sensitivities as Sensitivities,
        sensitivities as sensitivities,
    )
    from ._workflows.sweep import (
        run_sweep as run_sweep,
        Sweep as Sweep,
    )
    from ._workflows.tradeoff import (
        TradeFront as TradeFront,
        Tradeoff as Tradeoff,
        tradeoff as tradeoff,
    )
    from ._workflows.trajectory import (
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


__version__ = _VERSION
