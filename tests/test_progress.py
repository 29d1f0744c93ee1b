"""Progress bars where people wait, and the package logger."""

import logging

import numpy as np

import escape_jax as ej
from escape_jax._workflows.sweep import run_sweep, Sweep


def test_applicability_and_fit_show_progress(capsys):
    found = ej.applicability("path", 0.05, (1e-4, 0.2), progress=True)
    # The path's boundary is analytic, tol^2/sqrt(20), whether or not a bar is shown.
    np.testing.assert_allclose(found.intervals[0][1], 0.05**2 / 20**0.5, rtol=1e-9)
    assert "applicability" in capsys.readouterr().err
    quiet = ej.applicability("path", 0.05, (1e-4, 0.2))
    assert quiet.intervals == found.intervals and capsys.readouterr().err == ""
    fit = ej.fit_corrections(
        (1e-3, 0.1), degree=2, ripple_degree=2, samples=40, holdout=20, steps=2, progress=True
    )
    assert "fit" in capsys.readouterr().err and fit.history.size == 2


def test_sweep_and_study_log_to_the_package_logger(tmp_path, caplog):
    sweep = Sweep.from_grid(np.array([1e-2, 2e-2]), np.array([1.0]), 1.0, chunk_size=1)
    with caplog.at_level(logging.INFO, logger="escape_jax"):
        run_sweep(sweep, tmp_path / "s.csv", progress=False)
    assert "0 of 2 chunks verified on disk, 2 to solve" in caplog.text
    assert all(r.name == "escape_jax" for r in caplog.records)


def test_solve_shows_progress_for_its_buckets(capsys):
    eps = np.geomspace(1e-3, 1.0, 300)
    shown = ej.solve(eps, 1.0, 1.0, progress=True)
    err = capsys.readouterr().err
    assert "solve" in err and "300/300" in err
    np.testing.assert_array_equal(shown.radius, ej.solve(eps, 1.0, 1.0).radius)


def test_solve_shows_progress_away_from_the_seeds_case_too(capsys):
    # One derivative rule and one scheduler for every problem: the generalised solve
    # reports its buckets as the seed's does, with the same results as without the bar.
    eps = np.geomspace(1e-2, 1.0, 40)
    shown = ej.solve(eps, 1.0, 1.0, v_inf=0.2, progress=True)
    assert "40/40" in capsys.readouterr().err
    np.testing.assert_array_equal(shown.radius, ej.solve(eps, 1.0, 1.0, v_inf=0.2).radius)
