"""`fit_model`: a user's JAX model fitted to the exact solution with optax.

The reference constant is c1 = lim (1 - delta_v/v0)/eps^(1/4) = 0.8081 +/- 0.0006 (the
asymptotic series of the exact solution, `escape_jax._workflows.fit.asymptotic_constants`).
"""

import jax.numpy as jnp
import numpy as np
import pytest

import escape_jax as ej
from escape_jax._workflows.fit_model import exact, is_linear


C1 = 0.8081
SMALL = (1e-6, 1e-5)


def battin_dv(eps, p):
    return 1 - p[0] * eps**0.25 + p[1] * eps**0.5


def test_fitted_c1_is_the_asymptotic_constant():
    f = ej.fit_model(
        lambda e, p: 1 - p["c1"] * e**0.25, {"c1": 0.5}, "delta_v", SMALL,
        samples=12, holdout=6, steps=10,
    )  # fmt: skip
    assert f.linear  # affine in c1: detected, least-squares start
    assert abs(float(f.params["c1"]) - C1) < 0.02
    # With the next term the leading constant stays at (or moves closer to) 0.8081.
    g = ej.fit_model(battin_dv, jnp.zeros(2), "delta_v", SMALL, samples=12, holdout=6, steps=10)
    assert abs(float(g.params[0]) - C1) < 0.005
    assert abs(float(g.params[0]) - C1) <= abs(float(f.params["c1"]) - C1) + 1e-4
    assert g.holdout_error < 1e-6 and set(g.table) >= {"eps", "holdout", "relative_error_delta_v"}


def test_linear_model_starts_from_least_squares_and_the_optimiser_keeps_it():
    rng = (1e-5, 1e-2)
    f = ej.fit_model(battin_dv, jnp.zeros(2), "delta_v", rng, samples=12, holdout=6, steps=10)
    assert f.linear
    # The least-squares solution on relative residuals, by hand.
    eps = f.table["eps"][~f.table["holdout"]]
    y = exact(eps)["delta_v"]
    design = np.stack([-(eps**0.25), eps**0.5], 1) / y[:, None]
    coef, *_ = np.linalg.lstsq(design, (y - 1) / y, rcond=None)
    np.testing.assert_allclose(f.start_params, coef, rtol=1e-8)
    assert f.history[-1] <= f.history[0] * (1 + 1e-12)
    assert np.all(np.diff(np.minimum.accumulate(f.history)) <= 0)
    # Battin's form with fitted constants: held-out error below 1e-2 (measured 3.6e-4).
    assert f.holdout_error < 1e-2


def test_nonlinear_model_and_several_quantities():
    eps = jnp.geomspace(1e-5, 1e-2, 5)
    assert not is_linear(lambda e, p: 1 - jnp.exp(p[0]) * e**0.25, jnp.zeros(1), eps,
                         ("delta_v",), True)  # fmt: skip

    def model(e, p):
        dv = 1 - jnp.exp(p["log_c1"]) * e**0.25 + p["c2"] * e**0.5
        return {"delta_v": dv, "time": dv / e}

    params = {"log_c1": jnp.asarray(0.0), "c2": jnp.asarray(0.0)}
    f = ej.fit_model(model, params, ("delta_v", "time"), (1e-5, 1e-2), samples=12,
                     holdout=6, steps=60)  # fmt: skip
    assert not f.linear
    assert f.history[-1] < 1e-3 * f.history[0]
    assert set(f.holdout_error) == {"delta_v", "time"}
    assert f.holdout_error["delta_v"] < 1e-2 and f.holdout_error["time"] < 1e-2
    assert abs(float(jnp.exp(f.params["log_c1"])) - C1) < 0.02
    fig = f.figure()
    assert fig.axes[0].get_xscale() == "log"
    import matplotlib.pyplot as plt

    plt.close(fig)


def test_two_input_fit_reproduces_the_least_squares_optimum():
    # A model over (eps, kappa), affine in its parameters: the deficit of Battin's form
    # at the end-of-spiral acceleration eps exp(kappa), with a kappa term of its own.
    def model(e, k, p):
        x = (e * jnp.exp(k)) ** 0.25
        return 1 - (p[0] + p[1] * k) * x

    rng, kappa = (1e-4, 1e-3), (0.0, 1.0)
    f = ej.fit_model(model, jnp.zeros(2), "delta_v", rng, kappa_range=kappa, samples=12,
                     holdout=6, steps=5)  # fmt: skip
    assert f.linear and f.kappa_range == kappa
    hold = f.table["holdout"]
    eps, k = f.table["eps"][~hold], f.table["kappa"][~hold]
    assert np.all((k >= 0) & (k <= 1)) and len(set(k)) == 12
    # The eps of a two-input sample are those of a one-input fit with the same seed.
    one = ej.fit_model(battin_dv, jnp.zeros(2), "delta_v", rng, samples=12, holdout=6, steps=0)
    np.testing.assert_array_equal(eps, one.table["eps"][:12])
    # The weighted least-squares optimum by hand, against solves made here.
    r = ej.solve(eps, 1.0, 1.0, exhaust_velocity=1 / k)
    y = np.asarray(r.delta_v)
    x = (eps * np.exp(k)) ** 0.25
    design = np.stack([-x, -k * x], 1) / y[:, None]
    coef, *_ = np.linalg.lstsq(design, (y - 1) / y, rcond=None)
    np.testing.assert_allclose(f.start_params, coef, rtol=1e-8)
    np.testing.assert_allclose(f.params, coef, rtol=1e-6)
    # From a poor start, without the least-squares start, L-BFGS finds the same optimum.
    g = ej.fit_model(model, jnp.array([0.5, 0.0]), "delta_v", rng, kappa_range=kappa,
                     samples=12, holdout=6, steps=30, linear=False)  # fmt: skip
    assert not g.linear
    np.testing.assert_allclose(g.params, coef, rtol=1e-5)
    # The constant is near c1 = 0.8081 (kappa = 0); measured held-out error 1.03e-3.
    assert abs(float(coef[0]) - C1) < 0.02 and f.holdout_error < 2e-3
    np.testing.assert_allclose(f.predict(eps, k), y, rtol=2e-3)
    table = f.error_table(eps_edges=[1e-4, 1e-3], kappa_edges=[0, 0.5, 1])
    assert table["delta_v"].shape == (1, 2) and np.nanmax(table["delta_v"]) == f.holdout_error
    with pytest.raises(ValueError, match=r"predict\(eps, kappa\)"):
        f.predict(eps)


def test_two_input_arguments_are_checked():
    def model(e, k, p):
        return 1 - p[0] * e**0.25

    for bad in ((-0.5, 1.0), (1.0, 0.5), (0.0, np.inf), "ab"):
        with pytest.raises(ValueError, match="kappa_range must be"):
            ej.fit_model(model, jnp.zeros(1), "delta_v", (1e-3, 1e-2), kappa_range=bad)
    with pytest.raises(ValueError, match="exhaust_velocity is set by kappa"):
        ej.fit_model(model, jnp.zeros(1), "delta_v", (1e-3, 1e-2), kappa_range=(0, 1),
                     samples=2, holdout=1, exhaust_velocity=3.0)  # fmt: skip
    with pytest.raises(ValueError, match="propellant_fraction"):
        ej.fit_model(lambda e, p: e, jnp.zeros(1), "propellant_fraction", (1e-3, 1e-2))


def test_a_model_without_a_finite_prediction_or_parameters_is_refused():
    # Each used to fail silently or deep inside: NaN predictions returned the initial
    # parameters and a NaN holdout error; no parameters, an IndexError in optax; a model
    # of the wrong shape, NumPy's broadcast error.
    rng = (1e-3, 1e-2)
    kw = dict(samples=12, holdout=6, steps=3)
    with pytest.raises(
        ValueError, match=r"model is not finite at the initial parameters .*12 of 12"
    ):
        ej.fit_model(lambda e, p: jnp.nan * p[0] + e, jnp.zeros(1), "delta_v", rng, **kw)
    for params in ({}, jnp.zeros(0)):
        with pytest.raises(ValueError, match=r"params must hold at least one parameter"):
            ej.fit_model(lambda e, p: 1 - 0.8 * e**0.25, params, "delta_v", rng, **kw)
    with pytest.raises(ValueError, match=r"params must be a pytree of float arrays"):
        ej.fit_model(battin_dv, ["a", "b"], "delta_v", rng, **kw)
    with pytest.raises(ValueError, match=r"shape \(12,\) \(or a scalar\), got shape \(2,\)"):
        ej.fit_model(lambda e, p: 1 - p[0] * jnp.ones(2), jnp.zeros(1), "delta_v", rng, **kw)
    with pytest.raises(ValueError, match=r"a dict with the keys delta_v, time .*\['delta_v'\]"):
        ej.fit_model(lambda e, p: {"delta_v": battin_dv(e, p)}, jnp.zeros(2),
                     ("delta_v", "time"), rng, **kw)  # fmt: skip
    # Finite on the training eps alone: the held-out predictions are named, not a NaN
    # error returned.
    train = ej.fit_model(battin_dv, jnp.zeros(2), "delta_v", rng, **kw).table
    seen = jnp.asarray(train["eps"][~train["holdout"]])

    def partial(e, p):
        return jnp.where(jnp.isin(e, seen), battin_dv(e, p), jnp.nan)

    with pytest.raises(ValueError, match=r"not finite at the fitted parameters .*6 of 18"):
        ej.fit_model(partial, jnp.zeros(2), "delta_v", rng, **kw)
