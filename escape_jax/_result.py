"""The one result type that every path returns, and the per-element status codes."""

import enum

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float, Int

from . import _x64  # noqa: F401 (switches JAX to 64-bit floats; see _x64)


QUANTITIES = ("path", "radius", "time", "delta_v", "revolutions")
"""The five quantities the seed compares with Battin's closed forms."""

FIELDS = (*QUANTITIES, "flight_path_angle")
"""Every physical output of a solve, in SI units (angles in radians)."""


class Status(enum.IntEnum):
    """Per-element status of a solve. `0` means the element holds a result."""

    ok = 0
    max_steps_reached = 1
    invalid_input = 2
    solver_failed = 3
    no_escape = 4
    budget_exceeded = 5
    outside_validity = 6
    masked_input = 7
    inside_body = 8

    @property
    def message(self) -> str:
        return _MESSAGES[self]


_MESSAGES = {
    Status.ok: "ok",
    Status.max_steps_reached: (
        "the integrator reached max_steps before escape; the truncated result was "
        "discarded (raise `max_steps`)"
    ),
    Status.invalid_input: (
        "a, r0 and mu must be positive, finite, normal float64 numbers, and so must eps = a r0^2/mu"
    ),
    Status.solver_failed: "the ODE solver failed (step size collapsed or non-finite state)",
    Status.no_escape: "the Cartesian run reached its time bound without reaching escape",
    Status.budget_exceeded: (
        "eps is so small that the revolutions needed exceed the step budget (raise `max_steps`)"
    ),
    Status.outside_validity: (
        "Battin's closed forms do not apply for eps >= 1/sqrt(20) ~ 0.2236 "
        "(they give zero or negative values)"
    ),
    Status.masked_input: "an input is masked (numpy.ma): no value to solve for",
    Status.inside_body: (
        "r0 is inside the body whose gravitational parameter mu is (below its mean radius)"
    ),
}


class EscapeResult(eqx.Module):
    """Escape conditions for one or many `(a, r0, mu)`, in SI units.

    Every field has the broadcast shape of the inputs. Elements whose `status` is not
    `Status.ok` hold NaN in every physical field: a failed or truncated integration is
    never returned as a number.

    **Fields:**

    - `eps`: $a r_0^2/\\mu$, thrust acceleration over local gravity at $r_0$.
    - `path`: arc length flown until escape, m.
    - `radius`: distance from the body's centre at escape, m.
    - `time`: time of flight, s.
    - `delta_v`: characteristic velocity $a t$, m/s.
    - `revolutions`: polar angle swept over $2\\pi$.
    - `flight_path_angle`: angle of the velocity above the local horizontal, rad.
    - `status`: a `Status` code per element.
    - `num_steps`: integrator steps taken (0 for closed forms).
    """

    eps: Float[Array, "*batch"]
    path: Float[Array, "*batch"]
    radius: Float[Array, "*batch"]
    time: Float[Array, "*batch"]
    delta_v: Float[Array, "*batch"]
    revolutions: Float[Array, "*batch"]
    flight_path_angle: Float[Array, "*batch"]
    status: Int[Array, "*batch"]
    num_steps: Int[Array, "*batch"]

    @property
    def shape(self) -> tuple[int, ...]:
        return jnp.shape(self.eps)

    @property
    def ok(self) -> Array:
        """Boolean mask: True where the element holds a result."""
        return self.status == Status.ok

    def messages(self) -> np.ndarray:
        """The status of every element as text (a NumPy array of str)."""
        codes = np.asarray(self.status)
        return np.vectorize(lambda c: Status(int(c)).message, otypes=[object])(codes)

    def to_dict(self) -> dict[str, np.ndarray]:
        """Every field as a NumPy array (for CSV, JSON or pandas)."""
        return {
            name: np.asarray(getattr(self, name))
            for name in ("eps", *FIELDS, "status", "num_steps")
        }


def closed_form_result(a, r0, mu, code, valid, forms, fallback_eps: float) -> EscapeResult:
    """An `EscapeResult` in SI units from dimensionless closed forms.

    `a, r0, mu, code` come from `as_inputs`; `valid` marks the eps where the forms apply
    (elsewhere NaN with `Status.outside_validity`); `forms(eps)` returns the five
    quantities in units of r0, v0 and sqrt(r0^3/mu), evaluated at `fallback_eps` where
    an element is not kept (so that no NaN or inf enters a derivative).
    """
    eps = a * r0**2 / mu
    bad = code != Status.ok
    status = jnp.where(bad, code, jnp.where(valid, 0, Status.outside_validity))
    keep = status == 0
    d = forms(jnp.where(keep, eps, fallback_eps))
    v0 = jnp.sqrt(mu / r0)
    scale = {"path": r0, "radius": r0, "time": r0 / v0, "delta_v": v0, "revolutions": 1.0}
    return EscapeResult(
        eps=jnp.where(bad, jnp.nan, eps),
        flight_path_angle=jnp.full(eps.shape, jnp.nan, dtype=jnp.float64),
        status=status.astype(jnp.int32),
        num_steps=jnp.zeros(eps.shape, jnp.int32),
        **{q: jnp.where(keep, d[q] * scale[q], jnp.nan) for q in QUANTITIES},
    )


def relative_error(numeric, approximate) -> dict[str, Array]:
    """The seed's relative error `(numeric - approximate) / numeric` per quantity.

    Takes two `EscapeResult`s (or anything with the five quantities as attributes).

    NaN wherever either side has no value (for example Battin's forms at
    `eps >= 1/sqrt(20)`).
    """
    return {
        q: (getattr(numeric, q) - getattr(approximate, q)) / getattr(numeric, q) for q in QUANTITIES
    }
