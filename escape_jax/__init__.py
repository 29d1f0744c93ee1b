"""escape_jax: when does a spacecraft under small tangential thrust reach escape speed?

Importing escape_jax enables 64-bit floats in JAX (`jax_enable_x64`): every result is
float64, and `solve` refuses to run if they are switched off again.

It also appends an XLA:CPU option to `XLA_FLAGS` (unless the user's flags already carry
`xla_backend_extra_options`, a backend is already running, or `ESCAPE_JAX_NO_XLA_TUNING=1`)
and points JAX's persistent compilation cache at the user cache directory (unless the user
configured one, or `ESCAPE_JAX_NO_CACHE=1`; `ESCAPE_JAX_CACHE_DIR` picks the directory).
See `escape_jax/_config.py`.
"""

import importlib.metadata

from ._config import enable_compilation_cache as _enable_compilation_cache, tune_xla as _tune_xla


_tune_xla()  # before anything creates a JAX backend: XLA reads XLA_FLAGS once

import jax  # noqa: E402


jax.config.update("jax_enable_x64", True)
_enable_compilation_cache()

from ._battin import battin as battin, EPS_BATTIN_MAX as EPS_BATTIN_MAX  # noqa: E402
from ._bodies import (  # noqa: E402
    BODIES as BODIES,
    body_mu as body_mu,
    body_radius as body_radius,
    MU_EARTH as MU_EARTH,
    RADII as RADII,
)
from ._boundary import (  # noqa: E402
    Applicability as Applicability,
    applicability as applicability,
    applicability_table as applicability_table,
    Crossing as Crossing,
)
from ._fit import (  # noqa: E402
    corrected as corrected,
    Corrections as Corrections,
    default_corrections as default_corrections,
    fit_corrections as fit_corrections,
    FitResult as FitResult,
)
from ._inputs import as_si as as_si, SI_UNITS as SI_UNITS  # noqa: E402
from ._model import (  # noqa: E402
    AbstractFormulation as AbstractFormulation,
    ArcLength as ArcLength,
    Cartesian as Cartesian,
)
from ._result import (  # noqa: E402
    EscapeResult as EscapeResult,
    FIELDS as FIELDS,
    QUANTITIES as QUANTITIES,
    relative_error as relative_error,
    Status as Status,
)
from ._solve import (  # noqa: E402
    DEFAULT_MAX_STEPS as DEFAULT_MAX_STEPS,
    EscapeSolveError as EscapeSolveError,
    estimated_revolutions as estimated_revolutions,
    estimated_steps as estimated_steps,
    solve as solve,
)
from ._sweep import run_sweep as run_sweep, Sweep as Sweep  # noqa: E402
from ._tableaus import Vern9 as Vern9  # noqa: E402
from ._trajectory import trajectory as trajectory  # noqa: E402


try:
    __version__ = importlib.metadata.version("escape_jax")
except importlib.metadata.PackageNotFoundError:  # running from a source tree
    __version__ = "0.0.0"
