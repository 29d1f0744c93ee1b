"""How the thrust is pointed: the steering laws, a component of the problem.

A steering law maps the state of a trajectory to the direction of its thrust, in the
orbit plane. Every law is an equinox Module; its array fields are its parameters, one
number per trajectory (broadcast against `a` and `r0` like every input of `solve`), and
the results are differentiable in them. In the problem's units (`mu = r0 = 1`) the state
is the radius `r`, the polar angle `theta` swept from the start, and the radial and
transverse velocity `v_r`, `v_theta` (`v_theta > 0`: the motion is prograde).

The engines read a law through `relative(r, theta, v, sin_g, cos_g)`: the cosine and
sine of the angle `alpha` from the velocity to the thrust, positive toward the outward normal
of the velocity (the direction in which the flight-path angle `gamma` grows). The
thrust then makes the angle `gamma + alpha` with the local horizontal:

- `Tangential()`: along the velocity, `alpha = 0` (the seed's law, the default);
- `Circumferential()`: along the local horizontal, `alpha = -gamma` (Tsien 1953);
- `Radial()`: outward along the radius, `alpha = pi/2 - gamma` (Tsien 1953);
- `FixedAngle(alpha)`: a constant `alpha`, rad (Ting and Brofman 1962; a thruster's cant).

A law of one's own subclasses `AbstractSteering` and defines `direction`.
"""

import abc
from typing import ClassVar

import equinox as eqx
import jax.numpy as jnp


class AbstractSteering(eqx.Module):
    """A steering law: the direction of the thrust as a function of the state.

    Subclass it and define `direction(r, theta, v_r, v_theta) -> (u_r, u_theta)`, the
    thrust direction's radial and transverse components (normalised here: only the
    direction counts; the thrust's magnitude is the problem's). Every array field is a
    parameter of the law, a number per trajectory, which `solve` broadcasts against its
    other inputs and differentiates through. Everything is in the problem's units
    (`mu = r0 = 1`, speeds in units of the circular speed at `r0`).

    `energy_rises` says whether the thrust never points behind the normal of the
    velocity (`cos(alpha) > 0` along every trajectory): the energy then rises
    monotonically and the fast engines integrate the law with the energy as their
    clock; otherwise (`False`, the default for a law of one's own) the diffrax engine
    integrates it in time. A law declared `True` whose thrust turns backwards fails
    with `Status.solver_failed`, not a wrong number.
    """

    energy_rises: ClassVar[bool] = False

    @abc.abstractmethod
    def direction(self, r, theta, v_r, v_theta):
        """`(u_r, u_theta)`: the thrust direction in the local radial-transverse frame."""

    def relative(self, r, theta, v, sin_g, cos_g):
        """`(cos(alpha), sin(alpha))`: the thrust direction relative to the velocity
        (speed `v`, flight-path angle `gamma` by its sine and cosine), `alpha` toward
        the outward normal."""
        u_r, u_t = self.direction(r, theta, v * sin_g, v * cos_g)
        norm = jnp.sqrt(u_r * u_r + u_t * u_t)
        u_r, u_t = u_r / norm, u_t / norm
        return u_r * sin_g + u_t * cos_g, u_r * cos_g - u_t * sin_g

    def never_escapes(self):
        """Which trajectories this law can never take to escape whatever the thrust
        (for `Status.no_escape` before any integration); by default none."""
        return False

    def efficiency(self):
        """About which fraction of the thrust raises the energy (`cos(alpha)` on
        average): it scales the revolutions the budget expects, and the delta-v bound
        of a run in time. By default 1/2, a margin for a law of one's own."""
        return 0.5


class Tangential(AbstractSteering):
    """Thrust along the velocity: the seed's law and the default, on today's engines."""

    energy_rises = True

    def direction(self, r, theta, v_r, v_theta):
        return v_r, v_theta

    def efficiency(self):
        return 1.0

    def relative(self, r, theta, v, sin_g, cos_g):
        return jnp.ones_like(sin_g), jnp.zeros_like(sin_g)


class Circumferential(AbstractSteering):
    """Thrust along the local horizontal, prograde: perpendicular to the radius.

    Its torque `r a` only raises the angular momentum, so `|gamma| < pi/2` and the
    energy, at the rate `a v cos(gamma)`, rises monotonically.
    """

    energy_rises = True

    def direction(self, r, theta, v_r, v_theta):
        return jnp.zeros_like(r), jnp.ones_like(r)

    def efficiency(self):
        return 1.0

    def relative(self, r, theta, v, sin_g, cos_g):
        return cos_g, -sin_g


class Radial(AbstractSteering):
    """Thrust outward along the radius.

    The angular momentum is conserved and, at constant acceleration from a circular
    orbit, so is `v^2/2 - 1/r - eps r`: the spacecraft escapes only for `eps >= 1/8`
    (Tsien 1953); below it, it oscillates between `r0` and an outer radius forever
    (`Status.no_escape`). The energy falls on the way in, so it is integrated in time.
    """

    def direction(self, r, theta, v_r, v_theta):
        return jnp.ones_like(r), jnp.zeros_like(r)

    def efficiency(self):
        # Near its critical acceleration the outward swing slows to a crawl at twice
        # r0: time to escape grows like log(1/(eps - 1/8)).
        return 0.1

    def relative(self, r, theta, v, sin_g, cos_g):
        return sin_g, cos_g


class FixedAngle(AbstractSteering):
    """Thrust at a constant angle `alpha` (rad) from the velocity, positive toward the
    outward normal of the velocity in the orbit plane; `FixedAngle(0.0)` is tangential.

    Only `cos(alpha)` of the thrust raises the energy: a law with `|alpha| >= pi/2`
    never escapes (`Status.no_escape`). `alpha` is a number or an array (one per
    trajectory), or an angle quantity (astropy, pint), differentiable.
    """

    alpha: object = eqx.field(metadata={"unit": "rad"})
    energy_rises = True

    def direction(self, r, theta, v_r, v_theta):
        c, s = jnp.cos(self.alpha), jnp.sin(self.alpha)
        v = jnp.sqrt(v_r * v_r + v_theta * v_theta)
        sin_g, cos_g = v_r / v, v_theta / v
        return c * sin_g + s * cos_g, c * cos_g - s * sin_g

    def relative(self, r, theta, v, sin_g, cos_g):
        shape = jnp.shape(sin_g)
        return (
            jnp.broadcast_to(jnp.cos(self.alpha), shape),
            jnp.broadcast_to(jnp.sin(self.alpha), shape),
        )

    def never_escapes(self):
        # cos(pi/2) is 6e-17 in float64: a thrust at pi/2 from the velocity.
        return ~(jnp.cos(self.alpha) > 1e-15)

    def efficiency(self):
        return jnp.clip(jnp.cos(self.alpha), 1e-3, 1.0)


def is_tangential(steering) -> bool:
    """Whether `steering` (a law, or `None`) points the thrust along the velocity: the
    law of the seed's case and of the closed forms."""
    return steering is None or type(steering) is Tangential


STEERING = {
    "tangential": Tangential,
    "circumferential": Circumferential,
    "radial": Radial,
    "angle": FixedAngle,
}
"""The built-in laws by their names on the command line."""
