"""Bring your own correction: fit a user's JAX model of the exact solution with optax.

`fit_model(model, params, "delta_v", (1e-5, 1e-2))` samples the exact dimensionless
solution at log-uniform eps (`mu = r0 = 1`: lengths in units of `r0`, speeds of
`v0 = sqrt(mu/r0)`, times of `sqrt(r0^3/mu)`), and fits `model(eps, params)` to it by
minimising the mean squared relative error with an optax optimiser. A model that is
linear (affine) in its parameters starts from the weighted least-squares solution:
the design matrix is `jax.jacfwd` of the model with respect to the flattened parameters.

The exact solutions are cached per eps within the process (the same eps and solve
options are never solved twice), so refitting another model on the same sample costs
no integration.
"""

import time
from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np
import optax
from jax.flatten_util import ravel_pytree

from . import _x64  # noqa: F401 (switches JAX to 64-bit floats; see _x64)
from ._fit import optimiser_step, sample_eps
from ._progress import logger, progress_bar
from ._result import FIELDS
from ._solve import solve


MODEL_QUANTITIES = FIELDS
"""The dimensionless outputs a model can be fitted to."""

# (eps as 8 bytes, the solve options) -> {quantity: value}; see `exact`.
_CACHE: dict[tuple[bytes, str], dict[str, float]] = {}


def exact(eps, **solve_kwargs) -> dict[str, np.ndarray]:
    """The exact dimensionless outputs at `eps` (`mu = r0 = 1`), cached per eps."""
    eps = np.asarray(eps, dtype=np.float64).reshape(-1)
    options = repr(sorted(solve_kwargs.items()))
    keys = [(e.tobytes(), options) for e in eps]
    missing = sorted({k[0] for k in keys if k not in _CACHE})
    if missing:
        new = np.frombuffer(b"".join(missing), dtype=np.float64)
        r = solve(new, 1.0, 1.0, throw=True, **solve_kwargs)
        values = {q: np.asarray(getattr(r, q)) for q in FIELDS}
        for i, b in enumerate(missing):
            _CACHE[(b, options)] = {q: float(values[q][i]) for q in FIELDS}
    return {q: np.array([_CACHE[k][q] for k in keys]) for q in FIELDS}


@dataclass
class ModelFit:
    """What `fit_model` returns.

    - `params`: the fitted parameters (the pytree structure of the initial ones); the
      iterate with the lowest training loss, the start included.
    - `quantity`: the fitted quantity, or a tuple of them.
    - `train_error`, `holdout_error`: the largest `|relative error|` on the training and
      held-out eps; a float for one quantity, a dict per quantity for several.
    - `history`: the training loss at the start and after each optimiser step.
    - `table`: per eps: `eps`, `holdout` (bool), and per quantity `target_<q>`,
      `prediction_<q>`, `relative_error_<q>` (`(exact - model) / exact`), NumPy arrays.
    - `linear`: whether the least-squares start was used; `start_params` its result
      (or the given parameters).
    """

    model: object
    params: object
    quantity: str | tuple[str, ...]
    eps_range: tuple[float, float]
    train_error: float | dict[str, float]
    holdout_error: float | dict[str, float]
    history: np.ndarray
    table: dict[str, np.ndarray]
    linear: bool
    start_params: object = None
    seconds: float = 0.0
    _names: tuple[str, ...] = field(default=(), repr=False)

    def predict(self, eps):
        """The fitted model at `eps` (dimensionless)."""
        return self.model(jnp.asarray(eps), self.params)

    def figure(self, ax=None):
        """|relative error| of the fitted model against eps, training and held-out."""
        import matplotlib.pyplot as plt

        if ax is None:
            fig, ax = plt.subplots(figsize=(6.4, 4.0))
        else:
            fig = ax.figure
        eps, hold = self.table["eps"], self.table["holdout"]
        for q in self._names:
            err = np.abs(self.table[f"relative_error_{q}"])
            ax.loglog(eps[~hold], err[~hold], "o", ms=4, label=f"{q}, training")
            ax.loglog(eps[hold], err[hold], "x", ms=5, label=f"{q}, held out")
        ax.set_xlabel(r"$\varepsilon = a r_0^2/\mu$")
        ax.set_ylabel("|relative error| of the model")
        ax.legend()
        ax.grid(True, which="both", alpha=0.3)
        return fig


def _as_dict(names, single, out):
    return {names[0]: out} if single else {q: out[q] for q in names}


def is_linear(model, params, eps, names, single, seed=0, rtol=1e-9) -> bool:
    """Whether `model` is affine in `params`: `m(p1 + p2) = m(p1) + m(p2) - m(0)` for two
    random parameter vectors (and their scaled copies), to `rtol` of the values."""
    flat, unravel = ravel_pytree(params)
    rng = np.random.default_rng(seed)
    zero = _as_dict(names, single, model(eps, unravel(jnp.zeros_like(flat))))
    for scale in (1.0, 10.0):
        p1 = jnp.asarray(rng.normal(size=flat.shape) * scale)
        p2 = jnp.asarray(rng.normal(size=flat.shape) * scale)
        m = [_as_dict(names, single, model(eps, unravel(p))) for p in (p1 + p2, p1, p2)]
        for q in names:
            lhs, rhs = np.asarray(m[0][q]), np.asarray(m[1][q] + m[2][q] - zero[q])
            size = np.max(np.abs(np.stack([lhs, rhs, np.asarray(zero[q])]))) + 1e-300
            if not np.all(np.isfinite(lhs)) or np.max(np.abs(lhs - rhs)) > rtol * size:
                return False
    return True


def _least_squares(model, params, eps, y, names, single):
    """Weighted least squares on the relative residuals of an affine model."""
    flat, unravel = ravel_pytree(params)

    def predict(f):
        out = _as_dict(names, single, model(eps, unravel(f)))
        return jnp.concatenate([jnp.reshape(out[q], -1) for q in names])

    zero = jnp.zeros_like(flat)
    b = np.asarray(predict(zero))
    jac = np.asarray(jax.jacfwd(predict)(zero))
    target = np.concatenate([y[q] for q in names])
    w = 1.0 / target
    coef, *_ = np.linalg.lstsq(jac * w[:, None], (target - b) * w, rcond=None)
    return unravel(jnp.asarray(coef, dtype=flat.dtype))


def fit_model(
    model,
    params,
    quantity,
    eps_range,
    *,
    samples: int = 200,
    holdout: int = 100,
    optimizer: optax.GradientTransformation | None = None,
    steps: int = 200,
    linear: bool | None = None,
    seed: int = 0,
    progress: bool = False,
    **solve_kwargs,
) -> ModelFit:
    """Fit `model(eps, params)` to the exact dimensionless solution.

    **Arguments:**

    - `model`: a JAX function `model(eps, params) -> prediction` in units of `r0`,
      `v0 = sqrt(mu/r0)` and `sqrt(r0^3/mu)` (dimensionless); for a tuple `quantity` it
      returns a dict `{quantity: prediction}`.
    - `params`: the initial parameters, any pytree of float arrays.
    - `quantity`: one of `path, radius, time, delta_v, revolutions, flight_path_angle`,
      or a tuple of them (the losses add up).
    - `eps_range`: `(lo, hi)`, where to sample eps (log-uniform).
    - `samples`, `holdout`: sizes of the training and held-out samples (seeds `seed`
      and `seed + 1`, as `escape_jax.fit_corrections`).
    - `optimizer`: an optax `GradientTransformation` (default `optax.lbfgs()`).
    - `steps`: optimiser steps on the mean squared relative error.
    - `linear`: `True` starts from the weighted least-squares solution (the model must
      be affine in `params`), `False` from `params`; `None` (default) tests whether the
      model is affine (`is_linear`) and starts from least squares if it is.
    - `solve_kwargs`: passed to `escape_jax.solve` (`max_steps` for small eps, ...).

    **Returns:** a `ModelFit`.
    """
    single = isinstance(quantity, str)
    names = (quantity,) if single else tuple(quantity)
    for q in names:
        if q not in MODEL_QUANTITIES:
            raise ValueError(
                f"quantity must be one of {', '.join(MODEL_QUANTITIES)} or a tuple of them, "
                f"got {q!r}"
            )
    lo, hi = map(float, eps_range)
    if not 0 < lo < hi:
        raise ValueError(f"eps_range must be (lo, hi) with 0 < lo < hi, got {eps_range!r}")
    for name, value, least in (
        ("samples", samples, 1),
        ("holdout", holdout, 1),
        ("steps", steps, 0),
    ):
        if not (isinstance(value, int) and not isinstance(value, bool) and value >= least):
            raise ValueError(f"{name} must be an integer >= {least}, got {name}={value!r}")
    t0 = time.perf_counter()
    params = jax.tree_util.tree_map(lambda p: jnp.asarray(p, dtype=jnp.float64), params)
    train = sample_eps(samples, (lo, hi), seed)
    test = sample_eps(holdout, (lo, hi), seed + 1)
    y_train = exact(train, **solve_kwargs)
    y_test = exact(test, **solve_kwargs)
    e_train = jnp.asarray(train)
    if linear is None:
        linear = is_linear(model, params, e_train, names, single, seed)
    if linear:
        params = _least_squares(model, params, e_train, y_train, names, single)
    start = params
    y = {q: jnp.asarray(y_train[q]) for q in names}

    def loss(p):
        out = _as_dict(names, single, model(e_train, p))
        return sum(jnp.mean(((y[q] - out[q]) / y[q]) ** 2) for q in names)

    state, step = optimiser_step(loss, params, optimizer)

    best, best_loss = params, float(loss(params))
    history = [best_loss]
    with progress_bar(progress, total=steps, desc="fit_model", unit=" step") as bar:
        for _ in range(steps):
            new, state, _ = step(params, state)
            value = float(loss(new))
            if not np.isfinite(value):
                break
            params = new
            history.append(value)
            if value < best_loss:
                best, best_loss = new, value
            bar.update(1)
    logger.info("fit_model: loss %.3e after %d steps", best_loss, len(history) - 1)

    eps_all = np.concatenate([train, test])
    hold = np.concatenate([np.zeros(train.size, bool), np.ones(test.size, bool)])
    pred = _as_dict(names, single, model(jnp.asarray(eps_all), best))
    table: dict[str, np.ndarray] = {"eps": eps_all, "holdout": hold}
    worst_train, worst_test = {}, {}
    for q in names:
        target = np.concatenate([y_train[q], y_test[q]])
        p = np.broadcast_to(np.asarray(pred[q]), target.shape)
        err = (target - p) / target
        table[f"target_{q}"], table[f"prediction_{q}"] = target, p
        table[f"relative_error_{q}"] = err
        worst_train[q] = float(np.max(np.abs(err[~hold])))
        worst_test[q] = float(np.max(np.abs(err[hold])))
    return ModelFit(
        model=model,
        params=best,
        quantity=quantity if single else names,
        eps_range=(lo, hi),
        train_error=worst_train[names[0]] if single else worst_train,
        holdout_error=worst_test[names[0]] if single else worst_test,
        history=np.asarray(history),
        table=table,
        linear=bool(linear),
        start_params=start,
        seconds=time.perf_counter() - t0,
        _names=names,
    )
