"""The three fitting stages both families of corrected forms share.

A family (`FormFamily`) is fitted by three calls of `escape_jax.fit_model` on the same
sample (its cache solves each input once):

1. **The phase.** The smooth revolution count alone (no ripple) is linear in its
   coefficients: `fit_model`'s weighted least-squares start, no optimiser steps.
2. **The linear start.** With the phase fixed, every quantity is linear in its
   coefficients: least squares again, every fitted quantity together.
3. **The optimiser.** An optax optimiser refines every coefficient together, the phase
   included, on the mean squared relative error.

What differs between the families is the inputs (eps alone, `model(eps, params)`, or
eps and kappa, `model(eps, kappa, params)` with `kappa_range`), the coefficient shapes,
the smooth revolution count and the class the coefficients make; the checks of the
fitting arguments and the worst relative errors are shared too.
"""

from collections.abc import Callable
from dataclasses import dataclass

import jax.numpy as jnp
import numpy as np
import optax

from .fit_model import fit_model, ModelFit


@dataclass(frozen=True)
class FormFamily:
    """What the three stages need to know about a family of corrected forms.

    - `names`: the quantities with fitted coefficients.
    - `phase_shape`: the shape of the phase series' coefficients.
    - `shapes`: the shapes of each quantity's `(smooth, cos, sin)` coefficients.
    - `smooth_revolutions(*inputs, phase)`: the smooth revolution count, linear in
      `phase` (`inputs` is `(eps,)` or `(eps, kappa)`).
    - `build(coefficients, phase)`: the forms (with `dimensionless(*inputs)`) of the
      coefficients `{quantity: (smooth, cos, sin)}` and the phase.
    """

    names: tuple[str, ...]
    phase_shape: tuple[int, ...]
    shapes: tuple[tuple[int, ...], tuple[int, ...], tuple[int, ...]]
    smooth_revolutions: Callable
    build: Callable


@dataclass
class StagedFit:
    """The three stages' `ModelFit`s; `final.params` are the fitted forms."""

    phase: ModelFit
    linear: ModelFit
    final: ModelFit


def fit_stages(
    family: FormFamily,
    eps_range: tuple[float, float],
    *,
    samples: int,
    holdout: int,
    seed: int,
    steps: int,
    optimizer: optax.GradientTransformation | None = None,
    progress: bool = False,
    kappa_range: tuple[float, float] | None = None,
    **solve_kwargs,
) -> StagedFit:
    """Fit `family` in the three stages of the module doc over `eps_range` (and
    `kappa_range` for a two-input family); the other arguments are `fit_model`'s."""
    common = dict(kappa_range=kappa_range, samples=samples, holdout=holdout, seed=seed)
    common.update(solve_kwargs)

    # 1. The phase: the smooth revolution count, linear in its coefficients.
    first = fit_model(
        family.smooth_revolutions, jnp.zeros(family.phase_shape), "revolutions", eps_range,
        steps=0, linear=True, **common,
    )  # fmt: skip
    phase = first.params

    # 2. With the phase fixed, every other coefficient enters linearly.
    zeros = {q: tuple(jnp.zeros(s) for s in family.shapes) for q in family.names}

    def fixed_phase(*args):
        *inputs, coefficients = args
        return family.build(coefficients, phase).dimensionless(*inputs)

    second = fit_model(fixed_phase, zeros, family.names, eps_range, steps=0, linear=True, **common)
    start = family.build(second.params, phase)

    # 3. Everything together, the phase included.
    def together(*args):
        *inputs, forms = args
        return forms.dimensionless(*inputs)

    third = fit_model(
        together, start, family.names, eps_range, steps=steps, linear=False,
        optimizer=optimizer, progress=progress, **common,
    )  # fmt: skip
    return StagedFit(first, second, third)


def is_integer(x) -> bool:
    """An integer (Python or NumPy), not a bool."""
    return isinstance(x, (int, np.integer)) and not isinstance(x, bool)


def check_integers(*checks: tuple[str, object, int]) -> None:
    """`ValueError` unless every `(name, value, least)` has an integer `value >= least`."""
    for name, value, least in checks:
        if not (is_integer(value) and value >= least):
            raise ValueError(f"{name} must be an integer >= {least}, got {name}={value!r}")


def check_samples(samples, unknowns: int, why: str) -> None:
    """`ValueError` unless `samples` is an integer of at least `unknowns` (`why`: what
    they are, for the message)."""
    if not (is_integer(samples) and samples >= unknowns):
        raise ValueError(
            f"samples must be an integer of at least {unknowns} ({why}), got samples={samples!r}"
        )


def worst_relative_errors(model: dict, targets: dict, names, where=None) -> dict[str, float]:
    """The largest `|(target - model) / target|` per quantity of `names`, over the
    elements `where` (a boolean mask; default all)."""
    out = {}
    for q in names:
        err = np.abs((targets[q] - np.asarray(model[q])) / targets[q])
        out[q] = float(np.max(err if where is None else err[where]))
    return out
