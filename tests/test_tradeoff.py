"""The propellant-time trade of perigee arcs (`escape_jax.tradeoff`).

References: the independent SciPy integration of the piecewise problem
(`test_throttle.perigee_arcs_reference`) at two points of the front; a brute-force
Pareto filter; dense scans of the half-width, which no optimum may lose to; the limits
themselves (feasibility); statuses where no half-width meets a limit.

The problem, eps = 2e-2 from e0 = 0.7 (r0 = mu = 1, c = 5), has a few arcs: its
sawtooth has teeth tenths of a radian wide, and a limit can be met on slivers of a few
hundredths, which is what the search must find.
"""

import numpy as np
import pytest
from test_throttle import perigee_arcs_reference

import escape_jax as ej
from escape_jax._workflows.tradeoff import pareto_mask


EPS, E0, C = 2e-2, 0.7, 5.0
KW = dict(r0=1.0, mu=1.0, eccentricity=E0, exhaust_velocity=C)


@pytest.fixture(scope="module")
def front():
    return ej.tradeoff(EPS, **KW, samples=6).front


@pytest.fixture(scope="module")
def scan(front):
    # A dense scan between the front's second and fifth samples (200 half-widths).
    w = np.linspace(front.half_width[1], front.half_width[4], 200)
    r = ej.solve(EPS, **KW, throttle=ej.PerigeeArcs(w))
    assert np.all(np.asarray(r.status) == ej.Status.ok)
    return w, np.asarray(r.delta_v), np.asarray(r.time)


def test_front_against_an_independent_integration(front):
    assert front.half_width[0] == 0.2 and front.half_width[-1] == np.pi
    assert np.all(front.status == ej.Status.ok)
    for k in (1, 3):  # the hand check, at two points of the front
        ref = perigee_arcs_reference(EPS, E0, front.half_width[k], kappa=1.0 / C)
        np.testing.assert_allclose(front.time[k], ref["time"], rtol=1e-8)
        np.testing.assert_allclose(front.delta_v[k], ref["delta_v"], rtol=1e-8)
        np.testing.assert_allclose(front.propellant_fraction[k], -np.expm1(-ref["delta_v"] / C),
                                   rtol=1e-8)  # fmt: skip
    # The trade's trend: narrower arcs save propellant and cost time.
    assert np.all(np.diff(front.delta_v[:-1]) > 0) and np.all(np.diff(front.time[:-1]) < 0)


def test_pareto_mask_against_brute_force():
    rng = np.random.default_rng(3)
    cost, time = rng.random((50, 9)), rng.random((50, 9))
    cost[0, 4] = np.nan
    brute = np.zeros(cost.shape, bool)
    for i in range(50):
        for j in range(9):
            if not np.isfinite(cost[i, j]):
                continue
            beaten = (cost[i] <= cost[i, j]) & (time[i] <= time[i, j])
            beaten &= (cost[i] < cost[i, j]) | (time[i] < time[i, j])
            brute[i, j] = not beaten[np.isfinite(cost[i])].any()
    assert np.array_equal(pareto_mask(cost, time), brute)


def test_least_propellant_within_a_time_limit(front, scan):
    # A limit met, between the third and fourth samples, only on slivers of teeth.
    limit = 0.5 * (front.time[2] + front.time[3])
    t = ej.tradeoff(EPS, **KW, samples=6, time_limit=limit)
    assert t.objective == "propellant" and int(t.status) == ej.Status.ok
    assert float(t.solution.time) <= limit
    w, dv, time = scan
    feasible = time <= limit
    # No feasible point of the dense scan needs less propellant.
    assert float(t.solution.delta_v) <= dv[feasible].min()
    # ... and the answer is a point of the problem: the solve there gives it.
    again = ej.solve(EPS, **KW, throttle=ej.PerigeeArcs(float(t.half_width)))
    np.testing.assert_allclose(float(again.delta_v), float(t.solution.delta_v), rtol=1e-12)
    # Better than any sample of the front (the sawtooth's sliver was found).
    assert float(t.solution.delta_v) < front.delta_v[(front.time <= limit)].min()


def test_shortest_time_within_a_delta_v_limit(front, scan):
    limit = 0.5 * (front.delta_v[2] + front.delta_v[3])
    t = ej.tradeoff(EPS, **KW, samples=6, delta_v_limit=limit)
    assert t.objective == "time" and int(t.status) == ej.Status.ok
    assert float(t.solution.delta_v) <= limit
    w, dv, time = scan
    assert float(t.solution.time) <= time[dv <= limit].min()
    # The same limit as a propellant fraction, by the rocket equation.
    p = ej.tradeoff(EPS, **KW, samples=6, propellant_limit=-np.expm1(-limit / C))
    np.testing.assert_allclose(float(p.solution.time), float(t.solution.time), rtol=1e-9)


def test_statuses_and_refusals(front):
    # Faster than continuous thrust: unreachable; slower than the narrowest arcs: the
    # range's end, the limit not active.
    limits = [0.5 * front.time[-1], 10 * front.time[0]]
    t = ej.tradeoff(EPS, **KW, samples=6, time_limit=limits)
    assert list(np.asarray(t.status)) == [ej.Status.unreachable_target, ej.Status.ok]
    assert np.isnan(float(t.half_width[0])) and bool(t.at_bound[1])
    assert float(t.half_width[1]) == 0.2
    assert "status: 1 of 2 ok (ok, unreachable_target)" in repr(t)
    with pytest.raises(ValueError, match="needs the thrust acceleration"):
        ej.tradeoff(r0=1.0, mu=1.0, time_limit=1.0)
    with pytest.raises(ValueError, match="at most one of time_limit"):
        ej.tradeoff(EPS, **KW, time_limit=1.0, delta_v_limit=1.0)
    with pytest.raises(ValueError, match=r"half_width must be a range 0 < low < high <= pi"):
        ej.tradeoff(EPS, **KW, half_width=(1.0, 4.0))
    with pytest.raises(ValueError, match="samples must be an integer of at least 2"):
        ej.tradeoff(EPS, **KW, samples=1)
    with pytest.raises(ValueError, match="propellant_limit must be a fraction"):
        ej.tradeoff(EPS, **KW, propellant_limit=1.5)
    with pytest.raises(ValueError, match="time_limit must be positive and finite"):
        ej.tradeoff(EPS, **KW, time_limit=-1.0)


def test_max_apoapsis_bounds_the_last_coasts():
    # Beyond the apoapsis limit the engine stays on: from e0 = 0.7 at eps = 2e-2 the
    # narrow arcs' escape time (dominated by coasts on nearly parabolic orbits) falls,
    # and their propellant rises toward continuous thrust's. A limit below the start's
    # apoapsis is continuous thrust from the start.
    w = np.array([0.5, 1.0])
    free = ej.solve(EPS, **KW, throttle=ej.PerigeeArcs(w))
    capped = ej.solve(EPS, **KW, throttle=ej.PerigeeArcs(w, max_apoapsis=20.0))
    assert np.all(np.asarray(capped.time) < np.asarray(free.time))
    assert np.all(np.asarray(capped.delta_v) > np.asarray(free.delta_v))
    low = ej.solve(EPS, **KW, throttle=ej.PerigeeArcs(w, max_apoapsis=2.0))
    cont = ej.solve(EPS, **KW, throttle=ej.PerigeeArcs(np.pi))
    np.testing.assert_allclose(np.asarray(low.delta_v), float(cont.delta_v), rtol=1e-10)
    with pytest.raises(ValueError, match="max_apoapsis must be a finite positive length"):
        ej.solve(EPS, **KW, throttle=ej.PerigeeArcs(1.0, max_apoapsis=0.0))


def test_the_command_line(front, capsys):
    import json

    from escape_jax.cli import main

    limit = float(0.5 * (front.time[2] + front.time[3]))
    argv = ["tradeoff", "--a", str(EPS), "--r0", "1", "--mu", "1", "--ecc", str(E0),
            "--exhaust-velocity", str(C), "--samples", "6"]  # fmt: skip
    assert main([*argv, "--time-limit", f"{limit!r}s", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    t = ej.tradeoff(EPS, **KW, samples=6, time_limit=limit)
    assert out["objective"] == "propellant" and out["status_name"] == "ok"
    assert out["half_width"] == float(t.half_width)
    assert out["numeric"]["delta_v"] == float(t.solution.delta_v)
    assert out["front"]["time"] == [float(x) for x in front.time]
    assert out["units"]["half_width"] == "rad" and out["settings"]["samples"] == 6
    assert main(argv) == 0  # the front alone, as a table
    text = capsys.readouterr().out
    assert "Pareto front" in text and "180.00 deg" in text
    # Refused: a fixed half-width, a limit that is not a time, a range backwards.
    assert main([*argv, "--perigee-arcs", "1"]) == 2
    assert "searches the arcs' half-width" in capsys.readouterr().err
    assert main([*argv, "--time-limit", "3km"]) == 2
    assert main([*argv, "--half-width-range", "2,1"]) == 2
    assert "half_width must be a range" in capsys.readouterr().err
    # solve: --max-apoapsis goes with --perigee-arcs, and says so in the header.
    assert main(["solve", "--a", "1e-3", "--r0", "7000km", "--max-apoapsis", "1e6km"]) == 2
    assert "goes with --perigee-arcs" in capsys.readouterr().err
