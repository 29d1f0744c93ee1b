"""The corrected closed forms: shipped coefficients meet the targets on eps the fit never
saw, a short rerun reproduces them, the optimiser is configurable, the constants."""

import json

import numpy as np
import optax
import pytest

import escape_jax as ej
from escape_jax._workflows.fit import worst_errors
from escape_jax._workflows.fit_model import sample_eps
from escape_jax.cli import main


@pytest.fixture(scope="module")
def fresh():
    # Seeds 0 and 1 are the shipped fit's training and held-out samples; 7 is new.
    eps = sample_eps(150, (1e-6, 0.1), seed=7)
    r = ej.solve(eps, 1.0, 1.0)
    return eps, {q: np.asarray(getattr(r, q)) for q in ej.QUANTITIES}


def test_shipped_corrections_meet_targets_on_unseen_eps(fresh):
    eps, targets = fresh
    err = worst_errors(ej.default_corrections(), eps, targets)
    assert err["radius"] <= 5e-3
    for q in ("time", "delta_v", "revolutions"):
        assert err[q] <= 1e-3, (q, err[q])
    assert err["path"] == 0.0  # the path is exact: S = mu / (2 a r0)
    battin = ej.relative_error(ej.solve(eps, 1.0, 1.0), ej.battin(eps, 1.0, 1.0))
    assert np.max(np.abs(battin["delta_v"])) > 100 * err["delta_v"]  # orders better


def test_short_rerun_reproduces_shipped(fresh):
    eps, targets = fresh
    res = ej.fit_corrections(samples=150, holdout=40, steps=3)
    ours = res.corrections.dimensionless(eps)
    shipped = ej.default_corrections().dimensionless(eps)
    for q, tol in (("radius", 2e-3), ("delta_v", 3e-4), ("revolutions", 3e-4)):
        np.testing.assert_allclose(ours[q], shipped[q], rtol=tol, err_msg=q)
    assert res.holdout_error["delta_v"] <= 1e-3
    assert res.history.shape == (3,)


def test_optimizer_is_configurable():
    # The linear start is already the least-squares optimum of the linear part; L-BFGS
    # (default) only lowers the loss from there, a small Adam step stays near it.
    lbfgs = ej.fit_corrections((1e-3, 0.1), samples=60, holdout=20, steps=10)
    assert np.all(np.diff(lbfgs.history) <= 1e-12 * lbfgs.history[0])
    adam = ej.fit_corrections(
        (1e-3, 0.1), samples=60, holdout=20, steps=10, optimizer=optax.adam(1e-9)
    )
    assert np.all(np.isfinite(adam.history)) and adam.history[-1] <= 1.05 * adam.history[0]
    assert not np.array_equal(adam.history, lbfgs.history)


def test_asymptotic_constants(fresh):
    res = ej.fit_corrections(samples=150, holdout=20, steps=0)
    c = res.asymptotics
    # The flight-path angle at escape tends to about 0.684 rad (39.2 deg); Battin's forms
    # imply c1 = 20^(1/8) = 1.454 and c2 = 20^(-1/4) = 0.473: the exact ones differ.
    value, err = c["c4 flight-path angle, rad"]
    assert abs(value - 0.6842) < 0.003 and err < 0.003
    assert abs(c["c2 r sqrt(eps)/r0"][0] - 0.8786) < 0.01
    assert abs(c["c1 (1 - dv/v0)/eps^(1/4)"][0] - 0.808) < 0.01
    assert abs(c["c3 N - 1/(8 pi eps)"][0] - 0.1155) < 0.005


def test_corrected_result_and_validity():
    r = ej.corrected(np.array([1e-7, 1e-3, 0.5]), 1.0, 1.0)
    assert list(np.asarray(r.status)) == [ej.Status.outside_validity, 0, ej.Status.outside_validity]
    num = ej.solve(1e-3, 1.0, 1.0)
    np.testing.assert_allclose(float(r.radius[1]), float(num.radius), rtol=5e-3)


def test_cli_fit_and_solve_corrected_block(tmp_path, capsys):
    out = tmp_path / "c.json"
    assert (
        main(
            [
                "fit",
                "--samples",
                "80",
                "--holdout",
                "20",
                "--steps",
                "2",
                "--eps-min",
                "1e-4",
                "--out",
                str(out),
                "--json",
            ]
        )
        == 0
    )
    payload = json.loads(capsys.readouterr().out)
    assert json.loads(out.read_text()) == payload
    assert set(payload["holdout_error"]) >= {"radius", "delta_v"}
    assert main(["solve", "--a", "1e-3", "--r0", "1", "--mu", "1", "--json"]) == 0
    solved = json.loads(capsys.readouterr().out)
    assert set(solved["corrected"]) == set(solved["battin"])
    assert abs(solved["corrected_relative_error"]["delta_v"]) < 1e-3
