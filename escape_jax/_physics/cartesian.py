"""The cross-check of every formulation: Newton's equations in the plane, in time.

Shares no algebra with the arc-length or energy systems beyond the initial state: the
thrust acceleration `a = eps/(1 - eps kappa t)` along the velocity (the mass falls as
`m/m0 = 1 - eps kappa t`), stopped by an event at the target energy `lam^2/2`; the
delta-v and the propellant follow from the time by the rocket equation.
"""

import diffrax as dfx
import jax
import jax.numpy as jnp
import optimistix as optx

from .._core import x64 as _x64  # noqa: F401 (switches JAX to 64-bit floats; see _x64)
from .._core.throttle import eccentricity_vector
from .energy import initial_energy, steering_efficiency
from .formulation import (
    AbstractFormulation,
    CODE_FAILED,
    CODE_MAX_STEPS,
    CODE_NO_ESCAPE,
    code_of,
    CODE_OK,
    CODE_PROPELLANT,
    integrate_from_zero,
    pack,
)
from .kepler import coast


# Bound on the characteristic velocity (units of v0) of a run that no propellant bound
# stops first: from any bound orbit to lam <= a few, low thrust needs about 1 + lam (1
# to reach zero energy, then lam), well below this.
_DV_BOUND = 6.0


def cartesian_vector_field(t, state, args):
    """Planar two-body motion with `a = eps/(1 - eps kappa t)` along the velocity, or
    as a steering law points it.

    `state = (x, y, vx, vy, s, theta)`; `s` is the arc length and `theta` the polar
    angle, both integrated as quadratures. `args = (eps, kappa, target energy)`, and a
    steering law after them where the thrust is not along the velocity.
    """
    eps, kappa, _, *steering = args
    x, y, vx, vy, _, theta = state
    acc = eps / (1.0 - eps * kappa * t)
    return _motion(state, acc, steering[0] if steering else None)


def _motion(state, acc, steering):
    # d(x, y, vx, vy, s, theta)/dt with the thrust acceleration `acc` along the velocity,
    # or at `alpha` from it toward its outward normal `(vy, -vx)/v` (the motion is
    # counter-clockwise) as `steering` points it.
    x, y, vx, vy, _, theta = state[:6]
    r2 = x * x + y * y
    r = jnp.sqrt(r2)
    v = jnp.sqrt(vx * vx + vy * vy)
    k = -1.0 / (r2 * r)
    if steering is not None:
        rv = r * v
        sin_g, cos_g = (x * vx + y * vy) / rv, (x * vy - y * vx) / rv
        cos_a, sin_a = steering.relative(r, theta, v, sin_g, cos_g)
        ux, uy = (cos_a * vx + sin_a * vy) / v, (cos_a * vy - sin_a * vx) / v
    else:
        ux, uy = vx / v, vy / v
    return jnp.stack([vx, vy, k * x + acc * ux, k * y + acc * uy, v, (x * vy - y * vx) / r2])


def coast_vector_field(t, state, args):
    """`cartesian_vector_field` with the engine on (`on = 1`) or off (`on = 0`), and the
    burn time `tau` as a seventh component: `a = on eps/(1 - eps kappa tau)`.
    `args = (eps, kappa, target energy, on, throttle, steering or None)`."""
    eps, kappa, _, on, _, steering = args
    acc = on * eps / (1.0 - eps * kappa * state[6])
    return jnp.concatenate([_motion(state, acc, steering), on[None]])


def specific_energy(t, y, args, **kwargs):
    """`v^2/2 - 1/r` of a Cartesian state above the target energy: zero at the target."""
    # diffrax calls event functions with keyword arguments `t, y, args`.
    x, y, vx, vy, _, _ = y
    return 0.5 * (vx * vx + vy * vy) - 1.0 / jnp.sqrt(x * x + y * y) - args[2]


def _energy_reached(t, y, args, **kwargs):
    # Rising through zero at the target energy, while the engine is on (a coast keeps
    # its energy: never).
    return jnp.where(args[3] > 0, specific_energy(t, y[:6], args), -1.0)


def _switch(t, y, args, **kwargs):
    # Falling through zero at the throttle's next switch.
    s = args[4].switching(y[0], y[1], y[2], y[3])
    return jnp.where(args[3] > 0, s, -s)


def kepler_coast(y, nu_on):
    """A coast on the fixed osculating ellipse of the state `y = (x, y, vx, vy, s,
    theta, tau)` (energy below zero, prograde) to the true anomaly `nu_on`, the next
    time it is reached: the state there and the time of flight (`kepler.coast`: Kepler's
    equation, the path an elliptic integral). The polar angle sweeps the change
    of true anomaly; the burn time stays.
    """
    x, yy, vx, vy, s, theta, tau = y
    ex, ey, r = eccentricity_vector(x, yy, vx, vy)
    e = jnp.sqrt(ex * ex + ey * ey)
    rv, h = x * vx + yy * vy, x * vy - yy * vx
    semi = 1.0 / (2.0 / r - (vx * vx + vy * vy))  # the semi-major axis (mu = 1)
    nu0 = jnp.arctan2(h * rv / r, h * h / r - 1.0)  # e sin(nu) = h v_r, e cos(nu) = p/r - 1
    turn, nu1, r1, dt, path = coast(h, e, semi, nu0, nu_on)
    phi = jnp.arctan2(yy, x) + turn
    vr, vt = e * jnp.sin(nu1) / h, h / r1
    cos_p, sin_p = jnp.cos(phi), jnp.sin(phi)
    out = [r1 * cos_p, r1 * sin_p, vr * cos_p - vt * sin_p, vr * sin_p + vt * cos_p]
    return jnp.stack([*out, s + path, theta + turn, tau]), dt


def _coast(t, y, code, done, nu_on):
    # After a thrust arc that ended at a switch: the coast to the next arc, on Kepler's
    # solution. An unbound coast never returns to periapsis (`Status.no_escape`). The
    # solution is written for prograde motion; a law that has turned the motion
    # retrograde gets `Status.solver_failed` rather than a coast the wrong way round.
    energy = specific_energy(t, y[:6], (0.0, 0.0, 0.0))
    bound = energy < 0.0
    prograde = y[0] * y[3] - y[1] * y[2] > 0.0
    coasted, dt = kepler_coast(y, nu_on)
    go = ~done & bound & prograde
    code = jnp.where(~done & ~bound, CODE_NO_ESCAPE, code)
    code = jnp.where(~done & bound & ~prograde, CODE_FAILED, code)
    return jnp.where(go, t + dt, t), jnp.where(go, coasted, y), code, done | ~go


def _coast_from(y0, on0, code, nu_on):
    # The start's coast to the first arc, where the start is off the arcs.
    t, y, code, done = _coast(jnp.zeros(()), y0, code, on0 > 0, nu_on)
    return t, y, code, done & ~(on0 > 0)


def _start(problem):
    """The state `(x, y, vx, vy, s, theta)` at the start, `r = 1` on the +x axis."""
    energy0, gamma0 = initial_energy(problem.value("e0"), problem.value("nu0"))
    speed = jnp.sqrt(2.0 * (energy0 + 1.0))
    return jnp.stack([1.0, 0.0, speed * jnp.sin(gamma0), speed * jnp.cos(gamma0), 0.0, 0.0])


def _rocket(eps, kappa, burn):
    """`(delta_v, propellant_fraction)` after a burn time `burn` at `a = eps/(1 - eps
    kappa t)`: the rocket equation, `m/m0 = 1 - eps kappa t` (`eps t` at `kappa = 0`)."""
    propellant = eps * kappa * burn
    safe = jnp.where(kappa > 0, kappa, 1.0)
    return jnp.where(kappa > 0, -jnp.log1p(-propellant) / safe, eps * burn), propellant


class Cartesian(AbstractFormulation):
    """Time-domain Cartesian integration, stopped by an event at the target energy:
    every problem and every steering law.

    The time bound: in the seed's case `1/eps` (the characteristic velocity to escape
    is below `v0`, so escape always happens before it); otherwise where the
    characteristic velocity reaches 6 `v0` (over the law's `efficiency`, a steering
    law's) or the propellant fraction
    `max_propellant_fraction` (before the mass runs out at `t = 1/(eps kappa)`). No
    event by then gives `Status.propellant_exhausted` if the propellant bound came
    first, else `Status.no_escape`.
    """

    max_propellant_fraction: float = 1.0
    root_finder: optx.AbstractRootFinder = optx.Newton(rtol=1e-14, atol=1e-14)
    # The ends of the arcs of a throttle law. Newton converges quadratically: an
    # iterate whose step is below 1e-10 of the time is exact to rounding (the same root
    # to every digit as at 1e-14, which the switching function's rounding, about 1e-14,
    # can keep from ever terminating).
    arc_root_finder: optx.AbstractRootFinder = optx.Newton(rtol=1e-10, atol=1e-10)
    # Measured with Dopri8 at rtol = atol = 1e-13: about 53 steps per revolution at
    # eps = 1e-5 (209,544 steps).
    steps_per_revolution = 80.0
    parameters = ("eps", "kappa", "lam", "e0", "nu0")

    def with_propellant_bound(self, bound):
        # The run stops at the batch's largest bound: no event by then is a propellant
        # exhaustion if the bound came first.
        return Cartesian(bound, self.root_finder, self.arc_root_finder)

    def steers(self, steering):
        return True

    def throttles(self, throttle):
        return True

    def solve_one(self, problem, solver, controller, max_steps):
        if problem.throttle is None:
            return super().solve_one(problem, solver, controller, max_steps)
        return self._solve_arcs(problem, solver, controller, max_steps)

    def _solve_arcs(self, problem, solver, controller, max_steps):
        # Arc by arc: each thrust arc a diffeqsolve stopped by the next switch (a zero of
        # the throttle's switching function, located by the root finder), the target
        # energy or the burn-time bound. Where the throttle says where its coasts end
        # (`on_at`), each coast is Kepler's solution (`kepler_coast`); otherwise a
        # diffeqsolve with the engine off, to the next switch, within a period of its
        # (fixed) orbit. An unbound coast never returns to periapsis: `Status.no_escape`.
        # `max_steps` bounds the steps of all arcs together (a run stops once past it; its
        # last arc may take up to `max_steps` more).
        eps, kappa, lam = problem.eps, problem.value("kappa"), problem.value("lam")
        y0 = jnp.concatenate([_start(problem), jnp.zeros(1)])  # and the burn time
        vx0, vy0 = y0[2], y0[3]
        burn_bound, by_propellant = self._bounds(problem)
        throttle, target = problem.throttle, 0.5 * lam * lam
        event = dfx.Event((_energy_reached, _switch), self.arc_root_finder, direction=(True, False))
        on0 = jnp.where(throttle.switching(1.0, 0.0, vx0, vy0) >= 0.0, 1.0, 0.0)

        nu_on = throttle.on_at()
        kepler = nu_on is not None

        def arc(carry):
            t, y, on, steps, _, _ = carry
            t1 = t + (burn_bound - y[6])  # a thrust arc ends by its burn-time bound
            if kepler:  # a thrust arc, then the coast on Kepler's solution
                on = jnp.ones_like(on)
            else:  # a coast within a period of its orbit
                energy = specific_energy(t, y[:6], (0.0, 0.0, 0.0))
                bound = energy < 0.0
                period = 2.0 * jnp.pi / jnp.where(bound, -2.0 * energy, 1.0) ** 1.5
                t1 = jnp.where(on > 0, t1, jnp.where(bound, t + 1.01 * period, t))
            args = (eps, kappa, target, on, throttle, problem.steering)
            # Each arc on its own clock from 0 (the field does not depend on time): the
            # derivative of a solve with respect to its start time is not taken, the
            # derivative of its event time is.
            sol = dfx.diffeqsolve(
                dfx.ODETerm(coast_vector_field),
                solver,
                t0=0.0,
                t1=t1 - t,
                dt0=None,
                y0=y,
                args=args,
                saveat=dfx.SaveAt(t1=True),
                stepsize_controller=controller,
                event=event,
                max_steps=max_steps,
                adjoint=dfx.ForwardMode(),
                throw=False,
            )
            code = code_of(sol.result)
            reached, switched = sol.event_mask
            good = code == CODE_OK
            escaped = good & reached
            ended = good & ~reached & ~switched  # the bound of the arc, no event
            steps = steps + sol.stats["num_steps"]
            stop_code = jnp.where(ended & (on > 0) & by_propellant, CODE_PROPELLANT, CODE_NO_ESCAPE)
            code = jnp.where(escaped, CODE_OK, jnp.where(ended, stop_code, code))
            done = escaped | ended | ~good
            over = ~done & (steps >= max_steps)
            code = jnp.where(over, CODE_MAX_STEPS, code)
            t, y = t + sol.ts[-1], sol.ys[-1]
            if not kepler:
                on = jnp.where(good & switched & ~reached, 1.0 - on, on)
                return t, y, on, steps, done | over, code
            t, y, code, done = _coast(t, y, code, done | over, nu_on)
            return t, y, on, steps, done, code

        t0, done0, code0 = jnp.zeros(()), jnp.array(False), jnp.asarray(CODE_OK)
        if kepler:  # a start off the arcs coasts to the first one
            t0, y0, code0, done0 = _coast_from(y0, on0, code0, nu_on)
        start = (t0, y0, on0, jnp.zeros((), jnp.int32), done0, code0)
        t, y, _, steps, _, code = jax.lax.while_loop(lambda c: ~c[4], arc, start)
        x, yy, vx, vy, path, theta, tau = y
        delta_v, propellant = _rocket(eps, kappa, tau)
        gamma = jnp.arctan2(x * vx + yy * vy, x * vy - yy * vx)
        r = jnp.sqrt(x * x + yy * yy)
        return pack(path, r, t, delta_v, theta, gamma, propellant, steps, jnp.asarray(code))

    def _bounds(self, problem):
        eps, kappa = problem.eps, problem.value("kappa")
        if problem.is_seed:
            return 1.0 / eps, False
        # A law that spends part of its thrust off the velocity needs more delta-v.
        bound = _DV_BOUND / steering_efficiency(problem.steering)
        frac_dv = -jnp.expm1(-kappa * bound)
        frac = jnp.minimum(frac_dv, self.max_propellant_fraction)
        flow = eps * kappa
        t1 = jnp.where(kappa > 0, frac / jnp.where(kappa > 0, flow, 1.0), bound / eps)
        by_propellant = (kappa > 0) & (self.max_propellant_fraction < frac_dv)
        return t1, by_propellant

    def integrate(
        self, problem, solver, controller, max_steps, saveat=dfx.SaveAt(t1=True), until=None
    ):
        """As every formulation's; with `until` (a time), up to that time and not to the
        target energy (dense output up to a known escape time)."""
        lam = problem.value("lam")
        y0 = _start(problem)
        t1, _ = self._bounds(problem)
        args = (problem.eps, problem.value("kappa"), 0.5 * lam * lam)
        if problem.steering is not None:
            args = (*args, problem.steering)
        event = dfx.Event(specific_energy, self.root_finder, direction=True)
        if until is not None:
            t1, event = until, None
        return integrate_from_zero(
            cartesian_vector_field, y0, args, t1, solver, controller, max_steps, saveat, event
        )

    def outputs(self, problem, sol):
        eps, kappa = problem.eps, problem.value("kappa")
        x, y, vx, vy, path, theta = sol.ys[-1]
        t = sol.ts[-1]
        r = jnp.sqrt(x * x + y * y)
        v = jnp.sqrt(vx * vx + vy * vy)
        delta_v, propellant = _rocket(eps, kappa, t)
        _, by_propellant = self._bounds(problem)
        code = code_of(sol.result)
        missed = (code == CODE_OK) & ~sol.event_mask
        code = jnp.where(missed, jnp.where(by_propellant, CODE_PROPELLANT, CODE_NO_ESCAPE), code)
        if problem.steering is None:
            gamma = jnp.arcsin((x * vx + y * vy) / (r * v))
        else:  # a law can turn the velocity past the vertical (`v_theta < 0`)
            gamma = jnp.arctan2(x * vx + y * vy, x * vy - y * vx)
        return pack(path, r, t, delta_v, theta, gamma, propellant, sol.stats["num_steps"], code)
