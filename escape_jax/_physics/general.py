"""The generalised escape spiral: mass flow, a target excess speed, elliptic starts.

Dimensionless as in `_model` (`mu = 1`, lengths in units of the START radius `r0`,
speeds of `v0 = sqrt(mu/r0)`), with five parameters per trajectory, one row of `P`:

- `eps = a r0^2/mu`, the initial thrust acceleration `T/m0` over local gravity;
- `kappa = v0/c`, `c` the exhaust velocity (`kappa = 0`: constant acceleration);
- `lam = v_inf/v0`, the target hyperbolic excess speed (target energy `lam^2/2`);
- `e0`, the eccentricity of the initial orbit (`0 <= e0 < 1`);
- `nu0`, its true anomaly at the start point, rad.

Thrust is along the velocity with `a(t) = eps/(1 - eps kappa t)` (mass
`m/m0 = 1 - eps kappa t`). Two independent formulations:

- `Energy`: the specific energy `E = v^2/2 - 1/r` rises monotonically (`dE/dt = a v`),
  so it replaces time as the independent variable on the fixed interval `[E0, E1]`,
  normalised to `sigma in [0, 1]`. The characteristic velocity `w` is a state
  (`dw/dE = 1/v`), and the rocket equation gives `a = eps exp(kappa w)`: the same
  acceleration as `eps/(1 - eps kappa t)` (both say `m/m0 = exp(-kappa w) = 1 - eps kappa
  t`), but with no singularity to approach. The time is a quadrature `dt/dE = 1/(a v)`.
- `CartesianGeneral`: Newton's equations in time with `a = eps/(1 - eps kappa t)`, an
  event at the target energy; delta-v and propellant from `t`. Shares no algebra with
  `Energy` beyond the initial state.

Two engines run them over a batch (`general_engine`): `GeneralRun`, `diffrax.diffeqsolve`
vmapped (the integrator of record, any formulation), and `FastGeneralRun`, the Energy
system through `_fast.integrate` (the seed's lean stepper: the same Dopri8 or Vern9
tableau, diffrax's error norm and controller, per-trajectory steps, on a struct-of-arrays
batch; `energy_field_batched` is its field, with a hand-written tangent, on a state
without the time and with `x = (exp(kappa w) - 1)/kappa` for the delta-v, whence the
rocket equation gives the delta-v, the time and the propellant). Both sit below
one derivative rule (`dimensionless_general`) that takes each trajectory's Jacobian in
forward mode.
"""

import abc
import math
from collections.abc import Sequence
from typing import ClassVar

import diffrax as dfx
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
from jaxtyping import Array, ArrayLike, Float, Scalar

from .._core import x64 as _x64  # noqa: F401 (switches JAX to 64-bit floats; see _x64)
from .._core.config import fused
from .._core.defaults import DEFAULT_ATOL, DEFAULT_MAX_STEPS, DEFAULT_RTOL
from .._core.result import EscapeResult, Status
from .._engines.multirev import (
    DEFAULT_MACRO_TOL,
    estimated_steps_multirev,
    MACRO_BELOW,
    multirev_general,
)


PARAMS = ("eps", "kappa", "lam", "e0", "nu0")
"""The columns of the parameter matrix `P[n, 5]`."""

COLUMNS = (
    "path",
    "radius",
    "time",
    "delta_v",
    "revolutions",
    "flight_path_angle",
    "propellant_fraction",
    "num_steps",
    "code",
)
"""Columns of the general kernel's output: dimensionless results, then bookkeeping."""

_COL = {name: i for i, name in enumerate(COLUMNS)}
_WIDTH = len(COLUMNS)
_NP = len(PARAMS)

CODE_OK = float(Status.ok)
CODE_MAX_STEPS = float(Status.max_steps_reached)
CODE_FAILED = float(Status.solver_failed)
CODE_NO_ESCAPE = float(Status.no_escape)
CODE_PROPELLANT = float(Status.propellant_exhausted)

# Bound on the characteristic velocity (units of v0) of the Cartesian run when no
# propellant bound comes first: from any bound orbit to lam <= a few, low thrust needs
# about 1 + lam (1 to reach zero energy, then lam), well below this.
_DV_BOUND = 6.0


def initial_energy(e0, nu0):
    """`(E0, gamma0)`: energy and flight-path angle at `r = 1` on the initial orbit."""
    p = 1.0 + e0 * jnp.cos(nu0)  # the semi-latus rectum in units of the start radius
    return -(1.0 - e0 * e0) / (2.0 * p), jnp.arctan2(e0 * jnp.sin(nu0), p)


def _unpack(p):
    eps, kappa, lam, e0, nu0 = (p[i] for i in range(_NP))
    energy0, gamma0 = initial_energy(e0, nu0)
    return eps, kappa, lam, energy0, gamma0


def _code(result: dfx.RESULTS) -> Scalar:
    return jnp.where(
        (result == dfx.RESULTS.successful) | (result == dfx.RESULTS.event_occurred),
        CODE_OK,
        jnp.where(result == dfx.RESULTS.max_steps_reached, CODE_MAX_STEPS, CODE_FAILED),
    )


def _pack(path, radius, time, delta_v, theta, gamma, propellant, num_steps, code, axis=0):
    return jnp.stack(
        [
            path,
            radius,
            time,
            delta_v,
            theta / (2.0 * jnp.pi),
            gamma,
            propellant,
            jnp.asarray(num_steps).astype(jnp.float64),
            code,
        ],
        axis=axis,
    )


class AbstractGeneralFormulation(eqx.Module):
    """A way of integrating one trajectory of the generalised problem."""

    steps_per_revolution: eqx.AbstractClassVar[float]

    @abc.abstractmethod
    def integrate(self, p, solver, controller, max_steps) -> dfx.Solution:
        """The diffrax solution of one dimensionless trajectory, `p` a row of `P`."""

    @abc.abstractmethod
    def outputs(self, p, sol: dfx.Solution) -> Float[Array, " 9"]:
        """Dimensionless results in the order of `COLUMNS`."""

    def solve_one(self, p, solver, controller, max_steps) -> Float[Array, " 9"]:
        return self.outputs(p, self.integrate(p, solver, controller, max_steps))


def energy_vector_field(sigma, state, args):
    """The system in `sigma = (E - E0)/(E1 - E0)`; `state = (r, theta, gamma, w, t, s)`."""
    eps, kappa, energy0, span = args
    r, _, gamma, w, _, _ = state
    energy = energy0 + span * sigma
    inv_r = 1.0 / r
    v2 = 2.0 * (energy + inv_r)
    inv_v = jax.lax.rsqrt(v2)
    inv_a = jnp.exp(-kappa * w) / eps  # 1/a = m/(eps m0) = exp(-kappa w)/eps
    cos_g = jnp.cos(gamma)
    return span * jnp.stack(
        [
            jnp.sin(gamma) * inv_a,
            cos_g * inv_a * inv_r,
            inv_r * (1.0 - inv_r / v2) * cos_g * inv_a,
            inv_v,
            inv_a * inv_v,
            inv_a,
        ]
    )


class Energy(AbstractGeneralFormulation):
    """Energy as the independent variable, from `E0` to `E1 = lam^2/2`."""

    # Measured with Dopri8 at rtol = atol = 1e-13 (tests/test_general.py checks the
    # budget estimate against the step counts over a sample of the parameter space).
    steps_per_revolution = 16.0

    def integrate(self, p, solver, controller, max_steps):
        eps, kappa, lam, energy0, gamma0 = _unpack(p)
        span = 0.5 * lam * lam - energy0
        return dfx.diffeqsolve(
            dfx.ODETerm(energy_vector_field),
            solver,
            t0=0.0,
            t1=1.0,
            dt0=None,
            y0=jnp.stack([1.0, 0.0, gamma0, 0.0, 0.0, 0.0]),
            args=(eps, kappa, energy0, span),
            saveat=dfx.SaveAt(t1=True),
            stepsize_controller=controller,
            max_steps=max_steps,
            adjoint=dfx.ForwardMode(),
            throw=False,
        )

    def outputs(self, p, sol):
        kappa = p[1]
        r, theta, gamma, w, t, s = sol.ys[-1]
        propellant = -jnp.expm1(-kappa * w)
        code = _code(sol.result)
        code = jnp.where((code == CODE_OK) & ~(propellant < 1.0), CODE_PROPELLANT, code)
        return _pack(s, r, t, w, theta, gamma, propellant, sol.stats["num_steps"], code)


def cartesian_general_vector_field(t, state, args):
    """Planar two-body motion with `a = eps/(1 - eps kappa t)` along the velocity.

    `state = (x, y, vx, vy, s, theta)`.
    """
    eps, kappa, _ = args
    x, y, vx, vy, _, _ = state
    r2 = x * x + y * y
    r = jnp.sqrt(r2)
    v = jnp.sqrt(vx * vx + vy * vy)
    k = -1.0 / (r2 * r)
    acc = eps / (1.0 - eps * kappa * t)
    return jnp.stack(
        [vx, vy, k * x + acc * vx / v, k * y + acc * vy / v, v, (x * vy - y * vx) / r2]
    )


def _energy_above_target(t, y, args, **kwargs):
    x, y, vx, vy, _, _ = y
    return 0.5 * (vx * vx + vy * vy) - 1.0 / jnp.sqrt(x * x + y * y) - args[2]


class CartesianGeneral(AbstractGeneralFormulation):
    """Time-domain Cartesian integration, stopped by an event at the target energy.

    The time bound is where the characteristic velocity reaches `_DV_BOUND` or the
    propellant fraction `max_propellant_fraction` (before the mass runs out at
    `t = 1/(eps kappa)`); no event by then gives `Status.propellant_exhausted` if the
    propellant bound came first, else `Status.no_escape`.
    """

    max_propellant_fraction: float = 1.0
    root_finder: optx.AbstractRootFinder = optx.Newton(rtol=1e-14, atol=1e-14)
    steps_per_revolution = 80.0

    def _bounds(self, eps, kappa):
        frac_dv = -jnp.expm1(-kappa * _DV_BOUND)
        frac = jnp.minimum(frac_dv, self.max_propellant_fraction)
        flow = eps * kappa
        t1 = jnp.where(kappa > 0, frac / jnp.where(kappa > 0, flow, 1.0), _DV_BOUND / eps)
        by_propellant = (kappa > 0) & (self.max_propellant_fraction < frac_dv)
        return t1, by_propellant

    def integrate(self, p, solver, controller, max_steps):
        eps, kappa, lam, energy0, gamma0 = _unpack(p)
        speed = jnp.sqrt(2.0 * (energy0 + 1.0))
        y0 = jnp.stack([1.0, 0.0, speed * jnp.sin(gamma0), speed * jnp.cos(gamma0), 0.0, 0.0])
        t1, _ = self._bounds(eps, kappa)
        return dfx.diffeqsolve(
            dfx.ODETerm(cartesian_general_vector_field),
            solver,
            t0=0.0,
            t1=t1,
            dt0=None,
            y0=y0,
            args=(eps, kappa, 0.5 * lam * lam),
            saveat=dfx.SaveAt(t1=True),
            stepsize_controller=controller,
            event=dfx.Event(_energy_above_target, self.root_finder, direction=True),
            max_steps=max_steps,
            adjoint=dfx.ForwardMode(),
            throw=False,
        )

    def outputs(self, p, sol):
        eps, kappa = p[0], p[1]
        x, y, vx, vy, path, theta = sol.ys[-1]
        t = sol.ts[-1]
        r = jnp.sqrt(x * x + y * y)
        v = jnp.sqrt(vx * vx + vy * vy)
        propellant = eps * kappa * t
        safe = jnp.where(kappa > 0, kappa, 1.0)
        delta_v = jnp.where(kappa > 0, -jnp.log1p(-propellant) / safe, eps * t)
        _, by_propellant = self._bounds(eps, kappa)
        code = _code(sol.result)
        missed = (code == CODE_OK) & ~sol.event_mask
        code = jnp.where(missed, jnp.where(by_propellant, CODE_PROPELLANT, CODE_NO_ESCAPE), code)
        gamma = jnp.arcsin((x * vx + y * vy) / (r * v))
        return _pack(path, r, t, delta_v, theta, gamma, propellant, sol.stats["num_steps"], code)


# --- cost estimate --------------------------------------------------------------------

# Steps per revolution grow with the eccentricity of the initial orbit (the periapsis
# passes are short and fast); measured with Energy and Dopri8 at rtol = atol = 1e-13
# and bounded in tests/test_general.py.
ECCENTRIC_STEPS = 4.0


def estimated_revolutions_general(eps, kappa, lam, e0, nu0) -> Array:
    """Revolutions to the target, a conservative estimate.

    A near-circular spiral under constant acceleration gains energy `eps v` per unit
    time and turns at `r^{-3/2}`, so `dtheta/dE = 1/(eps r) = -2E/eps` and the
    revolutions from `E0` to zero energy are `E0^2/(2 pi eps)` (`1/(8 pi eps)` from a
    circle). Mass flow only raises the acceleration, so it only shortens the spiral;
    the part beyond zero energy is less than a revolution (the `+ 1`).
    """
    del kappa, lam
    energy0, _ = initial_energy(jnp.asarray(e0), jnp.asarray(nu0))
    return energy0**2 / (2.0 * jnp.pi * jnp.asarray(eps)) + 1.0


def estimated_steps_general(
    eps, kappa, lam, e0, nu0, formulation: AbstractGeneralFormulation | None = None
) -> Array:
    """A conservative estimate of the integrator steps at the default tolerances."""
    per_rev = (Energy() if formulation is None else formulation).steps_per_revolution
    factor = 1.0 + ECCENTRIC_STEPS * jnp.asarray(e0) / (1.0 - jnp.minimum(jnp.asarray(e0), 0.99))
    revs = estimated_revolutions_general(eps, kappa, lam, e0, nu0)
    return per_rev * factor * revs + 200.0


def tolerance_for_accuracy_general(eps, kappa, lam, e0, nu0, accuracy, ceiling=1e-6) -> Array:
    """The tolerance (rtol = atol) at which a trajectory of the fast general engine meets
    `accuracy` (relative, for every output; rad for the flight-path angle).

    `tol = accuracy / (N (0.5 + e0^2 N^(1/4) (accuracy/1e-9)^0.3))`, clipped to
    [1e-15, `ceiling`], with `N` the estimated revolutions
    (`estimated_revolutions_general`). As for the seed (`_solve.tolerance_for_accuracy`)
    the global error grows with the revolutions flown, about `0.1-0.2 N tol` from a
    circle; from an eccentric orbit it grows faster, with the eccentricity and with the
    tolerance itself (near the start's eccentricity the radius and the angle at the
    target energy depend on the phase of the last periapsis pass): measured up to
    `2.9 N tol` at e0 = 0.8, N = 12,900 and 1e-9, `7.9 N tol` at 1e-8. Calibrated on the
    108 points of `benchmarks/accuracy_general.py` (eps in [1e-5, 1], kappa in [0, 3],
    lambda in [0, 1], e0 in [0, 0.8], any nu0) against the Energy formulation through
    diffrax at rtol = atol = 1e-15, from tolerances 1e-6 to 1e-15
    (`benchmarks/calibrate_general.py`); at accuracy 1e-10 one corner (eps = 1e-5,
    e0 = 0.8 from apoapsis, N = 12,900) misses by 1.3x in tolerance, at the floor that
    rounding sets there (about 1e-10 at any tolerance; benchmarks/README.md).
    """
    revs = estimated_revolutions_general(eps, kappa, lam, e0, nu0)
    e0 = jnp.asarray(e0)
    spread = 0.5 + e0 * e0 * revs**0.25 * (accuracy / 1e-9) ** 0.3
    return jnp.clip(accuracy / (revs * spread), 1e-15, ceiling)


# --- the fast engine: the Energy system through the lean batched stepper --------------


def _horner(z, coeffs):
    out = coeffs[-1]
    for c in reversed(coeffs[:-1]):
        out = c + z * out
    return out


# fdlibm's kernels (`__kernel_sin`, `__kernel_cos`): minimax polynomials on [-pi/4,
# pi/4], below an ulp there.
_SIN = (
    -1.66666666666666324348e-01,
    8.33333333332248946124e-03,
    -1.98412698298579493134e-04,
    2.75573137070700676789e-06,
    -2.50507602534068634195e-08,
    1.58969099521155010221e-10,
)
_COS = (
    4.16666666666666019037e-02,
    -1.38888888888741095749e-03,
    2.48015872894767294178e-05,
    -2.75573143513906633035e-07,
    2.08757232129817482790e-09,
    -1.13596475577881948265e-11,
)


def sincos(x):
    """`(sin x, cos x)` for a flight-path angle, `|x| < pi/2`, in float64 arithmetic
    that XLA vectorises: within 2 ulp of the exact values for `|x| <= 1` (the sine;
    2.5 ulp the cosine, 4 ulp at `|x| = 1.2`, where it is small; measured,
    tests/test_general_fast.py).

    fdlibm's kernels at `x/2` (within `[-pi/4, pi/4]`, so no argument reduction) and
    the double-angle formulas `sin x = 2 s c`, `cos x = (c - s)(c + s)`. Along the
    spiral `|gamma| < pi/2`: thrust along the velocity has a torque `r a cos(gamma)`,
    so the angular momentum `r v cos(gamma)`, positive at the start, only grows.
    XLA:CPU's own `sin` and `cos` cost about 14 ns per element each inside the
    stepper's fused stages; fdlibm's argument reduction by `pi/2`, which this saves,
    17 ns a lane-step of the Energy system fused, 12 stacked (benchmarks/README.md).
    """
    half = 0.5 * x
    z = half * half
    s = half + half * z * _horner(z, _SIN)
    hz = 0.5 * z
    w = 1.0 - hz
    c = w + (((1.0 - w) - hz) + z * z * _horner(z, _COS))
    return 2.0 * s * c, (c - s) * (c + s)


# From this many lanes on, the field reads its state through a gather (`_rows`).
_GATHER_LANES = 32


def _once(*values):
    """The values, computed once each where XLA would compute them in every user.

    Compiled with multi-output fusion (`_config.fused`), the fused kernels share them
    already, and this returns them as they are. Otherwise XLA:CPU emits each row of a
    stacked result as its own loop and recomputes inside it every cheap operation the
    row needs (multiplications, additions, and so the whole stage combination of a
    Runge-Kutta step and the sine's polynomial). A gather is an operation it does not
    duplicate, so its result is computed once and read by each row: this gather (by
    the identity) makes a step of the Energy system about 1.4x cheaper there (measured
    on a 128-lane bucket: 200 to 143 ns per step and lane). Exact: it moves values only.
    """
    if fused():
        return values
    return tuple(jnp.stack(values)[np.arange(len(values))])


def _rows(state):
    """`(r, gamma, x)` of a state (or its tangent), a tuple of five `[B]` components.

    Not fused, on 32 lanes or more, through a gather (`_once`): the stage combination
    of the Runge-Kutta step that makes them is then computed once, not once per row of
    the field (about 1.1x faster per step at 32 to 256 lanes); on fewer lanes the
    gather's own kernel costs more than it saves (1.5x slower per step at 16 lanes).
    """
    rows = state[0], state[2], state[3]
    if state[0].shape[-1] >= _GATHER_LANES:
        return _once(*rows)
    return rows


def _energy_terms(sigma, state, args, tangent: bool = False):
    # `energy_vector_field`'s equations on the state `(r, theta, gamma, x, s)`, with
    # `sincos` for XLA's sine and cosine and (`tangent=True`) the subexpressions the
    # tangent reuses: one division for 1/r, one for 1/a, one reciprocal square root,
    # `1/(r v^2) = (1/r)(1/v)^2`, one sine-cosine pair and no exponential per
    # evaluation. (Sharing one division between 1/r and 1/v^2, `z = 1/(r^2 v^2)`,
    # measured no faster fused and 1.3x slower a step stacked, where XLA recomputes the
    # multiplications that would derive them in every row.) The primal keeps only what
    # its rows read: each value `_once` holds is computed and stored whether used or not.
    eps, kappa, energy0, span = args
    r, gamma, x = _rows(state)
    energy = energy0 + span * sigma
    inv_r = 1.0 / r
    v2 = 2.0 * (energy + inv_r)
    inv_v = jax.lax.rsqrt(v2)
    grow = 1.0 + kappa * x  # m0/m
    inv_a = 1.0 / (eps * grow)
    sin_g, cos_g = sincos(gamma)
    ratio = inv_r * inv_v * inv_v
    sin_a, cos_a = sin_g * inv_a, cos_g * inv_a
    if tangent:
        terms = _once(inv_r, inv_v, inv_a, sin_g, cos_g, ratio, sin_a, cos_a, cos_a * inv_r, grow)
        inv_r, inv_v, inv_a, sin_g, cos_g, ratio, sin_a, cos_a, turn, grow = terms
        keep = 1.0 - ratio
    else:
        terms = None
        sin_a, turn, keep, inv_v, inv_a, grow = _once(
            sin_a, cos_a * inv_r, 1.0 - ratio, inv_v, inv_a, grow
        )
    g = (sin_a, turn, turn * keep, grow * inv_v, inv_a)
    return terms, g


@jax.custom_jvp
def energy_field_batched(sigma, state, args):
    """`energy_vector_field` for `_fast.integrate`, on a state without the exponential
    and the time, with a hand-written tangent.

    The state is `(r, theta, gamma, x, s)` with `x = (m0/m - 1)/kappa =
    (exp(kappa w) - 1)/kappa` in place of the delta-v `w` (`x = w` at `kappa = 0`):
    then `1/a = 1/(eps (1 + kappa x))` is a division, not an exponential, and
    `dx/dE = (1 + kappa x)/v`. The delta-v, the time and the propellant fraction are
    functions of `x` at the end (`from_growth`), each as well conditioned as `x`
    itself: a relative error in `x` is at most the same relative error in `w`. (The
    time as the state, `T = eps t`, needs no exponential either, but `w =
    -log(1 - kappa T)/kappa` amplifies its errors by `1/(1 - kappa T)` near the
    propellant's exhaustion: at kappa 3 to 100, 4e-7 off where `w` and `x` give 7e-13,
    benchmarks/README.md.) The same equations otherwise (broadcast over a
    struct-of-arrays batch, `state` a tuple of five `[B]` components and `args` of
    `[B]`), written for XLA:CPU's fused loops: `sincos`, which it vectorises, for the
    sine and cosine, and the shared subexpressions computed once (`_once`). Its values
    differ from the diffrax engine's field by an ulp or so. The rule below is its
    derivative written on its own subexpressions.
    """
    return tuple(args[3] * gi for gi in _energy_terms(sigma, state, args)[1])


def _energy_field_batched_jvp(primals, tangents):
    # The traced derivative of the field takes further divisions (for 1/r, 1/a, 1/v^2
    # and the reciprocal root) and is evaluated once per parameter direction in a
    # forward-mode solve; this one takes none beyond the primal's (`deps/eps` is
    # constant along the trajectory, so XLA computes it once, outside the loop; `1/grow`
    # is `eps/a`).
    sigma, state, args = primals
    dsigma, dstate, dargs = tangents
    zero = jax.custom_derivatives.SymbolicZero
    eps, kappa, _, span = args
    dstate = tuple(
        jnp.zeros_like(x) if isinstance(dx, zero) else dx for x, dx in zip(state, dstate)
    )
    deps, dkappa, denergy0, dspan = (
        jnp.zeros_like(x) if isinstance(dx, zero) else dx for x, dx in zip(args, dargs)
    )
    terms, g = _energy_terms(sigma, state, args, tangent=True)
    inv_r, inv_v, inv_a, sin_g, cos_g, ratio, sin_a, cos_a, turn, grow = terms
    x = state[3]
    dr, dgamma, dx = _rows(dstate)
    denergy = denergy0 + dspan * sigma
    if not isinstance(dsigma, zero):
        denergy = denergy + span * dsigma
    inv_v2 = inv_v * inv_v
    dinv_r = -inv_r * inv_r * dr
    dv2 = 2.0 * (denergy + dinv_r)
    dgrow = dkappa * x + kappa * dx
    dinv_a = -inv_a * (deps / eps + eps * inv_a * dgrow)
    dinv_v, dratio, dinv_a, dgamma, dinv_r, dgrow = _once(
        -0.5 * inv_v * inv_v2 * dv2, (dinv_r - ratio * dv2) * inv_v2, dinv_a, dgamma, dinv_r, dgrow
    )
    dturn = (cos_g * dinv_a - sin_a * dgamma) * inv_r + cos_a * dinv_r
    dg = (
        cos_a * dgamma + sin_g * dinv_a,
        dturn,
        dturn * (1.0 - ratio) - turn * dratio,
        dgrow * inv_v + grow * dinv_v,
        dinv_a,
    )
    return tuple(span * gi for gi in g), tuple(dspan * gi + span * dgi for gi, dgi in zip(g, dg))


energy_field_batched.defjvp(_energy_field_batched_jvp, symbolic_zeros=True)


# Below this `kappa x` (or `kappa w`), the series of `from_growth`'s delta-v and of
# `growth_from_delta_v`: their first omitted terms are `z^6/7` and `z^6/5040`, 1.4e-19
# and 2e-22 relative at the switch, and their derivatives' `6 z^5/7` and `z^5/840`.
_SERIES_BELOW = 1e-3
# Taylor coefficients of psi(z) = log1p(z)/z and phi(z) = expm1(z)/z, through z^5.
_PSI = tuple((-1.0) ** i / (i + 1) for i in range(6))
_PHI = tuple(1.0 / math.factorial(i + 1) for i in range(6))


def _series(z, coeffs, exact):
    small = z < _SERIES_BELOW
    safe = jnp.where(small, 1.0, z)
    return jnp.where(small, _horner(z, coeffs), exact(safe))


def from_growth(x, eps, kappa):
    """`(delta_v, time, propellant_fraction)` at the state `x = (exp(kappa w) - 1)/kappa`
    of `energy_field_batched`: `w = log(1 + kappa x)/kappa` (`x` at `kappa = 0`), `t =
    x/(eps (1 + kappa x))` and `1 - m/m0 = kappa x/(1 + kappa x)`: the rocket equation,
    `dw/dt = a = eps m0/m`, `m/m0 = exp(-kappa w) = 1 - eps kappa t`.

    The delta-v is `x psi(kappa x)`, `psi(z) = log1p(z)/z`, and below `z = 1e-3` its
    Taylor series: accurate to an ulp or two for every `kappa >= 0`, with its
    derivatives (at `kappa = 0`, `dw/dkappa = -x^2/2`).
    """
    z = kappa * x
    grow = 1.0 + z
    psi = _series(z, _PSI, lambda z: jnp.log1p(z) / z)
    return x * psi, x / (eps * grow), z / grow


def growth_from_delta_v(w, kappa):
    """`x = (exp(kappa w) - 1)/kappa` (`w` at `kappa = 0`), the inverse of
    `from_growth`'s delta-v: `w phi(kappa w)`, `phi(z) = expm1(z)/z`, and its Taylor
    series below `z = 1e-3`."""
    return w * _series(kappa * w, _PHI, lambda z: jnp.expm1(z) / z)


def fast_general(
    rows: Float[Array, "batch 5"], rtol, atol, max_steps: int, method: str = "dopri8"
) -> Float[Array, "batch 9"]:
    """The Energy system of a batch of parameter rows through `_fast.integrate`.

    The outputs and codes of `Energy.outputs`, in the order of `COLUMNS`; `rtol`, `atol`
    scalars or one per row. The state is `energy_field_batched`'s, five components
    (the delta-v, the time and the propellant from its `x` at the end): the error norm
    is over those five.
    """
    from .._engines.rk import integrate

    eps, kappa, lam, e0, nu0 = (rows[:, i] for i in range(_NP))
    energy0, gamma0 = initial_energy(e0, nu0)
    span = 0.5 * lam * lam - energy0
    zero = jnp.zeros_like(eps)
    y0 = (zero + 1.0, zero, gamma0, zero, zero)
    args = (eps, kappa, energy0, span)
    y, done, steps = integrate(energy_field_batched, zero, y0, args, rtol, atol, max_steps, method)
    return fast_general_outputs(rows, y, done, steps)


def fast_general_outputs(rows, y, done, steps) -> Float[Array, "batch 9"]:
    """The `COLUMNS` of final states `(r, theta, gamma, x, s)` of `energy_field_batched`,
    `done` whether each got there and `steps` its steps."""
    eps, kappa = rows[:, 0], rows[:, 1]
    r, theta, gamma, x, s = y
    w, t, propellant = from_growth(x, eps, kappa)
    finite = jnp.all(jnp.isfinite(jnp.stack(y)), axis=0)
    code = jnp.where(done & finite, CODE_OK, jnp.where(finite, CODE_MAX_STEPS, CODE_FAILED))
    code = jnp.where((code == CODE_OK) & ~(propellant < 1.0), CODE_PROPELLANT, code)
    return _pack(s, r, t, w, theta, gamma, propellant, steps, code, axis=1)


# --- batched, deduplicated solve ------------------------------------------------------


class GeneralRun(eqx.Module):
    """`diffrax.diffeqsolve` vmapped over a bucket of parameter rows."""

    formulation: AbstractGeneralFormulation
    solver: dfx.AbstractSolver
    controller: dfx.AbstractStepSizeController
    max_steps: int = eqx.field(static=True)
    width: ClassVar[int] = _WIDTH

    def one(self, p: Float[Array, " 5"]) -> Float[Array, " 9"]:
        return self.formulation.solve_one(p, self.solver, self.controller, self.max_steps)

    def __call__(self, rows: Float[Array, "bucket 5"]) -> Float[Array, "bucket 9"]:
        return jax.vmap(self.one)(rows)

    def with_jacobian(self, rows: Float[Array, "bucket 5"]) -> Float[Array, "bucket 54"]:
        def both(p):
            jac, out = jax.jacfwd(lambda q: (lambda y: (y, y))(self.one(q)), has_aux=True)(p)
            return jnp.concatenate([out, jac.reshape(-1)])

        return jax.vmap(both)(rows)


def _as_float64(x) -> Array:
    return jnp.asarray(x, dtype=jnp.float64)


class FastGeneralRun(eqx.Module):
    """The Energy system through the lean batched stepper of `_fast.py`.

    The method of `GeneralRun` with `Energy()`, `Dopri8` (or `Vern9`) and the PID
    controller on `rtol`/`atol`, with the struct-of-arrays state and per-trajectory
    step sizes of the seed's fast engine; the state is Energy's without the time and
    with `x = (exp(kappa w) - 1)/kappa` for the delta-v `w` (`energy_field_batched`:
    five components, so the error norm is over those five; the delta-v, the time and
    the propellant come from `x`, `from_growth`). With `accuracy` set, each
    trajectory gets its own tolerance from `tolerance_for_accuracy_general` (at most
    `ceiling`). The tolerances are arrays, not compile-time constants: one compiled
    bucket serves every tolerance and accuracy.
    """

    rtol: Array = eqx.field(converter=_as_float64)
    atol: Array = eqx.field(converter=_as_float64)
    max_steps: int = eqx.field(static=True)
    method: str = eqx.field(static=True, default="dopri8")
    accuracy: Array | None = eqx.field(
        default=None, converter=lambda x: None if x is None else _as_float64(x)
    )
    ceiling: Array = eqx.field(default=1e-6, converter=_as_float64)
    formulation: AbstractGeneralFormulation = Energy()
    multirev: bool = eqx.field(static=True, default=False)
    width: ClassVar[int] = _WIDTH
    fusable: ClassVar[bool] = True

    def tolerances(self, rows):
        """`(rtol, atol)`: scalars, or one per row from the tolerance law."""
        if self.accuracy is None:
            return self.rtol, self.atol
        tol = tolerance_for_accuracy_general(
            *(rows[:, i] for i in range(_NP)), self.accuracy, self.ceiling
        )
        tol = jax.lax.stop_gradient(tol)
        return tol, tol

    def __call__(self, rows: Float[Array, "bucket 5"]) -> Float[Array, "bucket 9"]:
        rtol, atol = self.tolerances(rows)
        if not self.multirev:
            return fast_general(rows, rtol, atol, self.max_steps, self.method)
        # Macro steps of many revolutions from circular starts (`_multirev`), then the
        # same Energy system from the energy reached; the macro tolerance is a tenth of
        # the accuracy, as in the seed's multi-revolution engine.
        macro_tol = DEFAULT_MACRO_TOL if self.accuracy is None else self.accuracy / 10.0
        macro_tol = jax.lax.stop_gradient(macro_tol)
        return multirev_general(rows, rtol, atol, self.max_steps, macro_tol, self.method)

    def estimated_steps(self, rows) -> Array:
        """The steps each row is expected to take (checked against `max_steps`)."""
        cols = [rows[:, i] for i in range(_NP)]
        steps = estimated_steps_general(*cols, self.formulation)
        if not self.multirev:
            return steps
        macro = (cols[3] == 0.0) & (cols[0] < MACRO_BELOW)
        return jnp.where(macro, 2.0 * estimated_steps_multirev(cols[0]), steps)

    def with_jacobian(self, rows: Float[Array, "bucket 5"]) -> Float[Array, "bucket 54"]:
        # Five tangent directions (one per parameter, the same for every row: each row's
        # outputs depend on its own parameters alone) alongside one primal solve.
        basis = jnp.broadcast_to(jnp.eye(_NP)[:, None, :], (_NP, *rows.shape))
        out, jac = jax.vmap(lambda t: jax.jvp(self, (rows,), (t,)), out_axes=(None, 0))(basis)
        return jnp.concatenate([out, jac.transpose(1, 2, 0).reshape(rows.shape[0], -1)], axis=1)


class WithJacobian(eqx.Module):
    """Each trajectory's outputs and their Jacobian with respect to its five parameters.

    Forward mode: five tangent solves (one per parameter) alongside one primal, for the
    whole bucket (`jax.jacfwd` per row for `GeneralRun`, five batched tangent directions
    for `FastGeneralRun`). Columns: the outputs, then the Jacobian row-major (`width`
    outputs by 5 parameters).
    """

    run: GeneralRun | FastGeneralRun
    width: ClassVar[int] = _WIDTH * (1 + _NP)

    @property
    def fusable(self) -> bool:
        return getattr(self.run, "fusable", False)

    def __call__(self, rows: Float[Array, "bucket 5"]) -> Float[Array, "bucket k"]:
        return self.run.with_jacobian(rows)


def _solve_rows(rows, run, bucket_size, devices, cost_of):
    """Every row of `rows` through `run`, deduplicated and in buckets sorted by cost."""
    from .._engines.schedule import run_sorted

    if isinstance(rows, jax.core.Tracer):  # jit, vmap: sort by cost, keep every row
        order = jnp.argsort(-cost_of(rows))
        return run_sorted(rows[order], run, bucket_size, devices)[jnp.argsort(order)]
    unique, inverse = np.unique(np.asarray(rows), axis=0, return_inverse=True)
    cost = np.asarray(cost_of(unique))
    order = np.argsort(-cost, kind="stable")  # the costliest first: 1/cost ascending
    out = run_sorted(unique[order], run, bucket_size, devices, key=1.0 / cost[order])
    return jnp.asarray(out[np.argsort(order)][inverse.reshape(-1)])


def dimensionless_general(
    rows: Float[Array, "n 5"], run: GeneralRun, bucket_size: int, devices
) -> Float[Array, "n 9"]:
    """The dimensionless outputs of every parameter row, with their derivative rule.

    The rule sits above the scheduler (as `_solve._dimensionless`): it computes each
    distinct trajectory's Jacobian `d(outputs)/d(params)` by forward mode and returns
    `J @ dP`, which is linear in `dP`, so JAX transposes it for `jax.grad`.
    """

    def cost_of(p):
        p = jnp.asarray(p)
        if isinstance(run, FastGeneralRun):
            return run.estimated_steps(p)
        return estimated_steps_general(*(p[:, i] for i in range(_NP)), run.formulation)

    @jax.custom_jvp
    def outputs(p):
        return _solve_rows(p, run, bucket_size, devices, cost_of)

    @outputs.defjvp
    def outputs_jvp(primals, tangents):
        (p,), (dp,) = primals, tangents
        both = _solve_rows(p, WithJacobian(run), bucket_size, devices, cost_of)
        jac = both[:, _WIDTH:].reshape(-1, _WIDTH, _NP)
        return both[:, :_WIDTH], jnp.einsum("nkj,nj->nk", jac, dp)

    return outputs(rows)


# --- SI front end ---------------------------------------------------------------------


def _concrete_all(x, value) -> bool:
    if isinstance(x, jax.core.Tracer):
        return False
    try:
        return bool(np.all(np.asarray(x) == value))
    except (TypeError, ValueError):
        return False


def at_defaults(exhaust_velocity, v_inf, eccentricity, true_anomaly, max_propellant_fraction):
    """Whether every new parameter is at its default (concrete and equal everywhere)."""
    from .._core.inputs import as_si

    return (
        _concrete_all(as_si("exhaust_velocity", exhaust_velocity), np.inf)
        and _concrete_all(as_si("v_inf", v_inf), 0.0)
        and _concrete_all(as_si("eccentricity", eccentricity), 0.0)
        and _concrete_all(as_si("true_anomaly", true_anomaly), 0.0)
        and _concrete_all(as_si("max_propellant_fraction", max_propellant_fraction), 1.0)
    )


_CHECKS = {
    # name: (valid(x), what it must be)
    "exhaust_velocity": (lambda x: x > 0, "positive (inf for constant acceleration)"),
    "v_inf": (lambda x: (x >= 0) & (x < jnp.inf), "non-negative and finite"),
    "eccentricity": (lambda x: (x >= 0) & (x < jnp.inf), "non-negative and finite"),
    "true_anomaly": (lambda x: jnp.isfinite(x), "finite"),
    "max_propellant_fraction": (lambda x: (x > 0) & (x <= 1), "in (0, 1]"),
}


def general_inputs(a, r0, mu, exhaust_velocity, v_inf, eccentricity, true_anomaly, max_pf, throw):
    """SI arrays of one broadcast shape, and a `Status` code per element."""
    from .._core.inputs import _where, as_float_array, as_inputs, as_si

    a, r0, mu, code = as_inputs(a, r0, mu, throw=throw)
    values = {
        "exhaust_velocity": as_si("exhaust_velocity", exhaust_velocity),
        "v_inf": as_si("v_inf", v_inf),
        "eccentricity": as_si("eccentricity", eccentricity),
        "true_anomaly": as_si("true_anomaly", true_anomaly),
        "max_propellant_fraction": as_si("max_propellant_fraction", max_pf),
    }
    arrays = {}
    for name, v in values.items():
        arr, mask = as_float_array(name, v)
        if mask is not None:
            raise ValueError(f"{name} is a masked array; masks are supported on a, r0, mu only")
        arrays[name] = arr
    try:
        shape = jnp.broadcast_shapes(a.shape, *(x.shape for x in arrays.values()))
    except ValueError:
        shapes = ", ".join(f"{n}{tuple(x.shape)}" for n, x in arrays.items())
        raise ValueError(
            f"a, r0, mu and the thrust/orbit parameters must broadcast to one shape, got "
            f"a{tuple(a.shape)}, {shapes}"
        ) from None
    raise_now = throw if throw is not None else shape == ()
    a, r0, mu, code = (jnp.broadcast_to(x, shape) for x in (a, r0, mu, code))
    arrays = {n: jnp.broadcast_to(x, shape) for n, x in arrays.items()}
    concrete = not any(isinstance(x, jax.core.Tracer) for x in (a, *arrays.values()))
    e0 = arrays["eccentricity"]
    for name, (valid, what) in _CHECKS.items():
        bad = ~valid(arrays[name])
        if raise_now and concrete and bool(np.any(np.asarray(bad))):
            flat = np.asarray(arrays[name]).reshape(-1)
            i = int(np.argmax(np.asarray(bad).reshape(-1)))
            where = _where(name, shape, i)
            raise ValueError(f"{name} must be {what}, got {where}={flat[i].item()!r}")
        code = jnp.where((code == Status.ok) & bad, Status.invalid_input, code)
    unbound = e0 >= 1.0
    if raise_now and concrete and bool(np.any(np.asarray(unbound & (code == Status.ok)))):
        value = float(np.asarray(e0).reshape(-1)[int(np.argmax(np.asarray(unbound).reshape(-1)))])
        raise ValueError(
            f"eccentricity={value!r}: {Status.no_escape_needed.message} (the initial orbit "
            "must be an ellipse, 0 <= eccentricity < 1)"
        )
    code = jnp.where((code == Status.ok) & unbound, Status.no_escape_needed, code)
    return a, r0, mu, arrays, code


def parameters(a, r0, mu, exhaust_velocity, v_inf, eccentricity, true_anomaly):
    """The dimensionless rows `(eps, kappa, lam, e0, nu0)` of SI inputs."""
    v0 = jnp.sqrt(mu / r0)
    return jnp.stack(
        [a * r0**2 / mu, v0 / exhaust_velocity, v_inf / v0, eccentricity, true_anomaly],
        axis=-1,
    )


def general_formulation(formulation, max_propellant_fraction: float = 1.0):
    """The general formulation for `formulation` (the seed's ones map to theirs)."""
    from .seed import ArcLength, Cartesian

    if isinstance(formulation, AbstractGeneralFormulation):
        return formulation
    if isinstance(formulation, ArcLength):
        return Energy()
    if isinstance(formulation, Cartesian):
        return CartesianGeneral(max_propellant_fraction, formulation.root_finder)
    raise ValueError(
        "with exhaust_velocity, v_inf, eccentricity or true_anomaly given, formulation must "
        f"be ArcLength(), Cartesian() or a general formulation, got {formulation!r}"
    )


# The diffrax solvers the fast engine runs, by their names in `_fast.METHODS`.
def _fast_methods():
    from .tableaus import Vern9

    return {dfx.Dopri8: "dopri8", Vern9: "vern9"}


DEFAULT_ACCURACY = 1e-9
"""The accuracy the fast general engine's default tolerances are set for (every output
relative, the flight-path angle in rad; `benchmarks/accuracy_general.py`)."""


def general_engine(
    engine, formulation, solver, controller, rtol, atol, max_steps, accuracy=None
) -> "GeneralRun | FastGeneralRun":
    """The engine of a general solve.

    - `"diffrax"`: `GeneralRun`, `diffrax.diffeqsolve` vmapped (the integrator of
      record), with `controller` or the PID controller on `rtol`/`atol`;
    - `"fast"`: `FastGeneralRun`, the Energy system through the lean batched stepper,
      for `Energy()` with `Dopri8` or `Vern9` and no controller of one's own;
    - `"multirev"`: the same with the multi-revolution engine's macro steps for circular
      starts below eps = `MACRO_BELOW` (`_multirev.multirev_general`);
    - `"auto"`: `"multirev"` where those are the settings, else `"diffrax"`.

    The fast engine's tolerances: `rtol`/`atol` as given; at their defaults with Dopri8,
    each trajectory's own from `tolerance_for_accuracy_general` for `DEFAULT_ACCURACY`
    and never looser than the defaults; with `accuracy`, that law for `accuracy`.
    """
    methods = _fast_methods()
    if engine not in ("auto", "multirev", "diffrax", "fast"):
        raise ValueError(
            f"engine must be 'auto', 'multirev', 'diffrax' or 'fast', got engine={engine!r}"
        )
    fast_ok = isinstance(formulation, Energy) and type(solver) in methods and controller is None
    if engine in ("fast", "multirev") and not fast_ok:
        raise ValueError(
            f"engine={engine!r} integrates the Energy system with Dopri8 or Vern9 and the PID "
            "controller on rtol/atol; use engine='diffrax' for formulation="
            f"{formulation!r}, solver={solver!r}, controller={controller!r}"
        )
    fast = engine in ("fast", "multirev") or (engine == "auto" and fast_ok)
    multirev = engine == "multirev" or (engine == "auto" and fast_ok)
    defaults = (rtol, atol) == (DEFAULT_RTOL, DEFAULT_ATOL)
    if accuracy is not None:
        if isinstance(accuracy, (str, bytes)) or not 1e-14 <= _as_float(accuracy) < 1e-2:
            raise ValueError(
                f"accuracy must be a relative accuracy between 1e-14 and 1e-2, got "
                f"accuracy={accuracy!r}"
            )
        if not defaults:
            raise ValueError(
                f"give accuracy or rtol/atol, not both (got accuracy={accuracy!r}, "
                f"rtol={rtol!r}, atol={atol!r})"
            )
        if not fast or methods[type(solver)] != "dopri8":
            raise ValueError(
                "accuracy= is calibrated for the fast engine (Energy formulation, Dopri8, "
                "no controller of one's own); use rtol/atol with other settings"
            )
    if fast:
        method = methods[type(solver)]
        if accuracy is not None:
            return FastGeneralRun(
                float(rtol), float(atol), max_steps, method, float(accuracy), multirev=multirev
            )
        if defaults and method == "dopri8":
            return FastGeneralRun(
                float(rtol), float(atol), max_steps, method, DEFAULT_ACCURACY, DEFAULT_RTOL,
                multirev=multirev,
            )  # fmt: skip
        return FastGeneralRun(float(rtol), float(atol), max_steps, method, multirev=multirev)
    if controller is None:
        controller = dfx.PIDController(rtol=rtol, atol=atol)
    return GeneralRun(formulation, solver, controller, max_steps)


def _as_float(x) -> float:
    try:
        return float(x)
    except (TypeError, ValueError):
        return math.nan


def solve_general(
    a: ArrayLike,
    r0: ArrayLike,
    mu: ArrayLike,
    *,
    exhaust_velocity: ArrayLike = math.inf,
    v_inf: ArrayLike = 0.0,
    eccentricity: ArrayLike = 0.0,
    true_anomaly: ArrayLike = 0.0,
    max_propellant_fraction: ArrayLike = 1.0,
    formulation=None,
    solver: dfx.AbstractSolver = dfx.Dopri8(),
    rtol: float = DEFAULT_RTOL,
    atol: float = DEFAULT_ATOL,
    controller: dfx.AbstractStepSizeController | None = None,
    max_steps: int = DEFAULT_MAX_STEPS,
    throw: bool | None = None,
    bucket_size: int | None = None,
    devices: Sequence[jax.Device] | None = None,
    prior_code: Array | None = None,
    engine: str = "auto",
    accuracy: float | None = None,
) -> EscapeResult:
    """The generalised solve in SI units; `escape_jax.solve` dispatches here.

    Validation of `rtol`, `atol`, `max_steps` and `bucket_size` is `solve`'s;
    `prior_code` is its `as_inputs` code of `a, r0, mu` (which knows masked elements).
    `engine` and `accuracy` as in `general_engine`.
    """
    from .._core.defaults import DEFAULT_BUCKET_SIZE
    from .._solve import EscapeSolveError

    a, r0, mu, arrays, input_code = general_inputs(
        a, r0, mu, exhaust_velocity, v_inf, eccentricity, true_anomaly,
        max_propellant_fraction, throw,
    )  # fmt: skip
    shape = a.shape
    if prior_code is not None:
        prior_code = jnp.broadcast_to(prior_code, shape)
        input_code = jnp.where(prior_code != Status.ok, prior_code, input_code)
    raise_now = throw if throw is not None else shape == ()
    if devices is None:
        devices = jax.local_devices()
    if bucket_size is None:
        bucket_size = DEFAULT_BUCKET_SIZE.get(devices[0].platform, 1024)
    max_pf = arrays.pop("max_propellant_fraction")
    # The Cartesian run stops at the largest propellant bound of the batch; each element
    # is then checked against its own (the fraction only grows along a trajectory).
    # Only valid elements count: one NaN bound must not spoil its neighbours' runs.
    bound = 1.0
    if not isinstance(max_pf, jax.core.Tracer) and not isinstance(input_code, jax.core.Tracer):
        valid = np.broadcast_to(np.asarray(input_code) == Status.ok, shape)
        bounds = np.broadcast_to(np.asarray(max_pf, float), shape)[valid]
        bound = float(np.max(bounds)) if bounds.size else 1.0
    form = general_formulation(Energy() if formulation is None else formulation, bound)
    run = general_engine(engine, form, solver, controller, rtol, atol, max_steps, accuracy)

    bad = (input_code != Status.ok).reshape(-1)
    rows = parameters(a, r0, mu, *arrays.values()).reshape(-1, _NP)
    if isinstance(run, FastGeneralRun):
        steps = run.estimated_steps(rows)
    else:
        steps = estimated_steps_general(*(rows[:, i] for i in range(_NP)), form)
    over = jnp.where(bad, False, steps > max_steps)
    skip = bad | over
    dummy = jnp.array([1.0, 0.0, 0.0, 0.0, 0.0])
    work = jnp.where(skip[:, None], dummy, rows)
    concrete = not isinstance(work, jax.core.Tracer)
    if concrete and raise_now and bool(over.any()):
        i = int(jnp.argmax(over))
        raise ValueError(
            f"the parameters (eps, kappa, lam, e0, nu0) = {tuple(np.asarray(rows[i]).tolist())} "
            f"need about {float(steps[i]):,.0f} integrator steps, over the step budget "
            f"max_steps={max_steps:,}; pass max_steps={2 ** math.ceil(math.log2(steps[i])):,}"
        )
    out = dimensionless_general(work, run, bucket_size, devices)

    code = out[:, _COL["code"]].astype(jnp.int32)
    propellant = out[:, _COL["propellant_fraction"]]
    code = jnp.where(
        (code == Status.ok) & (propellant > max_pf.reshape(-1)), Status.propellant_exhausted, code
    )
    status = jnp.where(bad, input_code.reshape(-1), code)
    status = jnp.where(over, Status.budget_exceeded, status).reshape(shape)
    ok = status == Status.ok
    if raise_now:
        if concrete and not bool(ok.all()):
            flat = np.asarray(status).reshape(-1)
            i = int(np.argmax(flat != Status.ok))
            raise EscapeSolveError(
                f"no result for (eps, kappa, lam, e0, nu0) = "
                f"{tuple(np.asarray(rows[i]).tolist())}: {Status(int(flat[i])).message}"
            )
        elif not concrete:
            out = eqx.error_if(out, ~ok.all(), "escape_jax.solve: an element failed")

    def col(name):
        return jnp.where(ok, out[:, _COL[name]].reshape(shape), jnp.nan)

    v0 = jnp.sqrt(mu / r0)
    return EscapeResult(
        eps=jnp.where(input_code != Status.ok, jnp.nan, a * r0**2 / mu),
        path=col("path") * r0,
        radius=col("radius") * r0,
        time=col("time") * r0 / v0,
        delta_v=col("delta_v") * v0,
        revolutions=col("revolutions"),
        flight_path_angle=col("flight_path_angle"),
        status=status.astype(jnp.int32),
        num_steps=out[:, _COL["num_steps"]].reshape(shape).astype(jnp.int32),
        propellant_fraction=col("propellant_fraction"),
    )


def seed_case(a, r0, mu, code, exhaust_velocity, v_inf, eccentricity, true_anomaly):
    """`a, r0, mu, code` broadcast with the new parameters, and where they are the seed's.

    The closed forms (Battin's, the corrected ones) describe constant acceleration from
    a circular orbit to zero energy only: elsewhere they are not applicable. The true
    anomaly does not matter on a circle.
    """
    from .._core.inputs import as_float_array, as_si

    names = ("exhaust_velocity", "v_inf", "eccentricity", "true_anomaly")
    values = (exhaust_velocity, v_inf, eccentricity, true_anomaly)
    c, v, e, _ = (as_float_array(n, as_si(n, x))[0] for n, x in zip(names, values))
    seed = (c == jnp.inf) & (v == 0.0) & (e == 0.0)
    shape = jnp.broadcast_shapes(a.shape, seed.shape)
    a, r0, mu, code, seed = (jnp.broadcast_to(x, shape) for x in (a, r0, mu, code, seed))
    return a, r0, mu, code, seed
