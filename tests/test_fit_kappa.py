"""The corrected forms for a finite exhaust velocity: the shipped coefficients meet 1e-3
on pairs `(eps, kappa)` the fit never saw, agree with the constant-acceleration forms
at kappa = 0, obey the rocket equation, and refit through `fit_model` and the CLI.

The bar is the issue's: held-out relative error at most 1e-3 on delta-v, time and
revolutions for eps in [1e-5, 0.1] and kappa = v0/c in [0, 2] (circular start, zero
target energy). The shipped fit measured 7.7e-5, 7.5e-5 and 8.6e-5 there on 300 fresh
pairs and 124 on the edges of the range (radius 3.7e-4, path 4.1e-5;
benchmarks/corrections_kappa.py, results/corrections_kappa.json).
"""

import json
from importlib import resources

import numpy as np
import pytest

import escape_jax as ej
from escape_jax._workflows.fit_kappa import kappa_worst_errors
from escape_jax._workflows.fit_model import exhaust_velocity_of, sample_pairs
from escape_jax._workflows.forms import moment
from escape_jax.cli import main


EPS, KAPPA = (1e-5, 0.1), (0.0, 2.0)


def exact_pairs(eps, kappa):
    """The exact dimensionless solution, solved here (not through fit_model's cache)."""
    r = ej.solve(eps, 1.0, 1.0, exhaust_velocity=exhaust_velocity_of(kappa))
    assert np.all(np.asarray(r.status) == 0)
    return {q: np.asarray(getattr(r, q)) for q in (*ej.QUANTITIES, "propellant_fraction")}


@pytest.fixture(scope="module")
def fresh():
    # Seeds 0 and 1 are the shipped fit's training and held-out pairs; 11 is new. Plus
    # the corners of the range, where a fitted series is least constrained.
    eps, kappa = sample_pairs(14, EPS, KAPPA, seed=11)
    eps = np.concatenate([eps, [1e-5, 1e-5, 0.1, 0.1]])
    kappa = np.concatenate([kappa, [0.0, 2.0, 0.0, 2.0]])
    return eps, kappa, exact_pairs(eps, kappa)


def test_shipped_kappa_corrections_meet_1e_3_on_fresh_pairs(fresh):
    eps, kappa, targets = fresh
    c = ej.default_kappa_corrections()
    assert c.eps_range == EPS and c.kappa_range == KAPPA
    err = kappa_worst_errors(c, eps, kappa, targets)
    # Measured: delta_v 5.7e-5, time 3.5e-5, revolutions 2.4e-5, path 1.8e-5, radius 1.9e-4.
    for q in ("delta_v", "time", "revolutions", "path"):
        assert err[q] <= 1e-3, (q, err[q])
    assert err["radius"] <= 5e-3  # the constant-acceleration forms' bar for the radius
    # The file records its own held-out errors (300 pairs, seed 1), below the bar.
    shipped = json.loads(
        resources.files("escape_jax").joinpath("corrections_kappa.json").read_text()
    )
    assert all(shipped["holdout_error"][q] <= 1e-3 for q in ("delta_v", "time", "revolutions"))
    assert shipped["settings"]["samples"] == 1200 and shipped["settings"]["kappa_max"] == 2.0


def test_corrected_in_si_with_an_exhaust_velocity(fresh):
    # Isp 1600 s from a 7000 km Earth orbit (kappa = 0.481) at a = 0.005 m/s^2: the
    # corrected forms against the solver, every quantity and the propellant fraction.
    c = 1600 * 9.80665
    num = ej.solve(0.005, 7.0e6, exhaust_velocity=c)
    cor = ej.corrected(0.005, 7.0e6, exhaust_velocity=c)
    assert int(cor.status) == 0 and int(cor.num_steps) == 0
    for q in ("path", "time", "delta_v", "revolutions", "radius"):
        assert abs(float(getattr(cor, q)) / float(getattr(num, q)) - 1) < 1e-3, q
    assert abs(float(cor.propellant_fraction) - float(num.propellant_fraction)) < 1e-4
    assert np.isnan(float(cor.flight_path_angle))
    # The rocket equation holds exactly in the forms: m/m0 = exp(-dv/c) = 1 - a t/c.
    dv, t, pf = float(cor.delta_v), float(cor.time), float(cor.propellant_fraction)
    assert pf == pytest.approx(-np.expm1(-dv / c), rel=1e-13)
    assert 0.005 * t / c == pytest.approx(pf, rel=1e-12)


def test_kappa_zero_limit_is_the_constant_acceleration_solution():
    eps = np.geomspace(*EPS, 40)
    k0 = ej.default_kappa_corrections().dimensionless(eps, np.zeros_like(eps))
    const = ej.default_corrections().dimensionless(eps)
    r = ej.solve(eps, 1.0, 1.0)  # the seed's arc-length solve (no exhaust velocity)
    for q in ("delta_v", "time", "revolutions", "path"):
        num = np.asarray(getattr(r, q))
        # Measured: 8.6e-5 (delta_v, time), 8.6e-5 (revolutions), 3.5e-5 (path).
        assert np.max(np.abs(np.asarray(k0[q]) / num - 1)) < 1e-3, q
        assert np.max(np.abs(np.asarray(k0[q]) / np.asarray(const[q]) - 1)) < 1e-3, q
    assert np.all(np.asarray(k0["propellant_fraction"]) == 0.0)
    # Exactly the leading terms at kappa = 0: 1/(8 pi eps) and 1/(2 eps).
    assert float(moment(0.0, 3)) == 0.25 and float(moment(0.0, 1)) == 0.5
    # In SI: a huge exhaust velocity (kappa = 7.5e-9) is constant acceleration.
    a = np.array([1e-3, 5e-3, 2e-2])
    big = ej.corrected(a, 7.0e6, exhaust_velocity=1e12)
    inf = ej.corrected(a, 7.0e6)
    np.testing.assert_allclose(big.delta_v, inf.delta_v, rtol=1e-3)
    np.testing.assert_allclose(big.revolutions, inf.revolutions, rtol=1e-3)


def test_moment_series_and_closed_form_agree():
    # I_m(k) = int_0^1 (1 - s)^m exp(-k s) ds: the series (k <= 2) and the closed form
    # (k > 2) meet at k = 2; by quadrature at k = 1 and 5.
    s = np.linspace(0.0, 1.0, 200001)
    for m in (1, 3):
        for k in (1.0, 5.0):
            y = (1 - s) ** m * np.exp(-k * s)
            quad = float(np.sum((y[1:] + y[:-1]) / 2) * (s[1] - s[0]))
            assert float(moment(k, m)) == pytest.approx(quad, rel=1e-9)
        assert float(moment(2.0, m)) == pytest.approx(float(moment(2.0 + 1e-12, m)), rel=1e-10)


def test_validity_and_bad_input():
    kw = dict(exhaust_velocity=np.array([1.0, 0.2, 1.0, 1.0, 1.0]))
    kw["v_inf"] = np.array([0.0, 0.0, 0.1, 0.0, 0.0])
    a = np.array([1e-3, 1e-3, 1e-3, 1e-6, 1e-3])
    r = ej.corrected(a, 1.0, 1.0, **kw)
    # ok; kappa = 5 > 2; v_inf > 0; eps = 1e-6 < 1e-5: outside the fitted range.
    assert np.asarray(r.status).tolist() == [0, 6, 6, 6, 0]
    assert np.all(np.isnan(np.asarray(r.delta_v)[1:4]))
    with pytest.raises(ValueError, match=r"exhaust_velocity must be positive .* got "):
        ej.corrected(1e-3, 1.0, 1.0, exhaust_velocity=-1.0)
    r = ej.corrected(np.array([1e-3, 1e-3]), 1.0, 1.0, exhaust_velocity=np.array([0.0, 1.0]))
    assert np.asarray(r.status).tolist() == [ej.Status.invalid_input, 0]


def test_refit_through_fit_model_and_the_cli(tmp_path, monkeypatch, capsys):
    # A small fit: the three fit_model stages run, the coefficients read back.
    small = dict(degree=3, kappa_degree=1, ripple_degree=3, ripple_kappa_degree=1)
    res = ej.fit_kappa_corrections(
        (1e-3, 0.1), (0.0, 1.0), samples=40, holdout=10, steps=3, **small
    )
    assert res.corrections.degrees == small
    assert res.fit.kappa_range == (0.0, 1.0) and res.history.shape == (4,)
    assert res.history[-1] <= res.history[0]
    assert res.holdout_error["delta_v"] < 1e-2 and res.seconds >= res.solve_seconds > 0
    back = ej.KappaCorrections.from_json(json.loads(json.dumps(res.corrections.to_json())))
    np.testing.assert_array_equal(
        back.dimensionless(0.01, 0.5)["delta_v"],
        res.corrections.dimensionless(0.01, 0.5)["delta_v"],
    )
    with pytest.raises(ValueError, match=r"kappa_range must be \(lo, hi\).*kappa_range=\(-1"):
        ej.fit_kappa_corrections((1e-3, 0.1), (-1.0, 1.0), **small)
    with pytest.raises(ValueError, match="samples must be an integer of at least 16"):
        ej.fit_kappa_corrections((1e-3, 0.1), samples=10, **small)

    # The CLI writes a user file that default_kappa_corrections() and corrected() read.
    path = tmp_path / "mine" / "corrections_kappa.json"
    monkeypatch.setenv("ESCAPE_JAX_KAPPA_CORRECTIONS", str(path))
    argv = ["fit", "--kappa", "--eps-min", "1e-3", "--kappa-max", "1", "--degree", "3"]
    argv += ["--kappa-degree", "1", "--ripple-degree", "3", "--ripple-kappa-degree", "1"]
    argv += ["--samples", "40", "--holdout", "10", "--steps", "3", "--write-default", "--json"]
    assert main(argv) == 0
    payload = json.loads(capsys.readouterr().out)
    assert payload["settings"]["eps_min"] == 1e-3 and payload["settings"]["eps_max"] == 0.1
    assert payload["settings"]["kappa_max"] == 1.0 and payload["settings"]["samples"] == 40
    assert set(payload["holdout_error_table"]) >= {"eps_edges", "kappa_edges", "delta_v"}
    assert json.loads(path.read_text()) == payload
    mine = ej.default_kappa_corrections()
    assert mine.kappa_range == (0.0, 1.0)
    r = ej.corrected(np.array([0.01, 0.01]), 1.0, 1.0, exhaust_velocity=np.array([2.0, 0.5]))
    assert np.asarray(r.status).tolist() == [0, ej.Status.outside_validity]  # kappa 0.5, 2
    assert float(r.delta_v[0]) == float(mine.dimensionless(0.01, 0.5)["delta_v"])
    monkeypatch.setenv("ESCAPE_JAX_KAPPA_CORRECTIONS", str(tmp_path / "none.json"))
    with pytest.raises(FileNotFoundError, match="fit --kappa --write-default"):
        ej.default_kappa_corrections()
