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

How the thrust is pointed is a component of the problem too: `steering`, a steering law
(`escape_jax._core.steering`) whose parameters are `[n]` arrays, or `None` for thrust
along the velocity (`Tangential()`, the seed's law). The law's parameters are further
columns of `rows` after the active parameters; `layout` (static) says how to rebuild a
problem from its rows.
"""

from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from .steering import AbstractSteering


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


class Layout(NamedTuple):
    """The static structure of a `Problem`: its active parameters and, where it has a
    steering law, the law's tree structure (its parameters the last columns of `rows`)."""

    active: tuple[str, ...]
    # `()`, or the law's tree structure alone in a tuple (a PyTreeDef does not compare
    # with None, and compiled functions compare layouts).
    steering: tuple[jax.tree_util.PyTreeDef, ...] = ()

    @property
    def width(self) -> int:
        """The number of columns of `Problem.rows`."""
        return len(self.active) + sum(s.num_leaves for s in self.steering)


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
    steering: AbstractSteering | None = None

    @property
    def active(self) -> tuple[str, ...]:
        """The names of the active parameters, in the order of `PARAMETERS`."""
        return tuple(name for name in PARAMETERS if getattr(self, name) is not None)

    @property
    def is_seed(self) -> bool:
        """Whether this is the seed's case: constant acceleration along the velocity from
        a circular orbit to zero energy, `eps` the only parameter."""
        return self.active == ("eps",) and self.steering is None

    @property
    def layout(self) -> Layout:
        """The static structure that `from_rows` rebuilds the problem from."""
        if self.steering is None:
            return Layout(self.active)
        return Layout(self.active, (jax.tree_util.tree_structure(self.steering),))

    @property
    def columns(self) -> dict[str, Float[Array, " n"]]:
        """Every column of `rows` by name: the active parameters, then the steering
        law's parameters (by their paths in the law, e.g. `alpha`)."""
        out = {name: getattr(self, name) for name in self.active}
        if self.steering is not None:
            paths = jax.tree_util.tree_flatten_with_path(self.steering)[0]
            out.update((jax.tree_util.keystr(k).lstrip("."), x) for k, x in paths)
        return out

    def value(self, name: str):
        """The parameter `name`: its array, or its default (a float) where inactive."""
        x = getattr(self, name)
        return DEFAULTS[name] if x is None else x

    def full(self, name: str) -> Float[Array, " n"]:
        """The parameter `name` for every trajectory: its array, or its default."""
        x = getattr(self, name)
        return jnp.full_like(self.eps, DEFAULTS[name]) if x is None else x

    def rows(self) -> Float[Array, "n p"]:
        """The active parameters as columns, in the order of `active`, then the
        steering law's parameters."""
        return jnp.stack(list(self.columns.values()), axis=-1)

    @classmethod
    def from_si(cls, a, r0, mu, given: dict, steering: AbstractSteering | None = None):
        """The problem of SI inputs (flattened to `[n]`); `given` holds the SI arguments
        of the active parameters by their names in `ARGUMENTS` (the others inactive),
        `steering` a law whose parameters are broadcast to the inputs' shape already
        (angles in rad), or `None` for tangential thrust."""
        eps = (a * r0**2 / mu).reshape(-1)
        v0 = jnp.sqrt(mu / r0)
        values = {
            "kappa": lambda: v0 / given["exhaust_velocity"],
            "lam": lambda: given["v_inf"] / v0,
            "e0": lambda: given["eccentricity"],
            "nu0": lambda: given["true_anomaly"],
        }
        active = {n: f().reshape(-1) for n, f in values.items() if ARGUMENTS[n] in given}
        if steering is not None:
            steering = jax.tree.map(lambda x: jnp.asarray(x, jnp.float64).reshape(-1), steering)
        return cls(eps=eps, **active, steering=steering)

    @classmethod
    def from_rows(cls, rows: Float[Array, "n p"], layout: Layout | tuple[str, ...]) -> "Problem":
        """The problem of `layout` (or of the active parameters `layout`) whose
        parameters are the columns of `rows`."""
        layout = layout if isinstance(layout, Layout) else Layout(tuple(layout))
        p = len(layout.active)
        fields = {name: rows[..., i] for i, name in enumerate(layout.active)}
        for structure in layout.steering:
            leaves = [rows[..., p + i] for i in range(structure.num_leaves)]
            fields["steering"] = jax.tree_util.tree_unflatten(structure, leaves)
        return cls(**fields)
