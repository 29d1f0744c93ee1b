"""Perigee arcs on the fast engine: the energy is the clock of the thrust arcs, and a
coast is a jump.

While the engine is on, the energy rises (thrust along the velocity, and every steering
law with `energy_rises`): the energy system (`escape_jax._physics.energy`, state `(r,
theta, gamma, x, s)` in `sigma = (E - E0)/(E1 - E0)`) integrates each thrust arc. A
coast keeps the energy: it is a jump at constant `sigma`, on Kepler's solution
(`kepler.polar_coast`), from the switch to the true anomaly where the throttle says the
next arc begins (`on_at()`): the radius there, the flight-path angle, the polar angle
and the path jump, and the coast's time of flight adds to the clock. So each trajectory
is one loop of steps (`rk.integrate` with this module's `Switch` hook), and no lane
waits for another's arcs.

At each accepted step the throttle's switching function (positive on an arc) is taken
at the step's end. Where it has fallen below zero, the switch is located exactly: the
step is taken again from its start with step sizes found by Newton's method on the
switching function of the stepped state (each iterate a full Runge-Kutta step; the
derivative is the switching function's rate along the field, from the step's last
stage, safeguarded by bisection in the step), to within `1e-12` of a step. Then the
coast, a fresh first stage (one step of size zero: the FSAL stage of the state after
the jump), and the step control goes on from the size it proposed at the crossing.

Derivatives (forward mode, as `rk.integrate`'s): the located switch carries the
derivative of the implicit function theorem, `dsigma* = -dS/dS_sigma` (`S` the
switching function of the stepped state, with the derivatives of the state and the law's
parameters, `S_sigma` its rate along the field): each Newton iterate carries Newton's
tangent, and the state at the switch is moved along the field by the tangent of the last
correction, so the derivative is that of the exact root whatever the iterates were. The
step-size control is not differentiated, as in diffrax.

Statuses: an unbound coast (the orbit hyperbolic at a switch before the target) never
returns to periapsis (`Status.no_escape`); the coast is written for prograde motion, and
a retrograde one is `Status.solver_failed`; the step budget counts every step, the
Newton iterates and the fresh stages included.
"""

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jaxtyping import Array

from .._core import x64 as _x64  # noqa: F401 (switches JAX to 64-bit floats; see _x64)
from .._physics.energy import energy_outputs
from .._physics.formulation import CODE_FAILED, CODE_NO_ESCAPE, CODE_OK, COL
from .._physics.kepler import polar_coast
from .rk import integrate, METHODS, step_factor


# The modes of a trajectory: stepping; locating a switch (the step is taken again from
# its start); and, after a coast, the step of size zero that makes its first stage.
STEP, LOCATE, FRESH = 0, 1, 2
# A switch is located once Newton's correction is below this fraction of the step.
LOCATE_TOL = 1e-12
# At most this many Newton or bisection iterates per switch.
MAX_ITERATES = 40


class Carry(NamedTuple):
    """The per-trajectory state of the hook, `[B]` each."""

    mode: Array
    resume: Array  # the step size after the coast (proposed at the crossing)
    lo: Array  # a bracket of the switch in step sizes from the step's start
    hi: Array
    coast_time: Array  # the time spent coasting
    code: Array  # a status code where a coast fails, else CODE_OK
    iterates: Array
    held: Array  # whether the law holds the engine on at the state (`switching_parts`)


class Switch:
    """The hook of `rk.integrate` that flies coasts as jumps (see the module docstring).

    `throttle` (a law with `on_at()`), `energy0` and `span` (`E0` and `E1 - E0`, `[B]`),
    `method` the Runge-Kutta pair's name; `coast_time` and `code` (`[B]`) the start's.
    """

    def __init__(self, throttle, energy0, span, method: str, coast_time, code):
        self.throttle, self.energy0, self.span = throttle, energy0, span
        self.method = METHODS[method]
        self.coast_time, self.code = coast_time, code

    def parts(self, sigma, y):
        """The throttle's `switching_parts` at the energy system's state `y` (either
        layout): the law's, of the state turned onto the `+x` axis (they depend on the
        orbit and on the position on it, not on the polar angle)."""
        r, gamma = y[0], y[2]
        v = jnp.sqrt(2.0 * (self.energy0 + self.span * sigma + 1.0 / r))
        smooth, held = self.throttle.switching_parts(r, 0.0, v * jnp.sin(gamma), v * jnp.cos(gamma))
        return smooth, jnp.broadcast_to(held, r.shape)

    def smooth(self, sigma, y):
        return self.parts(sigma, y)[0]

    def coast(self, sigma, y):
        """`(y, time, bound, prograde)`: the state after the coast from `y` at `sigma`,
        its time of flight, and whether the coast is bound and prograde (else it is not
        flown)."""
        r, theta, gamma, x, s = (y[i] for i in range(5))
        energy = self.energy0 + self.span * sigma
        r1, gamma1, turn, time, path = polar_coast(r, gamma, energy, self.throttle.on_at())
        out = (r1, theta + turn, gamma1, x, s + path)
        return self._like(y, out), time, energy < 0.0, jnp.cos(gamma) > 0.0

    @staticmethod
    def _like(y, out):
        return out if isinstance(y, tuple) else jnp.stack(out)

    def cap(self, sigma, y, k):
        """The largest next step from a state on an arc: one that ends before the
        middle of the coast ahead (`throttle.coast_middle()`, in true anomaly), so that
        no step passes over a whole coast (the switching function positive at both of
        its ends) however short the coast. `k` the field at `y`; no cap for a law that
        does not say where its coasts are."""
        middle = self.throttle.coast_middle()
        if middle is None:
            return jnp.inf
        r, gamma = y[0], y[2]
        v = jnp.sqrt(2.0 * (self.energy0 + self.span * sigma + 1.0 / r))
        h = r * v * jnp.cos(gamma)
        nu = jnp.arctan2(h * v * jnp.sin(gamma), h * h / r - 1.0)
        ahead = jnp.mod(middle - nu, 2.0 * jnp.pi)
        # The polar angle's rate in sigma falls toward apoapsis (as 1/r): its value here
        # overestimates the angle a step sweeps.
        return jax.lax.stop_gradient(0.9 * ahead / jnp.abs(k[1]))

    def init(self, y0):
        zero = jnp.zeros_like(y0[0])
        mode = jnp.zeros(zero.shape, jnp.int32)
        held = self.parts(zero, y0)[1]
        return Carry(mode, zero, zero, zero, self.coast_time, self.code, mode, held)

    def size(self, h, aux: Carry):
        return jnp.where(aux.mode == FRESH, 0.0, h) if self.method.fsal else h

    def advance(self, sigma, h, y, y1, k1, k0, scaled, done, steps, aux: Carry):
        sg = jax.lax.stop_gradient
        m = self.method

        def where(c, a, b):
            return jax.tree.map(lambda p, q: jnp.where(c, p, q), a, b)

        active = ~done
        keep = scaled < 1.0
        factor = step_factor(scaled, keep, m.error_order)
        sigma1 = sigma + h
        s1, held1 = self.parts(sigma1, y1)
        # The switching function's rate along the field at the step's end (the last stage
        # is the field there for an FSAL pair; for Verner's, that of its last stage, at
        # sigma + h too).
        _, rate = jax.jvp(self.smooth, (sg(sigma1), sg(y1)), (jnp.ones_like(h), sg(k1)))
        rate = sg(rate)
        stepping = active & (aux.mode == STEP)
        locating = active & (aux.mode == LOCATE)
        fresh = active & (aux.mode == FRESH)
        crossed = stepping & keep & ~aux.held & (s1 < 0.0)
        finding = crossed | locating
        hs = sg(h)
        lo = jnp.where(crossed, 0.0, jnp.where(locating & (s1 > 0.0), hs, aux.lo))
        hi = jnp.where(crossed | (locating & (s1 <= 0.0)), hs, aux.hi)
        resume = jnp.where(crossed, hs * factor, aux.resume)
        iterates = jnp.where(crossed, 0, aux.iterates + locating)
        # Newton's correction, with its tangent (the implicit function theorem's where
        # the iterate has converged); on a rate of the wrong sign, bisection.
        falling = rate < 0.0
        delta = -s1 / jnp.where(falling, rate, -1.0)
        tangent = delta - sg(delta)
        newton = hs + sg(delta)
        inside = falling & (newton > lo) & (newton < hi)
        h_next = jnp.where(inside, newton, 0.5 * (lo + hi)) + (h - hs) + tangent
        located = finding & (
            (falling & (jnp.abs(sg(delta)) <= LOCATE_TOL * hi)) | (iterates >= MAX_ITERATES)
        )
        # The coast from the located switch, moved along the field by the tangent of the
        # last correction; or, where the law holds the engine on there, thrust on.
        sigma_j = sigma1 + tangent
        y_j = jax.tree.map(lambda a, b: a + b * tangent, y1, k1)
        coasts = located & ~held1
        coasted, time, bound, prograde = self.coast(sigma_j, y_j)
        fails = coasts & ~(bound & prograde)
        go = coasts & ~fails
        hold = located & held1
        code = jnp.where(fails & ~bound, CODE_NO_ESCAPE, aux.code)
        code = jnp.where(fails & bound, CODE_FAILED, code)
        # An ordinary step, accepted or not.
        accept = stepping & keep & ~crossed
        last = h >= 1.0 - sigma
        sigma_acc = jnp.where(last, 1.0, sigma1)
        moved = go | hold
        resume = jnp.where(moved, jnp.minimum(resume, 1.0 - sigma_j), resume)
        h_new = jnp.where(
            accept, jnp.minimum(hs * factor, 1.0 - sigma_acc), jnp.where(stepping, hs * factor, h)
        )
        h_new = jnp.where(finding & ~located, h_next, jnp.where(moved | fresh, resume, h_new))
        h_new = jnp.where(accept & ~held1, jnp.minimum(h_new, self.cap(sigma1, y1, k1)), h_new)
        sigma_new = jnp.where(accept, sigma_acc, jnp.where(moved, sigma_j, sigma))
        y_new = where(accept, y1, where(go, coasted, where(hold, y_j, y)))
        if m.fsal:
            k0 = where(accept | fresh | hold, k1, k0)
        after = FRESH if m.fsal else STEP
        mode = jnp.where(go, after, jnp.where(finding & ~located, LOCATE, aux.mode))
        mode = jnp.where(fresh | hold, STEP, mode)
        done = done | (accept & last) | fails
        coast_time = jnp.where(go, aux.coast_time + time, aux.coast_time)
        held = jnp.where(accept | hold, held1, aux.held)
        aux = Carry(mode, resume, lo, hi, coast_time, code, iterates, held)
        return sigma_new, h_new, y_new, k0, done, steps + active, aux


def fast_arcs(problem, field, y0, args, rtol, atol, max_steps: int, method: str):
    """`fast_general` for a throttle law with `on_at()`: the energy system's field
    `field` (`args = (eps, kappa, E0, E1 - E0, ...)`) from the start `y0` in thrust arcs
    and coasts (`Switch`); the outputs in the order of `COLUMNS`, the time the burn time
    plus the coasts'. A start off the arcs coasts to the first one."""
    eps, kappa, energy0, span = args[:4]
    zero = jnp.zeros_like(eps)
    start = Switch(problem.throttle, energy0, span, method, zero, zero)
    smooth, held = start.parts(zero, y0)
    off = (smooth < 0.0) & ~held
    coasted, time, bound, prograde = start.coast(zero, y0)
    go = off & bound & prograde
    y0 = tuple(jnp.where(go, a, b) for a, b in zip(coasted, y0))
    code = jnp.where(off & ~bound, CODE_NO_ESCAPE, jnp.where(off & ~prograde, CODE_FAILED, CODE_OK))
    switch = Switch(problem.throttle, energy0, span, method, jnp.where(go, time, 0.0), code)
    sigma0 = jnp.where(code == CODE_OK, 0.0, 1.0)  # a start that cannot coast: done
    y, done, steps, aux = integrate(field, sigma0, y0, args, rtol, atol, max_steps, method, switch)
    out = energy_outputs(eps, kappa, y, done, steps)
    out = out.at[:, COL["time"]].add(aux.coast_time)
    return out.at[:, COL["code"]].set(jnp.where(aux.code == CODE_OK, out[:, COL["code"]], aux.code))
