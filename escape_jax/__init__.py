"""escape_jax: when does a spacecraft under small tangential thrust reach escape speed?

Importing escape_jax enables 64-bit floats in JAX (`jax_enable_x64`): every result is
float64, and `solve` refuses to run if they are switched off again.
"""

import importlib.metadata

import jax


jax.config.update("jax_enable_x64", True)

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
from ._compare import compare as compare, Comparison as Comparison  # noqa: E402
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
from ._trajectory import trajectory as trajectory  # noqa: E402


try:
    __version__ = importlib.metadata.version("escape_jax")
except importlib.metadata.PackageNotFoundError:  # running from a source tree
    __version__ = "0.0.0"
