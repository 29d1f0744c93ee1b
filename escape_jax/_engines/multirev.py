"""The multi-revolution engine: a cost that does not grow with the revolutions.

At a small local thrust ratio `eps r^2` the spiral is a slowly deforming Kepler orbit.
With the polar angle `theta` as the independent variable every revolution spans exactly
`2 pi`, and the map `Phi` that carries the state over one revolution is the identity plus
a small smooth change. The states at `theta = 2 pi k` then lie on a smooth curve `X(k)`,
the flow of an autonomous field `dX/dk = F(X)` (the logarithm of `Phi`). This engine
integrates that curve with macro steps of many revolutions, in the spirit of the
multi-revolution methods of orbit computation (Mace and Thomas, Astron. J. 65, 1960;
Chartier, Makazaga, Murua and Vilmart, Numer. Math. 128, 2014):

1. **Micro revolutions.** `F(X)` is estimated from four revolutions integrated from `X`
   with a fixed-step Dopri8 (`MICRO_STEPS` steps a revolution), two forward and two
   backward, by the central difference of order four on their increments,
   `F = (8 (D1 - D-1) - (D2 - D-2)) / 12`, whose error is `(1/30) X^(5)`: each
   `k`-derivative carries a factor of the order of `4 pi eps r^2`, so the estimate is
   good to about `(4 pi eps r^2)^4 / 30` relative. The increments are integrated from
   zero (the state is the start plus the increment), so that the small change of a
   revolution keeps its own digits rather than those left over from the full state.
2. **Macro steps.** `X(k)` is integrated by Dormand-Prince 8(7), with the error
   estimate of the embedded pair, in `u` with `dk/du = 1/(4 pi eps r^2)` (about
   `ln r`: in `k` the curve runs into the escape singularity, in `u` it is nearly
   exponential), and a last step in `k` lands on a whole revolution `K`: the state
   there is the physical one at `theta = 2 pi K`, so the phase of the free oscillation
   (the small eccentricity the spiral carries) is never averaged away, and the ripple
   of the outputs with eps survives.
3. **Hand-over.** Once `eps r^2` exceeds `HANDOVER` (about 400 revolutions before
   escape), the state goes to the direct integration of the seed's arc-length system
   (`rk.integrate`), from the exact path reached to the exact escape path
   `S = 1/(2 eps)`, with `theta = 2 pi K`.

The state of the macro integration is `X = (r, y, t, q)`: radius, `y = sin(gamma)` of
the flight-path angle, time and `q = r v^2 - 1`. `q` (zero on a circular orbit)
replaces the energy `E = (q - 1)/(2 r)`: `dgamma/dtheta = q/(q + 1)` then has no
cancellation of nearly equal terms (written in `E`, it is `1 - 1/(r v^2)`, whose
rounding is as large as the change of `gamma` over a revolution at small eps). With
the characteristic velocity `w` and the path `s` added and `a = eps exp(kappa w)`, the
same field covers a finite exhaust velocity (the rocket equation, as in the energy system):
`multirev_general` runs the generalised problem from circular starts, handing over to
the energy formulation, which also carries it to a target energy `lam^2/2 > 0`.
Elliptic starts take the same macro loop on osculating elements
(`multirev_elliptic`) where that is cheaper than direct integration; `multirev_engine`
holds the engine that routes each trajectory (`MultirevEngine`).

Everything is a pure JAX function of eps: `jax.jvp` goes through the while loops and
scans (the step sizes are not differentiated, as in diffrax), and `_solve`'s custom JVP
rule makes `jax.grad` work on top.
"""

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jaxtyping import Array, Bool, Float

from .._core import x64 as _x64  # noqa: F401 (switches JAX to 64-bit floats; see _x64)
from .._core.config import fused
from .._physics.arclength import arc_length_outputs, arc_length_parts
from .._physics.energy import (
    energy_field_batched,
    energy_outputs,
    growth_from_delta_v,
    initial_energy,
)
from .._physics.formulation import CODE_FAILED, CODE_MAX_STEPS, CODE_OK
from .._physics.theta import theta_field
from .rk import combine, integrate, METHODS, rms, step_factor


MICRO_STEPS = 8
"""Fixed Dopri8 steps per micro revolution. In theta the near-circular spiral is smooth
and nearly sinusoidal: at eps = 1e-6, 1e-7 and 1e-8 the escape values with 8 steps
came out within 4e-11 of the long-double reference (with 12 and 16 steps within
1e-11; with 6 steps, 6e-10). Their truncation gives the free oscillation a spurious
rate of about 5e-8 per revolution, which limits the macro steps by stability once they
span some 1e8 revolutions: below eps of about 1e-11 the cost grows like 1/eps again."""

HANDOVER = 1e-4
"""The local thrust ratio `eps r^2` above which the direct integration takes over."""

MACRO_BELOW = 5e-5
"""The eps below which a trajectory takes macro steps. Measured on buckets of 16 with
the defaults, against direct integration: 5.9x faster at eps = 1e-5, 1.8x at 3e-5,
1.3x at 5e-5, equal at 1e-4. At and above it the trajectory is integrated directly
from the start. (Where the engines meet, the outputs step by about their error, 1e-11
relative: not at a round number such as 1e-4, which differences would straddle.)"""

MICRO_REVOLUTIONS = 4
"""Revolutions integrated per evaluation of `dX/dk` (two forward, two backward)."""

DEFAULT_MACRO_TOL = 1e-10
"""Default tolerance (relative, and absolute on the small angle and `q`) of a macro step.
With it the escape values at eps = 1e-6 .. 1e-8 came out within 4e-11 of the reference
(1e-11 with a tolerance of 1e-12, for 25-30% more micro revolutions)."""

MAX_MACRO_STEPS = 4096
"""The least budget of macro steps per trajectory (a few hundred is usual); a larger
step budget lifts it (`macro_budget`)."""

_DOPRI8 = METHODS["dopri8"]  # the micro steps' tableau and the macro steps' pair
_FACTORMAX = 5.0  # the macro steps grow by at most this factor after an accepted one
_FIRST_STEP = 0.05  # the first macro step in u (about ln r)


def macro_budget(max_steps: int) -> int:
    """The macro steps a trajectory may take under the step budget `max_steps`: as many
    as `max_steps` micro steps pay for (each macro step evaluates `dX/dk` up to 13 times,
    `MICRO_REVOLUTIONS * MICRO_STEPS` micro steps each), and at least `MAX_MACRO_STEPS`.

    Below eps of about 1e-11 the macro steps are limited by stability and their number
    grows like `1/eps` (measured: 2.79 million micro steps at 3e-14, about 6,700
    macro steps; 8.27 million at 1e-14, about 19,900): raising `max_steps` then
    raises this budget with it, as the message of `Status.max_steps_reached` says.
    """
    per_step = (len(_DOPRI8.a)) * MICRO_REVOLUTIONS * MICRO_STEPS
    return max(MAX_MACRO_STEPS, int(max_steps) // per_step)


def _revolutions(start, eps, kappa, h):
    """Increments after one and two revolutions from `start`, steps `h` (`[B]`, signed).

    On a tuple of `[B]` components when compiled with multi-output fusion, else on the
    stacked `[n, B]` (`rk._layout`); `start` and the results are stacked.
    """
    m = _DOPRI8
    if fused():
        start = tuple(start[i] for i in range(start.shape[0]))
        field = functools.partial(theta_field, eps=eps, kappa=kappa)
    else:
        field = lambda x: jnp.stack(theta_field(x, eps, kappa))  # noqa: E731

    def plus(x, d, c=None):  # x + d (+ h c), per component
        if c is None:
            return jax.tree.map(jnp.add, x, d)
        return jax.tree.map(lambda xi, di, ci: xi + di + h * ci, x, d, c)

    def step(carry, i):
        d, one = carry
        ks = [field(plus(start, d))]
        for row in m.a[:-1]:  # the last stage serves only the error estimate and FSAL
            ks.append(field(plus(start, d, combine(row, ks))))
        d = jax.tree.map(lambda di, ci: di + h * ci, d, combine(m.b_sol, ks))
        last = i == MICRO_STEPS - 1
        return (d, jax.tree.map(lambda di, oi: jnp.where(last, di, oi), d, one)), None

    zero = jax.tree.map(jnp.zeros_like, start)
    (two, one), _ = jax.lax.scan(step, (zero, zero), jnp.arange(2 * MICRO_STEPS))
    return jnp.stack(one), jnp.stack(two)


def revolution_rate(state, eps, kappa=None):
    """`dX/dk` at `state` (`[n, B]`), from four micro revolutions about it."""
    batch = state.shape[1]
    both = jnp.concatenate([state, state], axis=1)  # forward and backward in one scan
    h = jnp.concatenate([jnp.full(batch, 1.0), jnp.full(batch, -1.0)]) * (2 * jnp.pi / MICRO_STEPS)

    def twice(x):
        return None if x is None else jnp.concatenate([x, x])

    one, two = _revolutions(both, twice(eps), twice(kappa), h)
    d1, m1 = one[:, :batch], one[:, batch:]
    d2, m2 = two[:, :batch], two[:, batch:]
    return (8.0 * (d1 - m1) - (d2 - m2)) / 12.0


class MacroResult(NamedTuple):
    state: Float[Array, "n batch"]
    revolutions: Float[Array, " batch"]  # whole revolutions K flown by macro steps
    evaluations: Float[Array, " batch"]  # evaluations of dX/dk
    ok: Bool[Array, " batch"]  # within the macro step budget, and finite


def _time_scale(state, eps, kappa=None):
    """Revolutions over which `r` changes by its own size: `1/(4 pi a r^2)`."""
    r = state[0]
    a = eps if kappa is None else eps * jnp.exp(kappa * state[4])
    return 1.0 / (4.0 * jnp.pi * a * r * r)


def macro_integrate(
    eps,
    tol,
    max_macro_steps=MAX_MACRO_STEPS,
    kappa=None,
    where=None,
    start=None,
    *,
    rate=revolution_rate,
    time_scale=_time_scale,
    handover=HANDOVER,
    below=MACRO_BELOW,
) -> MacroResult:
    """The spiral from the circular orbit `r = 1` to the hand-over, in macro steps.

    The curve `X(k)` runs into the escape singularity (`r` grows like `(k* - k)^(-1/2)`),
    so steps in `k` would have to shrink with the distance to it. The macro steps are
    taken instead in `u`, with `dk/du = g(X) = 1/(4 pi eps r^2)` (the time scale of `r`,
    so that `u` is about `ln r`): in `u` the state is close to exponential, and an
    8th-order step spans about 0.2 in `ln r`. The revolution count `k` is a state of its
    own. Once the hand-over ratio is reached, one last step in `k` itself (of less than
    a revolution) lands on the next whole revolution `K`, where the state is the
    physical one at `theta = 2 pi K`.

    With `kappa` (`[B]`), the mass flow of a finite exhaust velocity: the state gains
    `w` and `s` and the acceleration is `eps exp(kappa w)`. `where` (`[B]` bool) limits
    the macro steps to those lanes (besides eps below `MACRO_BELOW`); the others keep
    the start state, with `k = 0`. `start` (`[n, B]`) is the start state, by default
    the circle `r = 1` with the rest zero: given as functions of the inputs, it carries
    their tangents (a circular start's derivatives with respect to its eccentricity).

    Another system of the same shape (`multirev_elliptic`'s) passes its own `rate(x,
    eps, kappa)` (`dX/dk`), `time_scale(x, eps, kappa)` (`dk/du`, the revolutions over
    which its slow variables change by their own size: the local ratio is `1/(4 pi
    time_scale)`), `handover` (the local ratio of the hand-over) and `below` (the eps
    below which a trajectory takes macro steps).
    """
    m = _DOPRI8
    batch = eps.shape[0]
    n = 4 if kappa is None else 6
    x0 = jnp.zeros((n, batch)).at[0].set(1.0) if start is None else start

    def local_ratio(x):
        if time_scale is not _time_scale:
            return 1.0 / (4.0 * jnp.pi * time_scale(x, eps, kappa))
        a = eps if kappa is None else eps * jnp.exp(kappa * x[4])
        return a * x[0] * x[0]

    active0 = eps < below
    if where is not None:
        active0 = active0 & where
    zeros = jnp.zeros(batch)

    def cond(carry):
        it, *_, active, _ = carry
        return (it < max_macro_steps) & jnp.any(active)

    stages = len(m.a) + 1
    a_matrix = jnp.zeros((stages, stages))
    for i, row in enumerate(m.a):
        a_matrix = a_matrix.at[i + 1, : len(row)].set(row)
    b_sol, b_err = jnp.asarray(m.b_sol), jnp.asarray(m.b_err)

    def body(carry):
        it, k, du, x, f_first, landing, active, evals = carry
        # Normal steps: `du` in u, rates F g and g. The landing step: `ceil(k) - k` in k.
        h = jnp.where(landing, jnp.ceil(k) - k, du)

        def g(xi):
            return jnp.where(landing, 1.0, time_scale(xi, eps, kappa))

        def stage(i, state):  # one copy of the micro revolutions in the compiled loop
            fs, gs = state
            w = a_matrix[i][:, None] * gs  # the stage's weights times g at each stage
            xi = x + h * jnp.einsum("sb,snb->nb", w, fs)
            return fs.at[i].set(rate(xi, eps, kappa)), gs.at[i].set(g(xi))

        # The first stage is the last of the step before (FSAL), except on the first step.
        fs = jnp.zeros((stages,) + x.shape).at[0].set(f_first)
        gs = jnp.zeros((stages, batch)).at[0].set(g(x))
        fs, gs = jax.lax.fori_loop(jnp.where(it == 0, 0, 1), stages, stage, (fs, gs))
        x1 = x + h * jnp.einsum("s,sb,snb->nb", b_sol, gs, fs)
        k1 = k + h * jnp.einsum("s,sb->b", b_sol, gs)
        k1 = jnp.where(landing, jnp.ceil(k), k1)  # exactly, not to rounding
        err = h * jnp.einsum("s,sb,snb->nb", b_err, gs, fs)
        err = jnp.concatenate([err, h[None] * jnp.einsum("s,sb->b", b_err, gs)[None]])
        size = jnp.maximum(
            jnp.abs(jnp.concatenate([x, k[None]])), jnp.abs(jnp.concatenate([x1, k1[None]]))
        )
        scaled = rms(err / (tol * (1.0 + size)))
        scaled = jax.lax.stop_gradient(scaled)
        keep = (scaled < 1.0) | landing  # a step of under a revolution: error ~ eps^5
        factor = step_factor(scaled, keep, m.error_order, _FACTORMAX)
        accept = keep & active
        x = jnp.where(accept, x1, x)
        k = jnp.where(accept, k1, k)
        f_first = jnp.where(accept, fs[-1], fs[0])
        evals = evals + jnp.where(active, stages - jnp.where(it == 0, 0, 1), 0)
        active = active & ~(accept & landing)
        landing = landing | (accept & (local_ratio(x) >= handover))
        du = jax.lax.stop_gradient(jnp.where(active & ~landing, du * factor, du))
        return it + 1, k, du, x, f_first, landing, active, evals

    du0 = jnp.full(batch, _FIRST_STEP)
    init = (0, zeros, du0, x0, jnp.zeros_like(x0), zeros > 1, active0, zeros)
    _, k, _, x, _, _, active, evals = jax.lax.while_loop(cond, body, init)
    return MacroResult(x, k, evals, ~active & jnp.all(jnp.isfinite(x), axis=0))


def estimated_steps_multirev(eps) -> Array:
    """A conservative estimate of the steps (micro and direct) at the default tolerances.

    The macro steps grow with `ln(r_K)`, `r_K = sqrt(HANDOVER / eps)` the radius at the
    hand-over: measured, about 40 evaluations of `dX/dk` per unit of `ln(r_K)` plus 50
    (92 at eps = 1e-5, 222 at 1e-8), each of `MICRO_REVOLUTIONS * MICRO_STEPS` steps;
    estimated as 100 per unit plus 150. Below eps of about 1e-11 the macro steps are
    limited by stability instead (see `MICRO_STEPS`), and the micro steps grow like
    `1/eps`: measured 81,600 at 1e-12, 268,000 at 3e-13 and 808,000 at 1e-13, estimated
    as `1e5 * 1e-12 / eps` more. The direct part flies the last `1/(8 pi HANDOVER)`
    revolutions (about 400) at up to 16 steps each.
    """
    eps = jnp.asarray(eps)
    log_r = 0.5 * jnp.log(jnp.maximum(HANDOVER / eps, 1.0))
    macro = eps < MACRO_BELOW
    evaluations = jnp.where(macro, 100.0 * log_r + 150.0, 0.0)
    stability = jnp.where(macro, 1e5 * 1e-12 / eps, 0.0)
    direct = 16.0 * (1.0 / (8.0 * jnp.pi * jnp.where(macro, HANDOVER, eps)) + 1.0) + 100.0
    return evaluations * (MICRO_REVOLUTIONS * MICRO_STEPS) + stability + direct


def multirev_solve(
    eps: Float[Array, " batch"],
    rtol,
    atol,
    max_steps: int,
    macro_tol: float = DEFAULT_MACRO_TOL,
    method: str = "dopri8",
    max_macro_steps: int = MAX_MACRO_STEPS,
) -> Float[Array, "batch 7"]:
    """Dimensionless escape values for a batch of eps, in the order of `COLUMNS`.

    `rtol`, `atol` (scalars, `[B]`, or functions of `(eps, r)` at the hand-over) are the
    direct integration's tolerances after the hand-over; `macro_tol` the macro steps'.
    Trajectories with eps >= `MACRO_BELOW` are integrated directly from the start,
    exactly as by `fast.fast_solve`.
    """
    macro = macro_integrate(eps, macro_tol, max_macro_steps)
    r, y, t, q = macro.state
    if callable(rtol):  # tolerances that depend on where the hand-over came
        rtol, atol = rtol(eps, r), atol(eps, r)
    # The arc-length system's sigma = s/S = 2 eps s = 2 E + 1, with E = (q - 1)/(2 r).
    # A lane whose macro phase failed starts at the end: no direct steps, its status set
    # from `macro.ok` below.
    sigma0 = jnp.where(macro.ok, (r + q - 1.0) / r, 1.0)
    y0 = (r, y, t, 2.0 * jnp.pi * macro.revolutions)
    y, done, direct_steps = integrate(
        arc_length_parts, sigma0, y0, eps, rtol, atol, max_steps, method
    )
    radius, yy, time, theta = y
    code, steps = _code_and_steps(jnp.stack(y), done, direct_steps, macro)
    return arc_length_outputs(eps, radius, yy, time, theta, steps, code, axis=1)


def _code_and_steps(y, done, direct_steps, macro: MacroResult):
    """The status code of the whole integration, and its steps (micro and direct)."""
    finite = jnp.all(jnp.isfinite(y), axis=0)
    done = done & macro.ok
    code = jnp.where(done & finite, CODE_OK, jnp.where(finite, CODE_MAX_STEPS, CODE_FAILED))
    return code, direct_steps + macro.evaluations * (MICRO_REVOLUTIONS * MICRO_STEPS)


def multirev_general(
    rows: tuple,
    rtol,
    atol,
    max_steps: int,
    macro_tol: float = DEFAULT_MACRO_TOL,
    method: str = "dopri8",
    max_macro_steps: int = MAX_MACRO_STEPS,
) -> Float[Array, "batch 9"]:
    """The generalised problem with macro steps; `rows` the five parameters `(eps,
    kappa, lam, e0, nu0)`, `[B]` each.

    Circular starts (`e0 = 0`) with eps below `MACRO_BELOW` take macro steps with the
    mass flow of `kappa` until the local ratio `a r^2` reaches `HANDOVER`; the energy
    formulation (its batched field) then goes from
    the energy reached, `E = (q - 1)/(2 r)`, to the target `lam^2/2`, from
    `theta = 2 pi K`. Elliptic starts are integrated directly from the start here
    (`multirev_elliptic.multirev_eccentric` gives them macro steps). The outputs are
    those of the fast engine, in the order of `COLUMNS`.
    """
    handover = circular_handover(rows, macro_tol, max_macro_steps)
    return energy_tail(rows, handover, rtol, atol, max_steps, method)


class Handover(NamedTuple):
    """Where a macro phase hands a trajectory over to the energy system's direct
    integration: from `sigma0` with the state `y0 = (r, theta, gamma, x, s)`."""

    sigma0: Float[Array, " batch"]
    y0: tuple
    evaluations: Float[Array, " batch"]  # micro steps, in fact (see `circular_handover`)
    ok: Bool[Array, " batch"]


def circular_handover(rows: tuple, macro_tol, max_macro_steps: int) -> Handover:
    """`multirev_general`'s macro phase from circular starts (`e0 = 0`); the other
    lanes start at the start, `sigma0 = 0`. `evaluations` counts micro steps."""
    eps, kappa, lam, e0, nu0 = rows
    energy0, gamma0 = initial_energy(e0, nu0)
    span = 0.5 * lam * lam - energy0
    # The start as functions of the inputs (at e0 = 0: r = 1, y = 0, q = 1 + 2 E0 = 0),
    # so that the tangents of e0 and nu0 enter the macro phase.
    zero = jnp.zeros_like(eps)
    start = jnp.stack([zero + 1.0, jnp.sin(gamma0), zero, 1.0 + 2.0 * energy0, zero, zero])
    macro = macro_integrate(
        eps, macro_tol, max_macro_steps, kappa=kappa, where=e0 == 0.0, start=start
    )
    r, y, _, q, w, s = macro.state
    took = macro.revolutions > 0.0
    energy = (q - 1.0) / (2.0 * r)
    sigma0 = jnp.where(took, (energy - energy0) / span, 0.0)
    sigma0 = jnp.where(macro.ok, sigma0, 1.0)  # a failed macro phase: no direct steps
    gamma = jnp.where(took, jnp.arcsin(y), gamma0)
    # The direct state (r, theta, gamma, x, s): the macro phase's time is left behind,
    # the direct one's is that of `x` at the end (the rocket equation).
    y0 = (r, 2.0 * jnp.pi * macro.revolutions, gamma, growth_from_delta_v(w, kappa), s)
    micro = macro.evaluations * (MICRO_REVOLUTIONS * MICRO_STEPS)
    return Handover(sigma0, y0, micro, macro.ok)


def energy_tail(rows: tuple, handover: Handover, rtol, atol, max_steps: int, method: str):
    """The energy system's direct integration from the hand-over to the target, and the
    outputs in the order of `COLUMNS` (steps: direct and micro)."""
    eps, kappa, lam, e0, nu0 = rows
    energy0, _ = initial_energy(e0, nu0)
    span = 0.5 * lam * lam - energy0
    y1, done, direct_steps = integrate(
        energy_field_batched,
        handover.sigma0,
        handover.y0,
        (eps, kappa, energy0, span),
        rtol,
        atol,
        max_steps,
        method,
    )
    steps = direct_steps + handover.evaluations
    return energy_outputs(eps, kappa, y1, done & handover.ok, steps)
