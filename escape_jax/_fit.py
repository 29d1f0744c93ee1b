"""Correction terms fitted with optax: compact closed forms that beat Battin's.

With `x = eps^(1/4)` the exact solution behaves like Battin's forms with other constants
(`1 - delta_v/v0 ~ c1 x`, `radius sqrt(eps)/r0 -> c2`, `revolutions - 1/(8 pi eps) -> c3`)
plus a ripple whose phase follows the revolution count (docs/physics.md, The ripple). The model
family keeps both:

$$N = \\frac{1}{8\\pi\\varepsilon} + S(x) + \\cos\\theta\\, S_c(x) + \\sin\\theta\\, S_s(x),
\\qquad \\theta = 2\\pi\\Big(\\frac{1}{8\\pi\\varepsilon} + \\Phi(x)\\Big),$$

$$\\frac{\\Delta v}{v_0} = 1 - x\\,[P(x) + \\cos\\theta\\, P_c(x) + \\sin\\theta\\, P_s(x)],\\qquad
\\frac{r}{r_0} = x^{-2}\\,[Q(x) + \\cos\\theta\\, Q_c(x) + \\sin\\theta\\, Q_s(x)],$$

with polynomials `P, Q, S` and the smooth revolution count's series `Phi` (which sets the
phase) of degree `degree`, and ripple amplitudes `P_c, P_s, ...` with
terms `x^2 .. x^ripple_degree` (they vanish as eps -> 0, where the ripple does). Time
follows exactly from `delta_v = a t`, and the path is exact already. The fit starts from
weighted linear least squares (the model is linear in every coefficient once the phase
is fixed by a first fit of `S`), then an optax optimiser refines all coefficients
together, the phase included, on the mean squared relative error of batched solves.
"""

import errno
import functools
import json
import math
import os
import time
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax
from jaxtyping import Array, ArrayLike, Float

from . import _x64  # noqa: F401 (switches JAX to 64-bit floats; see _x64)
from ._bodies import MU_EARTH
from ._defaults import (
    DEFAULT_FIT_DEGREE,
    DEFAULT_FIT_HOLDOUT,
    DEFAULT_FIT_RANGE,
    DEFAULT_FIT_RIPPLE_DEGREE,
    DEFAULT_FIT_SAMPLES,
    DEFAULT_FIT_SEED,
    DEFAULT_FIT_STEPS,
)
from ._inputs import as_inputs, eps_of
from ._io import atomic_write, check_output
from ._progress import logger, progress_bar
from ._result import closed_form_result, EscapeResult, QUANTITIES
from ._solve import solve


FITTED = ("radius", "delta_v", "revolutions")
DEFAULT_RANGE = DEFAULT_FIT_RANGE


class Corrections(eqx.Module):
    """Coefficients of the corrected closed forms, per quantity: `(smooth, cos, sin)`
    coefficient vectors in powers of `x = eps^(1/4)` (the ripple ones start at `x^2`)."""

    coefficients: dict[str, tuple[Array, Array, Array]]
    phase: Float[Array, " k"]
    eps_range: tuple[float, float] = eqx.field(static=True, default=DEFAULT_RANGE)

    def dimensionless(self, eps) -> dict[str, Array]:
        """Corrected values in units of r0, v0 and sqrt(r0^3/mu)."""
        eps = jnp.asarray(eps)
        x = eps**0.25

        def series(c, start=0):
            return x**start * jnp.polyval(c[::-1], x)

        n_smooth = 1.0 / (8 * jnp.pi * eps) + series(self.phase)
        theta = 2 * jnp.pi * n_smooth
        cos, sin = jnp.cos(theta), jnp.sin(theta)

        def full(q):
            smooth, c, s = self.coefficients[q]
            return series(smooth) + cos * series(c, 2) + sin * series(s, 2)

        dv = 1.0 - x * full("delta_v")
        return {
            "path": 0.5 / eps,
            "radius": full("radius") / x**2,
            "time": dv / eps,
            "delta_v": dv,
            "revolutions": 1.0 / (8 * jnp.pi * eps) + full("revolutions"),
        }

    def to_json(self) -> dict:
        return {
            "eps_range": list(self.eps_range),
            "phase": np.asarray(self.phase).tolist(),
            **{q: [np.asarray(c).tolist() for c in self.coefficients[q]] for q in FITTED},
        }

    @classmethod
    def from_json(cls, data: dict) -> "Corrections":
        coeffs = {q: tuple(jnp.asarray(c, dtype=jnp.float64) for c in data[q]) for q in FITTED}
        phase = jnp.asarray(data["phase"], dtype=jnp.float64)
        return cls(coeffs, phase, eps_range=tuple(data["eps_range"]))


CORRECTIONS_ENV = "ESCAPE_JAX_CORRECTIONS"
"""The environment variable naming a corrections file to use instead of the shipped one."""


def user_corrections_path() -> Path:
    """Where `escape-jax fit --write-default` writes the coefficients, and where
    `default_corrections` looks first: the file named by $ESCAPE_JAX_CORRECTIONS if set,
    else `corrections.json` in the user data folder (`platformdirs.user_data_dir`)."""
    named = os.environ.get(CORRECTIONS_ENV, "")
    if named:
        return Path(named).expanduser()
    import platformdirs

    return Path(platformdirs.user_data_dir("escape_jax")) / "corrections.json"


def save_user_corrections(payload: dict) -> Path:
    """Write `payload` (the JSON of `escape-jax fit`, with its "coefficients") to
    `user_corrections_path()`, making its folder if needed; returns the path.

    The file is replaced atomically: a process reading it meanwhile sees the old or the
    new coefficients, never part of a file.
    """
    Corrections.from_json(payload["coefficients"])  # refuse what could not be read back
    path = user_corrections_path()
    check_output(path, "corrections")
    atomic_write(path, lambda tmp: tmp.write_text(json.dumps(payload, indent=1) + "\n"))
    return path


def default_corrections() -> Corrections:
    """The coefficients `corrected` uses by default: those of the file named by
    $ESCAPE_JAX_CORRECTIONS if set, else of the user data file if there is one (both
    written by `escape-jax fit --write-default`), else the shipped ones
    (escape_jax/corrections.json, read-only).

    A file is read once per process while it is unchanged (`corrected` calls this on
    every call); a rewritten file is read again.
    """
    path = user_corrections_path()
    if os.environ.get(CORRECTIONS_ENV, ""):
        if not path.is_file():
            raise FileNotFoundError(
                errno.ENOENT,
                f"{CORRECTIONS_ENV} names no file (write one with `escape-jax fit "
                f"--write-default`, or unset {CORRECTIONS_ENV})",
                str(path),
            )
    elif not path.is_file():
        return _shipped_corrections()
    stat = path.stat()
    return _read_corrections(str(path.resolve()), stat.st_mtime_ns, stat.st_size)


@functools.cache
def _parse_corrections(text: str, where: str) -> Corrections:
    try:
        return Corrections.from_json(json.loads(text)["coefficients"])
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        raise ValueError(
            f"{where} is not an escape_jax corrections file (as `escape-jax fit --out` "
            f"writes): {type(exc).__name__}: {exc}"
        ) from None


def _shipped_corrections() -> Corrections:
    text = resources.files("escape_jax").joinpath("corrections.json").read_text()
    return _parse_corrections(text, "the shipped corrections.json")


@functools.lru_cache(maxsize=8)
def _read_corrections(path: str, mtime_ns: int, size: int) -> Corrections:
    return _parse_corrections(Path(path).read_text(), path)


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
) -> EscapeResult:
    """The corrected closed forms as an `EscapeResult` in SI units.

    Elements with eps outside the fitted range (default [1e-6, 0.1]) are NaN with
    `Status.outside_validity`; `flight_path_angle` is NaN (not modelled). So are
    elements away from the seed's case (finite `exhaust_velocity`, `v_inf > 0`,
    `eccentricity > 0`): the forms are not applicable there.
    """
    from ._general import seed_case

    c = default_corrections() if corrections is None else corrections
    a, r0, mu, code = as_inputs(a, r0, mu, throw=None)
    a, r0, mu, code, seed = seed_case(
        a, r0, mu, code, exhaust_velocity, v_inf, eccentricity, true_anomaly
    )
    eps = eps_of(a, r0, mu)
    lo, hi = c.eps_range
    valid = (eps >= lo * (1 - 1e-12)) & (eps <= hi * (1 + 1e-12)) & seed
    return closed_form_result(a, r0, mu, code, valid, c.dimensionless, math.sqrt(lo * hi))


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


def sample_eps(n: int, eps_range, seed: int) -> np.ndarray:
    """`n` log-uniform eps in `eps_range`, sorted."""
    lo, hi = np.log(eps_range[0]), np.log(eps_range[1])
    return np.sort(np.exp(np.random.default_rng(seed).uniform(lo, hi, n)))


def _targets(eps, **solve_kwargs) -> dict[str, np.ndarray]:
    r = solve(eps, 1.0, 1.0, throw=True, **solve_kwargs)
    return {q: np.asarray(getattr(r, q)) for q in (*QUANTITIES, "flight_path_angle")}


def worst_errors(corrections: Corrections, eps, targets) -> dict[str, float]:
    """Worst `|(numeric - corrected) / numeric|` per quantity over `eps`."""
    model = corrections.dimensionless(jnp.asarray(eps))
    return {
        q: float(np.max(np.abs((targets[q] - np.asarray(model[q])) / targets[q])))
        for q in QUANTITIES
    }


def _design(q, eps, theta, degree, ripple_degree):
    """Columns and offset of the model for quantity `q`, linear in its coefficients."""
    x = eps**0.25
    smooth = np.stack([x**k for k in range(degree + 1)], 1)
    ripple = np.stack([x**k for k in range(2, ripple_degree + 1)], 1)
    cols = [smooth]
    if theta is not None:
        cols += [ripple * np.cos(theta)[:, None], ripple * np.sin(theta)[:, None]]
    a = np.concatenate(cols, 1)
    if q == "radius":
        return a / x[:, None] ** 2, np.zeros_like(x)
    if q == "delta_v":
        return -a * x[:, None], np.ones_like(x)
    return a, 1.0 / (8 * np.pi * eps)


def _least_squares(q, eps, y, theta, degree, ripple_degree):
    a, b0 = _design(q, eps, theta, degree, ripple_degree)
    w = 1.0 / y
    coef, *_ = np.linalg.lstsq(a * w[:, None], (y - b0) * w, rcond=None)
    n = degree + 1
    if theta is None:
        return coef, np.zeros(ripple_degree - 1), np.zeros(ripple_degree - 1)
    m = ripple_degree - 1
    return coef[:n], coef[n : n + m], coef[n + m :]


def linear_start(eps, targets, degree, ripple_degree, eps_range) -> Corrections:
    """Weighted least squares: `S` first (no ripple), its phase, then every quantity."""
    s0, _, _ = _least_squares("revolutions", eps, targets["revolutions"], None, degree, 2)
    x = eps**0.25
    theta = 2 * np.pi * (1 / (8 * np.pi * eps) + np.polyval(s0[::-1], x))
    coeffs = {
        q: tuple(
            jnp.asarray(c) for c in _least_squares(q, eps, targets[q], theta, degree, ripple_degree)
        )
        for q in FITTED
    }
    return Corrections(coeffs, jnp.asarray(s0), eps_range=tuple(map(float, eps_range)))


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


def optimiser_step(loss, params, optimizer: optax.GradientTransformation | None):
    """An optax optimiser (default L-BFGS) on `loss`: its initial state at `params`, and
    one jitted step `(params, state) -> (params, state, loss before the step)`."""
    opt = optax.with_extra_args_support(optimizer if optimizer is not None else optax.lbfgs())

    @eqx.filter_jit
    def step(p, state):
        value, grad = jax.value_and_grad(loss)(p)
        updates, state = opt.update(grad, state, p, value=value, grad=grad, value_fn=loss)
        return optax.apply_updates(p, updates), state, value

    return opt.init(params), step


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

    def integer(x):
        return isinstance(x, (int, np.integer)) and not isinstance(x, bool)

    for name, value, least in (
        ("degree", degree, 0),
        ("ripple_degree", ripple_degree, 2),  # amplitudes have terms x^2 .. x^ripple_degree
        ("holdout", holdout, 1),
        ("steps", steps, 0),
    ):
        if not (integer(value) and value >= least):
            raise ValueError(f"{name} must be an integer >= {least}, got {name}={value!r}")
    unknowns = degree + 1 + 2 * (ripple_degree - 1)  # per quantity, in the linear start
    if not (integer(samples) and samples >= unknowns):
        raise ValueError(
            f"samples must be an integer of at least {unknowns} (the coefficients per "
            f"quantity at degree={degree}, ripple_degree={ripple_degree}), got "
            f"samples={samples!r}"
        )
    lo, hi = eps_range
    if not 0 < lo < hi:
        raise ValueError(
            f"eps_range must be (lo, hi) with 0 < lo < hi, got eps_range={eps_range!r}"
        )
    t0 = time.perf_counter()
    train = sample_eps(samples, eps_range, seed)
    test = sample_eps(holdout, eps_range, seed + 1)
    y_train, y_test = _targets(train, **solve_kwargs), _targets(test, **solve_kwargs)
    params = linear_start(train, y_train, degree, ripple_degree, eps_range)
    e_train = jnp.asarray(train)
    y = {q: jnp.asarray(y_train[q]) for q in FITTED}

    def loss(p: Corrections) -> Array:
        model = p.dimensionless(e_train)
        return sum(jnp.mean(((y[q] - model[q]) / y[q]) ** 2) for q in FITTED)

    state, step = optimiser_step(loss, params, optimizer)

    history = []
    with progress_bar(progress, total=steps, desc="fit", unit=" step") as bar:
        for _ in range(steps):
            params, state, value = step(params, state)
            history.append(float(value))
            bar.set_postfix_str(f"loss {history[-1]:.3e}")
            bar.update(1)
    logger.info("fit: loss %s after %d optimiser steps", history[-1] if history else None, steps)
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
