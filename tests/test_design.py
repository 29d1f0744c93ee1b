"""Inverse design: `design` finds the input that reaches a target output.

Targets are made by solving at known inputs, so the found input can be checked against
the one that made it, and the re-solved output against the target (1e-9 relative: the
root is refined to 1e-12 relative in the unknown, and the outputs' elasticities to a, r0
are of order 1, see test_sensitivity.py).
"""

import json
import math

import numpy as np
import pytest

import escape_jax as ej
from escape_jax import cli


R0 = 7.0e6
MU = ej.MU_EARTH
V0 = math.sqrt(MU / R0)
# Log-uniform eps in [1e-5, 0.1], not on the bracket's grid.
EPS = np.sort(np.exp(np.random.default_rng(3).uniform(np.log(1e-5), np.log(0.1), 5)))
A = EPS * MU / R0**2


def test_design_reproduces_time_delta_v_and_revolutions_targets():
    ref = ej.solve(A, R0, MU)
    for quantity in ("time", "delta_v", "revolutions"):
        target = np.asarray(getattr(ref, quantity))
        d = ej.design(quantity, target, r0=R0, mu=MU)
        assert d.solve_for == "a" and d.value is d.a
        assert np.all(np.asarray(d.status) == ej.Status.ok), quantity
        back = np.asarray(getattr(ej.solve(np.asarray(d.a), R0, MU), quantity))
        np.testing.assert_allclose(back, target, rtol=1e-9, err_msg=quantity)
        np.testing.assert_allclose(getattr(d.solution, quantity), target, rtol=1e-9)
        # These three are monotone in eps over this range (their eps-derivative keeps its
        # sign): one solution, the generating a.
        np.testing.assert_allclose(d.a, A, rtol=1e-9, err_msg=quantity)
        assert not np.any(np.asarray(d.multiple)), quantity
        assert np.all(np.asarray(d.iterations) <= 20)


def test_design_for_r0_and_for_the_exhaust_velocity():
    r0 = np.array([7.0e6, 2.0e7, 4.2e7])
    ref = ej.solve(1e-3, r0, MU)
    d = ej.design("time", ref.time, solve_for="r0", a=1e-3, mu=MU)
    np.testing.assert_allclose(d.r0, r0, rtol=1e-9)
    np.testing.assert_allclose(d.solution.time, ref.time, rtol=1e-9)
    # Finite exhaust velocity: the generalised solve (energy formulation).
    c = 2.0e4
    pf = ej.solve(1e-3, R0, MU, exhaust_velocity=c).propellant_fraction
    d = ej.design("propellant_fraction", pf, solve_for="exhaust_velocity", a=1e-3, r0=R0)
    assert int(d.status) == ej.Status.ok
    np.testing.assert_allclose(float(d.exhaust_velocity), c, rtol=1e-9)


def test_unreachable_delta_v_gets_its_status_and_nan():
    # For constant acceleration from a circular orbit, delta_v/v0 falls from 1 (eps -> 0)
    # to the impulsive limit sqrt(2) - 1 = 0.41421 (eps -> infinity): 0.41 and 1.01 are
    # out of reach, 0.9 is not.
    d = ej.design("delta_v", np.array([0.41, 0.9, 1.01]) * V0, r0=R0, mu=MU)
    status = np.asarray(d.status)
    unreachable = ej.Status.unreachable_target
    assert status.tolist() == [unreachable, ej.Status.ok, unreachable]
    assert np.isnan(np.asarray(d.a)[[0, 2]]).all() and np.isfinite(float(d.a[1]))
    assert np.isnan(np.asarray(d.solution.delta_v)[[0, 2]]).all()
    np.testing.assert_allclose(float(d.solution.delta_v[1]), 0.9 * V0, rtol=1e-9)
    assert "impulsive limit" in ej.Status.unreachable_target.message


def test_cli_design_json(capsys):
    assert cli.main(["design", "--quantity", "time", "--target", "30d", "--r0", "7000km"]) == 0
    text = capsys.readouterr().out
    assert "a = " in text and "30.000 d" in text
    argv = ["design", "--quantity", "time", "--target", "30d", "--r0", "7000km", "--json"]
    assert cli.main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["schema_version"] == 1 and out["solve_for"] == "a"
    assert out["status_name"] == "ok" and out["units"]["a"] == "m/s^2"
    assert math.isclose(out["numeric"]["time"], 30 * 86400, rel_tol=1e-9)
    back = ej.solve(out["a"], 7.0e6, MU).time
    assert math.isclose(float(back), 30 * 86400, rel_tol=1e-9)
    # Below the impulsive limit: status, null, exit code 3 (finished, no result).
    argv = ["design", "--quantity", "delta_v", "--target", "2km/s", "--r0", "7000km", "--json"]
    assert cli.main(argv) == 3
    out = json.loads(capsys.readouterr().out)
    assert out["status_name"] == "unreachable_target" and out["a"] is None


class _Cubic:
    """A residual with three roots in its bracket, g(x) = (x - s)^3 - (x - s), roots at
    s - 1, s, s + 1 (a stand-in for a target met several times in the ripple), with a
    "ripple" of period 1 in x (revolutions -x)."""

    def __init__(self, shift):
        self.shift = np.asarray(shift, float)

    def evaluate(self, x, idx, slope=False):
        u = x - self.shift[idx]
        revs = (-x, -np.ones_like(x) if slope else None)
        return u**3 - u, (3 * u**2 - 1) if slope else None, np.zeros(x.shape, int), revs


def test_several_roots_give_the_smallest_and_the_flag():
    from escape_jax._workflows.design import _search

    problem = _Cubic([0.0, 0.25, 10.0])
    k = np.arange(3)
    # Brackets: the first two hold three roots each; the third only the root at 9.
    lo, hi = np.array([-3.0, -2.9, 8.5]), np.array([3.0, 3.3, 9.5])
    glo = problem.evaluate(lo, k)[0]
    x, conv, iterations, multiple = _search(problem, k, lo, hi, glo, 1e-12, 100, 200)
    assert conv.all()
    np.testing.assert_allclose(x, [-1.0, -0.75, 9.0], atol=1e-11)
    assert multiple.tolist() == [True, True, False]


def test_design_for_the_thrust_the_mass_and_the_isp():
    # Dimensionless (mu = r0 = 1): the target is made at a = 0.01 = 0.02 N / 2 kg and at
    # an exhaust velocity of 2 (an Isp of 2/G0 s); design finds each back.
    ref = ej.solve(0.01, 1.0, 1.0, exhaust_velocity=2.0)
    common = {"r0": 1.0, "mu": 1.0, "exhaust_velocity": 2.0}
    thrust = ej.design("time", ref.time, solve_for="thrust", mass=2.0, **common)
    assert thrust.solve_for == "thrust" and thrust.value is thrust.thrust
    np.testing.assert_allclose(float(thrust.thrust), 0.02, rtol=1e-9)
    mass = ej.design("time", ref.time, solve_for="mass", thrust=0.02, **common)
    np.testing.assert_allclose(float(mass.mass), 2.0, rtol=1e-9)
    np.testing.assert_allclose(float(mass.solution.time), float(ref.time), rtol=1e-9)
    g0 = 9.80665
    isp = ej.design(
        "propellant_fraction", ref.propellant_fraction, solve_for="isp", a=0.01, r0=1.0, mu=1.0
    )
    np.testing.assert_allclose(float(isp.isp), 2.0 / g0, rtol=1e-9)
    # The spacecraft given instead of a and c: thrust/mass and isp G0, the same design.
    same = ej.design("time", ref.time, solve_for="r0", thrust=0.02, mass=2.0, isp=2.0 / g0, mu=1.0)
    np.testing.assert_allclose(float(same.r0), 1.0, rtol=1e-9)


def test_half_a_spacecraft_is_refused_by_design():
    for kwargs, message in [
        ({"thrust": 0.02}, "thrust needs the mass too"),
        ({"mass": 2.0}, "mass needs the thrust too"),
        ({"thrust": 0.02, "mass": 2.0, "a": 0.01}, "give a or thrust with mass, not both"),
        ({"solve_for": "thrust"}, r"design\(solve_for='thrust'\) needs the mass"),
        ({"solve_for": "mass", "thrust": 0.02, "mass": 2.0}, "mass is the unknown"),
        ({"solve_for": "isp", "a": 0.01, "isp": 1000.0}, "isp is the unknown"),
        ({"a": 0.01, "isp": 1000.0, "exhaust_velocity": 9000.0}, "exhaust_velocity or isp"),
    ]:
        with pytest.raises(ValueError, match=message):
            ej.design("time", 30 * 86400, r0=R0, **kwargs)


def test_cli_design_for_the_thrust_and_the_mass(capsys):
    base = ["design", "--quantity", "time", "--target", "30d", "--r0", "7000km", "--json"]
    a = cli.main(base) == 0 and json.loads(capsys.readouterr().out)["a"]
    assert cli.main([*base, "--solve-for", "thrust", "--mass", "500kg"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["solve_for"] == "thrust" and out["units"]["thrust"] == "N"
    np.testing.assert_allclose(out["thrust"], 500 * a, rtol=1e-9)
    assert out["inputs"]["mass"] == 500.0
    np.testing.assert_allclose(out["inputs"]["a"], a, rtol=1e-9)
    assert cli.main([*base, "--solve-for", "mass", "--thrust", "2N"]) == 0
    np.testing.assert_allclose(json.loads(capsys.readouterr().out)["mass"], 2 / a, rtol=1e-9)
    assert cli.main([*base, "--solve-for", "thrust", "--thrust", "2N", "--mass", "5kg"]) == 2
    assert "leave out --thrust" in capsys.readouterr().err
    assert cli.main([*base, "--solve-for", "mass"]) == 2
    assert "--solve-for mass needs --thrust" in capsys.readouterr().err


def test_the_smallest_of_several_crossings_against_a_fine_scan():
    # From an eccentric start the escape radius ripples by about 7% a revolution about
    # its trend r ~ 0.88/sqrt(eps): a target of 12 r0 is met three times between eps =
    # 4.8e-3 and 6e-3. A scan finer than the ripple (about 140 points a revolution)
    # brackets every crossing; design must return the lowest.
    d = ej.design("radius", 12.0, r0=1.0, mu=1.0, eccentricity=0.3)
    assert int(d.status) == ej.Status.ok and bool(d.multiple)
    eps = np.geomspace(2.5e-3, 1.2e-2, 1500)
    g = np.log(np.asarray(ej.solve(eps, 1.0, 1.0, eccentricity=0.3).radius) / 12.0)
    crossings = np.nonzero(np.sign(g[1:]) != np.sign(g[:-1]))[0]
    assert crossings.size >= 3, crossings  # the case has several crossings
    first = crossings[0]
    assert eps[first] <= float(d.a) <= eps[first + 1], (float(d.a), eps[crossings])
    np.testing.assert_allclose(float(d.solution.radius), 12.0, rtol=1e-9)


def test_an_unreachable_propellant_fraction_is_refused_before_any_solve(monkeypatch):
    # A spiral never spends all of its mass, nor more than max_propellant_fraction: the
    # target 1.5 used to be searched for (16 s) until every solve ran out of propellant.
    from escape_jax._workflows import design as module

    calls = []
    real = module.solve
    monkeypatch.setattr(module, "solve", lambda *a, **k: calls.append(1) or real(*a, **k))
    kw = dict(solve_for="exhaust_velocity", a=1e-3, r0=R0)
    for target in (1.5, 1.0, -0.1):
        with pytest.raises(ValueError, match=rf"target must be a fraction .*target={target!r}"):
            ej.design("propellant_fraction", target, **kw)
    with pytest.raises(ValueError, match=r"below max_propellant_fraction .*target=0.3"):
        ej.design("propellant_fraction", 0.3, max_propellant_fraction=0.2, **kw)
    assert calls == []
    d = ej.design("propellant_fraction", np.array([1.5, 0.3]), max_propellant_fraction=0.2, **kw)
    assert np.asarray(d.status).tolist() == [ej.Status.invalid_input] * 2
    assert len(calls) == 1  # the one solve that assembles the (empty) solution
