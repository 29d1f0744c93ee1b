"""Bring your own correction: fit a user's JAX model of the exact solution with optax.

`fit_model(model, params, "delta_v", (1e-5, 1e-2))` samples the exact dimensionless
solution at log-uniform eps (`mu = r0 = 1`: lengths in units of `r0`, speeds of
`v0 = sqrt(mu/r0)`, times of `sqrt(r0^3/mu)`), and fits `model(eps, params)` to it by
minimising the mean squared relative error with an optax optimiser. A model that is
linear (affine) in its parameters starts from the weighted least-squares solution:
the design matrix is `jax.jacfwd` of the model with respect to the flattened parameters.

With `kappa_range=(lo, hi)` the fit runs over a second input, `kappa = v0/c` (`c` the
exhaust velocity; `kappa = 0` is constant acceleration): pairs `(eps, kappa)` are
sampled, eps log-uniform and kappa uniform, and the model is called as
`model(eps, kappa, params)`. The exact solution at a pair is
`solve(eps, 1, 1, exhaust_velocity=1/kappa)` (circular start, to zero energy unless
`v_inf` is passed through to the solve).

The exact solutions are cached per eps (per `(eps, kappa)` pair) within the process
(the same inputs and solve options are never solved twice), so refitting another model
on the same sample costs no integration.
"""

import math
import time
from dataclasses import dataclass, field

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax
from jax.flatten_util import ravel_pytree

from .._core import x64 as _x64  # noqa: F401 (switches JAX to 64-bit floats; see _x64)
from .._core.result import FIELDS
from .._io.progress import logger, progress_bar
from .._solve import solve


MODEL_QUANTITIES = FIELDS
"""The dimensionless outputs a model can be fitted to."""

KAPPA_QUANTITIES = (*FIELDS, "propellant_fraction")
"""The dimensionless outputs a two-input model `model(eps, kappa, params)` can be fitted
to: those of `MODEL_QUANTITIES` and the propellant fraction `1 - m/m0`."""

# (eps as 8 bytes, the solve options) -> {quantity: value}; see `exact`.
_CACHE: dict[tuple[bytes, str], dict[str, float]] = {}
# (eps and kappa as 16 bytes, the solve options) -> {quantity: value}.
_CACHE_KAPPA: dict[tuple[bytes, str], dict[str, float]] = {}


def sample_eps(n: int, eps_range, seed: int) -> np.ndarray:
    """`n` log-uniform eps in `eps_range`, sorted."""
    lo, hi = np.log(eps_range[0]), np.log(eps_range[1])
    return np.sort(np.exp(np.random.default_rng(seed).uniform(lo, hi, n)))


def optimiser_step(loss, params, optimizer: optax.GradientTransformation | None):
    """An optax optimiser (default L-BFGS) on `loss`: its initial state at `params`, and
    one jitted step `(params, state) -> (params, state, loss before the step)`."""
    opt = optax.with_extra_args_support(optimizer if optimizer is not None else optax.lbfgs())

    @eqx.filter_jit
    def step(p, state):
        value, grad = jax.value_and_grad(loss)(p)
        updates, state = opt.update(grad, state, p, value=value, grad=grad, value_fn=loss)
        return optax.apply_updates(p, updates), state, value

    return opt.init(params), step


def exhaust_velocity_of(kappa) -> np.ndarray:
    """The dimensionless exhaust velocity `1/kappa` (inf at `kappa = 0`)."""
    kappa = np.asarray(kappa, dtype=np.float64)
    with np.errstate(divide="ignore"):
        return np.where(kappa > 0, 1.0 / kappa, np.inf)


def exact(eps, kappa=None, **solve_kwargs) -> dict[str, np.ndarray]:
    """The exact dimensionless outputs at `eps` (`mu = r0 = 1`), cached per eps.

    With `kappa` (broadcast against `eps`), at the pairs `(eps, kappa)`: the solve runs
    with `exhaust_velocity = 1/kappa` (inf where `kappa = 0`), cached per pair, and
    the outputs include `propellant_fraction`.
    """
    if kappa is not None:
        return _exact_kappa(eps, kappa, solve_kwargs)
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


def _exact_kappa(eps, kappa, solve_kwargs) -> dict[str, np.ndarray]:
    if "exhaust_velocity" in solve_kwargs:
        raise ValueError(
            "exhaust_velocity is set by kappa (exhaust_velocity = 1/kappa with mu = r0 = 1); "
            f"do not pass it as well, got exhaust_velocity={solve_kwargs['exhaust_velocity']!r}"
        )
    eps, kappa = np.broadcast_arrays(
        np.asarray(eps, dtype=np.float64).reshape(-1), np.asarray(kappa, dtype=np.float64)
    )
    pairs = np.ascontiguousarray(np.stack([eps, kappa.reshape(-1)], 1))
    options = repr(sorted(solve_kwargs.items()))
    keys = [(row.tobytes(), options) for row in pairs]
    missing = sorted({k[0] for k in keys if k not in _CACHE_KAPPA})
    if missing:
        new = np.frombuffer(b"".join(missing), dtype=np.float64).reshape(-1, 2)
        r = solve(
            new[:, 0], 1.0, 1.0, exhaust_velocity=exhaust_velocity_of(new[:, 1]), throw=True,
            **solve_kwargs,
        )  # fmt: skip
        values = {q: np.asarray(getattr(r, q)) for q in KAPPA_QUANTITIES}
        for i, b in enumerate(missing):
            _CACHE_KAPPA[(b, options)] = {q: float(values[q][i]) for q in KAPPA_QUANTITIES}
    return {q: np.array([_CACHE_KAPPA[k][q] for k in keys]) for q in KAPPA_QUANTITIES}


def sample_pairs(n: int, eps_range, kappa_range, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """`n` pairs `(eps, kappa)`, sorted by eps: eps log-uniform in `eps_range` (the same
    eps as `sample_eps(n, eps_range, seed)`), kappa uniform in `kappa_range`."""
    rng = np.random.default_rng(seed)
    lo, hi = np.log(eps_range[0]), np.log(eps_range[1])
    eps = np.exp(rng.uniform(lo, hi, n))
    kappa = rng.uniform(kappa_range[0], kappa_range[1], n)
    order = np.argsort(eps, kind="stable")
    return eps[order], kappa[order]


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
      `prediction_<q>`, `relative_error_<q>` (`(exact - model) / exact`), NumPy arrays;
      with `kappa_range`, also `kappa` (one row per pair).
    - `linear`: whether the least-squares start was used; `start_params` its result
      (or the given parameters).
    - `kappa_range`: the kappa range of a two-input fit (`model(eps, kappa, params)`),
      None for `model(eps, params)`.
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
    kappa_range: tuple[float, float] | None = None

    def predict(self, eps, kappa=None):
        """The fitted model at `eps` (dimensionless), and at `kappa` for a two-input fit
        (`kappa_range` given: `model(eps, kappa, params)`)."""
        if self.kappa_range is None:
            if kappa is not None:
                raise ValueError(
                    f"this model was fitted over eps alone (model(eps, params)); got "
                    f"kappa={kappa!r}"
                )
            return self.model(jnp.asarray(eps), self.params)
        if kappa is None:
            raise ValueError(
                "this model was fitted over (eps, kappa): predict(eps, kappa), got kappa=None"
            )
        eps, kappa = jnp.broadcast_arrays(
            jnp.asarray(eps, jnp.float64), jnp.asarray(kappa, jnp.float64)
        )
        return self.model(eps, kappa, self.params)

    def error_table(self, eps_edges=None, kappa_edges=None, holdout: bool = True):
        """The largest `|relative error|` per bin of eps (and of kappa), per quantity.

        **Arguments:**

        - `eps_edges`: bin edges in eps (default: the decades spanning `eps_range`).
        - `kappa_edges`: bin edges in kappa for a two-input fit (default: four equal
          bins of `kappa_range`); ignored for a fit over eps alone.
        - `holdout`: the held-out sample (default) or, with False, the training one.

        **Returns:** a dict `{quantity: array}`, each array `(eps bins, kappa bins)`
        (one kappa column for a fit over eps alone), NaN where a bin holds no sample;
        and under `"eps_edges"`, `"kappa_edges"` the edges used.
        """
        eps = self.table["eps"]
        keep = self.table["holdout"] if holdout else ~self.table["holdout"]
        if eps_edges is None:
            lo, hi = np.floor(np.log10(self.eps_range[0])), np.ceil(np.log10(self.eps_range[1]))
            eps_edges = np.array([float(f"1e{int(k)}") for k in np.arange(lo, hi + 1)])
        eps_edges = np.asarray(eps_edges, dtype=np.float64)
        if self.kappa_range is None:
            kappa, kappa_edges = np.zeros_like(eps), np.array([-np.inf, np.inf])
        else:
            kappa = self.table["kappa"]
            if kappa_edges is None:
                kappa_edges = np.linspace(*self.kappa_range, 5)
            kappa_edges = np.asarray(kappa_edges, dtype=np.float64)
        i = np.searchsorted(eps_edges, eps, side="right") - 1
        j = np.searchsorted(kappa_edges, kappa, side="right") - 1
        # The upper edges are inside the last bins.
        i = np.where(eps == eps_edges[-1], eps_edges.size - 2, i)
        j = np.where(kappa == kappa_edges[-1], kappa_edges.size - 2, j)
        inside = keep & (i >= 0) & (i < eps_edges.size - 1) & (j >= 0) & (j < kappa_edges.size - 1)
        out: dict[str, np.ndarray] = {"eps_edges": eps_edges, "kappa_edges": kappa_edges}
        for q in self._names:
            err = np.abs(self.table[f"relative_error_{q}"])
            worst = np.full((eps_edges.size - 1, kappa_edges.size - 1), np.nan)
            for a, b, e in zip(i[inside], j[inside], err[inside]):
                worst[a, b] = e if np.isnan(worst[a, b]) else max(worst[a, b], e)
            out[q] = worst
        return out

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


def _bind(model, eps, kappa):
    """`params -> prediction` at fixed inputs: `model(eps, p)`, or `model(eps, kappa, p)`."""
    if kappa is None:
        return lambda p: model(eps, p)
    return lambda p: model(eps, kappa, p)


def is_linear(model, params, eps, names, single, seed=0, rtol=1e-9, kappa=None) -> bool:
    """Whether `model` is affine in `params`: `m(p1 + p2) = m(p1) + m(p2) - m(0)` for two
    random parameter vectors (and their scaled copies), to `rtol` of the values.

    With `kappa`, `model` is a two-input model `model(eps, kappa, params)`."""
    flat, unravel = ravel_pytree(params)
    rng = np.random.default_rng(seed)
    call = _bind(model, eps, kappa)
    zero = _as_dict(names, single, call(unravel(jnp.zeros_like(flat))))
    for scale in (1.0, 10.0):
        p1 = jnp.asarray(rng.normal(size=flat.shape) * scale)
        p2 = jnp.asarray(rng.normal(size=flat.shape) * scale)
        m = [_as_dict(names, single, call(unravel(p))) for p in (p1 + p2, p1, p2)]
        for q in names:
            lhs, rhs = np.asarray(m[0][q]), np.asarray(m[1][q] + m[2][q] - zero[q])
            size = np.max(np.abs(np.stack([lhs, rhs, np.asarray(zero[q])]))) + 1e-300
            if not np.all(np.isfinite(lhs)) or np.max(np.abs(lhs - rhs)) > rtol * size:
                return False
    return True


def _least_squares(model, params, eps, y, names, single, kappa=None):
    """Weighted least squares on the relative residuals of an affine model."""
    flat, unravel = ravel_pytree(params)
    call = _bind(model, eps, kappa)

    def predict(f):
        out = _as_dict(names, single, call(unravel(f)))
        return jnp.concatenate([jnp.reshape(out[q], -1) for q in names])

    zero = jnp.zeros_like(flat)
    b = np.asarray(predict(zero))
    jac = np.asarray(jax.jacfwd(predict)(zero))
    target = np.concatenate([y[q] for q in names])
    w = 1.0 / target
    coef, *_ = np.linalg.lstsq(jac * w[:, None], (target - b) * w, rcond=None)
    return unravel(jnp.asarray(coef, dtype=flat.dtype))


def _checked_params(params):
    """`params` as float64 arrays, refused where it holds no parameter or no numbers."""
    try:
        params = jax.tree_util.tree_map(lambda p: jnp.asarray(p, dtype=jnp.float64), params)
    except (TypeError, ValueError):
        raise ValueError(
            f"params must be a pytree of float arrays (the model's parameters), got "
            f"params={params!r}"
        ) from None
    if ravel_pytree(params)[0].size == 0:
        raise ValueError(
            f"params must hold at least one parameter to fit, got params={params!r} (none)"
        )
    return params


def _first_bad(values, eps) -> str:
    bad = ~np.isfinite(values)
    i = int(np.argmax(bad))
    return (
        f"{int(bad.sum())} of {bad.size} values are not finite (eps={float(eps[i])!r}: "
        f"{float(values[i])!r})"
    )


def _check_model(model, params, eps, kappa, names, single, where: str) -> None:
    """Refuse a model whose prediction at `params` is not a finite array that broadcasts
    to the shape of `eps`, or not a dict with a key per quantity (for several)."""
    call = "model(eps, params)" if kappa is None else "model(eps, kappa, params)"
    out = _bind(model, eps, kappa)(params)
    if not single:
        if not isinstance(out, dict) or not set(names) <= set(out):
            got = sorted(out) if isinstance(out, dict) else type(out).__name__
            raise ValueError(
                f"model must return a dict with the keys {', '.join(names)} for "
                f"quantity={names!r}, got {got!r} from {call}"
            )
    elif isinstance(out, dict):
        raise ValueError(
            f"model must return an array for quantity={names[0]!r} (a dict for a tuple of "
            f"quantities), got a dict with the keys {sorted(out)!r} from {call}"
        )
    for q in names:
        value = out[q] if not single else out
        shape = np.shape(value)
        if shape not in ((), (1,), tuple(eps.shape)):
            raise ValueError(
                f"model must return one value per eps: shape {tuple(eps.shape)} (or a "
                f"scalar), got shape {shape} for {q} from {call} with eps of shape "
                f"{tuple(eps.shape)}"
            )
        value = np.broadcast_to(np.asarray(value, dtype=np.float64), eps.shape)
        if not np.all(np.isfinite(value)):
            raise ValueError(
                f"model is not finite at {where} for {q}: {_first_bad(value, np.asarray(eps))}; "
                "a fit from there would stop at once"
            )


def checked_range(name, value, least: float, strict: bool) -> tuple[float, float]:
    """`(lo, hi)` of a range argument, checked: `least < lo < hi` (strict) or
    `least <= lo <= hi`, both finite."""
    try:
        lo, hi = map(float, value)
    except (TypeError, ValueError):
        lo = hi = math.nan
    ok = (least < lo < hi) if strict else (least <= lo <= hi)
    if not (ok and math.isfinite(hi)):
        rule = f"{least:g} < lo < hi" if strict else f"{least:g} <= lo <= hi"
        raise ValueError(f"{name} must be (lo, hi) with {rule}, finite, got {name}={value!r}")
    return lo, hi


def fit_model(
    model,
    params,
    quantity,
    eps_range,
    *,
    kappa_range: tuple[float, float] | None = None,
    samples: int = 200,
    holdout: int = 100,
    optimizer: optax.GradientTransformation | None = None,
    steps: int = 200,
    linear: bool | None = None,
    seed: int = 0,
    progress: bool = False,
    **solve_kwargs,
) -> ModelFit:
    """Fit `model(eps, params)` (or `model(eps, kappa, params)`) to the exact
    dimensionless solution.

    **Arguments:**

    - `model`: a JAX function `model(eps, params) -> prediction` in units of `r0`,
      `v0 = sqrt(mu/r0)` and `sqrt(r0^3/mu)` (dimensionless); for a tuple `quantity` it
      returns a dict `{quantity: prediction}`. With `kappa_range`, a function
      `model(eps, kappa, params)` of two arrays of one shape.
    - `params`: the initial parameters, any pytree of float arrays.
    - `quantity`: one of `path, radius, time, delta_v, revolutions, flight_path_angle`
      (and `propellant_fraction` with `kappa_range`: 0 at `kappa = 0`, where its
      relative error is undefined, so with `kappa_range` above 0), or a tuple of them
      (the losses add up).
    - `eps_range`: `(lo, hi)`, where to sample eps (log-uniform).
    - `kappa_range`: `(lo, hi)` with `0 <= lo <= hi`: fit over a second input, `kappa =
      v0/c` with `c` the exhaust velocity (`kappa = 0`: constant acceleration), sampled
      uniformly beside eps; the targets are `solve(eps, 1, 1, exhaust_velocity=1/kappa)`
      (circular start). Default None: over eps alone, constant acceleration.
    - `samples`, `holdout`: sizes of the training and held-out samples (seeds `seed`
      and `seed + 1`, as `escape_jax.fit_corrections`; with `kappa_range`, the eps of
      each sample are those of a fit over eps alone with the same seed).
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
    allowed = MODEL_QUANTITIES if kappa_range is None else KAPPA_QUANTITIES
    for q in names:
        if q not in allowed:
            raise ValueError(
                f"quantity must be one of {', '.join(allowed)} or a tuple of them, got {q!r}"
            )
    lo, hi = map(float, eps_range)
    if not 0 < lo < hi:
        raise ValueError(f"eps_range must be (lo, hi) with 0 < lo < hi, got {eps_range!r}")
    if kappa_range is not None:
        kappa_range = checked_range("kappa_range", kappa_range, 0.0, strict=False)
    for name, value, least in (
        ("samples", samples, 1),
        ("holdout", holdout, 1),
        ("steps", steps, 0),
    ):
        if not (isinstance(value, int) and not isinstance(value, bool) and value >= least):
            raise ValueError(f"{name} must be an integer >= {least}, got {name}={value!r}")
    t0 = time.perf_counter()
    params = _checked_params(params)
    if kappa_range is None:
        train, test = sample_eps(samples, (lo, hi), seed), sample_eps(holdout, (lo, hi), seed + 1)
        k_train = k_test = None
    else:
        train, k_train = sample_pairs(samples, (lo, hi), kappa_range, seed)
        test, k_test = sample_pairs(holdout, (lo, hi), kappa_range, seed + 1)
    e_train = jnp.asarray(train)
    kj_train = None if k_train is None else jnp.asarray(k_train)
    _check_model(model, params, e_train, kj_train, names, single, "the initial parameters")
    y_train = exact(train, k_train, **solve_kwargs)
    y_test = exact(test, k_test, **solve_kwargs)
    if linear is None:
        linear = is_linear(model, params, e_train, names, single, seed, kappa=kj_train)
    if linear:
        params = _least_squares(model, params, e_train, y_train, names, single, kappa=kj_train)
        _check_model(model, params, e_train, kj_train, names, single, "the least-squares start")
    start = params
    y = {q: jnp.asarray(y_train[q]) for q in names}

    def loss(p):
        out = _as_dict(names, single, _bind(model, e_train, kj_train)(p))
        return sum(jnp.mean(((y[q] - out[q]) / y[q]) ** 2) for q in names)

    state, step = optimiser_step(loss, params, optimizer)

    best, best_loss = params, float(loss(params))
    history = [best_loss]
    with progress_bar(progress, total=steps, desc="fit_model", unit=" step") as bar:
        for _ in range(steps):
            new, state, _ = step(params, state)
            value = float(loss(new))
            if not np.isfinite(value):
                logger.warning(
                    "fit_model: the loss is %s after step %d; the best parameters so far are kept",
                    value,
                    len(history),
                )
                break
            params = new
            history.append(value)
            if value < best_loss:
                best, best_loss = new, value
            bar.update(1)
    logger.info("fit_model: loss %.3e after %d steps", best_loss, len(history) - 1)

    eps_all = np.concatenate([train, test])
    hold = np.concatenate([np.zeros(train.size, bool), np.ones(test.size, bool)])
    table: dict[str, np.ndarray] = {"eps": eps_all, "holdout": hold}
    if kappa_range is None:
        pred = _as_dict(names, single, model(jnp.asarray(eps_all), best))
    else:
        table["kappa"] = np.concatenate([k_train, k_test])
        pred = _as_dict(
            names, single, model(jnp.asarray(eps_all), jnp.asarray(table["kappa"]), best)
        )
    worst_train, worst_test = {}, {}
    for q in names:
        target = np.concatenate([y_train[q], y_test[q]])
        p = np.broadcast_to(np.asarray(pred[q]), target.shape)
        if not np.all(np.isfinite(p)):
            raise ValueError(
                f"model is not finite at the fitted parameters for {q}: {_first_bad(p, eps_all)}"
            )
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
        kappa_range=kappa_range,
    )
