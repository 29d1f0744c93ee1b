"""The corrected closed forms: what the fitted coefficients mean.

**Constant acceleration** (`Corrections`). With `x = eps^(1/4)` the exact solution
behaves like Battin's forms with other constants (`1 - delta_v/v0 ~ c1 x`,
`radius sqrt(eps)/r0 -> c2`, `revolutions - 1/(8 pi eps) -> c3`) plus a ripple whose
phase follows the revolution count (docs/physics.md, The ripple). The model family keeps
both:

$$N = \\frac{1}{8\\pi\\varepsilon} + S(x) + \\cos\\theta\\, S_c(x) + \\sin\\theta\\, S_s(x),
\\qquad \\theta = 2\\pi\\Big(\\frac{1}{8\\pi\\varepsilon} + \\Phi(x)\\Big),$$

$$\\frac{\\Delta v}{v_0} = 1 - x\\,[P(x) + \\cos\\theta\\, P_c(x) + \\sin\\theta\\, P_s(x)],\\qquad
\\frac{r}{r_0} = x^{-2}\\,[Q(x) + \\cos\\theta\\, Q_c(x) + \\sin\\theta\\, Q_s(x)],$$

with polynomials `P, Q, S` and the smooth revolution count's series `Phi` (which sets the
phase), and ripple amplitudes `P_c, P_s, ...` with terms `x^2 ..` (they vanish as
eps -> 0, where the ripple does). Time follows exactly from `delta_v = a t`, and the
path is exact already.

**A finite exhaust velocity** (`KappaCorrections`). The generalised problem with a
circular start and zero target energy depends on two numbers: `eps = a r0^2/mu` (the
initial `T/m0` over local gravity) and `kappa = v0/c` (`c` the exhaust velocity;
`kappa = 0` is constant acceleration). The forms keep the physics and fit what is left,
in `x = eps^(1/4)` and `kappa`:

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

with `P, Q, S, U, Phi` series `sum c_ij x^i kappa^j` and the ripple amplitudes
`P_c, P_s, ...` with `x^2 ..` in x.

How the coefficients are fitted: `escape_jax._workflows.fitting` (the three stages
both families share). Where they are stored: `escape_jax._workflows.corrections`.
"""

import math

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from .._core import x64 as _x64  # noqa: F401 (switches JAX to 64-bit floats; see _x64)
from .._core.defaults import (
    DEFAULT_FIT_RANGE,
    DEFAULT_KAPPA_FIT_EPS_RANGE,
    DEFAULT_KAPPA_FIT_KAPPA_RANGE,
)


FITTED = ("radius", "delta_v", "revolutions")
"""The quantities with fitted coefficients at constant acceleration."""

DEFAULT_RANGE = DEFAULT_FIT_RANGE

KAPPA_FITTED = ("radius", "delta_v", "revolutions", "path")
"""The quantities with fitted coefficients; time and propellant follow from delta-v."""

KAPPA_OUTPUTS = ("path", "radius", "time", "delta_v", "revolutions", "propellant_fraction")
"""What `KappaCorrections.dimensionless` returns."""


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


def kappa_of(r0: ArrayLike, mu: ArrayLike, exhaust_velocity: ArrayLike) -> Array:
    """`kappa = v0/c = sqrt(mu/r0)/c` (0 for an infinite exhaust velocity)."""
    return jnp.sqrt(jnp.asarray(mu) / jnp.asarray(r0)) / jnp.asarray(exhaust_velocity)
