"""Results as labelled tables: the status names beside the codes, and xarray Datasets
with every variable's CF attributes from the fields table."""

import numpy as np

from .fields import CONVENTIONS, field, FIELD_TABLE, history, Status, status_attrs


def with_status_names(columns: dict) -> dict:
    """`columns` with a `status_name` column after `status` (if there is one)."""
    if "status" not in columns or "status_name" in columns:
        return dict(columns)
    out = {}
    for k, v in columns.items():
        out[k] = v
        if k == "status":
            out["status_name"] = [Status(int(s)).name for s in np.asarray(v).reshape(-1)]
    return out


def variable_attrs(name: str) -> dict:
    """CF attributes of one variable: `long_name` and `units` (flags for the status)."""
    if name == "status":
        return status_attrs()
    f = field(name)
    return {"long_name": f.long_name, **({"units": f.unit} if f.unit else {})}


SEED_TITLE = "Escape from a circular orbit under tangential thrust (escape_jax)"


def dataset(
    variables: dict,
    dims: tuple[str, ...],
    coords: dict | None = None,
    settings=None,
    title: str = SEED_TITLE,
):
    """An xarray Dataset of `variables` (arrays of one shape over `dims`), CF-labelled.

    `coords` maps a dimension (or any name) to its values; known names (`a`, `r0`, ...)
    get their units. `settings` (a dict) goes into the `history` attribute; `title`
    says what was solved (by default the seed's problem).
    """
    import xarray as xr

    data = {k: (dims, np.asarray(v), variable_attrs(k)) for k, v in variables.items()}
    coords = {
        k: (k if np.ndim(v) == 1 and k in dims else (), np.asarray(v), _coord_attrs(k))
        for k, v in (coords or {}).items()
    }
    return xr.Dataset(
        data,
        coords=coords,
        attrs={
            "Conventions": CONVENTIONS,
            "title": title,
            "history": history(settings or {}),
            "relative_error": "(numeric - approximation) / numeric",
        },
    )


def _coord_attrs(name: str) -> dict:
    return variable_attrs(name) if name in FIELD_TABLE else {}
