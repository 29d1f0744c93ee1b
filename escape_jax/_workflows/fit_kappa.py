"""The fit of the corrected closed forms for a finite exhaust velocity, over `(eps, kappa)`.

The forms (`KappaCorrections`, over `eps` and `kappa = v0/c`) are described in
`escape_jax._workflows.forms`, with the coefficients' store in
`escape_jax._workflows.corrections`. The series `P, Q, S, U, Phi` have `i <= degree`
powers of `x = eps^(1/4)` and `j <= kappa_degree` of kappa; the ripple amplitudes
`P_c, P_s, ...` have `x^2 .. x^ripple_degree` and `kappa^0 .. kappa^ripple_kappa_degree`.

The fit is the three stages of `escape_jax._workflows.fitting`, each a call of
`escape_jax.fit_model` over `(eps, kappa)` (as `fit_corrections` over eps): the smooth
revolution count (linear: least squares) gives the phase; with the phase fixed the
forms are linear in every other coefficient (least squares again); then an optax
optimiser refines all coefficients together, the phase included, on the mean squared
relative error. The exact solutions are solved once (`fit_model`'s cache).
"""

import math
import time
from dataclasses import dataclass

import jax.numpy as jnp
import numpy as np
import optax

from .._core import x64 as _x64  # noqa: F401 (switches JAX to 64-bit floats; see _x64)
from .._core.defaults import (
    DEFAULT_KAPPA_FIT_DEGREE,
    DEFAULT_KAPPA_FIT_EPS_RANGE,
    DEFAULT_KAPPA_FIT_HOLDOUT,
    DEFAULT_KAPPA_FIT_KAPPA_DEGREE,
    DEFAULT_KAPPA_FIT_KAPPA_RANGE,
    DEFAULT_KAPPA_FIT_OVERSHOOT,
    DEFAULT_KAPPA_FIT_RIPPLE_DEGREE,
    DEFAULT_KAPPA_FIT_RIPPLE_KAPPA_DEGREE,
    DEFAULT_KAPPA_FIT_SAMPLES,
    DEFAULT_KAPPA_FIT_SEED,
    DEFAULT_KAPPA_FIT_STEPS,
)
from .._core.result import QUANTITIES
from .._io.progress import logger
from .fit_model import checked_range, exact, ModelFit, sample_pairs
from .fitting import (
    check_integers,
    check_samples,
    fit_stages,
    FormFamily,
    worst_relative_errors,
)
from .forms import (
    KAPPA_FITTED,
    KappaCorrections,
    smooth_revolutions,
)


def kappa_family(
    degree: int,
    kappa_degree: int,
    ripple_degree: int,
    ripple_kappa_degree: int,
    eps_range,
    kappa_range,
) -> FormFamily:
    """The finite-exhaust-velocity forms as a `FormFamily` for `fit_stages`."""
    ripple = (ripple_degree - 1, ripple_kappa_degree + 1)
    return FormFamily(
        names=KAPPA_FITTED,
        phase_shape=(degree + 1, kappa_degree + 1),
        shapes=((degree + 1, kappa_degree + 1), ripple, ripple),
        smooth_revolutions=smooth_revolutions,
        build=lambda coeffs, phase: KappaCorrections(coeffs, phase, eps_range, kappa_range),
    )


@dataclass
class KappaFitResult:
    """What `fit_kappa_corrections` returns.

    - `corrections`: the fitted `KappaCorrections`.
    - `history`: the training loss at the start and after each optimiser step.
    - `train_error`, `holdout_error`: the largest `|relative error|` per quantity
      (`path, radius, time, delta_v, revolutions`) on the training and held-out pairs
      inside `eps_range` (the pairs beyond it, up to `overshoot` times its top, are
      fitted but not claimed).
    - `fit`: the last stage's `ModelFit` (its `table` has every pair, `error_table()`
      the errors per bin of eps and kappa).
    - `seconds`: the whole fit, solves included; `solve_seconds` the solves alone.
    """

    corrections: KappaCorrections
    history: np.ndarray
    train_error: dict[str, float]
    holdout_error: dict[str, float]
    fit: ModelFit
    seconds: float
    solve_seconds: float


def fit_kappa_corrections(
    eps_range: tuple[float, float] = DEFAULT_KAPPA_FIT_EPS_RANGE,
    kappa_range: tuple[float, float] = DEFAULT_KAPPA_FIT_KAPPA_RANGE,
    *,
    degree: int = DEFAULT_KAPPA_FIT_DEGREE,
    kappa_degree: int = DEFAULT_KAPPA_FIT_KAPPA_DEGREE,
    ripple_degree: int = DEFAULT_KAPPA_FIT_RIPPLE_DEGREE,
    ripple_kappa_degree: int = DEFAULT_KAPPA_FIT_RIPPLE_KAPPA_DEGREE,
    samples: int = DEFAULT_KAPPA_FIT_SAMPLES,
    holdout: int = DEFAULT_KAPPA_FIT_HOLDOUT,
    optimizer: optax.GradientTransformation | None = None,
    steps: int = DEFAULT_KAPPA_FIT_STEPS,
    seed: int = DEFAULT_KAPPA_FIT_SEED,
    overshoot: float = DEFAULT_KAPPA_FIT_OVERSHOOT,
    progress: bool = False,
    **solve_kwargs,
) -> KappaFitResult:
    """Fit the finite-exhaust-velocity corrections with `escape_jax.fit_model`.

    **Arguments:**

    - `eps_range`: where to fit in eps (default [1e-5, 0.1], log-uniform).
    - `kappa_range`: where to fit in `kappa = v0/c` (default [0, 2], uniform).
    - `degree`, `kappa_degree`: degrees in `x = eps^(1/4)` and in kappa of the smooth
      series (and of the phase).
    - `ripple_degree`, `ripple_kappa_degree`: of the ripple amplitudes (terms `x^2 ..
      x^ripple_degree`).
    - `samples`, `holdout`: training and held-out pairs (seeds `seed`, `seed + 1`).
    - `optimizer`: an optax `GradientTransformation` (default `optax.lbfgs()`).
    - `steps`: optimiser steps after the least-squares start.
    - `overshoot`: the pairs are drawn with eps up to `overshoot` times the top of
      `eps_range` (default 1.5), so that the top is not the edge of the fitted series,
      where a polynomial extrapolates; the coefficients are for `eps_range`, and the
      errors reported are those of the pairs inside it.
    - `progress`: a progress bar over the optimiser steps.
    - `solve_kwargs`: passed to `escape_jax.solve` (not `exhaust_velocity`: kappa sets it).

    **Returns:** a `KappaFitResult`.
    """
    check_integers(
        ("degree", degree, 0),
        ("kappa_degree", kappa_degree, 0),
        ("ripple_degree", ripple_degree, 2),
        ("ripple_kappa_degree", ripple_kappa_degree, 0),
        ("holdout", holdout, 1),
        ("steps", steps, 0),
    )
    unknowns = (degree + 1) * (kappa_degree + 1) + 2 * (ripple_degree - 1) * (
        ripple_kappa_degree + 1
    )
    check_samples(samples, unknowns, "the coefficients per quantity at these degrees")
    eps_range = checked_range("eps_range", eps_range, 0.0, strict=True)
    kappa_range = checked_range("kappa_range", kappa_range, 0.0, strict=False)
    if kappa_range[0] == kappa_range[1]:
        raise ValueError(f"kappa_range must have lo < hi, got kappa_range={kappa_range!r}")
    if not (isinstance(overshoot, (int, float)) and 1.0 <= overshoot < math.inf):
        raise ValueError(f"overshoot must be a number >= 1, got overshoot={overshoot!r}")
    sampled = (eps_range[0], eps_range[1] * overshoot)
    t0 = time.perf_counter()
    # The solves first, timed (fit_model draws the same pairs and finds them cached).
    for n, s in ((samples, seed), (holdout, seed + 1)):
        exact(*sample_pairs(n, sampled, kappa_range, s), **solve_kwargs)
    solve_seconds = time.perf_counter() - t0
    family = kappa_family(
        degree, kappa_degree, ripple_degree, ripple_kappa_degree, eps_range, kappa_range
    )
    third = fit_stages(
        family, sampled, kappa_range=kappa_range, samples=samples, holdout=holdout, seed=seed,
        steps=steps, optimizer=optimizer, progress=progress, **solve_kwargs,
    ).final  # fmt: skip
    best = third.params
    logger.info("fit_kappa_corrections: loss %.3e", third.history.min())

    table = third.table
    inside = table["eps"] <= eps_range[1]
    hold, train = table["holdout"] & inside, ~table["holdout"] & inside
    targets = exact(table["eps"], table["kappa"], **solve_kwargs)
    model = best.dimensionless(jnp.asarray(table["eps"]), jnp.asarray(table["kappa"]))
    train_error = worst_relative_errors(model, targets, QUANTITIES, train)
    holdout_error = worst_relative_errors(model, targets, QUANTITIES, hold)
    return KappaFitResult(
        corrections=best,
        history=third.history,
        train_error=train_error,
        holdout_error=holdout_error,
        fit=third,
        seconds=time.perf_counter() - t0,
        solve_seconds=solve_seconds,
    )


def kappa_worst_errors(corrections: KappaCorrections, eps, kappa, targets) -> dict[str, float]:
    """Worst `|(exact - corrected)/exact|` per quantity at the pairs `(eps, kappa)`."""
    model = corrections.dimensionless(jnp.asarray(eps), jnp.asarray(kappa))
    return worst_relative_errors(model, targets, QUANTITIES)
