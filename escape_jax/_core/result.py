"""The one result type that every path returns, and the per-element status codes."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float, Int

from . import x64 as _x64  # noqa: F401 (switches JAX to 64-bit floats; see _x64)
from .fields import FIELDS, OUTPUTS, QUANTITIES, Status, units  # noqa: F401 (re-exported)
from .tables import dataset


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
    - `propellant_fraction`: fraction of the initial mass spent, $1 - m/m_0$ (0 for
      constant acceleration).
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
    propellant_fraction: Float[Array, "*batch"]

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

    def to_xarray(self, dims: tuple[str, ...] | None = None, coords: dict | None = None):
        """The result as an `xarray.Dataset`, every variable labelled (CF conventions).

        **Arguments:**

        - `dims`: a name per axis of the result, e.g. `("a", "r0")` for a grid solved as
          `solve(a[:, None], r0[None, :])` (default `dim_0, dim_1, ...`).
        - `coords`: values along the named dimensions, e.g. `{"a": a, "r0": r0}`, or
          scalars such as `{"mu": mu}`; known names get their units.

        **Returns:** a Dataset with `eps`, the physical fields, `status` (with
        `flag_values`/`flag_meanings`) and `num_steps`; units in each variable's
        `units` attribute (pint-xarray's `.pint.quantify()` reads them).
        """
        dims = tuple(f"dim_{i}" for i in range(len(self.shape))) if dims is None else tuple(dims)
        if len(dims) != len(self.shape):
            raise ValueError(
                f"dims must name each of the {len(self.shape)} axes, got dims={dims!r}"
            )
        # A result does not record its problem (only eps): the title claims no more.
        title = "Escape of a low-thrust spiral (escape_jax); the inputs say which problem"
        return dataset(self.to_dict(), dims, coords, title=title)

    def to_dataframe(self, dims: tuple[str, ...] | None = None, coords: dict | None = None):
        """The result as a `pandas.DataFrame`, a row per element (see `to_xarray`).

        Indexed by the dimensions; the units are in `frame.attrs["units"]`.
        """
        frame = self.to_xarray(dims, coords).to_dataframe()
        frame.attrs["units"] = units(frame.columns)
        return frame

    def __repr__(self) -> str:
        """Values with their units and statuses by name: every element of a small result
        (up to `_SHOWN` of them), the shape, the status counts and the range of each
        field over the elements that hold a result for a larger one. Traced results
        (inside `jax.jit`, `jax.vmap`) print as equinox prints any module."""
        try:
            fields = {name: np.asarray(getattr(self, name)) for name in _FIELDS}
        except Exception:  # tracers, or leaves that are not arrays (a filtered pytree)
            return super().__repr__()
        return _describe(fields)

    def to_dict(self) -> dict[str, np.ndarray]:
        """Every field as a NumPy array (for CSV, JSON or pandas)."""
        return {
            name: np.asarray(getattr(self, name))
            for name in ("eps", *OUTPUTS, "status", "num_steps")
        }


_FIELDS = ("eps", *OUTPUTS, "status", "num_steps")
_SHOWN = 6  # a result of at most this many elements prints every element
_DAY = 86400.0


def _show(name: str, x: float) -> str:
    """One value of field `name` with its unit, e.g. `248,118.3 km`, `15.25 d`."""
    if not np.isfinite(x):
        return "nan"
    if name in ("path", "radius"):
        if abs(x) >= 1e9:
            return f"{x / 1e3:,.0f} km"
        return f"{x / 1e3:,.7g} km" if abs(x) >= 1e4 else f"{x:.7g} m"
    if name == "time":
        return f"{x:.6g} s ({x / _DAY:,.5g} d)" if x >= 3600 else f"{x:.6g} s"
    if name == "delta_v":
        return f"{x:,.7g} m/s"
    if name == "flight_path_angle":
        return f"{x:.6g} rad ({np.degrees(x):.4g} deg)"
    if name == "propellant_fraction":
        return f"{100 * x:.6g} %"
    return f"{x:.7g}"


def _describe(fields: dict[str, np.ndarray]) -> str:
    status = fields["status"].astype(int)
    shape, size = status.shape, status.size
    counts = {Status(int(c)).name: int(n) for c, n in zip(*np.unique(status, return_counts=True))}
    width = max(map(len, _FIELDS[:-2]))
    if size == 1:
        code = Status(int(status.reshape(-1)[0]))
        head = f"status={code}" + ("" if code == Status.ok else f" ({code.message})")
        head += f", num_steps={int(fields['num_steps'].reshape(-1)[0]):,}"
        shown = "" if shape == () else f"shape={shape}, "
        lines = [f"EscapeResult({shown}{head})"]
        for name in _FIELDS[:-2]:
            lines.append(f"  {name:<{width}} = {_show(name, float(fields[name].reshape(-1)[0]))}")
        return "\n".join(lines)
    tally = ", ".join(f"{n:,} {name}" for name, n in sorted(counts.items(), key=lambda x: -x[1]))
    lines = [f"EscapeResult(shape={shape}, {size:,} elements: {tally})"]
    if size == 0:
        return lines[0]
    if size <= _SHOWN:
        for name in _FIELDS[:-2]:
            values = ", ".join(_show(name, float(x)) for x in fields[name].reshape(-1))
            lines.append(f"  {name:<{width}} = [{values}]")
        names = ", ".join(Status(int(c)).name for c in status.reshape(-1))
        lines.append(f"  {'status':<{width}} = [{names}]")
        steps = ", ".join(f"{int(n):,}" for n in fields["num_steps"].reshape(-1))
        lines.append(f"  {'num_steps':<{width}} = [{steps}]")
        return "\n".join(lines)
    ok = status == Status.ok
    if not ok.any():
        return lines[0]
    for name in _FIELDS[:-2]:
        values = fields[name][ok]
        lo, hi = float(np.min(values)), float(np.max(values))
        lines.append(f"  {name:<{width}} in [{_show(name, lo)}, {_show(name, hi)}]")
    lines.append(f"  (ranges over the {int(ok.sum()):,} elements that hold a result)")
    return "\n".join(lines)


def without_value(bad, *inputs) -> Float[Array, "*batch"]:
    """NaN where `bad`, 0 elsewhere, and so are its derivatives with respect to each of
    `inputs` (arrays broadcastable to `bad`'s shape).

    Added to an output that is NaN where `bad`, it makes that output's derivative NaN
    there too: a mask `jnp.where(bad, nan, x)` alone has a derivative of 0 at the masked
    elements, a number for an input without a value. Elsewhere it adds exactly 0 to the
    value and to every derivative (an infinite input included).
    """
    nan = jnp.where(bad, jnp.nan, 0.0)
    total = jnp.zeros(jnp.shape(bad), jnp.float64)
    for x in inputs:
        total = total + jnp.where(bad, x, 0.0) * nan
    return total + nan


def closed_form_result(
    a,
    r0,
    mu,
    code,
    valid,
    forms,
    fallback_eps: float,
    kappa=None,
    fallback_kappa: float = 0.0,
    others=(),
    mark: bool = True,
) -> EscapeResult:
    """An `EscapeResult` in SI units from dimensionless closed forms.

    `a, r0, mu, code` come from `as_inputs`; `valid` marks the eps where the forms apply
    (elsewhere NaN with `Status.outside_validity`); `forms(eps)` returns the five
    quantities in units of r0, v0 and sqrt(r0^3/mu), evaluated at `fallback_eps` where
    an element is not kept (so that no NaN or inf enters a derivative).

    With `kappa` (an array of the inputs' shape), `forms(eps, kappa)` is called instead
    (`fallback_kappa` where an element is not kept), and may return a
    `propellant_fraction` too (else 0). `others` are further inputs (of the inputs'
    shape) whose derivatives are NaN too where there is no value (`mark=False` leaves
    that to the caller, `with_nan_derivatives`, where it picks between two results:
    reverse mode would carry the NaN of the branch not picked).
    """
    eps = a * r0**2 / mu
    bad = code != Status.ok
    status = jnp.where(bad, code, jnp.where(valid, 0, Status.outside_validity))
    keep = status == 0
    e = jnp.where(keep, eps, fallback_eps)
    d = forms(e) if kappa is None else forms(e, jnp.where(keep, kappa, fallback_kappa))
    v0 = jnp.sqrt(mu / r0)
    scale = {"path": r0, "radius": r0, "time": r0 / v0, "delta_v": v0, "revolutions": 1.0}
    result = EscapeResult(
        eps=jnp.where(bad, jnp.nan, eps),
        flight_path_angle=jnp.full(eps.shape, jnp.nan),  # not modelled
        status=status.astype(jnp.int32),
        num_steps=jnp.zeros(eps.shape, jnp.int32),
        propellant_fraction=jnp.where(keep, d.get("propellant_fraction", 0.0), jnp.nan),
        **{q: jnp.where(keep, d[q] * scale[q], jnp.nan) for q in QUANTITIES},
    )
    if not mark:
        return result
    inputs = (a, r0, mu, *others) if kappa is None else (a, r0, mu, kappa, *others)
    return with_nan_derivatives(result, bad, inputs)


def with_nan_derivatives(result: EscapeResult, bad, inputs) -> EscapeResult:
    """`result` of a closed form with NaN derivatives, with respect to each of
    `inputs`, wherever an output has no value (`status` not ok; `eps` where `bad`, an
    invalid input) and for the flight-path angle, which no closed form models."""
    lost = without_value(result.status != Status.ok, *inputs)
    fields = {q: getattr(result, q) + lost for q in (*QUANTITIES, "propellant_fraction")}
    return eqx.tree_at(
        lambda r: (r.eps, r.flight_path_angle, *(getattr(r, q) for q in fields)),
        result,
        (
            result.eps + without_value(bad, *inputs),
            result.flight_path_angle + without_value(jnp.ones(bad.shape, bool), *inputs),
            *fields.values(),
        ),
    )


def without_answer(result: EscapeResult, lost, status) -> EscapeResult:
    """`result` with NaN outputs and `status` (one code, or one per element) where
    `lost`: the elements a workflow found no answer for, whose solve only stood in."""
    lost = jnp.asarray(lost)

    def nan(x):
        return jnp.where(lost, jnp.nan, x) if jnp.issubdtype(x.dtype, jnp.floating) else x

    out = jax.tree_util.tree_map(nan, result)
    code = jnp.where(lost, jnp.asarray(status, jnp.int32), out.status).astype(jnp.int32)
    return eqx.tree_at(lambda r: r.status, out, code)


def relative_error(numeric, approximate) -> dict[str, Array]:
    """The seed's relative error `(numeric - approximate) / numeric` per quantity.

    Takes two `EscapeResult`s (or anything with the five quantities as attributes).

    NaN wherever either side has no value (for example Battin's forms at
    `eps >= 1/sqrt(20)`).
    """
    return {
        q: (getattr(numeric, q) - getattr(approximate, q)) / getattr(numeric, q) for q in QUANTITIES
    }


class EscapeSolveError(RuntimeError):
    """An integration did not reach escape; no result is returned for it."""


def failure_counts(status) -> dict[str, int]:
    """The elements without a result, counted by `Status` name, the most frequent first
    (ties in code order); `{}` when every element is ok.

    `status`: status codes, e.g. an `EscapeResult`'s `status` or a sweep table's column.
    """
    status = np.asarray(status)
    codes, counts = np.unique(status[status != Status.ok], return_counts=True)
    ranked = sorted(zip(counts.tolist(), codes.tolist()), key=lambda x: (-x[0], x[1]))
    return {Status(code).name: count for count, code in ranked}
