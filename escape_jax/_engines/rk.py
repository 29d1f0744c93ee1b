"""The lean batched Runge-Kutta stepper that the fast and multi-revolution engines share.

diffrax is the integrator of record. This is the same method written for the batch:
an explicit Runge-Kutta pair with the tableau of a diffrax solver (`Dopri8`, Dormand-
Prince 8(7), FSAL; or `Vern9`, Verner's 9(8), `tableaus.py`, not FSAL), diffrax's error
norm (RMS of `err / (atol + rtol max(|y0|, |y1|))`), its I-controller (safety 0.9,
factors clipped to [1, 10] after an accepted step and [0.2, 0.9] after a rejected one,
exponent 1/order: 1/8, 1/9), its initial step selection (Hairer, Norsett & Wanner,
Sec. II.4) and its FSAL reuse where the pair has it, but on a struct-of-arrays state
(components of `[B]` trajectories; `_layout` picks a tuple or a stacked `[n, B]`) with
one step size per trajectory and none of the generic loop's bookkeeping.
Each trajectory takes the steps diffrax would take for it alone, up to rounding (which
can flip a step's acceptance: the counts differ by up to 2 in about 300 steps); the test
suite and `benchmarks/` check the agreement.

It differentiates in forward mode (`lax.while_loop` supports `jvp`), with the vector
field's hand-written tangent; one custom JVP rule above every engine
(`escape_jax._engines.derivative`) makes `jax.grad` work too. As in diffrax, the
step-size control is not differentiated.
"""

from typing import NamedTuple

import diffrax as dfx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .._core import x64 as _x64  # noqa: F401 (switches JAX to 64-bit floats; see _x64)
from .._core.config import fused
from .._physics.tableaus import Vern9


class _Method(NamedTuple):
    a: list  # rows 2..s of the lower triangle
    c: np.ndarray
    b_sol: np.ndarray
    b_err: np.ndarray
    error_order: float  # diffrax's `solver.error_order(terms)` for an ODE
    fsal: bool


def _method(solver: dfx.AbstractERK) -> _Method:
    tableau = solver.tableau
    m = _Method(
        a=[np.asarray(row, dtype=np.float64) for row in tableau.a_lower],
        c=np.asarray(tableau.c, dtype=np.float64),
        b_sol=np.asarray(tableau.b_sol, dtype=np.float64),
        b_err=np.asarray(tableau.b_error, dtype=np.float64),
        error_order=float(solver.error_order(dfx.ODETerm(lambda t, y, args: y))),
        fsal=bool(tableau.fsal),
    )
    assert not m.fsal or m.b_sol[-1] == 0.0
    return m


# The solvers the fast engine runs, by name; `_solve` maps a diffrax solver to its name.
METHODS = {"dopri8": _method(dfx.Dopri8()), "vern9": _method(Vern9())}
_SAFETY, _FACTORMIN = 0.9, 0.2
FACTORMAX = 10.0
"""The largest growth of a step after an accepted one (diffrax's default)."""


def step_factor(scaled, keep, error_order: float, factormax: float = FACTORMAX):
    """The I-controller of every adaptive loop here: the factor the next step is scaled
    by, from the scaled error norm `scaled` (accepted where `keep`), clipped to
    `[1, factormax]` after an accepted step and `[0.2, 0.9]` after a rejected one, and
    0.2 where the error is not finite."""
    factor = jnp.clip(
        _SAFETY * (1.0 / scaled) ** (1.0 / error_order),
        jnp.where(keep, 1.0, _FACTORMIN),
        jnp.where(keep, factormax, _SAFETY),
    )
    return jnp.where(jnp.isfinite(scaled), factor, _FACTORMIN)


def combine(coeffs, ks):
    # sum_j coeffs[j] ks[j] over the nonzero coefficients, on states of either layout.
    out = None
    for coeff, k in zip(coeffs, ks):
        if coeff != 0.0:
            term = jax.tree.map(lambda x: float(coeff) * x, k)
            out = term if out is None else jax.tree.map(jnp.add, out, term)
    return out


def _sum_squares(x):  # per trajectory, over the components of either layout
    if isinstance(x, tuple):
        return sum(c * c for c in x)
    return jnp.sum(x * x, axis=0)


def rms(x):  # diffrax's default norm, per trajectory (over the state axis 0)
    return jnp.sqrt(jnp.mean(x * x, axis=0))


def _initial_step(field, sigma0, f0, y0, args, rtol, atol, error_order):
    n = len(y0)

    def rms(x):
        return jnp.sqrt(_sum_squares(x) / n)

    def ratio(x):
        return jax.tree.map(lambda xi, yi: xi / (atol + jnp.abs(yi) * rtol), x, y0)

    d0, d1 = rms(ratio(y0)), rms(ratio(f0))
    small = (d0 < 1e-5) | (d1 < 1e-5)
    h0 = jnp.where(small, 1e-6, 0.01 * d0 / jnp.where(small, 1.0, d1))
    f1 = field(sigma0 + h0, jax.tree.map(lambda y, f: y + h0 * f, y0, f0), args)
    d2 = rms(ratio(jax.tree.map(jnp.subtract, f1, f0))) / h0
    max_d = jnp.maximum(d1, d2)
    h1 = jnp.where(
        max_d <= 1e-15, jnp.maximum(1e-6, h0 * 1e-3), (0.01 / max_d) ** (1 / error_order)
    )
    return jnp.minimum(100 * h0, h1)


def _layout(field, y0):
    """`(field, y0, back)` in the state layout that compiles fastest here.

    Compiled with XLA:CPU's multi-output fusion (`config.fused_compilation`), a tuple
    of `[B]` components: each stage then fuses into kernels over `[B]` that share the
    field's divisions and roots. Otherwise a stacked `[n, B]`: XLA would copy a tuple
    stage's producers into each of its consumers, 2x slower a step (benchmarks/README.md,
    Cost per lane-step). `back` returns a state in the layout of `y0`.
    """
    as_tuple = isinstance(y0, tuple)
    if fused() == as_tuple:
        return field, y0, lambda y: y
    if as_tuple:  # tuple field and state, run stacked
        return (
            lambda sigma, y, args: jnp.stack(field(sigma, tuple(y), args)),
            jnp.stack(y0),
            lambda y: tuple(y),
        )
    n = y0.shape[0]

    def split(x):
        return tuple(x[i] for i in range(n))

    return (lambda sigma, y, args: split(field(sigma, jnp.stack(y), args)), split(y0), jnp.stack)


def integrate(
    field,
    sigma0: Float[Array, " batch"],
    y0,
    args,
    rtol,
    atol,
    max_steps: int,
    method: str = "dopri8",
    switch=None,
):
    """Integrate `dy/dsigma = field(sigma, y, args)` from `sigma0` to 1, per trajectory.

    The state `y` is either a stacked `[n, B]` array or a tuple of `n` arrays `[B]`
    (faster to compile for, see `_layout`); `field` maps `sigma [B]`, a state and `args`
    (a pytree of `[B]` arrays) to a derivative in the same layout. `rtol` and `atol`
    are scalars or `[B]`. Returns `(y1, done, steps)`: the state at `sigma = 1` in the
    layout of `y0`, whether each trajectory got there within `max_steps`, and the steps
    each one took.

    `switch` (a hook, `escape_jax._engines.arcs.Switch`): a state that jumps where a
    function of it falls through zero. It sets each step's size (`switch.size`) and
    decides what follows each step (`switch.advance`, in place of the step control
    below); its per-trajectory carry (`switch.init`) is returned fourth.
    """
    m = METHODS[method]
    field, y0, back = _layout(field, y0)
    n, batch = len(y0), sigma0.shape[0]
    f0 = field(sigma0, y0, args)
    h0 = _initial_step(field, sigma0, f0, y0, args, rtol, atol, m.error_order)
    h0 = jax.lax.stop_gradient(jnp.minimum(h0, 1.0 - sigma0))

    def cond(carry):
        it, _, _, _, _, done, _, _ = carry
        return (it < max_steps) & ~jnp.all(done)

    def step(y, h, coeffs, ks):
        return jax.tree.map(lambda yj, cj: yj + h * cj, y, combine(coeffs, ks))

    def body(carry):
        it, sigma, h, y, k0, done, steps, aux = carry
        if switch is not None:
            h = switch.size(h, aux)
        # FSAL: the first stage is the last one of the step before; else evaluated here.
        ks = [k0 if m.fsal else field(sigma, y, args)]
        for i in range(len(m.a)):
            ks.append(field(sigma + m.c[i] * h, step(y, h, m.a[i], ks), args))
        y1 = step(y, h, m.b_sol, ks)
        err = jax.tree.map(
            lambda e, a, b: h * e / (atol + jnp.maximum(jnp.abs(a), jnp.abs(b)) * rtol),
            combine(m.b_err, ks),
            y,
            y1,
        )
        scaled = jax.lax.stop_gradient(jnp.sqrt(_sum_squares(err) / n))
        if switch is not None:
            return it + 1, *switch.advance(sigma, h, y, y1, ks[-1], k0, scaled, done, steps, aux)
        keep = scaled < 1.0
        factor = step_factor(scaled, keep, m.error_order)
        active = ~done
        accept = keep & active
        last = h >= 1.0 - sigma
        sigma_new = jnp.where(accept, jnp.where(last, 1.0, sigma + h), sigma)

        def keep_accepted(new, old):
            return jax.tree.map(lambda a, b: jnp.where(accept, a, b), new, old)

        y = keep_accepted(y1, y)
        if m.fsal:
            k0 = keep_accepted(ks[-1], k0)
        h_new = jnp.where(active, jnp.minimum(h * factor, 1.0 - sigma_new), h)
        done = done | (accept & last)
        return it + 1, sigma_new, h_new, y, k0, done, steps + active, aux

    done0 = sigma0 >= 1.0
    aux0 = () if switch is None else switch.init(y0)
    init = (0, sigma0, h0, y0, f0, done0, jnp.zeros(batch, jnp.int32), aux0)
    _, _, _, y, _, done, steps, aux = jax.lax.while_loop(cond, body, init)
    return (back(y), done, steps) + (() if switch is None else (aux,))
