"""The one problem description: the dimensionless parameters of a batch of spirals.

Lengths are in units of the start radius `r0`, speeds of `v0 = sqrt(mu/r0)`, times of
`sqrt(r0^3/mu)`; then `mu = r0 = 1` and a trajectory is fixed by

- `eps = a r0^2/mu`, the (initial) thrust acceleration over local gravity at `r0`;
- `kappa = v0/c`, `c` the exhaust velocity (0: constant acceleration);
- `lam = v_inf/v0`, the target hyperbolic excess speed (0: escape at zero energy);
- `e0`, the eccentricity of the initial orbit (0: a circle);
- `nu0`, its true anomaly at the start point, rad.

A parameter that is at its default for every element of a batch is *inactive*: its
field is `None`, so the structure of a `Problem` (a pytree) says which parameters a
solve has, at trace time. The seed's case is `Problem(eps)`, with one active column:
its engines run the arc-length system, and its derivative is one tangent solve. A new
parameter is a field here, with its default, and an entry in `PARAMETERS`.
"""

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float


PARAMETERS = ("eps", "kappa", "lam", "e0", "nu0")
"""Every parameter of the problem, in the order of the columns of `Problem.rows`."""

DEFAULTS = {"kappa": 0.0, "lam": 0.0, "e0": 0.0, "nu0": 0.0}
"""The value an inactive parameter stands for (`eps` has none: it is always active)."""

ARGUMENTS = {
    "kappa": "exhaust_velocity",
    "lam": "v_inf",
    "e0": "eccentricity",
    "nu0": "true_anomaly",
}
"""The SI argument of `solve` behind each parameter beyond `eps`."""


class Problem(eqx.Module):
    """Dimensionless parameters, each a `[n]` array, or `None` where inactive.

    Engines take a `Problem` of one bucket; `value(name)` gives any parameter, its
    default where inactive.
    """

    eps: Float[Array, " n"]
    kappa: Float[Array, " n"] | None = None
    lam: Float[Array, " n"] | None = None
    e0: Float[Array, " n"] | None = None
    nu0: Float[Array, " n"] | None = None

    @property
    def active(self) -> tuple[str, ...]:
        """The names of the active parameters, in the order of `PARAMETERS`."""
        return tuple(name for name in PARAMETERS if getattr(self, name) is not None)

    @property
    def is_seed(self) -> bool:
        """Whether this is the seed's case: constant acceleration from a circular orbit
        to zero energy, `eps` the only parameter."""
        return self.active == ("eps",)

    def value(self, name: str):
        """The parameter `name`: its array, or its default (a float) where inactive."""
        x = getattr(self, name)
        return DEFAULTS[name] if x is None else x

    def full(self, name: str) -> Float[Array, " n"]:
        """The parameter `name` for every trajectory: its array, or its default."""
        x = getattr(self, name)
        return jnp.full_like(self.eps, DEFAULTS[name]) if x is None else x

    def rows(self) -> Float[Array, "n p"]:
        """The active parameters as columns, in the order of `active`."""
        return jnp.stack([getattr(self, name) for name in self.active], axis=-1)

    @classmethod
    def from_si(cls, a, r0, mu, given: dict) -> "Problem":
        """The problem of SI inputs (flattened to `[n]`); `given` holds the SI arguments
        of the active parameters by their names in `ARGUMENTS` (the others inactive)."""
        eps = (a * r0**2 / mu).reshape(-1)
        v0 = jnp.sqrt(mu / r0)
        values = {
            "kappa": lambda: v0 / given["exhaust_velocity"],
            "lam": lambda: given["v_inf"] / v0,
            "e0": lambda: given["eccentricity"],
            "nu0": lambda: given["true_anomaly"],
        }
        active = {n: f().reshape(-1) for n, f in values.items() if ARGUMENTS[n] in given}
        return cls(eps=eps, **active)

    @classmethod
    def from_rows(cls, rows: Float[Array, "n p"], active: tuple[str, ...]) -> "Problem":
        """The problem whose active parameters `active` are the columns of `rows`."""
        return cls(**{name: rows[..., i] for i, name in enumerate(active)})
