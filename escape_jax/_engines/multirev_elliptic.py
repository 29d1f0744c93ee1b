"""The multi-revolution engine for elliptic starts.

`multirev`'s scheme (micro revolutions, macro steps in `u`, a hand-over on a whole
revolution) on the osculating elements of `escape_jax._physics.elements`, for a start
on an eccentric orbit (`e0 > 0`) with thrust along the velocity:

1. **Micro revolutions.** `dX/dk` at `X = (h, ex, ey, x, s)` from six revolutions
   integrated from `X` at `theta = 0` (mod `2 pi`), three forward and three backward,
   with `MICRO_STEPS` fixed Dopri8 steps each, by the central difference of order six on
   their increments, `F = (45 (D1 - D-1) - 9 (D2 - D-2) + (D3 - D-3))/60`. Fixed steps
   in the polar angle resolve a periapsis pass evenly in angle, and every micro
   revolution, whatever its state, evaluates the field at the same angles: their sines
   and cosines are constants of the compiled program. The increments are integrated
   from zero.
2. **Macro steps**: `multirev.macro_integrate`, in `u` with `dk/du = 1/(4 pi A a^2)`
   (`A` the thrust acceleration, `a` the osculating semi-major axis), landing on a
   whole revolution `K` once `A a^2` reaches `HANDOVER`: the state there is the
   physical one at `theta = 2 pi K`, so the phasing of the periapsis passes is kept.
3. **Hand-over** to the energy system's direct integration (`rk.integrate` of
   `energy_field_batched`) from the energy reached to the target, with
   `theta = 2 pi K`.

Where direct integration is cheaper (the estimate `estimated_steps_elliptic` against
the direct engine's), a trajectory is integrated directly from the start.
"""

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .._core import x64 as _x64  # noqa: F401 (switches JAX to 64-bit floats; see _x64)
from .._core.config import fused
from .._physics.elements import (  # noqa: F401 (initial_elements: for the tests too)
    elements_field,
    initial_elements,
    polar_state,
    semi_major_axis,
)
from .._physics.energy import initial_energy
from .._physics.estimates import estimated_revolutions_general, tolerance_for_accuracy_general
from .multirev import circular_handover, energy_tail, Handover, macro_integrate
from .rk import combine, METHODS


MICRO_STEPS = 40
"""Fixed Dopri8 steps per micro revolution."""

REACH = 3
"""Micro revolutions each way per evaluation of `dX/dk` (central difference of order 6)."""

HANDOVER = 4e-4
"""The `A a^2` (thrust over local gravity at the osculating semi-major axis) above which
the direct integration takes over."""

LOOP_STAGES = True
"""Whether a micro step's stages run in a loop (a smaller program) or unrolled."""

MACRO_TOL_FACTOR = 0.01
"""The macro steps' tolerance here, relative to the circular engine's."""

_DOPRI8 = METHODS["dopri8"]
# Central-difference weights of order 6 on D1 - D-1, D2 - D-2, D3 - D-3.
_WEIGHTS = (45.0 / 60.0, -9.0 / 60.0, 1.0 / 60.0)


def _angles(steps: int):
    """`(cos, sin)` of the stage angles of `REACH * steps` forward steps of `2 pi/steps`
    from `theta = 0`, `[REACH * steps, stages]` (the first 12 stages of Dopri8: the
    13th serves only the error estimate)."""
    nodes = np.concatenate([[0.0], _DOPRI8.c[: len(_DOPRI8.a) - 1]])
    theta = (np.arange(REACH * steps)[:, None] + nodes[None, :]) * (2.0 * np.pi / steps)
    return np.cos(theta), np.sin(theta)


def _revolutions(start, eps, kappa, sign, steps: int):
    """Increments after 1 .. `REACH` revolutions from `start` (`[5, B]`) at `theta = 0`,
    forward where `sign` is 1 and backward where it is -1 (`[B]`): `[REACH, 5, B]`."""
    m = _DOPRI8
    h = sign * (2.0 * jnp.pi / steps)
    if fused():
        start = tuple(start[i] for i in range(start.shape[0]))

        def field(x, c, s):
            return elements_field(x, c, sign * s, eps, kappa)
    else:

        def field(x, c, s):
            return jnp.stack(elements_field(x, c, sign * s, eps, kappa))

    def plus(x, d, c=None):  # x + d (+ h c), per component
        if c is None:
            return jax.tree.map(jnp.add, x, d)
        return jax.tree.map(lambda xi, di, ci: xi + di + h * ci, x, d, c)

    def step(d, xs):
        cos, sin = xs
        ks = [field(plus(start, d), cos[0], sin[0])]
        for i, row in enumerate(m.a[:-1]):
            ks.append(field(plus(start, d, combine(row, ks)), cos[i + 1], sin[i + 1]))
        d = jax.tree.map(lambda di, ci: di + h * ci, d, combine(m.b_sol, ks))
        return d, d

    stages = len(m.a)  # the 13th stage serves only the error estimate
    a_matrix = np.zeros((stages, stages))
    for i, row in enumerate(m.a[:-1]):
        a_matrix[i + 1, : len(row)] = row
    b_sol = jnp.asarray(m.b_sol[:stages])

    def looped(d, xs):  # the stages in a loop: one copy of the field in the program
        cos, sin = xs
        base = jnp.stack(plus(start, d)) if fused() else start + d

        def stage(i, ks):
            x = base + h * jnp.einsum("s,snb->nb", jnp.asarray(a_matrix)[i], ks)
            x = tuple(x[j] for j in range(x.shape[0])) if fused() else x
            return ks.at[i].set(jnp.stack(field(x, cos[i], sin[i])))

        ks = jax.lax.fori_loop(0, stages, stage, jnp.zeros((stages,) + base.shape))
        inc = h * jnp.einsum("s,snb->nb", b_sol, ks)
        d = jax.tree.map(jnp.add, d, tuple(inc[j] for j in range(inc.shape[0])) if fused() else inc)
        return d, d

    cos, sin = _angles(steps)
    zero = jax.tree.map(jnp.zeros_like, start)
    body = looped if LOOP_STAGES else step
    _, ds = jax.lax.scan(body, zero, (jnp.asarray(cos), jnp.asarray(sin)))
    ends = np.arange(1, REACH + 1) * steps - 1
    return jnp.stack([jnp.stack(jax.tree.map(lambda d: d[j], ds)) for j in ends])


def revolution_rate(state, eps, kappa, steps: int | None = None):
    """`dX/dk` at `state` (`[5, B]`, at `theta = 0`) from `2 REACH` micro revolutions of
    `steps` steps each (default `MICRO_STEPS`)."""
    steps = MICRO_STEPS if steps is None else steps
    batch = state.shape[1]
    both = jnp.concatenate([state, state], axis=1)  # forward and backward in one scan
    sign = jnp.concatenate([jnp.full(batch, 1.0), jnp.full(batch, -1.0)])
    d = _revolutions(both, jnp.concatenate([eps, eps]), jnp.concatenate([kappa, kappa]), sign,
                     steps)  # fmt: skip
    fwd, bwd = d[:, :, :batch], d[:, :, batch:]
    return sum(wj * (fwd[j] - bwd[j]) for j, wj in enumerate(_WEIGHTS))


def _acceleration(state, eps, kappa):
    return eps * (1.0 + kappa * state[3])


def _time_scale(state, eps, kappa):
    """Revolutions over which `a` changes by its own size, about: `1/(4 pi A a^2)`."""
    a = semi_major_axis(state[0], state[1], state[2])
    return 1.0 / (4.0 * jnp.pi * _acceleration(state, eps, kappa) * a * a)


def elliptic_handover(rows: tuple, where, macro_tol, max_macro_steps: int) -> Handover:
    """The macro phase from the starts `where` (`[B]` bool; eccentric or not), to a
    whole revolution `K` where `A a^2` reaches `HANDOVER`; the other lanes, and those
    at the hand-over ratio from the start, start at the start (`sigma0 = 0`)."""
    eps, kappa, lam, e0, nu0 = rows
    energy0, gamma0 = initial_energy(e0, nu0)
    span = 0.5 * lam * lam - energy0
    zero = jnp.zeros_like(eps)
    start = jnp.stack([*initial_elements(e0, nu0, zero), zero, zero])
    macro = macro_integrate(
        eps,
        macro_tol,
        max_macro_steps,
        kappa=kappa,
        where=where,
        start=start,
        rate=revolution_rate,
        time_scale=_time_scale,
        handover=HANDOVER,
        below=np.inf,
    )
    h, ex, ey, x, s = macro.state
    took = macro.revolutions > 0.0
    r, gamma, energy = polar_state(h, ex, ey)
    sigma0 = jnp.where(took, (energy - energy0) / span, 0.0)
    sigma0 = jnp.where(macro.ok, sigma0, 1.0)  # a failed macro phase: no direct steps
    y0 = (
        jnp.where(took, r, 1.0),
        2.0 * jnp.pi * macro.revolutions,
        jnp.where(took, gamma, gamma0),
        jnp.where(took, x, 0.0),
        jnp.where(took, s, 0.0),
    )
    micro = macro.evaluations * (2 * REACH * MICRO_STEPS)
    return Handover(sigma0, y0, micro, macro.ok)


def tail_tolerance(rows: tuple, handover: Handover, accuracy, ceiling):
    """The tolerance law of the direct part (`tolerance_for_accuracy_general`) on the
    revolutions it flies: the problem from the hand-over state, rescaled to its radius
    (`eps' = A r^2`, the eccentricity and true anomaly there)."""
    eps, kappa, lam, _, _ = rows
    r, _, gamma, x, _ = handover.y0
    energy0, _ = initial_energy(rows[3], rows[4])
    energy = energy0 + (0.5 * lam * lam - energy0) * handover.sigma0
    # At r: p = r^2 v^2 cos^2(gamma) and e cos(nu) = p/r - 1, e sin(nu) = (p/r) tan(gamma).
    v2 = 2.0 * (energy + 1.0 / r)
    p_r = r * v2 * jnp.cos(gamma) ** 2
    e = jnp.hypot(p_r - 1.0, p_r * jnp.tan(gamma))
    nu = jnp.arctan2(p_r * jnp.tan(gamma), p_r - 1.0)
    a_r2 = eps * (1.0 + kappa * x) * r * r
    return tolerance_for_accuracy_general(a_r2, kappa, lam, e, nu, accuracy, ceiling)


def multirev_eccentric(
    rows: tuple,
    where,
    rtol,
    atol,
    max_steps: int,
    macro_tol,
    method: str = "dopri8",
    max_macro_steps: int = 4096,
    accuracy=None,
    ceiling=1e-6,
    circular: bool = True,
) -> Float[Array, "batch 9"]:
    """The generalised problem with macro steps from circular and eccentric starts;
    `rows` the five parameters `(eps, kappa, lam, e0, nu0)`, `[B]` each.

    Circular starts below `MACRO_BELOW` take `multirev.circular_handover`'s macro phase
    (as in `multirev_general`, with the same numbers), the eccentric starts of `where`
    this module's; one direct integration of the energy system then carries every lane
    to the target. `rtol`, `atol` (`[B]` or scalars) are the direct integration's; with
    `accuracy`, the eccentric lanes' direct part gets `tail_tolerance` instead.
    `circular=False` (static) leaves the circular macro phase out of the compiled
    program, for buckets where no lane takes it.
    """
    e0 = rows[3]
    pick = where & (e0 > 0.0)
    elliptic = elliptic_handover(rows, pick, macro_tol * MACRO_TOL_FACTOR, max_macro_steps)
    if circular:
        others = circular_handover(rows, macro_tol, max_macro_steps)
    else:  # the lanes not picked start at the start in `elliptic` too
        others = elliptic._replace(evaluations=jnp.zeros_like(e0), ok=e0 == e0)
    if accuracy is not None:
        tail = jax.lax.stop_gradient(tail_tolerance(rows, elliptic, accuracy, ceiling))
        rtol = jnp.where(pick, tail, rtol)
        atol = jnp.where(pick, tail, atol)

    def choose(a, b):
        return jax.tree.map(lambda ai, bi: jnp.where(pick, ai, bi), a, b)

    handover = Handover(
        choose(elliptic.sigma0, others.sigma0),
        choose(elliptic.y0, others.y0),
        elliptic.evaluations + others.evaluations,
        elliptic.ok & others.ok,
    )
    return energy_tail(rows, handover, rtol, atol, max_steps, method)


def _revolutions_and_steps(rows: tuple):
    """`(N, micro and direct steps here, direct steps)`: the revolutions to the target
    (`estimated_revolutions_general`) and what each way is measured to take at the
    default accuracy (1e-9).

    Measured from perigee starts at e0 = 0.2, 0.5 and 0.7265 (eps 1e-5 .. 3e-7, Isp
    2000 s, C3 = 1 km^2/s^2; benchmarks/bench_gto.py): the macro path takes about
    `6300 ln N - 8000` steps (25,900 at N = 318, 64,200 at N = 79,745), the direct
    engine `35 + 100 e0^2` a revolution (84-102 at e0 = 0.7265, 35-47 at 0.2; more at
    larger N, where the tolerance law tightens).
    """
    eps, kappa, lam, e0, nu0 = rows
    revs = estimated_revolutions_general(eps, kappa, lam, e0, nu0)
    macro = 6300.0 * jnp.log(revs) - 8000.0
    return revs, macro, (35.0 + 100.0 * e0 * e0) * revs


def estimated_steps_elliptic(rows: tuple) -> Array:
    """A conservative estimate of the steps (micro and direct) of a start through this
    engine at the default tolerances: 1.5 times the measured law of
    `_revolutions_and_steps`, and at least 20,000."""
    _, macro, _ = _revolutions_and_steps(rows)
    return jnp.maximum(1.5 * macro, 20_000.0)


def takes_elliptic(rows: tuple) -> Array:
    """Which trajectories take macro steps: eccentric starts where the macro path is
    measured cheaper than direct integration (`_revolutions_and_steps`) and whose
    start is well below the hand-over ratio (`A a^2 < HANDOVER / 4`)."""
    eps, kappa, lam, e0, nu0 = rows
    _, macro, direct = _revolutions_and_steps(rows)
    h, ex, ey = initial_elements(e0, nu0, jnp.zeros_like(eps))
    a = semi_major_axis(h, ex, ey)
    return (e0 > 0.0) & (e0 < 1.0) & (macro < direct) & (eps * a * a < HANDOVER / 4.0)
