"""When the thrust is on: the throttle laws, a component of the problem.

A throttle law says where along the orbit the engine fires; elsewhere the spacecraft
coasts on its osculating conic. Like a steering law it is an equinox Module whose array
fields are its parameters, one number per trajectory, broadcast against the other
inputs and differentiable.

- `Continuous()`: always on (the default; the problem as without a law);
- `PerigeeArcs(half_width)`: on while the osculating true anomaly is within
  `half_width` of periapsis, coasting elsewhere.

The switches are the zeros of a smooth function of the state (`switching`), located
exactly by the integrator's event finder: nothing is smoothed.
"""

import abc

import equinox as eqx
import jax.numpy as jnp


def eccentricity_vector(x, y, vx, vy):
    """`(ex, ey, r)`: the osculating eccentricity vector of a planar state (`mu = 1`),
    `(v^2 - 1/r) r - (r . v) v`, and the radius."""
    r = jnp.sqrt(x * x + y * y)
    c = vx * vx + vy * vy - 1.0 / r
    rv = x * vx + y * vy
    return c * x - rv * vx, c * y - rv * vy, r


class AbstractThrottle(eqx.Module):
    """A throttle law: where the engine is on.

    `switching(x, y, vx, vy)` (the problem's units, `mu = r0 = 1`, the Cartesian state
    in the orbit plane) is positive where the engine is on and negative where it is
    off; its zeros are the switches.
    """

    @abc.abstractmethod
    def switching(self, x, y, vx, vy):
        """Positive where the engine is on, negative where it coasts."""

    def switching_parts(self, x, y, vx, vy):
        """`(smooth, held)`: a smooth function whose falls through zero are the
        switches, and where the engine is held on whatever it says (`switching` is
        `smooth` elsewhere). The fast engine looks for switches in `smooth`, away from
        `held`: a step that passes a switch and then enters `held` does not lose it. By
        default `(switching, False)`."""
        return self.switching(x, y, vx, vy), False

    def duty(self, e0):
        """About which fraction of the time the engine is on, from an orbit of
        eccentricity `e0` (scales the revolutions that the budget expects)."""
        return 1.0

    def on_at(self):
        """The osculating true anomaly (rad) at which a coast ends, where the law says
        so in closed form: the coasts are then flown on Kepler's solution, with nothing
        to integrate or to locate. `None` (the default): coasts are integrated."""
        return None

    def never_escapes(self):
        """Which trajectories never fire the engine (`Status.no_escape` at once)."""
        return False

    def coast_middle(self):
        """A true anomaly (rad) inside every coast, where the law says so (the fast
        engine then never steps over a whole coast, however short); `None` (the
        default) where it does not."""
        return None


class Continuous(AbstractThrottle):
    """The engine always on: the default."""

    def switching(self, x, y, vx, vy):
        return jnp.ones_like(x)


class PerigeeArcs(AbstractThrottle):
    """Thrust on arcs of the osculating orbit around periapsis, `|nu| <= half_width`
    (rad, or an angle quantity), coasting elsewhere; `PerigeeArcs(pi)` is continuous.

    With `e` the osculating eccentricity vector and `r` the unit position vector, the
    engine is on where `e . r >= |e| cos(half_width)`, i.e. `e cos(nu) >= e
    cos(half_width)`. Written so, the switching function is smooth in the state and
    stays well posed as the orbit approaches a circle (where the true anomaly is not
    defined): on an exact circle it is zero and the engine is on; on a near circle the
    arcs are those of its osculating ellipse, wherever the thrust itself has put the
    periapsis. The switches are its zeros, located exactly.

    `max_apoapsis` (m, or a length quantity; default `None`, no limit): coast only
    while the osculating apoapsis radius is below it, and thrust on all round once it
    is passed (or once the orbit is unbound). Without a limit the last coasts fly out
    to the apoapses of nearly parabolic orbits, whose periods can be years: the escape
    time then jumps by such a period wherever the escape moves to the next arc. With a
    limit (the Moon's distance, say) a coast lasts at most about one period of an orbit
    of that apoapsis, and an unbound orbit below a target `c3 > 0` keeps thrusting
    rather than coasting away.
    """

    half_width: object = eqx.field(metadata={"unit": "rad"})
    max_apoapsis: object = eqx.field(default=None, metadata={"unit": "m", "length": True})

    def switching(self, x, y, vx, vy):
        s, on = self.switching_parts(x, y, vx, vy)
        return jnp.where(on, jnp.ones_like(s), s)

    def switching_parts(self, x, y, vx, vy):
        ex, ey, r = eccentricity_vector(x, y, vx, vy)
        e = jnp.sqrt(ex * ex + ey * ey)
        s = (ex * x + ey * y) / r - e * jnp.cos(self.half_width)
        # From pi on, continuous: no switch at the apoapsis, where s only touches zero.
        on = self.half_width >= jnp.pi
        if self.max_apoapsis is not None:
            # The apoapsis (1 + e)/(-2 E) at or beyond the limit, or an unbound orbit.
            minus_2e = 2.0 / r - (vx * vx + vy * vy)
            on = on | (1.0 + e >= minus_2e * self.max_apoapsis)
        return s, on

    def duty(self, e0):
        # The fraction of a period spent within `half_width` of periapsis on an ellipse
        # of eccentricity e0: M(half_width)/pi, M the mean anomaly (Kepler's equation).
        nu = jnp.clip(self.half_width, 0.0, jnp.pi)
        e0 = jnp.clip(e0, 0.0, 0.99)
        big_e = 2.0 * jnp.arctan(jnp.sqrt((1.0 - e0) / (1.0 + e0)) * jnp.tan(0.5 * nu))
        big_e = jnp.where(nu >= jnp.pi, jnp.pi, big_e)
        return jnp.clip((big_e - e0 * jnp.sin(big_e)) / jnp.pi, 0.02, 1.0)

    def never_escapes(self):
        return ~(self.half_width > 0.0)

    def on_at(self):
        return -self.half_width

    def coast_middle(self):
        return jnp.pi  # the coasts are centred on apoapsis


THROTTLES = {"continuous": Continuous, "perigee-arcs": PerigeeArcs}
"""The built-in laws by their names."""


def is_continuous(throttle) -> bool:
    """Whether `throttle` (a law, or `None`) keeps the engine on: the problem as without
    a law."""
    return throttle is None or type(throttle) is Continuous
