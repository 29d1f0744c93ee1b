"""Corrected closed forms for a finite exhaust velocity, fitted over `(eps, kappa)`.

The generalised problem with a circular start and zero target energy depends on two
numbers: `eps = a r0^2/mu` (the initial `T/m0` over local gravity) and `kappa = v0/c`
(`c` the exhaust velocity; `kappa = 0` is constant acceleration). The forms keep the
physics and fit what is left, in `x = eps^(1/4)` and `kappa`:

- **Low thrust.** A slow spiral stays near-circular, so the characteristic velocity
  `w = v0 - v` and `dtheta/dE = -2E/a` with `a = eps exp(kappa w)`: from `u = v/v0`,
  the revolutions are `N0 = I3(kappa)/(2 pi eps)` and the path `S0 = I1(kappa)/eps`,
  with `I_m(kappa) = int_0^1 (1 - s)^m exp(-kappa s) ds` (`1/4` and `1/2` at
  `kappa = 0`: `1/(8 pi eps)` and `1/(2 eps)`, Battin's leading terms), and
  `delta_v -> v0` whatever `kappa`.
- **The end of the spiral** sets the departures (`1 - delta_v/v0 ~ eps^(1/4)`,
  `r ~ eps^(-1/2)` at constant acceleration). There the acceleration has grown to
  about `eps exp(kappa)`: the deficit scales with `(eps exp(kappa))^(1/4)` and the
  radius with `(eps exp(kappa))^(-1/2)`.
- **The rocket equation** gives the rest exactly: `m/m0 = exp(-kappa delta_v) =
  1 - eps kappa t`, so `t = (1 - exp(-kappa delta_v))/(eps kappa)` (`delta_v/eps` at
  `kappa = 0`) and the propellant fraction is `1 - exp(-kappa delta_v)`.
- **The ripple** (docs/physics.md, The ripple) has the phase of the revolution count,
  `theta = 2 pi (N0 + Phi(x, kappa))`, and amplitudes that vanish as eps -> 0.

$$\\frac{\\Delta v}{v_0} = 1 - x e^{\\kappa/4} [P + \\cos\\theta\\,P_c + \\sin\\theta\\,P_s],
\\quad \\frac{r}{r_0} = \\frac{e^{-\\kappa/2}}{x^2} [Q + \\dots],
\\quad N = N_0 + S + \\dots, \\quad \\frac{s}{r_0} = S_0 [1 + U + \\dots],$$

with `P, Q, S, U, Phi` series `sum c_ij x^i kappa^j` (`i <= degree`, `j <=
kappa_degree`) and the ripple amplitudes `P_c, P_s, ...` with `x^2 .. x^ripple_degree`
and `kappa^0 .. kappa^ripple_kappa_degree`.

The fit is three calls of `escape_jax.fit_model` over `(eps, kappa)`: the smooth
revolution count (linear: least squares) gives the phase; with the phase fixed the
forms are linear in every other coefficient (least squares again); then an optax
optimiser refines all coefficients together, the phase included, on the mean squared
relative error. The exact solutions are solved once (`fit_model`'s cache).
"""

import functools
import math
import time
from dataclasses import dataclass
from importlib import resources

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import optax
from jaxtyping import Array, ArrayLike, Float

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
from .._io.progress import logger


KAPPA_FITTED = ("radius", "delta_v", "revolutions", "path")
"""The quantities with fitted coefficients; time and propellant follow from delta-v."""

KAPPA_OUTPUTS = ("path", "radius", "time", "delta_v", "revolutions", "propellant_fraction")
"""What `KappaCorrections.dimensionless` returns."""

# Beyond this kappa the series of `moment` would lose digits; the closed form is used.
_SERIES_KAPPA_MAX = 2.0
_SERIES_TERMS = 30


def moment(kappa, m: int) -> Array:
    """`I_m(kappa) = int_0^1 (1 - s)^m exp(-kappa s) ds` (`1/(m + 1)` at `kappa = 0`).

    The series `m! sum_n (-kappa)^n/(n + m + 1)!` up to `kappa = 2`, the closed form
    (integration by parts) above; differentiable everywhere.
    """
    kappa = jnp.asarray(kappa, jnp.float64)
    small = kappa <= _SERIES_KAPPA_MAX
    k = jnp.where(small, kappa, 0.0)
    # Horner from the last term: sum_n (-k)^n m!/(n + m + 1)!.
    series = jnp.zeros_like(k)
    for n in range(_SERIES_TERMS - 1, -1, -1):
        series = series * (-k) + math.factorial(m) / math.factorial(n + m + 1)
    big = jnp.where(small, 1.0, kappa)
    # I_m = 1/k - (m/k) I_{m-1}, I_0 = (1 - exp(-k))/k.
    closed = -jnp.expm1(-big) / big
    for j in range(1, m + 1):
        closed = 1.0 / big - j / big * closed
    return jnp.where(small, series, closed)


def _powers(v: Array, n: int) -> Array:
    """`v^0 .. v^(n-1)` along a new last axis, by products (no `0^0` in a derivative)."""
    out = [jnp.ones_like(v)]
    for _ in range(n - 1):
        out.append(out[-1] * v)
    return jnp.stack(out, -1)


def _series2(c: Array, x: Array, k: Array, start: int = 0) -> Array:
    """`x^start sum_ij c[i, j] x^i k^j`."""
    px = _powers(x, start + c.shape[0])[..., start:]
    return jnp.einsum("...i,ij,...j->...", px, c, _powers(k, c.shape[1]))


def _phi(z: Array) -> Array:
    """`(1 - exp(-z))/z`, 1 at `z = 0`, with finite derivatives there."""
    tiny = jnp.abs(z) < 1e-6
    safe = jnp.where(tiny, 1.0, z)
    return jnp.where(tiny, 1.0 - z / 2 + z * z / 6, -jnp.expm1(-safe) / safe)


def smooth_revolutions(eps, kappa, phase) -> Array:
    """The smooth revolution count `I3(kappa)/(2 pi eps) + Phi(x, kappa)`; its phase
    `2 pi N` is the ripple's."""
    eps, kappa = jnp.asarray(eps), jnp.asarray(kappa)
    return moment(kappa, 3) / (2 * jnp.pi * eps) + _series2(phase, eps**0.25, kappa)


class KappaCorrections(eqx.Module):
    """Coefficients of the corrected closed forms over `(eps, kappa = v0/c)`.

    Per quantity of `KAPPA_FITTED`, `(smooth, cos, sin)` coefficient matrices `c[i, j]`
    of `x^i kappa^j` with `x = eps^(1/4)` (the ripple ones start at `x^2`: row 0 is
    `x^2`); `phase`, the smooth revolution count's series. `eps_range` and
    `kappa_range` are where they were fitted (and where `corrected` uses them).
    """

    coefficients: dict[str, tuple[Array, Array, Array]]
    phase: Float[Array, "i j"]
    eps_range: tuple[float, float] = eqx.field(static=True, default=DEFAULT_KAPPA_FIT_EPS_RANGE)
    kappa_range: tuple[float, float] = eqx.field(static=True, default=DEFAULT_KAPPA_FIT_KAPPA_RANGE)

    def dimensionless(self, eps, kappa) -> dict[str, Array]:
        """Corrected values in units of r0, v0 and sqrt(r0^3/mu) (keys `KAPPA_OUTPUTS`)."""
        eps, kappa = jnp.broadcast_arrays(jnp.asarray(eps, jnp.float64), jnp.asarray(kappa))
        x = eps**0.25
        theta = 2 * jnp.pi * smooth_revolutions(eps, kappa, self.phase)
        cos, sin = jnp.cos(theta), jnp.sin(theta)

        def full(q):
            smooth, c, s = self.coefficients[q]
            ripple = cos * _series2(c, x, kappa, 2) + sin * _series2(s, x, kappa, 2)
            return _series2(smooth, x, kappa) + ripple

        dv = 1.0 - x * jnp.exp(kappa / 4) * full("delta_v")
        path0 = moment(kappa, 1) / eps
        return {
            "path": path0 * (1.0 + full("path")),
            "radius": jnp.exp(-kappa / 2) / x**2 * full("radius"),
            "time": dv / eps * _phi(kappa * dv),
            "delta_v": dv,
            "revolutions": moment(kappa, 3) / (2 * jnp.pi * eps) + full("revolutions"),
            "propellant_fraction": -jnp.expm1(-kappa * dv),
        }

    @property
    def degrees(self) -> dict[str, int]:
        """The degrees the coefficients were fitted with (from their shapes)."""
        smooth, ripple, _ = self.coefficients[KAPPA_FITTED[0]]
        return {
            "degree": smooth.shape[0] - 1,
            "kappa_degree": smooth.shape[1] - 1,
            "ripple_degree": ripple.shape[0] + 1,
            "ripple_kappa_degree": ripple.shape[1] - 1,
        }

    def to_json(self) -> dict:
        return {
            "eps_range": list(self.eps_range),
            "kappa_range": list(self.kappa_range),
            "phase": np.asarray(self.phase).tolist(),
            **{q: [np.asarray(c).tolist() for c in self.coefficients[q]] for q in KAPPA_FITTED},
        }

    @classmethod
    def from_json(cls, data: dict) -> "KappaCorrections":
        def matrix(c):
            m = np.asarray(c, dtype=np.float64)
            if m.ndim != 2 or m.size == 0:
                raise ValueError(f"a coefficient matrix must be 2-D and non-empty, got {c!r}")
            return jnp.asarray(m)

        coeffs = {q: tuple(matrix(c) for c in data[q]) for q in KAPPA_FITTED}
        for q, c in coeffs.items():
            if len(c) != 3 or c[1].shape != c[2].shape:
                raise ValueError(f"{q} must hold three matrices (smooth, cos, sin)")
        return cls(
            coeffs,
            matrix(data["phase"]),
            eps_range=tuple(map(float, data["eps_range"])),
            kappa_range=tuple(map(float, data["kappa_range"])),
        )


# --- the shipped and user coefficients ---------------------------------------------------

KAPPA_CORRECTIONS_FILE = "corrections_kappa.json"


@functools.cache
def _parse(text: str, where: str) -> KappaCorrections:
    import json

    try:
        return KappaCorrections.from_json(json.loads(text)["coefficients"])
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        raise ValueError(
            f"{where} is not an escape_jax finite-exhaust-velocity corrections file (as "
            f"`escape-jax fit --kappa --out` writes): {type(exc).__name__}: {exc}"
        ) from None


def shipped_kappa_corrections() -> KappaCorrections:
    """The shipped coefficients (escape_jax/corrections_kappa.json, `make fit-kappa`)."""
    text = resources.files("escape_jax").joinpath(KAPPA_CORRECTIONS_FILE).read_text()
    return _parse(text, f"the shipped {KAPPA_CORRECTIONS_FILE}")


def default_kappa_corrections() -> KappaCorrections:
    """The coefficients `corrected` uses for a finite `exhaust_velocity`: those of the
    file named by $ESCAPE_JAX_KAPPA_CORRECTIONS if set, else of the user data file
    `corrections_kappa.json` if there is one (both written by `escape-jax fit --kappa
    --write-default`), else the shipped ones (read-only). As `default_corrections`."""
    from .fit import _default_file

    return _default_file(KAPPA_ENV, KAPPA_CORRECTIONS_FILE, shipped_kappa_corrections, _parse)


KAPPA_ENV = "ESCAPE_JAX_KAPPA_CORRECTIONS"
"""The environment variable naming a finite-exhaust-velocity corrections file."""


# --- the fit -----------------------------------------------------------------------------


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
    fit: object
    seconds: float
    solve_seconds: float


def _integer(x) -> bool:
    return isinstance(x, (int, np.integer)) and not isinstance(x, bool)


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
    from .fit_model import _range, exact, fit_model, sample_pairs

    for name, value, least in (
        ("degree", degree, 0),
        ("kappa_degree", kappa_degree, 0),
        ("ripple_degree", ripple_degree, 2),
        ("ripple_kappa_degree", ripple_kappa_degree, 0),
        ("holdout", holdout, 1),
        ("steps", steps, 0),
    ):
        if not (_integer(value) and value >= least):
            raise ValueError(f"{name} must be an integer >= {least}, got {name}={value!r}")
    unknowns = (degree + 1) * (kappa_degree + 1) + 2 * (ripple_degree - 1) * (
        ripple_kappa_degree + 1
    )
    if not (_integer(samples) and samples >= unknowns):
        raise ValueError(
            f"samples must be an integer of at least {unknowns} (the coefficients per "
            f"quantity at these degrees), got samples={samples!r}"
        )
    eps_range = _range("eps_range", eps_range, 0.0, strict=True)
    kappa_range = _range("kappa_range", kappa_range, 0.0, strict=False)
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
    common = dict(kappa_range=kappa_range, samples=samples, holdout=holdout, seed=seed)
    common.update(solve_kwargs)

    # 1. The phase: the smooth revolution count, linear in its coefficients.
    first = fit_model(
        smooth_revolutions, jnp.zeros((degree + 1, kappa_degree + 1)), "revolutions",
        sampled, steps=0, linear=True, **common,
    )  # fmt: skip
    phase = first.params

    # 2. With the phase fixed, every other coefficient enters linearly.
    shapes = ((degree + 1, kappa_degree + 1), *2 * ((ripple_degree - 1, ripple_kappa_degree + 1),))
    zeros = {q: tuple(jnp.zeros(s) for s in shapes) for q in KAPPA_FITTED}

    def fixed_phase(eps, kappa, coeffs):
        return KappaCorrections(coeffs, phase, eps_range, kappa_range).dimensionless(eps, kappa)

    second = fit_model(fixed_phase, zeros, KAPPA_FITTED, sampled, steps=0, linear=True, **common)
    start = KappaCorrections(second.params, phase, eps_range, kappa_range)

    # 3. Everything together, the phase included.
    third = fit_model(
        lambda eps, kappa, c: c.dimensionless(eps, kappa), start, KAPPA_FITTED, sampled,
        steps=steps, linear=False, optimizer=optimizer, progress=progress, **common,
    )  # fmt: skip
    best = third.params
    logger.info("fit_kappa_corrections: loss %.3e", third.history.min())

    table = third.table
    inside = table["eps"] <= eps_range[1]
    hold, train = table["holdout"] & inside, ~table["holdout"] & inside
    targets = exact(table["eps"], table["kappa"], **solve_kwargs)
    model = best.dimensionless(jnp.asarray(table["eps"]), jnp.asarray(table["kappa"]))
    train_error, holdout_error = {}, {}
    for q in ("path", "radius", "time", "delta_v", "revolutions"):
        err = np.abs((targets[q] - np.asarray(model[q])) / targets[q])
        train_error[q], holdout_error[q] = float(err[train].max()), float(err[hold].max())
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
    return {
        q: float(np.max(np.abs((targets[q] - np.asarray(model[q])) / targets[q])))
        for q in ("path", "radius", "time", "delta_v", "revolutions")
    }


def kappa_of(r0: ArrayLike, mu: ArrayLike, exhaust_velocity: ArrayLike) -> Array:
    """`kappa = v0/c = sqrt(mu/r0)/c` (0 for an infinite exhaust velocity)."""
    return jnp.sqrt(jnp.asarray(mu) / jnp.asarray(r0)) / jnp.asarray(exhaust_velocity)
