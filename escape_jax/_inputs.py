"""Validation of user input and the single governing parameter eps."""

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Bool, Float


_NAMES = ("a", "r0", "mu")


def require_x64() -> None:
    """Refuse to compute in float32: escape_jax needs 64-bit floats throughout."""
    if not jax.config.jax_enable_x64:
        raise RuntimeError(
            "escape_jax computes in float64, but 64-bit floats are disabled in JAX "
            "(jax_enable_x64=False). `import escape_jax` enables them; something turned "
            "them off again. Call `jax.config.update('jax_enable_x64', True)`."
        )


def _is_concrete(x) -> bool:
    return not isinstance(x, jax.core.Tracer)


def _as_float_array(name: str, value) -> Array:
    if isinstance(value, jax.core.Tracer) or isinstance(value, jax.Array):
        arr = value
    else:
        try:
            arr = np.asarray(value)
        except (ValueError, TypeError) as exc:
            raise ValueError(f"{name} must be a number or an array, got {name}={value!r}") from exc
    if not (jnp.issubdtype(arr.dtype, jnp.floating) or jnp.issubdtype(arr.dtype, jnp.integer)):
        raise ValueError(f"{name} must be real numbers, got {name}={value!r} (dtype {arr.dtype})")
    return jnp.asarray(arr, dtype=jnp.float64)


def _describe_bad(name: str, arr: np.ndarray, bad: np.ndarray) -> str:
    idx = np.argwhere(bad)[0]
    where = f"{name}" if arr.ndim == 0 else f"{name}[{', '.join(map(str, idx))}]"
    value = arr[tuple(idx)].item()
    count = "" if arr.size == 1 else f" ({int(bad.sum())} of {arr.size} elements invalid)"
    return f"{name} must be positive and finite, got {where}={value!r}{count}"


def as_inputs(
    a: ArrayLike, r0: ArrayLike, mu: ArrayLike, *, throw: bool | None
) -> tuple[Array, Array, Array, Bool[Array, "*batch"]]:
    """Broadcast `a, r0, mu` to float64 arrays of one shape and find invalid elements.

    **Arguments:**

    - `throw`: `True` raises `ValueError` for any invalid element, `False` never
      raises (invalid elements are reported in the returned mask), `None` raises only
      for scalar input.

    **Returns:** `(a, r0, mu, bad)`.
    """
    require_x64()
    arrays = [_as_float_array(n, v) for n, v in zip(_NAMES, (a, r0, mu))]
    try:
        shape = jnp.broadcast_shapes(*(x.shape for x in arrays))
    except ValueError:
        shapes = ", ".join(f"{n}{tuple(x.shape)}" for n, x in zip(_NAMES, arrays))
        raise ValueError(f"a, r0 and mu must broadcast to one shape, got shapes {shapes}") from None
    raise_now = throw if throw is not None else shape == ()
    bad = jnp.zeros(shape, bool)
    for name, x in zip(_NAMES, arrays):
        bad_x = ~jnp.isfinite(x) | (x <= 0)
        if raise_now and _is_concrete(x):
            bad_np = np.asarray(bad_x)
            if bad_np.any():
                raise ValueError(_describe_bad(name, np.asarray(x), bad_np))
        bad = bad | bad_x
    a, r0, mu = (jnp.broadcast_to(x, shape) for x in arrays)
    return a, r0, mu, bad


def eps_of(a: Float[Array, "*batch"], r0: Float[Array, "*batch"], mu: Float[Array, "*batch"]):
    """$\\varepsilon = a r_0^2 / \\mu$: thrust acceleration over local gravity at `r0`."""
    return a * r0**2 / mu
