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

How the thrust is pointed and when it is on are components of the problem too:
`steering`, a steering law (`escape_jax._core.steering`), or `None` for thrust along the
velocity (`Tangential()`, the seed's law); `throttle`, a throttle law
(`escape_jax._core.throttle`), or `None` for the engine always on. Their parameters are
`[n]` arrays, further columns of `rows` after the active parameters; `layout` (static)
says how to rebuild a problem from its rows.
"""

from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from .steering import AbstractSteering
from .throttle import AbstractThrottle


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

COMPONENTS = ("steering", "throttle")
"""The laws a problem may have, in the order of their columns in `Problem.rows`."""


class Layout(NamedTuple):
    """The static structure of a `Problem`: its active parameters and the tree
    structure of each law it has, by name (their parameters the last columns of `rows`,
    in the order of `COMPONENTS`)."""

    active: tuple[str, ...]
    # Pairs `(name, structure)`: a PyTreeDef does not compare with None, and compiled
    # functions compare layouts.
    components: tuple[tuple[str, jax.tree_util.PyTreeDef], ...] = ()

    @property
    def width(self) -> int:
        """The number of columns of `Problem.rows`."""
        return len(self.active) + sum(s.num_leaves for _, s in self.components)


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
    throttle: AbstractThrottle | None = None

    @property
    def active(self) -> tuple[str, ...]:
        """The names of the active parameters, in the order of `PARAMETERS`."""
        return tuple(name for name in PARAMETERS if getattr(self, name) is not None)

    @property
    def is_seed(self) -> bool:
        """Whether this is the seed's case: constant acceleration along the velocity, the
        engine always on, from a circular orbit to zero energy, `eps` the only
        parameter."""
        return self.active == ("eps",) and self.steering is None and self.throttle is None

    @property
    def laws(self) -> dict:
        """The laws this problem has, by name (of `COMPONENTS`)."""
        return {n: getattr(self, n) for n in COMPONENTS if getattr(self, n) is not None}

    @property
    def layout(self) -> Layout:
        """The static structure that `from_rows` rebuilds the problem from."""
        tree = jax.tree_util.tree_structure
        return Layout(self.active, tuple((n, tree(law)) for n, law in self.laws.items()))

    @property
    def columns(self) -> dict[str, Float[Array, " n"]]:
        """Every column of `rows` by name: the active parameters, then the laws'
        parameters (by their paths, e.g. `steering.alpha`)."""
        out = {name: getattr(self, name) for name in self.active}
        for name, law in self.laws.items():
            paths = jax.tree_util.tree_flatten_with_path(law)[0]
            out.update((f"{name}{jax.tree_util.keystr(k)}", x) for k, x in paths)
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
        """The active parameters as columns, in the order of `active`, then the laws'
        parameters."""
        return jnp.stack(list(self.columns.values()), axis=-1)

    @classmethod
    def from_si(cls, a, r0, mu, given: dict, laws: dict | None = None) -> "Problem":
        """The problem of SI inputs (flattened to `[n]`); `given` holds the SI arguments
        of the active parameters by their names in `ARGUMENTS` (the others inactive),
        `laws` the laws by name (`steering`, `throttle`), their parameters broadcast to
        the inputs' shape already (angles in rad)."""
        eps = (a * r0**2 / mu).reshape(-1)
        v0 = jnp.sqrt(mu / r0)
        values = {
            "kappa": lambda: v0 / given["exhaust_velocity"],
            "lam": lambda: given["v_inf"] / v0,
            "e0": lambda: given["eccentricity"],
            "nu0": lambda: given["true_anomaly"],
        }
        active = {n: f().reshape(-1) for n, f in values.items() if ARGUMENTS[n] in given}
        for name, law in (laws or {}).items():
            active[name] = jax.tree.map(lambda x: jnp.asarray(x, jnp.float64).reshape(-1), law)
        return cls(eps=eps, **active)

    @classmethod
    def from_rows(cls, rows: Float[Array, "n p"], layout: Layout | tuple[str, ...]) -> "Problem":
        """The problem of `layout` (or of the active parameters `layout`) whose
        parameters are the columns of `rows`."""
        layout = layout if isinstance(layout, Layout) else Layout(tuple(layout))
        p = len(layout.active)
        fields = {name: rows[..., i] for i, name in enumerate(layout.active)}
        for name, structure in layout.components:
            leaves = [rows[..., p + i] for i in range(structure.num_leaves)]
            fields[name] = jax.tree_util.tree_unflatten(structure, leaves)
            p += structure.num_leaves
        return cls(**fields)
