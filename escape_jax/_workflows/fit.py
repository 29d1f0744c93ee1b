"""The corrected closed forms at constant acceleration: `corrected`, and their fit.

`corrected(a, r0, mu)` evaluates the forms of `escape_jax._workflows.forms` (the
`Corrections` for constant acceleration; for a finite exhaust velocity the
`KappaCorrections` over `(eps, kappa = v0/c)`) with the coefficients of the store
(`escape_jax._workflows.corrections`: the user's file, else the shipped one).

`fit_corrections` fits the constant-acceleration coefficients, with polynomials of
degree `degree` and ripple amplitudes with terms `x^2 .. x^ripple_degree` in
`x = eps^(1/4)`: the three stages of `escape_jax._workflows.fitting` (shared with
`fit_kappa_corrections`), each a call of `escape_jax.fit_model` (whose cache solves each
eps once). The phase comes from a first least-squares fit of the smooth revolution count
`S`; with the phase fixed the model is linear in every other coefficient (weighted
linear least squares), then an optax optimiser refines all coefficients together, the
phase included, on the mean squared relative error of batched solves. Then the
asymptotic constants of the exact solution (`asymptotic_constants`), with error bars.
"""

import math
import time
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np
import optax
from jaxtyping import ArrayLike

from .._core import x64 as _x64  # noqa: F401 (switches JAX to 64-bit floats; see _x64)
from .._core.bodies import MU_EARTH
from .._core.defaults import (
    DEFAULT_FIT_DEGREE,
    DEFAULT_FIT_HOLDOUT,
    DEFAULT_FIT_RIPPLE_DEGREE,
    DEFAULT_FIT_SAMPLES,
    DEFAULT_FIT_SEED,
    DEFAULT_FIT_STEPS,
)
from .._core.inputs import as_float_array, as_inputs, as_si, eps_of, seed_case
from .._core.result import (
    closed_form_result,
    EscapeResult,
    QUANTITIES,
    Status,
    with_nan_derivatives,
)
from .._core.steering import AbstractSteering, is_tangential
from .._core.throttle import AbstractThrottle, is_continuous
from .._io.progress import logger
from .corrections import default_corrections, default_kappa_corrections
from .fit_model import exact
from .fitting import (
    check_integers,
    check_samples,
    fit_stages,
    FormFamily,
    worst_relative_errors,
)
from .forms import (
    Corrections,
    DEFAULT_RANGE,
    FITTED,
    kappa_of,
    KappaCorrections,
)


def corrected(
    a: ArrayLike,
    r0: ArrayLike,
    mu: ArrayLike = MU_EARTH,
    corrections: Corrections | None = None,
    *,
    exhaust_velocity: ArrayLike = math.inf,
    v_inf: ArrayLike = 0.0,
    eccentricity: ArrayLike = 0.0,
    true_anomaly: ArrayLike = 0.0,
    kappa_corrections: KappaCorrections | None = None,
    steering: AbstractSteering | None = None,
    throttle: AbstractThrottle | None = None,
) -> EscapeResult:
    """The corrected closed forms as an `EscapeResult` in SI units.

    **Arguments:**

    - `a`, `r0`, `mu`: as for `escape_jax.solve`.
    - `corrections`: the constant-acceleration coefficients (default
      `default_corrections()`).
    - `exhaust_velocity`: the exhaust velocity `c`, m/s (default inf: constant
      acceleration, the forms of `corrections`). Finite, the finite-exhaust-velocity
      forms over `(eps, kappa = sqrt(mu/r0)/c)` (`kappa_corrections`, default
      `default_kappa_corrections()`: fitted for eps in [1e-5, 0.1] and kappa in [0, 2])
      give every quantity and the propellant fraction.
    - `v_inf`, `eccentricity`, `true_anomaly`: as for `solve`; the forms cover a
      circular start to zero energy only (`v_inf = 0`, `eccentricity = 0`).
    - `kappa_corrections`: a `KappaCorrections` to use instead of the default ones.
    - `steering`, `throttle`: as for `solve`; the forms describe thrust along the
      velocity, the engine always on, only.

    **Returns:** an `EscapeResult`. Elements outside the fitted range (default eps in
    [1e-6, 0.1] at constant acceleration) are NaN with `Status.outside_validity`;
    `flight_path_angle` is NaN (not modelled). So are elements away from a circular
    start to zero energy (`v_inf > 0`, `eccentricity > 0`): the forms are not
    applicable there. A non-positive or NaN `exhaust_velocity` is invalid input (a
    `ValueError` for scalar input).
    """
    c = default_corrections() if corrections is None else corrections
    a, r0, mu, code = as_inputs(a, r0, mu, throw=None)
    a, r0, mu, code, seed, others = seed_case(
        a, r0, mu, code, exhaust_velocity, v_inf, eccentricity, true_anomaly
    )
    eps = eps_of(a, r0, mu)
    lo, hi = c.eps_range
    fallback = math.sqrt(lo * hi)
    along = is_tangential(steering) and is_continuous(throttle)
    seed = seed & along
    valid = (eps >= lo * (1 - 1e-12)) & (eps <= hi * (1 + 1e-12)) & seed
    ev = jnp.broadcast_to(
        as_float_array("exhaust_velocity", as_si("exhaust_velocity", exhaust_velocity))[0],
        eps.shape,
    )
    concrete = not isinstance(ev, jax.core.Tracer)
    if concrete and bool(np.all(np.asarray(ev) == np.inf)):  # constant acceleration
        return closed_form_result(a, r0, mu, code, valid, c.dimensionless, fallback, others=others)

    bad = ~(ev > 0)
    if concrete and eps.shape == () and bool(bad):
        raise ValueError(
            "exhaust_velocity must be positive (inf for constant acceleration), got "
            f"exhaust_velocity={float(ev)!r}"
        )
    code = jnp.where((code == Status.ok) & bad, Status.invalid_input, code)
    constant = closed_form_result(a, r0, mu, code, valid, c.dimensionless, fallback, mark=False)
    k = default_kappa_corrections() if kappa_corrections is None else kappa_corrections
    names = ("v_inf", "eccentricity")
    v, e = (as_float_array(n, as_si(n, x))[0] for n, x in zip(names, (v_inf, eccentricity)))
    finite = (ev > 0) & (ev < jnp.inf)
    kappa = kappa_of(r0, mu, jnp.where(finite, ev, 1.0))
    (elo, ehi), (klo, khi) = k.eps_range, k.kappa_range
    valid_k = (
        finite
        & along
        & (v == 0.0)
        & (e == 0.0)
        & (eps >= elo * (1 - 1e-12))
        & (eps <= ehi * (1 + 1e-12))
        & (kappa >= klo * (1 - 1e-12))
        & (kappa <= khi * (1 + 1e-12))
    )
    with_mass = closed_form_result(
        a, r0, mu, code, valid_k, k.dimensionless, math.sqrt(elo * ehi), kappa=kappa,
        fallback_kappa=0.5 * (klo + khi), mark=False,
    )  # fmt: skip
    pick = finite | bad
    result = jax.tree_util.tree_map(lambda m, n: jnp.where(pick, m, n), with_mass, constant)
    # The NaN derivatives after the pick: on either branch before it, reverse mode would
    # carry the NaN of the one not picked (a zero cotangent times NaN).
    return with_nan_derivatives(result, bad, (a, r0, mu, kappa, *others))


@dataclass
class FitResult:
    """What `fit_corrections` returns."""

    corrections: Corrections
    history: np.ndarray  # training loss per optimiser step
    train_eps: np.ndarray
    holdout_eps: np.ndarray
    train_error: dict[str, float]  # worst |relative error| per quantity
    holdout_error: dict[str, float]
    asymptotics: dict[str, tuple[float, float]]  # name -> (value, error bar)
    seconds: float


def worst_errors(corrections: Corrections, eps, targets) -> dict[str, float]:
    """Worst `|(numeric - corrected) / numeric|` per quantity over `eps`."""
    return worst_relative_errors(corrections.dimensionless(jnp.asarray(eps)), targets, QUANTITIES)


def asymptotic_constants(eps, targets, degrees=(4, 5, 6, 7, 8)) -> dict[str, tuple[float, float]]:
    """The constants of the exact solution as eps -> 0, with error bars.

    `c1 = lim (1 - delta_v/v0)/eps^(1/4)`, `c2 = lim radius sqrt(eps)/r0`,
    `c3 = lim revolutions - 1/(8 pi eps)`, `c4 = lim flight_path_angle`: the constant
    terms of smooth least-squares series in `x = eps^(1/4)` fitted to the smallest-eps
    half of the sample; value = median over `degrees`, error bar = their spread.
    """
    keep = eps <= np.sqrt(eps.min() * eps.max())
    e = eps[keep]
    x = e**0.25
    out = {}
    series = {
        "c1 (1 - dv/v0)/eps^(1/4)": (1 - targets["delta_v"][keep]) / x,
        "c2 r sqrt(eps)/r0": targets["radius"][keep] * x**2,
        "c3 N - 1/(8 pi eps)": targets["revolutions"][keep] - 1 / (8 * np.pi * e),
        "c4 flight-path angle, rad": targets["flight_path_angle"][keep],
    }
    for name, y in series.items():
        consts = [np.polyfit(x, y, d)[-1] for d in degrees]
        out[name] = (float(np.median(consts)), float(np.ptp(consts) / 2))
    return out


def _smooth_revolutions(eps, s):
    """The smooth revolution count `1/(8 pi eps) + S(x)`: its phase is the ripple's."""
    return 1.0 / (8 * jnp.pi * eps) + jnp.polyval(s[::-1], eps**0.25)


def corrections_family(degree: int, ripple_degree: int, eps_range) -> FormFamily:
    """The constant-acceleration forms as a `FormFamily` for `fit_stages`."""
    return FormFamily(
        names=FITTED,
        phase_shape=(degree + 1,),
        shapes=((degree + 1,), (ripple_degree - 1,), (ripple_degree - 1,)),
        smooth_revolutions=_smooth_revolutions,
        build=lambda coeffs, phase: Corrections(coeffs, phase, eps_range=eps_range),
    )


def fit_corrections(
    eps_range: tuple[float, float] = DEFAULT_RANGE,
    *,
    degree: int = DEFAULT_FIT_DEGREE,
    ripple_degree: int = DEFAULT_FIT_RIPPLE_DEGREE,
    samples: int = DEFAULT_FIT_SAMPLES,
    holdout: int = DEFAULT_FIT_HOLDOUT,
    optimizer: optax.GradientTransformation | None = None,
    steps: int = DEFAULT_FIT_STEPS,
    seed: int = DEFAULT_FIT_SEED,
    progress: bool = False,
    **solve_kwargs,
) -> FitResult:
    """Fit the correction coefficients to batched solves over log-uniform eps.

    **Arguments:**

    - `eps_range`: where to fit (default [1e-6, 0.1]).
    - `degree`, `ripple_degree`: degrees of the smooth series and of the ripple
      amplitudes, in `x = eps^(1/4)`.
    - `samples`, `holdout`: sizes of the training and held-out samples (other seeds).
    - `optimizer`: an optax `GradientTransformation` (default `optax.lbfgs()`).
    - `steps`: optimiser steps after the linear start.
    - `progress`: show a progress bar over the optimiser steps (tqdm).
    - `solve_kwargs`: passed to `escape_jax.solve`.

    **Returns:** a `FitResult` with the coefficients, the loss history, the worst
    relative errors on the training and held-out eps, and the asymptotic constants.
    """
    check_integers(
        ("degree", degree, 0),
        ("ripple_degree", ripple_degree, 2),  # amplitudes have terms x^2 .. x^ripple_degree
        ("holdout", holdout, 1),
        ("steps", steps, 0),
    )
    unknowns = degree + 1 + 2 * (ripple_degree - 1)  # per quantity, in the linear start
    check_samples(
        samples,
        unknowns,
        f"the coefficients per quantity at degree={degree}, ripple_degree={ripple_degree}",
    )
    lo, hi = eps_range
    if not 0 < lo < hi:
        raise ValueError(
            f"eps_range must be (lo, hi) with 0 < lo < hi, got eps_range={eps_range!r}"
        )
    t0 = time.perf_counter()
    eps_range = (float(lo), float(hi))
    family = corrections_family(degree, ripple_degree, eps_range)
    third = fit_stages(
        family, eps_range, samples=samples, holdout=holdout, seed=seed, steps=steps,
        optimizer=optimizer, progress=progress, **solve_kwargs,
    ).final  # fmt: skip
    params = third.params
    # The loss before each optimiser step (fit_model's history has the start and the
    # loss after each step).
    history = third.history[:steps]
    logger.info(
        "fit: loss %s after %d optimiser steps", history[-1] if history.size else None, steps
    )
    hold = third.table["holdout"]
    train, test = third.table["eps"][~hold], third.table["eps"][hold]
    y_train = exact(train, **solve_kwargs)
    y_test = exact(test, **solve_kwargs)
    return FitResult(
        corrections=params,
        history=np.asarray(history),
        train_eps=train,
        holdout_eps=test,
        train_error=worst_errors(params, train, y_train),
        holdout_error=worst_errors(params, test, y_test),
        asymptotics=asymptotic_constants(train, y_train),
        seconds=time.perf_counter() - t0,
    )
