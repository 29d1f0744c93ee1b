"""Validation of user input, unit-bearing inputs, and the governing parameter eps.

Every number the library takes goes through `as_si`: plain numbers and arrays are SI
already; an astropy or pint quantity (or an xarray DataArray whose `attrs` name its
units) is converted to the SI unit of its argument, and one whose unit cannot be
converted is refused with a message naming the argument and the unit. A unit is never
dropped. NumPy masked arrays keep their mask: masked elements get their own status.
"""

import dataclasses
import functools
import math
import numbers
import os
import sys
from collections.abc import Mapping

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float, Int

from . import x64 as _x64  # switches JAX to 64-bit floats (see _x64)
from .bodies import BODIES, body_mu, body_radius, G0, RADII
from .fields import SI_UNITS
from .result import Status
from .steering import AbstractSteering, is_tangential
from .throttle import AbstractThrottle, is_continuous


_NAMES = ("a", "r0", "mu")


# The same units as astropy and pint spell them.
_ASTROPY = {"m/s^2": "m / s2", "m": "m", "m^3/s^2": "m3 / s2", "m/s": "m / s", "s": "s", "1": ""}
_ASTROPY.update({"rad": "rad", "m^2/s^2": "m2 / s2", "N": "N", "kg": "kg"})
_PINT = {"m/s^2": "m / s**2", "m": "m", "m^3/s^2": "m**3 / s**2", "m/s": "m / s", "s": "s"}
_PINT["1"] = "dimensionless"
_PINT.update({"rad": "radian", "m^2/s^2": "m**2 / s**2", "N": "newton", "kg": "kilogram"})

_TINY = float(np.finfo(np.float64).tiny)  # the smallest normal float64


def require_x64() -> None:
    """Refuse to compute in float32: escape_jax needs 64-bit floats throughout."""
    if not jax.config.jax_enable_x64:
        if _x64.opted_out():
            why = (
                f"JAX_ENABLE_X64={os.environ['JAX_ENABLE_X64']} in the environment switches "
                "them off, and escape_jax results cannot be computed in float32. Unset it."
            )
        else:
            why = (
                "`import escape_jax` enables them; something turned them off again. Call "
                "`jax.config.update('jax_enable_x64', True)`."
            )
        raise RuntimeError(
            "escape_jax computes in float64, but 64-bit floats are disabled in JAX "
            f"(jax_enable_x64=False). {why}"
        )


def _is_concrete(x) -> bool:
    return not isinstance(x, jax.core.Tracer)


def _unit_error(name: str, unit, si: str, value=None) -> ValueError:
    shown = "" if value is None else f" ({name}={value!r})"
    text = str(unit) or "dimensionless"
    return ValueError(f"{name} has unit {text!r}{shown}, which is not convertible to {si}")


def as_si(name: str, value, unit: str | None = None):
    """The magnitude of `value` in the SI unit of argument `name` (or in `unit`; "1"
    for a dimensionless number such as eps).

    Plain numbers, arrays and tracers are returned unchanged (they are SI already).
    astropy and pint quantities are converted; a DataArray with `attrs["units"]` is
    converted through pint. Anything else that carries a unit is refused.
    """
    si = unit or SI_UNITS[name]
    astropy_units = sys.modules.get("astropy.units")
    # Before the plain types: an astropy Quantity is a NumPy array subclass.
    if astropy_units is not None and isinstance(value, astropy_units.Quantity):
        try:
            return value.to_value(astropy_units.Unit(_ASTROPY[si]))
        except astropy_units.UnitsError:
            raise _unit_error(name, value.unit, si, value) from None
    if type(value) in (float, int, np.ndarray, np.ma.MaskedArray) or isinstance(value, jax.Array):
        return value
    if hasattr(value, "_REGISTRY") and hasattr(value, "m_as"):  # a pint Quantity
        import pint

        try:
            return value.m_as(_PINT[si])
        except pint.DimensionalityError:
            raise _unit_error(name, value.units, si, value) from None
    attrs = getattr(value, "attrs", None)
    if isinstance(attrs, dict) and "units" in attrs and hasattr(value, "values"):
        return _from_attrs(name, value, attrs["units"], si)
    for attribute in ("unit", "units"):
        if hasattr(value, attribute):
            raise ValueError(
                f"{name} carries a unit ({getattr(value, attribute)!r}) that escape_jax "
                f"cannot convert: pass an astropy or pint quantity, or a number in {si}"
            )
    return value


def _from_attrs(name: str, value, units: str, si: str):
    try:
        import pint
    except ImportError:
        raise ValueError(
            f"{name} is labelled in {units!r} (attrs['units']); install pint to convert "
            f"it, or pass its values in {si}"
        ) from None
    registry = pint.get_application_registry()
    try:
        factor = registry.Quantity(1.0, units).m_as(_PINT[si])
    except pint.DimensionalityError:
        raise _unit_error(name, units, si) from None
    except (pint.UndefinedUnitError, ValueError, AttributeError, TypeError):
        raise ValueError(
            f"{name} is labelled in {units!r} (attrs['units']): unknown unit"
        ) from None
    return np.asarray(value.values) * factor


def as_float_array(name: str, value, unit: str | None = None) -> tuple[Array, np.ndarray | None]:
    """`value` in SI (or in `unit`) as a float64 array, and its mask if it is a NumPy
    masked array."""
    value = as_si(name, value, unit)
    mask = None
    if isinstance(value, np.ma.MaskedArray):
        mask = np.ma.getmaskarray(value)
        value = value.astype(np.float64).filled(np.nan) if value.dtype.kind in "fiu" else value
    if isinstance(value, jax.core.Tracer) or isinstance(value, jax.Array):
        arr = value
    else:
        try:
            arr = np.asarray(value)
        except (ValueError, TypeError) as exc:
            raise ValueError(f"{name} must be a number or an array, got {name}={value!r}") from exc
    if not (jnp.issubdtype(arr.dtype, jnp.floating) or jnp.issubdtype(arr.dtype, jnp.integer)):
        raise ValueError(f"{name} must be real numbers, got {name}={value!r} (dtype {arr.dtype})")
    if isinstance(arr, np.ndarray) and arr.dtype.itemsize > 8:  # long double: not float64
        raise ValueError(f"{name} has dtype {arr.dtype}; escape_jax computes in float64")
    return jnp.asarray(arr, dtype=jnp.float64), mask


def _first(bad, raise_now: bool, concrete: bool) -> int | None:
    """The flat index of the first element of `bad` to refuse with an exception (where
    the call raises and the values are known), else None."""
    if raise_now and concrete and bool(np.any(np.asarray(bad))):
        return int(np.argmax(np.asarray(bad).reshape(-1)))
    return None


def _where(name: str, shape, flat_index: int) -> str:
    if shape == ():
        return name
    return f"{name}[{', '.join(map(str, np.unravel_index(flat_index, shape)))}]"


def _count(bad: np.ndarray) -> str:
    return "" if bad.size == 1 else f" ({int(bad.sum())} of {bad.size} elements invalid)"


def _describe_value(name: str, arr: np.ndarray, bad: np.ndarray) -> str:
    i = int(np.flatnonzero(bad)[0])
    value = arr.reshape(-1)[i].item()
    where = _where(name, arr.shape, i)
    if np.isfinite(value) and 0 < abs(value) < _TINY:
        return (
            f"{name} must be a normal float64, got {where}={value!r}: it is subnormal "
            f"(below {_TINY:.6g}), and JAX on a CPU computes it as zero{_count(bad)}"
        )
    return f"{name} must be positive and finite, got {where}={value!r}{_count(bad)}"


def _normal_positive(x) -> Array:
    """True where `x` is a positive, finite, normal float64 (NaN gives False)."""
    return (x >= _TINY) & (x < jnp.inf)


def _body_radius(mu: Array) -> Array:
    """The mean radius of the body whose gravitational parameter is `mu`, else 0."""
    radius = jnp.zeros_like(mu)
    for name, value in BODIES.items():
        radius = jnp.where(mu == value, RADII[name], radius)
    return radius


def positive_integer(name: str, value) -> int:
    """`value` as a Python int, refused unless it is a positive integer below 2^63
    (NumPy's integers are integers; `True` is not)."""
    integral = isinstance(value, numbers.Integral) and not isinstance(value, (bool, np.bool_))
    if not (integral and 0 < int(value) < 2**63):
        why = ""
        if isinstance(value, (bool, np.bool_)):
            why = " (a bool is not a count)"
        elif integral and int(value) > 0:
            why = " below 2^63"
        raise ValueError(f"{name} must be a positive integer{why}, got {name}={value!r}")
    return int(value)


def broadcast_named(values: dict) -> dict:
    """`values` with the xarray DataArrays among them broadcast against each other by
    dimension name (`xarray.broadcast`; the dimensions in their order of first
    appearance), so that `a` along `"a"` and `r0` along `"r0"` make a grid instead of
    being paired element by element. Shared dimensions must carry the same coordinates
    (`xarray.align(join="exact")`). Other values are left as they are (plain arrays
    broadcast by position against the result)."""
    xr = sys.modules.get("xarray")
    if xr is None:
        return values
    named = {k: v for k, v in values.items() if isinstance(v, xr.DataArray)}
    if len(named) < 2:
        return values
    try:
        xr.align(*named.values(), join="exact")
    except ValueError as exc:
        dims = ", ".join(f"{k}{tuple(v.dims)}" for k, v in named.items())
        raise ValueError(
            f"the xarray inputs {dims} differ in the coordinates of a shared dimension "
            f"({exc}); align them first (xarray.align)"
        ) from None
    return {**values, **dict(zip(named, xr.broadcast(*named.values())))}


def as_inputs(
    a: ArrayLike, r0: ArrayLike, mu: ArrayLike, *, throw: bool | None
) -> tuple[Array, Array, Array, Int[Array, "*batch"]]:
    """Broadcast `a, r0, mu` to float64 arrays of one shape and find invalid elements.

    An element is invalid (its code is not `Status.ok`) when an input is masked
    (`Status.masked_input`), not a positive, finite, normal float64, or gives an eps
    outside float64's normal range (`Status.invalid_input`), or when `mu` is a body's
    gravitational parameter (`BODIES`) and `r0` is below its mean radius
    (`Status.inside_body`).

    **Arguments:**

    - `throw`: `True` raises `ValueError` for any invalid element, `False` never
      raises (invalid elements are reported in the returned codes), `None` raises only
      for scalar input.

    **Returns:** `(a, r0, mu, code)`, `code` an int32 `Status` per element.
    """
    require_x64()
    a, r0, mu = broadcast_named({"a": a, "r0": r0, "mu": mu}).values()
    converted = [as_float_array(n, v) for n, v in zip(_NAMES, (a, r0, mu))]
    arrays = [x for x, _ in converted]
    try:
        shape = jnp.broadcast_shapes(*(x.shape for x in arrays))
    except ValueError:
        shapes = ", ".join(f"{n}{tuple(x.shape)}" for n, x in zip(_NAMES, arrays))
        raise ValueError(f"a, r0 and mu must broadcast to one shape, got shapes {shapes}") from None
    raise_now = throw if throw is not None else shape == ()
    masks = [None if m is None else jnp.asarray(np.broadcast_to(m, shape)) for _, m in converted]
    a, r0, mu, code, bads = _checked(*arrays, masks, shape)
    if raise_now and all(_is_concrete(x) for x in (a, r0, mu)) and bool(np.any(code)):
        # The checks in increasing priority, with their messages: the first to fail of the
        # highest priority is raised.
        messages = [
            lambda bad: _inside_message(r0, mu, bad),
            lambda bad: _eps_message(a, r0, mu, bad),
        ]
        for name, x in reversed(list(zip(_NAMES, arrays))):
            messages.append(
                lambda bad, n=name, v=x: _describe_value(
                    n, np.asarray(v), np.asarray(~_normal_positive(v))
                )
            )
        for name, (_, mask) in reversed(list(zip(_NAMES, converted))):
            if mask is not None:
                messages.append(lambda bad, n=name, m=mask: _masked_message(n, m))
        for bad, message in reversed(list(zip(bads, messages))):
            bad_np = np.asarray(bad)
            if bad_np.any():
                raise ValueError(message(bad_np))
    return a, r0, mu, code


@functools.partial(jax.jit, static_argnums=4)
def _checked(a, r0, mu, masks, shape):
    """`a, r0, mu` broadcast to `shape`, the `Status` code of each element, and the mask
    of each check, in increasing priority (one compiled function: as eager operations the
    checks were most of the time of a small solve)."""
    a, r0, mu = (jnp.broadcast_to(x, shape) for x in (a, r0, mu))
    bads, statuses = [r0 < _body_radius(mu)], [Status.inside_body]
    eps = a * r0**2 / mu
    values_ok = _normal_positive(a) & _normal_positive(r0) & _normal_positive(mu)
    bads.append(values_ok & ~_normal_positive(eps))
    statuses.append(Status.invalid_input)
    for x in (mu, r0, a):
        bads.append(~_normal_positive(x))
        statuses.append(Status.invalid_input)
    for mask in reversed(masks):
        if mask is not None:
            bads.append(mask)
            statuses.append(Status.masked_input)
    code = jnp.zeros(shape, jnp.int32)
    for bad, status in zip(bads, statuses):
        code = jnp.where(bad, status, code)
    return a, r0, mu, code, bads


def _masked_message(name: str, mask: np.ndarray) -> str:
    i = int(np.flatnonzero(mask)[0])
    return (
        f"{_where(name, mask.shape, i)} is masked (numpy.ma): no value to solve for{_count(mask)}"
    )


def _eps_message(a, r0, mu, bad: np.ndarray) -> str:
    i = int(np.flatnonzero(bad)[0])
    av, rv, mv = (np.float64(np.asarray(x).reshape(-1)[i]) for x in (a, r0, mu))
    with np.errstate(over="ignore", under="ignore"):
        eps = float(av * rv**2 / mv)
    what = "overflows" if not eps < np.inf or eps > 1 else "underflows"
    av, rv, mv = float(av), float(rv), float(mv)
    return (
        f"eps = a r0^2/mu {what} float64 for a={av!r}, r0={rv!r}, mu={mv!r} "
        f"(eps={eps:.6g}; it must lie in [{_TINY:.6g}, inf)){_count(bad)}"
    )


def _inside_message(r0, mu, bad: np.ndarray) -> str:
    i = int(np.flatnonzero(bad)[0])
    rv, mv = float(np.asarray(r0).reshape(-1)[i]), float(np.asarray(mu).reshape(-1)[i])
    name = next(n for n, value in BODIES.items() if value == mv)
    where = _where("r0", np.shape(r0), i)
    return (
        f"{where} = {rv / 1e3:,.6g} km is inside {name.capitalize()}, radius "
        f"{RADII[name] / 1e3:,.6g} km (mu={mv!r} is {name.capitalize()}'s){_count(bad)}"
    )


def eps_of(a: Float[Array, "*batch"], r0: Float[Array, "*batch"], mu: Float[Array, "*batch"]):
    """$\\varepsilon = a r_0^2 / \\mu$: thrust acceleration over local gravity at `r0`."""
    return a * r0**2 / mu


ORBIT_DEFAULTS = {
    "exhaust_velocity": np.inf,
    "v_inf": 0.0,
    "eccentricity": 0.0,
    "true_anomaly": 0.0,
    "max_propellant_fraction": 1.0,
}
"""The arguments beyond `a, r0, mu` and their defaults: the seed's case."""

_CHECKS = {
    # name: (valid(x), what it must be)
    "exhaust_velocity": (lambda x: x > 0, "positive (inf for constant acceleration)"),
    "v_inf": (lambda x: (x >= 0) & (x < jnp.inf), "non-negative and finite"),
    "eccentricity": (lambda x: (x >= 0) & (x < jnp.inf), "non-negative and finite"),
    "true_anomaly": (lambda x: jnp.isfinite(x), "finite"),
    "max_propellant_fraction": (lambda x: (x > 0) & (x <= 1), "in (0, 1]"),
}


def _at_default(x, value) -> bool:
    # An empty array is not "the default everywhere": it takes part in the broadcast.
    if isinstance(x, jax.core.Tracer) or np.size(x) == 0:
        return False
    try:
        return bool(np.all(np.asarray(x) == value))
    except (TypeError, ValueError):
        return False


def all_inputs(a, r0, mu, others: dict, *, throw: bool | None, tangential: bool = True):
    """One validation pass over every argument of a solve.

    `others` maps names of `ORBIT_DEFAULTS` to the values given. Each is converted to SI
    once (`as_float_array`); those at their default for every element (concretely) are
    dropped: they are inactive, and the call stays the seed's case as far as they go.
    `tangential`: whether the thrust is along the velocity (no steering law), whose
    delta-v `impulsive_delta_v` bounds from below; for any other law the bound is that
    of `any_law_delta_v`.

    **Returns:** `(a, r0, mu, given, code)`: float64 arrays of one broadcast shape, the
    active arguments by name (broadcast too) and an int32 `Status` code per element.
    """
    named = broadcast_named({"a": a, "r0": r0, "mu": mu, **others})
    a, r0, mu = (named.pop(n) for n in _NAMES)
    others = named
    a, r0, mu, code = as_inputs(a, r0, mu, throw=throw)
    given = {}
    for name, value in others.items():
        arr, mask = as_float_array(name, value)
        if mask is not None:
            raise ValueError(f"{name} is a masked array; masks are supported on a, r0, mu only")
        if not _at_default(arr, ORBIT_DEFAULTS[name]):
            given[name] = arr
    if not given:
        return a, r0, mu, given, code
    try:
        shape = jnp.broadcast_shapes(a.shape, *(x.shape for x in given.values()))
    except ValueError:
        shapes = ", ".join(f"{n}{tuple(x.shape)}" for n, x in given.items())
        raise ValueError(
            f"a, r0, mu and the thrust/orbit parameters must broadcast to one shape, got "
            f"a{tuple(a.shape)}, {shapes}"
        ) from None
    raise_now = throw if throw is not None else shape == ()
    a, r0, mu, code = (jnp.broadcast_to(x, shape) for x in (a, r0, mu, code))
    given = {n: jnp.broadcast_to(x, shape) for n, x in given.items()}
    concrete = not any(isinstance(x, jax.core.Tracer) for x in (a, *given.values()))
    for name, x in given.items():
        bad = ~_CHECKS[name][0](x)
        if (i := _first(bad, raise_now, concrete)) is not None:
            value = np.asarray(x).reshape(-1)[i].item()
            raise ValueError(
                f"{name} must be {_CHECKS[name][1]}, got {_where(name, shape, i)}={value!r}"
            )
        code = jnp.where((code == Status.ok) & bad, Status.invalid_input, code)
    if "eccentricity" in given:
        e0, nu0 = given["eccentricity"], given.get("true_anomaly", 0.0)
        code = _check_unbound(r0, mu, e0, nu0, given.get("v_inf", 0.0), code, raise_now, concrete)
        code = _check_perigee(r0, mu, e0, nu0, code, raise_now, concrete)
    if "exhaust_velocity" in given:
        code = _check_mass_ratio(r0, mu, given, code, raise_now, concrete, tangential)
    return a, r0, mu, given, code


_LAST_FRACTION = 1.0 - 2.0**-53  # the largest float64 below 1: a mass of 2^-53 m0 is left


def impulsive_delta_v(r0, mu, eccentricity=0.0, true_anomaly=0.0, v_inf=0.0):
    """A lower bound on the delta-v from the start orbit to the target energy
    `v_inf^2/2`: the impulsive burn at the start orbit's perigee, `sqrt(v_inf^2 + 2 mu/r_p)
    - v_p` (`(sqrt(2) - 1) v0` from a circle to zero energy).

    Thrust along the velocity never lowers the perigee (Gauss's equations give `dr_p/dt =
    2 a a_t (1 - e)(1 - cos nu)/(v (1 + e)) >= 0`), so the speed at energy `E` is at most
    `sqrt(2 (E + mu/r_p))`, and `delta_v = integral dE/v` is at least the integral of its
    inverse: the burn at the perigee.
    """
    p = 1.0 + eccentricity * jnp.cos(true_anomaly)
    perigee = r0 * p / (1.0 + eccentricity)
    energy0 = mu * (eccentricity * eccentricity - 1.0) / (2.0 * r0 * p)
    v_perigee = jnp.sqrt(2.0 * (energy0 + mu / perigee))
    return jnp.sqrt(jnp.square(v_inf) + 2.0 * mu / perigee) - v_perigee


def any_law_delta_v(r0, mu, eccentricity=0.0, true_anomaly=0.0, v_inf=0.0):
    """A lower bound on the delta-v from the start orbit to the target energy
    `v_inf^2/2` for any thrust direction: the energy rises at most at `a v`, and while
    the spacecraft stays above the body's mean radius `R`, `v^2 <= 2 (E + mu/R)`; so
    `delta_v >= (E1 - E0)/sqrt(2 (E1 + mu/R))` (0 about a body of unknown radius)."""
    p = 1.0 + eccentricity * jnp.cos(true_anomaly)
    energy0 = mu * (eccentricity * eccentricity - 1.0) / (2.0 * r0 * p)
    energy1 = 0.5 * jnp.square(v_inf)
    radius = _body_radius(mu)
    fastest = jnp.sqrt(2.0 * (energy1 + mu / jnp.where(radius > 0, radius, 0.0)))
    return jnp.maximum(energy1 - energy0, 0.0) / fastest


def _check_mass_ratio(r0, mu, given, code, raise_now: bool, concrete: bool, tangential=True):
    """`Status.propellant_exhausted` at once where even the impulsive delta-v
    (`impulsive_delta_v`) needs more propellant than allowed: `c ln(1/(1 - f))`, with `f`
    the `max_propellant_fraction` and at most `1 - 2^-53` (beyond it the spent fraction
    is 1 in float64, and the mass ratio soon leaves float64 altogether: the integration
    would stall until its step budget was spent)."""
    c = given["exhaust_velocity"]
    fraction = jnp.minimum(given.get("max_propellant_fraction", 1.0), _LAST_FRACTION)
    orbit = {n: given.get(n, 0.0) for n in ("eccentricity", "true_anomaly", "v_inf")}
    needed = (impulsive_delta_v if tangential else any_law_delta_v)(r0, mu, **orbit)
    reach = -c * jnp.log1p(-fraction)  # the most delta-v the propellant gives
    short = (code == Status.ok) & (needed >= reach)
    if (i := _first(short, raise_now, concrete)) is not None:
        shape = np.shape(r0)
        dv, cv, most, f = (
            float(np.broadcast_to(np.asarray(x), shape).reshape(-1)[i])
            for x in (needed, c, reach, given.get("max_propellant_fraction", 1.0))
        )
        how = "an impulsive burn at the perigee" if tangential else "at the body's surface"
        limit = (
            f"max_propellant_fraction={f!r} allows m0/m = {1 / (1 - f):.6g}"
            if f < _LAST_FRACTION
            else "float64 represents m0/m up to 2^53 (a spent fraction below 1)"
        )
        raise ValueError(
            f"exhaust_velocity={cv!r} m/s is too small for this escape: it needs a delta-v "
            f"of at least {dv:,.6g} m/s ({how}), a mass ratio m0/m "
            f">= exp(delta_v/c) = exp({dv / cv:.6g}), and {limit}, a delta-v of at most "
            f"{most:,.6g} m/s; {Status.propellant_exhausted.message.split(';')[0]}"
        )
    return jnp.where(short, Status.propellant_exhausted, code)


def _check_unbound(r0, mu, e0, nu0, v_inf, code, raise_now: bool, concrete: bool):
    """The codes of unbound start orbits (`eccentricity >= 1`).

    Such a start is solved like any other when its specific energy, `mu (e^2 - 1)/(2 p)`
    with `p = r0 (1 + e cos nu)`, is below the target `v_inf^2/2` (a parabola's is 0);
    at or above it there is no spiral to fly (`Status.no_escape_needed`). A true anomaly
    at or beyond the asymptote of a hyperbola (`1 + e cos nu <= 0`) is no point of the
    orbit: `Status.invalid_input`.
    """
    p = 1.0 + e0 * jnp.cos(nu0)  # the semi-latus rectum over r0
    off = (code == Status.ok) & (p <= 0.0)
    energy0 = mu * (e0 * e0 - 1.0) / (2.0 * r0 * jnp.where(off, 1.0, p))
    target = 0.5 * jnp.asarray(v_inf) ** 2
    reached = (code == Status.ok) & ~off & (e0 >= 1.0) & (energy0 >= target)
    if raise_now and concrete:
        values = {"e": e0, "nu": nu0, "v": v_inf, "E": energy0, "T": target}
        at = {
            k: np.broadcast_to(np.asarray(x), np.shape(r0)).reshape(-1) for k, x in values.items()
        }
        if bool(np.any(np.asarray(off))):
            i = int(np.argmax(np.asarray(off).reshape(-1)))
            e, nu = float(at["e"][i]), float(at["nu"][i])
            raise ValueError(
                f"true_anomaly={nu!r} is no point of the start orbit with eccentricity={e!r}: "
                f"1 + e cos(true_anomaly) = {1 + e * math.cos(nu):.6g} <= 0, at or beyond the "
                f"asymptote of the hyperbola (|true_anomaly| < {math.acos(-1 / e):.6g} rad)"
            )
        if bool(np.any(np.asarray(reached))):
            i = int(np.argmax(np.asarray(reached).reshape(-1)))
            e, v, energy, goal = (float(at[k][i]) for k in ("e", "v", "E", "T"))
            raise ValueError(
                f"eccentricity={e!r}: {Status.no_escape_needed.message} (its specific energy "
                f"{energy:.6g} J/kg is at or above the target v_inf^2/2 = {goal:.6g} J/kg for "
                f"v_inf={v!r})"
            )
    code = jnp.where(off, Status.invalid_input, code)
    return jnp.where(reached, Status.no_escape_needed, code)


def _check_perigee(r0, mu, e0, nu0, code, raise_now: bool, concrete: bool):
    """`Status.inside_body` where the start orbit's perigee, `r0 (1 + e cos nu)/(1 + e)`,
    is below the mean radius of the body whose `mu` it is (r0 itself is checked with
    `a` and `mu`)."""
    perigee = r0 * (1.0 + e0 * jnp.cos(nu0)) / (1.0 + e0)
    radius = _body_radius(mu)
    inside = (code == Status.ok) & (perigee < radius)
    if (i := _first(inside, raise_now, concrete)) is not None:
        rp, rv, mv = (float(np.asarray(x).reshape(-1)[i]) for x in (perigee, r0, mu))
        e, nu = (
            float(np.broadcast_to(np.asarray(x), np.shape(r0)).reshape(-1)[i]) for x in (e0, nu0)
        )
        name = next(n for n, value in BODIES.items() if value == mv)
        raise ValueError(
            f"the perigee of the start orbit, {rp / 1e3:,.6g} km from the centre (r0 = "
            f"{rv / 1e3:,.6g} km, eccentricity={e!r}, true_anomaly={nu!r}), is inside "
            f"{name.capitalize()}, radius {RADII[name] / 1e3:,.6g} km"
        )
    return jnp.where(inside, Status.inside_body, code)


def seed_case(a, r0, mu, code, exhaust_velocity, v_inf, eccentricity, true_anomaly):
    """`a, r0, mu, code` broadcast with the new parameters, where they are the seed's,
    and the new parameters as float64 arrays (for the derivatives where a closed form
    has no value).

    The closed forms (Battin's, the corrected ones) describe constant acceleration from
    a circular orbit to zero energy only: elsewhere they are not applicable. The true
    anomaly does not matter on a circle.
    """
    names = ("exhaust_velocity", "v_inf", "eccentricity", "true_anomaly")
    values = (exhaust_velocity, v_inf, eccentricity, true_anomaly)
    others = tuple(as_float_array(n, x)[0] for n, x in zip(names, values))
    c, v, e, _ = others
    seed = (c == jnp.inf) & (v == 0.0) & (e == 0.0)
    shape = jnp.broadcast_shapes(a.shape, seed.shape, *(x.shape for x in others))
    a, r0, mu, code, seed = (jnp.broadcast_to(x, shape) for x in (a, r0, mu, code, seed))
    return a, r0, mu, code, seed, tuple(jnp.broadcast_to(x, shape) for x in others)


_LAWS = {
    # name: (base class, whether a value stands for no law, what it must be, why a law
    # that never escapes does not)
    "steering": (
        AbstractSteering,
        is_tangential,
        "a steering law (escape_jax.Tangential(), Circumferential(), Radial(), "
        "FixedAngle(alpha) or an AbstractSteering of one's own)",
        "its thrust has no component along the velocity to raise the energy (for a "
        "fixed angle, |alpha| must be below pi/2)",
    ),
    "throttle": (
        AbstractThrottle,
        is_continuous,
        "a throttle law (escape_jax.Continuous(), PerigeeArcs(half_width) or an "
        "AbstractThrottle of one's own)",
        "its engine never fires (a half-width must be positive)",
    ),
}


def law_inputs(laws: dict, a, r0, mu, given: dict, code, *, throw: bool | None):
    """The laws of a solve (`steering`, `throttle`: the values given, by name), their
    parameters in SI (angles in rad) and broadcast with the other inputs (which are
    broadcast to them in turn).

    A law that stands for none (`None`, `Tangential()`, `Continuous()`) is dropped: the
    problem is as without it. A parameter that is not finite is `Status.invalid_input`,
    and where a law can never escape (`never_escapes`) the status is `Status.no_escape`.
    A throttle law from an unbound start (eccentricity 1 or more) is
    `Status.invalid_input`: its coasts are flown on an ellipse's solution.

    **Returns:** `(laws, a, r0, mu, given, code)`, `laws` those that remain by name.
    """
    out = {}
    for kind, law in laws.items():
        base, stands_for_none, what, _ = _LAWS[kind]
        if stands_for_none(law):
            continue
        if not isinstance(law, base):
            raise ValueError(f"{kind} must be {what}, got {kind}={law!r}")
        units = {f.name: f.metadata.get("unit", "1") for f in dataclasses.fields(law)}
        lengths = {f.name for f in dataclasses.fields(law) if f.metadata.get("length")}
        for field in dataclasses.fields(law):  # a list is an array, as for every input
            value = getattr(law, field.name)
            if isinstance(value, (list, tuple)):
                law = eqx.tree_at(lambda x, n=field.name: getattr(x, n), law, np.asarray(value))
        paths, treedef = jax.tree_util.tree_flatten_with_path(law)
        names = [f"{kind}{jax.tree_util.keystr(k)}" for k, _ in paths]
        leaves = [
            as_float_array(n, leaf, units.get(n.split(".")[1].split("[")[0], "1"))[0]
            for n, (_, leaf) in zip(names, paths)
        ]
        is_length = [n.split(".")[1].split("[")[0] in lengths for n in names]
        out[kind] = (treedef, names, leaves, is_length)
    if not out:
        return {}, a, r0, mu, given, code
    everything = [x for _, _, leaves, _ in out.values() for x in leaves]
    try:
        shape = jnp.broadcast_shapes(a.shape, *(x.shape for x in everything))
    except ValueError:
        shapes = ", ".join(
            f"{n}{tuple(x.shape)}"
            for _, names, leaves, _ in out.values()
            for n, x in zip(names, leaves)
        )
        raise ValueError(
            f"a law's parameters must broadcast with a and r0, got a{tuple(a.shape)} and {shapes}"
        ) from None
    a, r0, mu, code = (jnp.broadcast_to(x, shape) for x in (a, r0, mu, code))
    given = {n: jnp.broadcast_to(x, shape) for n, x in given.items()}
    raise_now = throw if throw is not None else shape == ()
    concrete = not any(isinstance(x, jax.core.Tracer) for x in everything)
    result = {}
    for kind, (treedef, names, leaves, is_length) in out.items():
        leaves = [jnp.broadcast_to(x, shape) for x in leaves]
        given_leaves = list(leaves)  # SI, for the messages
        for j, (name, x, length) in enumerate(zip(names, given_leaves, is_length)):
            bad = ~jnp.isfinite(x) | (length & ~(x > 0.0))
            if (i := _first(bad, raise_now, concrete)) is not None:
                value = np.asarray(x).reshape(-1)[i].item()
                what = "a finite positive length" if length else "finite"
                raise ValueError(f"{name} must be {what}, got {_where(name, shape, i)}={value!r}")
            code = jnp.where((code == Status.ok) & bad, Status.invalid_input, code)
            if length:  # in units of the start radius, as every length of the problem
                leaves[j] = x / r0
        law = jax.tree_util.tree_unflatten(treedef, leaves)
        hopeless = jnp.broadcast_to(law.never_escapes(), shape) & (code == Status.ok)
        if (i := _first(hopeless, raise_now, concrete)) is not None:
            values = ", ".join(
                f"{n.split('.', 1)[1]}={np.asarray(x).reshape(-1)[i].item()!r}"
                for n, x in zip(names, given_leaves)
            )
            raise ValueError(
                f"{kind}={type(law).__name__}({values}) never escapes: {_LAWS[kind][3]}"
            )
        code = jnp.where(hopeless, Status.no_escape, code)
        result[kind] = law
    if "throttle" in result and "eccentricity" in given:
        # The coasts are flown on an ellipse's solution: from an unbound start (a coast
        # on a hyperbola to its periapsis) they are not, yet.
        unbound = (given["eccentricity"] >= 1.0) & (code == Status.ok)
        if (i := _first(unbound, raise_now, concrete)) is not None:
            e = float(np.asarray(given["eccentricity"]).reshape(-1)[i])
            raise ValueError(
                f"throttle={type(result['throttle']).__name__}(...) from an unbound start "
                f"(eccentricity={e!r}) is not supported: its coasts are flown on an ellipse"
            )
        code = jnp.where(unbound, Status.invalid_input, code)
    return result, a, r0, mu, given, code


def spacecraft(a, thrust, mass, exhaust_velocity, isp):
    """`(a, exhaust_velocity)` of a spacecraft given as `a` or as `thrust` (N) with
    `mass` (kg), and as `exhaust_velocity` (m/s) or `isp` (s, `c = isp G0`); each pair
    once (`a` stays None where neither is given)."""
    given = [n for n, x in (("thrust", thrust), ("mass", mass)) if x is not None]
    if given:
        if a is not None:
            raise ValueError(f"give a or thrust with mass, not both (got a and {given[0]})")
        if len(given) == 1:
            missing = "mass" if given[0] == "thrust" else "thrust"
            raise ValueError(
                f"{given[0]} needs the {missing} too: the thrust acceleration is "
                "a = thrust/mass (or give a)"
            )
        t, m = (
            np.asarray(as_si(n, x), np.float64) for n, x in (("thrust", thrust), ("mass", mass))
        )
        a = t / m
    if isp is not None:
        if not np.all(np.isinf(np.asarray(as_si("exhaust_velocity", exhaust_velocity)))):
            raise ValueError("give exhaust_velocity or isp (exhaust_velocity = isp G0), not both")
        exhaust_velocity = np.asarray(as_si("isp", isp), np.float64) * G0
    return a, exhaust_velocity


def v_inf_of_c3(v_inf, c3, *, throw: bool | None):
    """The `v_inf` of a solve given as a C3: `sqrt(c3)`, or `v_inf` itself without one.

    `c3` (m^2/s^2, or a quantity of specific energy) is the target's characteristic
    energy `v_inf^2`; with it, `v_inf` must be left at 0. A negative or non-finite C3 is
    refused (`throw=True`, or `throw=None` and a scalar `c3`) or gives NaN, hence
    `Status.invalid_input`, for its elements alone. A derivative with respect to `c3` at
    `c3 = 0` is NaN (that of the square root; the outputs' own derivative there is
    finite): differentiate with respect to `v_inf` there, or at a small positive C3.
    """
    if c3 is None:
        return v_inf
    given = c3
    c3, mask = as_float_array("c3", c3)
    if mask is not None:
        raise ValueError("c3 is a masked array; masks are supported on a, r0, mu only")
    if not _at_default(as_float_array("v_inf", v_inf)[0], 0.0):
        raise ValueError(
            f"give v_inf or c3 (= v_inf^2), not both: got v_inf={v_inf!r} and c3={given!r}"
        )
    bad = ~((c3 >= 0) & (c3 < jnp.inf))
    raise_now = throw if throw is not None else c3.shape == ()
    if raise_now and _is_concrete(c3) and bool(np.any(np.asarray(bad))):
        i = int(np.argmax(np.asarray(bad).reshape(-1)))
        value = np.asarray(c3).reshape(-1)[i].item()
        raise ValueError(
            f"c3 must be non-negative and finite (a negative C3 is a bound orbit, not a "
            f"departure), got {_where('c3', c3.shape, i)}={value!r}"
        )
    return jnp.sqrt(jnp.where(bad, jnp.nan, c3))


START_POINTS = ("perigee", "apogee")
"""Where an `Orbit` given by its apsides starts the spiral (`start`)."""


class Orbit(Mapping):
    """The initial orbit as engineers state it, by its perigee and apogee (radii, or
    altitudes above the body's mean radius), converted once into the `r0`,
    `eccentricity` and `true_anomaly` of `solve`.

    An `Orbit` is a mapping of those three (and of `mu` when a `body` is named), so that
    every function that takes them takes it unpacked:

    ```python
    gto = ej.Orbit(perigee=6678e3, apogee=42164e3)          # a GTO, start at perigee
    r = ej.solve(0.2 / 500, **gto, exhaust_velocity=1600 * 9.80665, c3=1e6)
    ej.Orbit(perigee_altitude=300e3, apogee_altitude=35786e3, start="apogee")
    ej.Orbit(perigee=3700e3, apogee=20000e3, body="mars")   # adds mu=Mars's
    ```

    **Arguments** (keywords; SI, or astropy/pint quantities):

    - `perigee` or `perigee_altitude`, and `apogee` or `apogee_altitude`: each apsis
      once, as a radius from the body's centre (m) or an altitude above its mean
      radius (m; `RADII`). `perigee <= apogee`; equal apsides are a circle.
    - `body`: the body by name (`BODIES`): its radius for the altitudes (default
      Earth's) and for the check that the perigee is above the surface, and its `mu`,
      which the mapping then carries.
    - `start`: `"perigee"` (default; `r0` is the perigee radius, true anomaly 0) or
      `"apogee"` (`r0` the apogee radius, true anomaly pi).
    - `true_anomaly`: any other start point, rad (not with `start`); `r0` is then the
      radius there, `p/(1 + e cos nu)` with `p = 2 r_a r_p/(r_a + r_p)`.
    - `throw`: as for `solve`: `True` raises for any invalid element, `None` (default)
      for scalar input only, `False` never (an invalid element gets NaN, so
      `Status.invalid_input` in a solve; a perigee inside the body gets
      `Status.inside_body` from the solve's own check).

    **Attributes:** `r0`, `eccentricity` (`(r_a - r_p)/(r_a + r_p)`), `true_anomaly`
    (float64 arrays of the broadcast shape), `perigee`, `apogee` (radii, m), `body` and
    `mu` (None without a `body`).
    """

    def __init__(
        self,
        *,
        perigee=None,
        apogee=None,
        perigee_altitude=None,
        apogee_altitude=None,
        body: str | None = None,
        start: str | None = None,
        true_anomaly=None,
        throw: bool | None = None,
    ):
        if start is not None and start not in START_POINTS:
            raise ValueError(f"start must be 'perigee' or 'apogee', got start={start!r}")
        if start is not None and true_anomaly is not None:
            raise ValueError(
                f"give start or true_anomaly, not both (start={start!r} is true anomaly "
                f"{0 if start == 'perigee' else 'pi'}; got true_anomaly={true_anomaly!r})"
            )
        altitudes = perigee_altitude is not None or apogee_altitude is not None
        radius = body_radius(body) if body is not None else None
        if radius is None and altitudes:
            radius = RADII["earth"]
        rp = self._apsis("perigee", perigee, perigee_altitude, radius)
        ra = self._apsis("apogee", apogee, apogee_altitude, radius)
        nu = None if true_anomaly is None else as_float_array("true_anomaly", true_anomaly)[0]
        shape = jnp.broadcast_shapes(rp.shape, ra.shape, () if nu is None else nu.shape)
        rp, ra = jnp.broadcast_to(rp, shape), jnp.broadcast_to(ra, shape)
        bad = ~(_normal_positive(rp) & _normal_positive(ra) & (rp <= ra))
        if nu is not None:
            nu = jnp.broadcast_to(nu, shape)
            bad = bad | ~jnp.isfinite(nu)
        raise_now = throw if throw is not None else shape == ()
        concrete = all(_is_concrete(x) for x in (rp, ra, nu))
        if raise_now and concrete:
            self._refuse(rp, ra, nu, radius, body)
        e = (ra - rp) / (ra + rp)
        if nu is None:
            nu = jnp.full(shape, 0.0 if start != "apogee" else math.pi, jnp.float64)
            r0 = ra if start == "apogee" else rp
        else:
            r0 = 2.0 * ra * rp / (ra + rp) / (1.0 + e * jnp.cos(nu))
        self.r0 = jnp.where(bad, jnp.nan, r0)
        self.eccentricity = jnp.where(bad, jnp.nan, e)
        self.true_anomaly = nu
        self.perigee, self.apogee = rp, ra
        self.body = None if body is None else body.strip().lower()
        self.mu = None if body is None else body_mu(body)

    @staticmethod
    def _apsis(name, r, h, radius):
        if r is not None and h is not None:
            raise ValueError(f"give {name} or {name}_altitude, not both")
        if r is None and h is None:
            raise ValueError(
                f"the {name} is needed: {name}= (a radius from the body's centre) or "
                f"{name}_altitude= (above its mean radius)"
            )
        if r is not None:
            return as_float_array(name, r)[0]
        return radius + as_float_array(f"{name}_altitude", h)[0]

    @staticmethod
    def _refuse(rp, ra, nu, radius, body):
        """Raise for the first invalid element: the reason, the values, the names."""
        rp_np, ra_np = np.asarray(rp), np.asarray(ra)
        shape = rp_np.shape
        for name, x in (("perigee", rp_np), ("apogee", ra_np)):
            bad = ~(np.isfinite(x) & (x > 0))
            if bad.any():
                i = int(np.argmax(bad.reshape(-1)))
                raise ValueError(
                    f"the {name} radius must be positive and finite, got "
                    f"{_where(name, shape, i)}={x.reshape(-1)[i].item()!r} m"
                )
        if nu is not None and not np.all(np.isfinite(np.asarray(nu))):
            raise ValueError(f"true_anomaly must be finite, got true_anomaly={nu!r}")
        above = rp_np > ra_np
        if above.any():
            i = int(np.argmax(above.reshape(-1)))
            rp_i, ra_i = rp_np.reshape(-1)[i], ra_np.reshape(-1)[i]
            raise ValueError(
                f"the perigee must not be above the apogee, got {_where('perigee', shape, i)}"
                f" = {rp_i / 1e3:,.6g} km > {_where('apogee', shape, i)} = {ra_i / 1e3:,.6g} km"
            )
        if radius is not None and np.any(rp_np < radius):
            i = int(np.argmax((rp_np < radius).reshape(-1)))
            name = (body or "earth").strip().capitalize()
            raise ValueError(
                f"the perigee, {rp_np.reshape(-1)[i] / 1e3:,.6g} km from the centre "
                f"(altitude {(rp_np.reshape(-1)[i] - radius) / 1e3:,.6g} km), is inside "
                f"{name}, radius {radius / 1e3:,.6g} km"
            )

    def _keys(self) -> tuple[str, ...]:
        return ("r0", "eccentricity", "true_anomaly", *(() if self.mu is None else ("mu",)))

    def __getitem__(self, key):
        if key not in self._keys():
            raise KeyError(key)
        return getattr(self, key)

    def __iter__(self):
        return iter(self._keys())

    def __len__(self) -> int:
        return len(self._keys())

    def __repr__(self) -> str:
        if not all(_is_concrete(x) for x in (self.r0, self.eccentricity)):
            return f"Orbit(<traced>, keys={list(self)})"
        if np.shape(self.r0) != ():
            return f"Orbit(shape {np.shape(self.r0)}, keys={list(self)})"
        body = "" if self.body is None else f", {self.body.capitalize()}"
        return (
            f"Orbit(perigee {float(self.perigee) / 1e3:,.6g} km x apogee "
            f"{float(self.apogee) / 1e3:,.6g} km{body}: r0={float(self.r0)!r} m, "
            f"eccentricity={float(self.eccentricity)!r}, "
            f"true_anomaly={float(self.true_anomaly)!r} rad)"
        )
