"""Dimensionless equations of motion.

Lengths are in units of `r0`, speeds of `v0 = sqrt(mu/r0)`, times of
`sqrt(r0^3/mu)`; then `mu = r0 = 1`, the thrust acceleration is `eps = a r0^2/mu`, and
every output depends on `eps` alone.

Two independent formulations are provided:

- `ArcLength`: the seed's system, arc length as the independent variable. Thrust along
  the velocity adds energy at the rate `eps` per unit path, so
  `v^2 = 2 eps s + 2/R - 1` exactly and escape happens at the exact path
  `S = 1/(2 eps)`. The system is integrated over the fixed interval, normalised to
  `sigma = s/S in [0, 1]` so that every trajectory of a batch ends at the same point.
- `Cartesian`: Newton's equations in the plane with time as the independent variable,
  stopped by an event at zero specific energy. A cross-check that shares no algebra
  with the seed's system.
"""

import abc

import diffrax as dfx
import equinox as eqx
import jax
import jax.numpy as jnp
import optimistix as optx
from jaxtyping import Array, Float, Scalar

from .._core import x64 as _x64  # noqa: F401 (switches JAX to 64-bit floats; see _x64)
from .._core.result import Status


# Columns of the kernel's output: dimensionless results, then bookkeeping.
COLUMNS = (
    "path",
    "radius",
    "time",
    "revolutions",
    "flight_path_angle",
    "num_steps",
    "code",
)
# Status codes a formulation can report, carried as floats in the kernel's output.
CODE_OK = float(Status.ok)
CODE_MAX_STEPS = float(Status.max_steps_reached)
CODE_FAILED = float(Status.solver_failed)
CODE_NO_ESCAPE = float(Status.no_escape)


def pack(path, radius, time, theta, sin_gamma, num_steps, code, axis: int = 0) -> Array:
    """Dimensionless results in the order of `COLUMNS`, stacked along `axis`."""
    return jnp.stack(
        [
            path,
            radius,
            time,
            theta / (2.0 * jnp.pi),
            jnp.arcsin(sin_gamma),
            jnp.asarray(num_steps).astype(jnp.float64),
            code,
        ],
        axis=axis,
    )


def _code(result: dfx.RESULTS) -> Scalar:
    # A terminating event is how the Cartesian run succeeds.
    return jnp.where(
        (result == dfx.RESULTS.successful) | (result == dfx.RESULTS.event_occurred),
        CODE_OK,
        jnp.where(result == dfx.RESULTS.max_steps_reached, CODE_MAX_STEPS, CODE_FAILED),
    )


class AbstractFormulation(eqx.Module):
    """A way of integrating the dimensionless escape problem for one `eps`."""

    steps_per_revolution: eqx.AbstractClassVar[float]

    @abc.abstractmethod
    def integrate(
        self,
        eps: Scalar,
        solver: dfx.AbstractSolver,
        controller: dfx.AbstractStepSizeController,
        max_steps: int,
        saveat: dfx.SaveAt = dfx.SaveAt(t1=True),
    ) -> dfx.Solution:
        """The diffrax solution of one dimensionless trajectory up to escape."""

    @abc.abstractmethod
    def outputs(self, eps: Scalar, sol: dfx.Solution) -> Float[Array, " 7"]:
        """Dimensionless results at escape in the order of `COLUMNS`."""

    def solve_one(self, eps, solver, controller, max_steps) -> Float[Array, " 7"]:
        return self.outputs(eps, self.integrate(eps, solver, controller, max_steps))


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
    them into kernels over the batch (`_fast.integrate`; benchmarks/README.md).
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


class ArcLength(AbstractFormulation):
    """The seed's arc-length system on the fixed interval up to `S = 1/(2 eps)`."""

    # Measured with Dopri8 at rtol = atol = 1e-13: about 10 steps per revolution at
    # eps = 1e-5 (38,110 steps); the budget estimate keeps a margin above that.
    steps_per_revolution = 16.0

    def integrate(self, eps, solver, controller, max_steps, saveat=dfx.SaveAt(t1=True)):
        return dfx.diffeqsolve(
            dfx.ODETerm(arc_length_vector_field),
            solver,
            t0=0.0,
            t1=1.0,
            dt0=None,
            y0=jnp.array([1.0, 0.0, 0.0, 0.0]),
            args=eps,
            saveat=saveat,
            stepsize_controller=controller,
            max_steps=max_steps,
            adjoint=dfx.ForwardMode(),
            throw=False,
        )

    def outputs(self, eps, sol):
        radius, y, time, theta = sol.ys[-1]
        return pack(0.5 / eps, radius, time, theta, y, sol.stats["num_steps"], _code(sol.result))


def cartesian_vector_field(t, state, eps):
    """Planar two-body motion with thrust `eps` along the velocity.

    `state = (x, y, vx, vy, s, theta)`; `s` is the arc length and `theta` the polar
    angle, both integrated as quadratures.
    """
    x, y, vx, vy, _, _ = state
    r2 = x * x + y * y
    r = jnp.sqrt(r2)
    v = jnp.sqrt(vx * vx + vy * vy)
    k = -1.0 / (r2 * r)
    return jnp.stack(
        [vx, vy, k * x + eps * vx / v, k * y + eps * vy / v, v, (x * vy - y * vx) / r2]
    )


def specific_energy(t, y, args, **kwargs):
    """`v^2/2 - 1/r` of a Cartesian state: zero at escape."""
    # diffrax calls event functions with keyword arguments `t, y, args`.
    x, y, vx, vy, _, _ = y
    return 0.5 * (vx * vx + vy * vy) - 1.0 / jnp.sqrt(x * x + y * y)


class Cartesian(AbstractFormulation):
    """Time-domain Cartesian integration, stopped by an event at zero energy.

    The time bound is `1/eps`: the characteristic velocity to escape is below `v0`, so
    escape always happens before it (`Status.no_escape` otherwise).
    """

    root_finder: optx.AbstractRootFinder = optx.Newton(rtol=1e-14, atol=1e-14)
    # Measured with Dopri8 at rtol = atol = 1e-13: about 53 steps per revolution at
    # eps = 1e-5 (209,544 steps).
    steps_per_revolution = 80.0

    def integrate(self, eps, solver, controller, max_steps, saveat=dfx.SaveAt(t1=True)):
        return dfx.diffeqsolve(
            dfx.ODETerm(cartesian_vector_field),
            solver,
            t0=0.0,
            t1=1.0 / eps,
            dt0=None,
            y0=jnp.array([1.0, 0.0, 0.0, 1.0, 0.0, 0.0]),
            args=eps,
            saveat=saveat,
            stepsize_controller=controller,
            event=dfx.Event(specific_energy, self.root_finder, direction=True),
            max_steps=max_steps,
            adjoint=dfx.ForwardMode(),
            throw=False,
        )

    def outputs(self, eps, sol):
        x, y, vx, vy, path, theta = sol.ys[-1]
        r = jnp.sqrt(x * x + y * y)
        v = jnp.sqrt(vx * vx + vy * vy)
        code = _code(sol.result)
        code = jnp.where((code == CODE_OK) & ~sol.event_mask, CODE_NO_ESCAPE, code)
        sin_gamma = (x * vx + y * vy) / (r * v)
        return pack(path, r, sol.ts[-1], theta, sin_gamma, sol.stats["num_steps"], code)
