"""The generalised problem's system: the specific energy as the independent variable.

Dimensionless as the problem (`escape_jax._core.problem`): `mu = 1`, lengths in units
of the start radius, speeds of `v0`. Thrust is along the velocity with `a(t) = eps/(1 -
eps kappa t)` (mass `m/m0 = 1 - eps kappa t`). The specific energy `E = v^2/2 - 1/r`
rises monotonically (`dE/dt = a v`), so it replaces time as the independent variable on
the fixed interval `[E0, E1 = lam^2/2]`, normalised to `sigma in [0, 1]`. The
characteristic velocity `w` is a state (`dw/dE = 1/v`), and the rocket equation gives
`a = eps exp(kappa w)`: the same acceleration as `eps/(1 - eps kappa t)` (both say
`m/m0 = exp(-kappa w) = 1 - eps kappa t`), but with no singularity to approach. The
time is a quadrature `dt/dE = 1/(a v)`.

Two forms of the same field: `energy_vector_field` on a stacked state, for
`diffrax.diffeqsolve` (`Energy`), and `energy_field_batched` on a struct-of-arrays
batch with a hand-written tangent and the delta-v replaced by `x = (exp(kappa w) -
1)/kappa`, for the lean batched stepper (`escape_jax._engines`).
"""

import math

import diffrax as dfx
import jax
import jax.numpy as jnp
import numpy as np

from .._core import x64 as _x64  # noqa: F401 (switches JAX to 64-bit floats; see _x64)
from .._core.config import fused
from .formulation import (
    AbstractBatchedFormulation,
    CODE_FAILED,
    CODE_MAX_STEPS,
    code_of,
    CODE_OK,
    CODE_PROPELLANT,
    integrate_from_zero,
    pack,
)


def initial_energy(e0, nu0):
    """`(E0, gamma0)`: energy and flight-path angle at `r = 1` on the initial orbit."""
    p = 1.0 + e0 * jnp.cos(nu0)  # the semi-latus rectum in units of the start radius
    return -(1.0 - e0 * e0) / (2.0 * p), jnp.arctan2(e0 * jnp.sin(nu0), p)


def wrapped(gamma):
    """A flight-path angle in `(-pi, pi]`, as the Cartesian run gives it (`atan2`): a
    steering law can turn the velocity past the vertical and beyond. Exact (the same
    bits) for `|gamma| < pi`, where `round(gamma/(2 pi)) = 0`."""
    return gamma - 2.0 * jnp.pi * jnp.round(gamma / (2.0 * jnp.pi))


def steering_efficiency(steering):
    """The fraction of the thrust that raises the energy, about (`efficiency`): 1 for
    thrust along the velocity (`None`)."""
    return 1.0 if steering is None else steering.efficiency()


def energy_vector_field(sigma, state, args):
    """The system in `sigma = (E - E0)/(E1 - E0)`; `state = (r, theta, gamma, w, t, s)`.

    `args = (eps, kappa, E0, E1 - E0)`, and a steering law after them where the thrust
    is not along the velocity (`steered_terms`).
    """
    eps, kappa, energy0, span, *steering = args
    r, theta, gamma, w, _, _ = state
    energy = energy0 + span * sigma
    inv_r = 1.0 / r
    v2 = 2.0 * (energy + inv_r)
    inv_v = jax.lax.rsqrt(v2)
    inv_a = jnp.exp(-kappa * w) / eps  # 1/a = m/(eps m0) = exp(-kappa w)/eps
    if steering:
        sin_cos = jnp.sin(gamma), jnp.cos(gamma)
        g = steered_terms(steering[0], r, theta, sin_cos, inv_r, inv_v, inv_a)
        return span * jnp.stack(g)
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


def steered_terms(steering, r, theta, sin_cos, inv_r, inv_v, inv_a):
    """`d(r, theta, gamma, w, t, s)/dE` with the thrust at `alpha` from the velocity
    (`steering.relative`): `dE/dt = a v cos(alpha)`, and the thrust's normal part `a
    sin(alpha)` turns the velocity, `v dgamma/dt = a sin(alpha) + (v^2/r - 1/r^2)
    cos(gamma)`. For tangential thrust, the energy system's own equations. `sin_cos`
    is `(sin(gamma), cos(gamma))`."""
    sin_g, cos_g = sin_cos
    cos_a, sin_a = steering.relative(r, theta, 1.0 / inv_v, sin_g, cos_g)
    per = inv_a / cos_a  # dt/dE times v: 1/(a cos(alpha))
    inv_v2 = inv_v * inv_v
    turn = inv_r * (1.0 - inv_r * inv_v2) * cos_g * per + sin_a / cos_a * inv_v2
    return sin_g * per, cos_g * per * inv_r, turn, inv_v / cos_a, per * inv_v, per


class Energy(AbstractBatchedFormulation):
    """Energy as the independent variable, from `E0` to `E1 = lam^2/2`: every problem
    whose energy rises monotonically (every steering law with `energy_rises`)."""

    # Measured with Dopri8 at rtol = atol = 1e-13 (tests/test_general.py checks the
    # budget estimate against the step counts over a sample of the parameter space).
    steps_per_revolution = 16.0
    parameters = ("eps", "kappa", "lam", "e0", "nu0")

    def steers(self, steering):
        return steering is None or steering.energy_rises

    def throttles(self, throttle):
        # The thrust arcs in energy, each coast a jump on Kepler's solution where the law
        # says where it ends: on the fast engines (`escape_jax._engines.arcs`); through
        # diffrax, such a problem is integrated in time (`Cartesian`).
        return throttle is None or throttle.on_at() is not None

    def integrate(self, problem, solver, controller, max_steps, saveat=dfx.SaveAt(t1=True)):
        eps, kappa, lam = (problem.value(n) for n in ("eps", "kappa", "lam"))
        energy0, gamma0 = initial_energy(problem.value("e0"), problem.value("nu0"))
        span = 0.5 * lam * lam - energy0
        y0 = jnp.stack([1.0, 0.0, gamma0, 0.0, 0.0, 0.0])
        args = (eps, kappa, energy0, span)
        if problem.steering is not None:
            args = (*args, problem.steering)
        return integrate_from_zero(
            energy_vector_field, y0, args, 1.0, solver, controller, max_steps, saveat
        )

    def outputs(self, problem, sol):
        kappa = problem.value("kappa")
        r, theta, gamma, w, t, s = sol.ys[-1]
        propellant = -jnp.expm1(-kappa * w)
        code = code_of(sol.result)
        code = jnp.where((code == CODE_OK) & ~(propellant < 1.0), CODE_PROPELLANT, code)
        gamma = wrapped(gamma)
        return pack(s, r, t, w, theta, gamma, propellant, sol.stats["num_steps"], code)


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

    Compiled with multi-output fusion (`config.fused`), the fused kernels share them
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
    """`energy_vector_field` for `rk.integrate`, on a state without the exponential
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


def steered_field_batched(sigma, state, args):
    """`energy_field_batched`'s system, on its state `(r, theta, gamma, x, s)`, for a
    steering law (`args = (eps, kappa, E0, E1 - E0, steering)`, the law's parameters
    `[B]`): `steered_terms`, differentiated by JAX (the tangential law keeps the
    hand-written tangent of `energy_field_batched`). The flight-path angle's sine and
    cosine are XLA's, not `sincos`'s: a law can turn the velocity past the vertical
    (a fixed angle of 1 rad from an eccentric start ends at `gamma = 2.0`)."""
    eps, kappa, energy0, span, steering = args
    r, theta, gamma, x, _ = state
    inv_r = 1.0 / r
    inv_v = jax.lax.rsqrt(2.0 * (energy0 + span * sigma + inv_r))
    grow = 1.0 + kappa * x
    sin_cos = jnp.sin(gamma), jnp.cos(gamma)
    g = steered_terms(steering, r, theta, sin_cos, inv_r, inv_v, 1.0 / (eps * grow))
    # dx/dE = (m0/m) dw/dE: `x = (m0/m - 1)/kappa`, `d(m0/m)/dw = kappa m0/m`.
    return tuple(span * gi for gi in (g[0], g[1], g[2], grow * g[3], g[5]))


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


def energy_outputs(eps, kappa, y, done, steps):
    """The `COLUMNS` of final states `(r, theta, gamma, x, s)` of `energy_field_batched`
    (`[B]` each), `done` whether each got there and `steps` its steps."""
    r, theta, gamma, x, s = y
    w, t, propellant = from_growth(x, eps, kappa)
    finite = jnp.all(jnp.isfinite(jnp.stack(y)), axis=0)
    code = jnp.where(done & finite, CODE_OK, jnp.where(finite, CODE_MAX_STEPS, CODE_FAILED))
    code = jnp.where((code == CODE_OK) & ~(propellant < 1.0), CODE_PROPELLANT, code)
    return pack(s, r, t, w, theta, wrapped(gamma), propellant, steps, code, axis=1)
