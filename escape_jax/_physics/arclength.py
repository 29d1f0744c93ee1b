"""The seed's system: the arc length as the independent variable.

Lengths are in units of `r0`, speeds of `v0 = sqrt(mu/r0)`, times of `sqrt(r0^3/mu)`;
then `mu = r0 = 1` and the thrust acceleration is `eps = a r0^2/mu`. Thrust along the
velocity adds energy at the rate `eps` per unit path, so `v^2 = 2 eps s + 2/R - 1`
exactly and escape happens at the exact path `S = 1/(2 eps)`. The system is integrated
over the fixed interval, normalised to `sigma = s/S in [0, 1]`, so that every trajectory
of a batch ends at the same point. It serves the seed's case only (`Problem.is_seed`);
the energy formulation serves every problem.
"""

import diffrax as dfx
import jax
import jax.numpy as jnp

from .._core import x64 as _x64  # noqa: F401 (switches JAX to 64-bit floats; see _x64)
from .cartesian import Cartesian
from .energy import Energy
from .formulation import AbstractBatchedFormulation, code_of, integrate_from_zero, pack


def _arc_length_terms(sigma, state, eps):
    # Two reciprocals and two square roots serve the field and its tangent: divisions
    # and roots are most of the field's cost.
    radius, y = state[0], state[1]
    path = 0.5 / eps
    w = 2.0 * eps * path * sigma - 1.0  # 2 eps s - 1
    u = 1.0 / radius
    inv_v2 = 1.0 / (w + 2.0 * u)  # 1/v^2, from the exact energy integral
    q = jnp.maximum(1.0 - y * y, 0.0)  # cos^2 of the flight-path angle
    sqrt_q, b = jnp.sqrt(q), (w + u) * inv_v2
    g = (y, q * u * b, jnp.sqrt(inv_v2), sqrt_q * u)
    return path, w, u, inv_v2, q, sqrt_q, b, g


@jax.custom_jvp
def arc_length_parts(sigma, state, eps):
    """The seed's system in `sigma = s/S` on a tuple of components `(R, y, T, theta)`.

    Written per component, not on a stacked array, so that XLA:CPU fuses a batch of
    them into kernels over the batch (`rk.integrate`; benchmarks/README.md).
    """
    path, *_, g = _arc_length_terms(sigma, state, eps)
    return tuple(path * gi for gi in g)


def _arc_length_parts_jvp(primals, tangents):
    # The tangent written out on the field's own subexpressions: one more division and
    # no more roots (the traced derivative of the field takes several of each, and the
    # field is most of a forward-mode solve). The eps tangent enters through the path
    # scale alone: `w = 2 eps S sigma - 1` with `S = 1/(2 eps)` does not depend on eps.
    sigma, state, eps = primals
    dsigma, dstate, deps = (
        None if isinstance(t, jax.custom_derivatives.SymbolicZero) else t for t in tangents
    )
    path, w, u, inv_v2, q, sqrt_q, b, g = _arc_length_terms(sigma, state, eps)
    out = tuple(path * gi for gi in g)
    y = state[1]
    # The state is a tuple: its tangent is a tuple too, a symbolic zero per component.
    d_radius, dy = (
        jnp.zeros_like(y) if isinstance(t, jax.custom_derivatives.SymbolicZero) else t
        for t in dstate[:2]
    )
    dw = 0.0 if dsigma is None else 2.0 * eps * path * dsigma
    du = -u * u * d_radius
    dv2 = dw + 2.0 * du
    dq = jnp.where(q > 0.0, -2.0 * y * dy, 0.0)
    dsqrt_q = 0.5 * dq / jnp.where(q > 0.0, sqrt_q, 1.0)  # dq is 0 where q is
    dg = (
        dy,
        (dq * u + q * du) * b + q * u * inv_v2 * (dw + du - b * dv2),
        -0.5 * g[2] * inv_v2 * dv2,
        dsqrt_q * u + sqrt_q * du,
    )
    if deps is None:
        dout = tuple(path * dgi for dgi in dg)
    else:
        dout = tuple(path * dgi - o * (deps / eps) for dgi, o in zip(dg, out))
    return out, dout


arc_length_parts.defjvp(_arc_length_parts_jvp, symbolic_zeros=True)


def arc_length_vector_field(sigma, state, eps):
    """The seed's system in `sigma = s/S`; `state = (R, y, T, theta)`, `y = dR/ds`."""
    return jnp.stack(arc_length_parts(sigma, tuple(state[i] for i in range(4)), eps))


class ArcLength(AbstractBatchedFormulation):
    """The seed's arc-length system on the fixed interval up to `S = 1/(2 eps)`.

    For a problem with more parameters than `eps`, or another steering law, it stands
    for `Energy()` (`for_problem`), the formulation of the generalised problem, and for
    `Cartesian()` where the law does not keep the energy rising.
    """

    # Measured with Dopri8 at rtol = atol = 1e-13: about 10 steps per revolution at
    # eps = 1e-5 (38,110 steps); the budget estimate keeps a margin above that.
    steps_per_revolution = 16.0
    parameters = ("eps",)

    def for_problem(self, problem):
        if self.supports(problem):
            return self
        # A steering law whose energy may fall (radial thrust, one's own law): in time.
        energy = Energy()
        return energy if energy.supports(problem) else Cartesian().for_problem(problem)

    def integrate(self, problem, solver, controller, max_steps, saveat=dfx.SaveAt(t1=True)):
        y0 = jnp.array([1.0, 0.0, 0.0, 0.0])
        return integrate_from_zero(
            arc_length_vector_field, y0, problem.eps, 1.0, solver, controller, max_steps, saveat
        )

    def outputs(self, problem, sol):
        radius, y, time, theta = sol.ys[-1]
        return arc_length_outputs(
            problem.eps, radius, y, time, theta, sol.stats["num_steps"], code_of(sol.result)
        )


def arc_length_outputs(eps, radius, y, time, theta, num_steps, code, axis=0):
    """The `COLUMNS` of the arc-length system's final state: the path is the exact
    `1/(2 eps)`, the delta-v `eps t` and no propellant is spent."""
    zero = jnp.zeros_like(radius)
    return pack(
        0.5 / eps, radius, time, eps * time, theta, jnp.arcsin(y), zero, num_steps, code, axis
    )
