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
Each of the three stages is a call of `escape_jax.fit_model` (whose cache solves each
eps once).

For a finite exhaust velocity, `corrected` uses the forms over `(eps, kappa = v0/c)`
of `escape_jax._workflows.fit_kappa` (`KappaCorrections`, fitted the same way over two inputs).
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
from typing import TYPE_CHECKING

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax
from jaxtyping import Array, ArrayLike, Float

from .._core import x64 as _x64  # noqa: F401 (switches JAX to 64-bit floats; see _x64)
from .._core.bodies import MU_EARTH
from .._core.defaults import (
    DEFAULT_FIT_DEGREE,
    DEFAULT_FIT_HOLDOUT,
    DEFAULT_FIT_RANGE,
    DEFAULT_FIT_RIPPLE_DEGREE,
    DEFAULT_FIT_SAMPLES,
    DEFAULT_FIT_SEED,
    DEFAULT_FIT_STEPS,
)
from .._core.inputs import as_inputs, eps_of
from .._core.result import closed_form_result, EscapeResult, QUANTITIES, Status
from .._io.files import atomic_write, check_output
from .._io.progress import logger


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


if TYPE_CHECKING:
    from .fit_kappa import KappaCorrections


CORRECTIONS_ENV = "ESCAPE_JAX_CORRECTIONS"
"""The environment variable naming a corrections file to use instead of the shipped one."""


def _user_path(env: str, filename: str) -> Path:
    named = os.environ.get(env, "")
    if named:
        return Path(named).expanduser()
    import platformdirs

    return Path(platformdirs.user_data_dir("escape_jax")) / filename


def user_corrections_path(kappa: bool = False) -> Path:
    """Where `escape-jax fit --write-default` writes the coefficients, and where
    `default_corrections` looks first: the file named by $ESCAPE_JAX_CORRECTIONS if set,
    else `corrections.json` in the user data folder (`platformdirs.user_data_dir`).

    With `kappa=True`, those of the finite-exhaust-velocity forms (`escape-jax fit
    --kappa --write-default`, `default_kappa_corrections`): $ESCAPE_JAX_KAPPA_CORRECTIONS,
    else `corrections_kappa.json` in the same folder.
    """
    if kappa:
        from .fit_kappa import KAPPA_CORRECTIONS_FILE, KAPPA_ENV

        return _user_path(KAPPA_ENV, KAPPA_CORRECTIONS_FILE)
    return _user_path(CORRECTIONS_ENV, "corrections.json")


def save_user_corrections(payload: dict, kappa: bool = False) -> Path:
    """Write `payload` (the JSON of `escape-jax fit`, with its "coefficients") to
    `user_corrections_path(kappa)`, making its folder if needed; returns the path.

    The file is replaced atomically: a process reading it meanwhile sees the old or the
    new coefficients, never part of a file.
    """
    if kappa:
        from .fit_kappa import KappaCorrections

        KappaCorrections.from_json(payload["coefficients"])  # refuse what could not be read
    else:
        Corrections.from_json(payload["coefficients"])  # refuse what could not be read back
    path = user_corrections_path(kappa)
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
    return _default_file(
        CORRECTIONS_ENV, "corrections.json", _shipped_corrections, _parse_corrections
    )


def _default_file(env: str, filename: str, shipped, parse):
    """The coefficients of the file named by `$env`, else of the user data file
    `filename`, else `shipped()`; a file is parsed by `parse(text, where)` once while it
    is unchanged."""
    path = _user_path(env, filename)
    if os.environ.get(env, ""):
        if not path.is_file():
            option = " --kappa" if env != CORRECTIONS_ENV else ""
            raise FileNotFoundError(
                errno.ENOENT,
                f"{env} names no file (write one with `escape-jax fit{option} "
                f"--write-default`, or unset {env})",
                str(path),
            )
    elif not path.is_file():
        return shipped()
    stat = path.stat()
    return _read_file(parse, str(path.resolve()), stat.st_mtime_ns, stat.st_size)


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
def _read_file(parse, path: str, mtime_ns: int, size: int):
    return parse(Path(path).read_text(), path)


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
    kappa_corrections: "KappaCorrections | None" = None,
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

    **Returns:** an `EscapeResult`. Elements outside the fitted range (default eps in
    [1e-6, 0.1] at constant acceleration) are NaN with `Status.outside_validity`;
    `flight_path_angle` is NaN (not modelled). So are elements away from a circular
    start to zero energy (`v_inf > 0`, `eccentricity > 0`): the forms are not
    applicable there. A non-positive or NaN `exhaust_velocity` is invalid input (a
    `ValueError` for scalar input).
    """
    from .._core.inputs import as_float_array, as_si, seed_case

    c = default_corrections() if corrections is None else corrections
    a, r0, mu, code = as_inputs(a, r0, mu, throw=None)
    a, r0, mu, code, seed = seed_case(
        a, r0, mu, code, exhaust_velocity, v_inf, eccentricity, true_anomaly
    )
    eps = eps_of(a, r0, mu)
    lo, hi = c.eps_range
    fallback = math.sqrt(lo * hi)
    valid = (eps >= lo * (1 - 1e-12)) & (eps <= hi * (1 + 1e-12)) & seed
    ev = jnp.broadcast_to(
        as_float_array("exhaust_velocity", as_si("exhaust_velocity", exhaust_velocity))[0],
        eps.shape,
    )
    concrete = not isinstance(ev, jax.core.Tracer)
    if concrete and bool(np.all(np.asarray(ev) == np.inf)):  # constant acceleration
        return closed_form_result(a, r0, mu, code, valid, c.dimensionless, fallback)

    from .fit_kappa import default_kappa_corrections, kappa_of

    bad = ~(ev > 0)
    if concrete and eps.shape == () and bool(bad):
        raise ValueError(
            "exhaust_velocity must be positive (inf for constant acceleration), got "
            f"exhaust_velocity={float(ev)!r}"
        )
    code = jnp.where((code == Status.ok) & bad, Status.invalid_input, code)
    constant = closed_form_result(a, r0, mu, code, valid, c.dimensionless, fallback)
    k = default_kappa_corrections() if kappa_corrections is None else kappa_corrections
    names = ("v_inf", "eccentricity")
    v, e = (as_float_array(n, as_si(n, x))[0] for n, x in zip(names, (v_inf, eccentricity)))
    finite = (ev > 0) & (ev < jnp.inf)
    kappa = kappa_of(r0, mu, jnp.where(finite, ev, 1.0))
    (elo, ehi), (klo, khi) = k.eps_range, k.kappa_range
    valid_k = (
        finite
        & (v == 0.0)
        & (e == 0.0)
        & (eps >= elo * (1 - 1e-12))
        & (eps <= ehi * (1 + 1e-12))
        & (kappa >= klo * (1 - 1e-12))
        & (kappa <= khi * (1 + 1e-12))
    )
    with_mass = closed_form_result(
        a, r0, mu, code, valid_k, k.dimensionless, math.sqrt(elo * ehi), kappa=kappa,
        fallback_kappa=0.5 * (klo + khi),
    )  # fmt: skip
    pick = finite | bad
    return jax.tree_util.tree_map(lambda m, n: jnp.where(pick, m, n), with_mass, constant)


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


def worst_errors(corrections: Corrections, eps, targets) -> dict[str, float]:
    """Worst `|(numeric - corrected) / numeric|` per quantity over `eps`."""
    model = corrections.dimensionless(jnp.asarray(eps))
    return {
        q: float(np.max(np.abs((targets[q] - np.asarray(model[q])) / targets[q])))
        for q in QUANTITIES
    }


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
    from .fit_model import exact, fit_model

    t0 = time.perf_counter()
    eps_range = (float(lo), float(hi))
    common = dict(samples=samples, holdout=holdout, seed=seed, **solve_kwargs)

    # 1. The phase: the smooth revolution count `S` alone (no ripple), linear in its
    # coefficients: fit_model's least-squares start, no optimiser steps.
    def smooth_revolutions(eps, s):
        return 1.0 / (8 * jnp.pi * eps) + jnp.polyval(s[::-1], eps**0.25)

    first = fit_model(
        smooth_revolutions, jnp.zeros(degree + 1), "revolutions", eps_range, steps=0,
        linear=True, **common,
    )  # fmt: skip
    phase = first.params

    # 2. With the phase fixed, every quantity is linear in its coefficients.
    zeros = {
        q: (jnp.zeros(degree + 1), jnp.zeros(ripple_degree - 1), jnp.zeros(ripple_degree - 1))
        for q in FITTED
    }

    def fixed_phase(eps, coeffs):
        return Corrections(coeffs, phase, eps_range=eps_range).dimensionless(eps)

    second = fit_model(fixed_phase, zeros, FITTED, eps_range, steps=0, linear=True, **common)
    start = Corrections(second.params, phase, eps_range=eps_range)

    # 3. The optimiser on every coefficient together, the phase included.
    third = fit_model(
        lambda eps, c: c.dimensionless(eps), start, FITTED, eps_range, steps=steps,
        linear=False, optimizer=optimizer, progress=progress, **common,
    )  # fmt: skip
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
