"""The cross-check of every formulation: Newton's equations in the plane, in time.

Shares no algebra with the arc-length or energy systems beyond the initial state: the
thrust acceleration `a = eps/(1 - eps kappa t)` along the velocity (the mass falls as
`m/m0 = 1 - eps kappa t`), stopped by an event at the target energy `lam^2/2`; the
delta-v and the propellant follow from the time by the rocket equation.
"""

import diffrax as dfx
import jax.numpy as jnp
import optimistix as optx

from .._core import x64 as _x64  # noqa: F401 (switches JAX to 64-bit floats; see _x64)
from .energy import initial_energy, steering_efficiency
from .formulation import (
    AbstractFormulation,
    CODE_NO_ESCAPE,
    code_of,
    CODE_OK,
    CODE_PROPELLANT,
    integrate_from_zero,
    pack,
)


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
    r2 = x * x + y * y
    r = jnp.sqrt(r2)
    v = jnp.sqrt(vx * vx + vy * vy)
    k = -1.0 / (r2 * r)
    acc = eps / (1.0 - eps * kappa * t)
    if steering:
        # The thrust at `alpha` from the velocity, toward its outward normal `(vy, -vx)/v`
        # (the motion is counter-clockwise).
        rv = r * v
        sin_g, cos_g = (x * vx + y * vy) / rv, (x * vy - y * vx) / rv
        cos_a, sin_a = steering[0].relative(r, theta, v, sin_g, cos_g)
        ux, uy = (cos_a * vx + sin_a * vy) / v, (cos_a * vy - sin_a * vx) / v
    else:
        ux, uy = vx / v, vy / v
    return jnp.stack([vx, vy, k * x + acc * ux, k * y + acc * uy, v, (x * vy - y * vx) / r2])


def specific_energy(t, y, args, **kwargs):
    """`v^2/2 - 1/r` of a Cartesian state above the target energy: zero at the target."""
    # diffrax calls event functions with keyword arguments `t, y, args`.
    x, y, vx, vy, _, _ = y
    return 0.5 * (vx * vx + vy * vy) - 1.0 / jnp.sqrt(x * x + y * y) - args[2]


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
    # Measured with Dopri8 at rtol = atol = 1e-13: about 53 steps per revolution at
    # eps = 1e-5 (209,544 steps).
    steps_per_revolution = 80.0
    parameters = ("eps", "kappa", "lam", "e0", "nu0")

    def with_propellant_bound(self, bound):
        # The run stops at the batch's largest bound: no event by then is a propellant
        # exhaustion if the bound came first.
        return Cartesian(bound, self.root_finder)

    def steers(self, steering):
        return True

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
        energy0, gamma0 = initial_energy(problem.value("e0"), problem.value("nu0"))
        speed = jnp.sqrt(2.0 * (energy0 + 1.0))
        y0 = jnp.stack([1.0, 0.0, speed * jnp.sin(gamma0), speed * jnp.cos(gamma0), 0.0, 0.0])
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
        propellant = eps * kappa * t
        safe = jnp.where(kappa > 0, kappa, 1.0)
        delta_v = jnp.where(kappa > 0, -jnp.log1p(-propellant) / safe, eps * t)
        _, by_propellant = self._bounds(problem)
        code = code_of(sol.result)
        missed = (code == CODE_OK) & ~sol.event_mask
        code = jnp.where(missed, jnp.where(by_propellant, CODE_PROPELLANT, CODE_NO_ESCAPE), code)
        if problem.steering is None:
            gamma = jnp.arcsin((x * vx + y * vy) / (r * v))
        else:  # a law can turn the velocity past the vertical (`v_theta < 0`)
            gamma = jnp.arctan2(x * vx + y * vy, x * vy - y * vx)
        return pack(path, r, t, delta_v, theta, gamma, propellant, sol.stats["num_steps"], code)
