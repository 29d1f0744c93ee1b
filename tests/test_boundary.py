"""Applicability of Battin's forms: the analytic path boundary, bisection on tight solves,
empty and whole-range answers, and the CLI."""

import json

import numpy as np
import pytest

import escape_jax as ej
from escape_jax._workflows.boundary import relative_errors
from escape_jax.cli import main


def test_path_boundary_is_analytic():
    # err_path = 20^(1/4) sqrt(eps) exactly, so |err| <= tol for eps <= tol^2 / sqrt(20).
    for tol in (0.01, 0.1):
        res = ej.applicability("path", tol, (1e-5, ej.EPS_BATTIN_MAX), points_per_decade=4)
        expected = tol**2 / np.sqrt(20)
        assert len(res.intervals) == 1
        lo, hi = res.intervals[0]
        assert lo == 1e-5
        np.testing.assert_allclose(hi, expected, rtol=1e-10)
        assert res.crossings[0].iterations < 10


def test_radius_is_never_within_ten_percent():
    # Battin's radius is more than 30% off everywhere (docs/physics.md, Battin's closed
    # forms): an empty set.
    res = ej.applicability("radius", 0.1, (1e-5, ej.EPS_BATTIN_MAX), points_per_decade=3)
    assert res.intervals == [] and res.crossings == []
    res = ej.applicability("radius", 0.9, (1e-5, 1e-2), points_per_decade=3)
    assert res.intervals == [(1e-5, 1e-2)]  # the whole range is an answer too


def _bisect(quantity, tol, lo, hi, iterations=40):
    # Plain bisection on tight solves (rtol 1e-14), no derivatives.
    def g(e):
        return abs(float(relative_errors(np.array([e]), rtol=1e-14, atol=1e-14)[quantity][0])) - tol

    g_lo = g(lo)
    for _ in range(iterations):
        mid = np.sqrt(lo * hi)
        if np.sign(g(mid)) == np.sign(g_lo):
            lo = mid
        else:
            hi = mid
    return np.sqrt(lo * hi)


@pytest.mark.parametrize("quantity, tol", [("revolutions", 0.05), ("delta_v", 0.2)])
def test_boundary_matches_bisection(quantity, tol):
    res = ej.applicability(quantity, tol, (1e-4, ej.EPS_BATTIN_MAX), points_per_decade=4)
    assert len(res.crossings) == 1
    c = res.crossings[0]
    # Bisect on a slightly wider bracket: Newton may stop with the root on a bracket end,
    # where the tighter solve's sign can differ by rounding.
    lo, hi = c.bracket
    ref = _bisect(quantity, tol, lo * (1 - 1e-6), hi * (1 + 1e-6))
    np.testing.assert_allclose(c.eps, ref, rtol=1e-8)
    assert res.intervals == [(1e-4, c.eps)]
    assert c.newton_steps >= 1


def test_all_is_the_intersection():
    res = ej.applicability("all", 0.9, (1e-4, 0.2), points_per_decade=3)
    parts = [ej.applicability(q, 0.9, (1e-4, 0.2), points_per_decade=3) for q in ej.QUANTITIES]
    hi = min(p.intervals[0][1] if p.intervals else 0 for p in parts)
    assert len(res.intervals) == 1
    np.testing.assert_allclose(res.intervals[0][1], hi, rtol=1e-9)


def test_dimensional_view():
    res = ej.applicability("path", 0.05, (1e-6, 0.2), points_per_decade=3)
    ((lo, hi),) = res.acceleration(7.0e6, ej.MU_EARTH)
    np.testing.assert_allclose(hi, 0.05**2 / np.sqrt(20) * ej.MU_EARTH / 7.0e6**2, rtol=1e-10)
    # Over a range of r0: the boundary curve a*(r0), slope -2 in log-log, about Mars.
    r0 = np.geomspace(4e6, 4e7, 5)
    ((lo_c, hi_c),) = res.acceleration(r0, ej.BODIES["mars"])
    np.testing.assert_allclose(np.diff(np.log(hi_c)) / np.diff(np.log(r0)), -2.0, rtol=1e-12)
    np.testing.assert_allclose(hi_c * r0**2 / ej.BODIES["mars"], res.intervals[0][1], rtol=1e-12)


def test_bad_arguments():
    with pytest.raises(ValueError, match="quantity must be one of .*got quantity='speed'"):
        ej.applicability("speed", 0.1)
    with pytest.raises(ValueError, match="tol must be a positive number, got tol=-0.1"):
        ej.applicability("time", -0.1)
    with pytest.raises(ValueError, match="eps_range must end at or below 1/sqrt"):
        ej.applicability("time", 0.1, (1e-3, 1.0))


def test_cli_boundary_json(capsys):
    assert (
        main(
            [
                "boundary",
                "--quantity",
                "path",
                "--tol",
                "0.01",
                "--eps-min",
                "1e-5",
                "--json",
            ]
        )
        == 0
    )
    out = json.loads(capsys.readouterr().out)
    assert out["quantity"] == "path" and out["tol"] == 0.01
    assert len(out["intervals"]) == 1
    np.testing.assert_allclose(out["intervals"][0][1], 1e-4 / np.sqrt(20), rtol=1e-10)
    assert (
        main(
            [
                "boundary",
                "--quantity",
                "path",
                "--tol",
                "0.01",
                "--eps-min",
                "1e-5",
                "--r0",
                "7000km",
            ]
        )
        == 0
    )
    assert "m/s^2" in capsys.readouterr().out
