"""Inputs that used to be misread: units, masks, subnormals, eps out of range, bodies."""

import re

import astropy.units as u
import diffrax as dfx
import numpy as np
import pint
import pytest
import xarray as xr

import escape_jax as ej
from escape_jax.cli import main


UREG = pint.UnitRegistry()
SEED = {"a": 5e-3, "r0": 7e6}  # the seed's case, SI


@pytest.fixture(scope="module")
def seed():
    return ej.solve(SEED["a"], SEED["r0"])


@pytest.mark.parametrize(
    "quantities",
    [
        {"a": 5 * u.mm / u.s**2, "r0": 7000 * u.km},
        {"a": 5 * u.mm / u.s**2, "r0": 7000 * u.km, "mu": 398600.4418 * u.km**3 / u.s**2},
        {"a": UREG.Quantity(5, "mm/s^2"), "r0": UREG.Quantity(7000, "km")},
        {"a": 5e-3, "r0": UREG.Quantity(7e3, "km"), "mu": UREG.Quantity(398600.4418, "km^3/s^2")},
        {"a": xr.DataArray(5.0, attrs={"units": "mm/s^2"}), "r0": 7e6},
    ],
    ids=["astropy", "astropy-mu", "pint", "pint-mu", "xarray-attrs"],
)
def test_quantities_are_converted_to_si(quantities, seed):
    r = ej.solve(**quantities)
    assert float(r.radius) == float(seed.radius) and float(r.eps) == float(seed.eps)
    b = ej.battin(**quantities)
    assert float(b.time) == float(ej.battin(SEED["a"], SEED["r0"]).time)
    c = ej.corrected(**quantities)
    assert float(c.delta_v) == float(ej.corrected(SEED["a"], SEED["r0"]).delta_v)


def test_quantity_arrays_and_trajectory():
    a = np.array([4.0, 5.0]) * u.mm / u.s**2
    r = ej.solve(a, 7000 * u.km)
    np.testing.assert_array_equal(r.radius, ej.solve(np.array([4e-3, 5e-3]), 7e6).radius)
    path = ej.trajectory(5 * u.mm / u.s**2, 7000 * u.km, points_per_revolution=4)
    assert path["r"][0] == 7e6


@pytest.mark.parametrize(
    "kwargs, pattern",
    [
        ({"a": 5 * u.mm, "r0": 7e6}, r"a has unit 'mm' .*not convertible to m/s\^2"),
        ({"a": 5e-3, "r0": 7 * u.s}, r"r0 has unit 's' .*not convertible to m"),
        ({"a": 5e-3, "r0": 7e6, "mu": 4e14 * u.m**2}, r"mu has unit 'm2' .*m\^3/s\^2"),
        ({"a": 5 * u.dimensionless_unscaled, "r0": 7e6}, r"a has unit 'dimensionless'"),
        ({"a": UREG.Quantity(5, "km"), "r0": 7e6}, r"a has unit 'kilometer'"),
        ({"a": xr.DataArray(5.0, attrs={"units": "parsec"}), "r0": 7e6}, r"a has unit 'parsec'"),
        ({"a": xr.DataArray(5.0, attrs={"units": "furlongz"}), "r0": 7e6}, r"unknown unit"),
    ],
)
def test_unconvertible_units_are_refused(kwargs, pattern):
    with pytest.raises(ValueError, match=pattern):
        ej.solve(**kwargs)
    with pytest.raises(ValueError, match=pattern):
        ej.battin(**kwargs)


def test_unknown_unit_bearing_object_is_refused():
    class Tagged(float):
        unit = "furlong/fortnight^2"

    with pytest.raises(ValueError, match="a carries a unit .*furlong.* cannot convert"):
        ej.solve(Tagged(5e-3), 7e6)


def test_masked_elements_are_not_solved():
    a = np.ma.array([0.01, 0.02, 0.03], mask=[False, True, False])
    r = ej.solve(a, 1.0, 1.0)
    assert list(np.asarray(r.status)) == [0, ej.Status.masked_input, 0]
    assert np.isnan(np.asarray(r.radius)[1])
    good = ej.solve(np.array([0.01, 0.03]), 1.0, 1.0)
    np.testing.assert_array_equal(np.asarray(r.radius)[[0, 2]], good.radius)
    with pytest.raises(ValueError, match=r"a\[1\] is masked"):
        ej.solve(a, 1.0, 1.0, throw=True)
    with pytest.raises(ValueError, match="r0 is masked"):
        ej.solve(0.01, np.ma.masked_array(1.0, mask=True), 1.0)
    assert np.asarray(ej.battin(a, 1.0, 1.0).status)[1] == ej.Status.masked_input


def test_subnormal_input_is_named_so():
    with pytest.raises(
        ValueError, match=r"a must be a normal float64, got a=5e-324: it is subnormal"
    ):
        ej.solve(5e-324, 1.0, 1.0)


@pytest.mark.parametrize(
    "a, r0, mu, what",
    [
        (1e-300, 1.0, 1e20, "underflows"),
        (1e300, 1e10, 1.0, "overflows"),
        (1e300, 1e200, 1.0, "overflows"),
    ],
)
def test_eps_out_of_float64_range(a, r0, mu, what):
    # eps = a r0^2/mu leaves float64's normal range though each input is a fine number.
    with pytest.raises(ValueError, match=re.escape(f"eps = a r0^2/mu {what} float64 for a={a!r}")):
        ej.solve(a, r0, mu)
    r = ej.solve(np.array([a, 0.01]), np.array([r0, 1.0]), np.array([mu, 1.0]))
    assert list(np.asarray(r.status)) == [ej.Status.invalid_input, 0]


def test_r0_inside_a_known_body():
    with pytest.raises(ValueError, match=r"r0 = 1,000 km is inside Earth, radius 6,371.01 km"):
        ej.solve(5e-3, 1e6)
    with pytest.raises(ValueError, match="inside Mars, radius 3,389.5 km"):
        ej.solve(5e-3, 3e6, ej.BODIES["mars"])
    r = ej.solve(5e-3, np.array([1e6, 7e6]))
    assert list(np.asarray(r.status)) == [ej.Status.inside_body, 0]
    assert float(np.asarray(r.radius)[1]) == float(ej.solve(5e-3, 7e6).radius)
    # A gravitational parameter that is no body's: no surface to check.
    assert int(ej.solve(5e-3, 1e6, 3.9e14).status) == 0
    assert ej.body_radius("Earth") == 6_371_008.4


def test_tolerance_below_float64_resolution_is_refused():
    # Measured: atol = 1e-300 spends all 2^24 steps; the floor 1e-16 solves.
    with pytest.raises(ValueError, match=r"atol=1e-300 is below what float64 can resolve"):
        ej.solve(5e-3, 7e6, atol=1e-300)
    assert int(ej.solve(5e-3, 7e6, atol=1e-16).status) == 0


def test_max_steps_reached_with_a_tight_tolerance_says_so():
    # A controller of one's own bypasses the floor; about 122 steps are expected here.
    tight = dfx.PIDController(rtol=1e-300, atol=1e-300)
    with pytest.raises(ej.EscapeSolveError, match="tolerances are more likely too tight"):
        ej.solve(0.1, 1.0, 1.0, controller=tight, max_steps=2000)
    with pytest.raises(ej.EscapeSolveError, match=r"reached max_steps .*\(raise `max_steps`\)$"):
        ej.solve(1e-3, 1.0, 1.0, rtol=1e-16, atol=1e-16, max_steps=1000)  # 1,760 needed


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--r0", "-7000km"], "r0 must be positive and finite, got r0='-7000km'"),
        (["--r0", "7000km", "--mu", "-1"], "mu must be positive and finite, got mu='-1'"),
        (["--r0", "7000km", "--body", ""], "unknown body ''"),
        (["--r0", "7000km", "--body", "vulcan"], "unknown body 'vulcan'"),
        (["--r0", "1000km"], "r0 = 1,000 km is inside Earth, radius 6,371.01 km"),
        (["--r0", "1e10", "--a", "1e300"], "eps = a r0^2/mu overflows float64"),
        (["--r0", "7000km", "--a", "5e-324"], "it is subnormal"),
    ],
)
def test_cli_one_line_errors(argv, message, capsys):
    args = ["solve", "--a", "0.005", *argv] if "--a" not in argv else ["solve", *argv]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1 and "Traceback" not in err


def test_boundary_takes_quantities():
    # The path's boundary is analytic: |err| = 20^(1/4) sqrt(eps), so eps = tol^2/sqrt(20).
    r = ej.applicability("path", 5 * u.percent, (1e-4 * u.dimensionless_unscaled, 0.2))
    assert r.tol == 0.05
    np.testing.assert_allclose(r.intervals[0][1], 0.05**2 / 20**0.5, rtol=1e-9)
    si = r.acceleration(7e6, ej.MU_EARTH)
    assert r.acceleration(7000 * u.km, UREG.Quantity(398600.4418, "km^3/s^2")) == si
    with pytest.raises(ValueError, match="r0 has unit 's'"):
        r.acceleration(7 * u.s, ej.MU_EARTH)


def test_sweeps_take_quantities_and_masks(tmp_path):
    from escape_jax._workflows.sweep import run_sweep, Sweep

    a, r0 = np.array([4e-3, 5e-3]), np.array([7e6, 8e6])
    si = Sweep.from_grid(a, r0, ej.MU_EARTH)
    with_units = Sweep.from_grid(
        a * 1e3 * u.mm / u.s**2, UREG.Quantity(r0 / 1e3, "km"), ej.MU_EARTH
    )
    assert with_units.fingerprint() == si.fingerprint()
    with pytest.raises(ValueError, match="r0 has unit 's'"):
        Sweep(a, r0 * u.s, 1.0)
    masked = Sweep(np.ma.array(a, mask=[True, False]), r0, ej.MU_EARTH)
    table = run_sweep(masked, tmp_path / "m.csv", progress=False)
    assert list(table["status"]) == [ej.Status.invalid_input, 0]
    assert table["radius"][1] == float(ej.solve(a[1], r0[1]).radius)


def test_an_empty_array_for_a_further_parameter_takes_part_in_the_broadcast():
    # An empty array is not "at its default everywhere": it broadcasts like any other
    # (to an empty result beside a scalar, and refused beside two elements), never
    # dropped in favour of the constant-acceleration answer.
    for name in ("exhaust_velocity", "v_inf", "eccentricity", "true_anomaly"):
        empty = ej.solve(0.005, 7e6, **{name: np.zeros(0)}, throw=False)
        assert empty.shape == (0,), name
        with pytest.raises(ValueError, match="must broadcast to one shape"):
            ej.solve(np.array([0.005, 0.006]), 7e6, **{name: np.zeros(0)})


def test_a_perigee_inside_the_body_is_refused_with_the_perigee():
    # From apogee of an orbit of eccentricity 0.999 about Earth at r0 = 42,164 km the
    # perigee is r0 (1 - e)/(1 + e) = 21.1 km from the centre, inside the Earth.
    with pytest.raises(ValueError, match=r"perigee of the start orbit, 21.0925 km .* inside Earth"):
        ej.solve(0.005, 42164e3, eccentricity=0.999, true_anomaly=np.pi)
    r = ej.solve(0.005, 42164e3, eccentricity=np.array([0.999, 0.5]), true_anomaly=np.pi)
    assert r.status.tolist() == [ej.Status.inside_body, ej.Status.ok]
    assert np.isnan(r.delta_v[0]) and np.isfinite(r.delta_v[1])
    # About a body escape_jax does not know (mu = 1), nothing is inside.
    assert ej.solve(1e-2, 1.0, 1.0, eccentricity=0.9, true_anomaly=np.pi, throw=False).ok


# A GTO by its apsides: the eccentricity is (ra - rp)/(ra + rp), exactly as computed here.
RP, RA = 6678e3, 42164e3
E_GTO = (RA - RP) / (RA + RP)


def test_an_orbit_by_its_apsides_is_r0_eccentricity_and_true_anomaly():
    at_perigee = ej.Orbit(perigee=RP, apogee=RA)
    assert dict(at_perigee).keys() == {"r0", "eccentricity", "true_anomaly"}
    assert (float(at_perigee.r0), float(at_perigee.true_anomaly)) == (RP, 0.0)
    assert float(at_perigee.eccentricity) == E_GTO
    at_apogee = ej.Orbit(perigee=RP, apogee=RA, start="apogee")
    assert (float(at_apogee.r0), float(at_apogee.true_anomaly)) == (RA, np.pi)
    # Any other point: r0 is the conic's radius there, and its apsides are the given ones
    # (r = p/(1 + e cos nu), p = r0 (1 + e cos nu); rp = p/(1 + e), ra = p/(1 - e)).
    nu = np.array([0.5, 2.0, -3.0])
    o = ej.Orbit(perigee=RP, apogee=RA, true_anomaly=nu)
    p = np.asarray(o.r0) * (1 + E_GTO * np.cos(nu))
    np.testing.assert_allclose(p / (1 + E_GTO), RP, rtol=1e-15)
    np.testing.assert_allclose(p / (1 - E_GTO), RA, rtol=1e-15)
    # Altitudes are above the body's mean radius (RADII); a named body adds its mu.
    h = ej.Orbit(perigee_altitude=300e3, apogee_altitude=35786e3)
    assert float(h.perigee) == ej.RADII["earth"] + 300e3 and "mu" not in h
    mars = ej.Orbit(perigee_altitude=300e3, apogee=2e7, body="Mars")
    assert float(mars.perigee) == ej.RADII["mars"] + 300e3 and mars["mu"] == ej.BODIES["mars"]
    # Quantities with units, and a circle when the apsides are equal.
    q = ej.Orbit(perigee=6678 * u.km, apogee=UREG.Quantity(42164, "km"))
    assert float(q.eccentricity) == E_GTO
    assert float(ej.Orbit(perigee=7e6, apogee=7e6).eccentricity) == 0.0
    assert "perigee 6,678 km x apogee 42,164 km" in repr(at_perigee)


@pytest.mark.parametrize(
    "kwargs, pattern",
    [
        ({"perigee": RA, "apogee": RP}, r"perigee must not be above the apogee, got perigee = "),
        ({"perigee": 6000e3, "apogee": RA, "body": "earth"}, r"perigee, 6,000 km .* inside Earth"),
        ({"perigee_altitude": -100e3, "apogee": RA}, r"\(altitude -100 km\), is inside Earth"),
        ({"perigee": -1.0, "apogee": RA}, r"perigee radius must be positive and finite, got"),
        ({"perigee": RP, "apogee": np.inf}, r"apogee radius must be positive and finite"),
        ({"perigee": RP}, r"the apogee is needed: apogee= .* or apogee_altitude="),
        ({"perigee": RP, "perigee_altitude": 3e5, "apogee": RA}, "perigee or perigee_altitude"),
        ({"perigee": RP, "apogee": RA, "start": "apogee", "true_anomaly": 1.0}, "start or true"),
        ({"perigee": RP, "apogee": RA, "start": "middle"}, r"start must be 'perigee' or 'apo"),
        ({"perigee": 6678 * u.s, "apogee": RA}, r"perigee has unit 's' .*not convertible to m"),
    ],
)
def test_an_impossible_orbit_is_refused(kwargs, pattern):
    with pytest.raises(ValueError, match=pattern):
        ej.Orbit(**kwargs)


def test_an_orbit_batch_reports_each_element():
    # The perigee above the apogee gives NaN, hence invalid_input; a perigee inside the
    # body is the solve's own inside_body (mu is Earth's); the others are solved.
    o = ej.Orbit(perigee=np.array([7e6, 9e6, 5e6]), apogee=8e6)
    assert np.isnan(np.asarray(o.eccentricity)[1]) and np.isfinite(np.asarray(o.r0)[[0, 2]]).all()
    r = ej.solve(0.05, **o, throw=False)
    assert [str(ej.Status(int(s))) for s in r.status] == ["ok", "invalid_input", "inside_body"]
    one = ej.solve(0.05, 7e6, eccentricity=1e6 / 15e6)
    assert float(r.radius[0]) == float(one.radius)
    with pytest.raises(ValueError, match=r"perigee\[1\] = 9,000 km > apogee\[1\] = 8,000 km"):
        ej.Orbit(perigee=np.array([7e6, 9e6]), apogee=8e6, throw=True)


def test_c3_is_the_square_of_v_inf():
    # Dimensionless (mu = r0 = 1): v_inf = 0.3 is C3 = 0.09, bit for bit the same solve.
    lam = np.array([0.3, 0.5])
    by_v = ej.solve(0.01, 1.0, 1.0, v_inf=lam)
    by_c3 = ej.solve(0.01, 1.0, 1.0, c3=lam**2)
    np.testing.assert_array_equal(by_c3.delta_v, by_v.delta_v)
    # With units: 1 km^2/s^2 is v_inf = 1 km/s.
    si = ej.solve(0.05, 7e6, v_inf=1000.0)
    assert float(ej.solve(0.05, 7e6, c3=1 * u.km**2 / u.s**2).time) == float(si.time)
    assert float(ej.solve(0.05, 7e6, c3=UREG.Quantity(1e6, "m^2/s^2")).time) == float(si.time)
    # A negative C3 is a bound orbit: refused, or invalid for its element alone.
    with pytest.raises(ValueError, match=r"c3 must be non-negative .* got c3=-1.0"):
        ej.solve(0.01, 1.0, 1.0, c3=-1.0)
    mixed = ej.solve(0.01, 1.0, 1.0, c3=np.array([0.09, -1.0]), throw=False)
    assert mixed.status.tolist() == [ej.Status.ok, ej.Status.invalid_input]
    assert float(mixed.delta_v[0]) == float(by_v.delta_v[0])
    with pytest.raises(ValueError, match=r"give v_inf or c3 \(= v_inf\^2\), not both"):
        ej.solve(0.01, 1.0, 1.0, v_inf=0.3, c3=0.09)
    with pytest.raises(ValueError, match=r"c3 has unit 'km / s' .*m\^2/s\^2"):
        ej.solve(0.01, 1.0, 1.0, c3=1 * u.km / u.s)


def test_an_orbit_is_differentiable_through_its_apsides():
    # Traced apsides pass through the conversion (no concrete check runs on them): the
    # derivative of the delta-v in the perigee matches a central difference.
    import jax

    def dv(rp):
        return ej.solve(0.05, mu=1.0, **ej.Orbit(perigee=rp, apogee=1.5)).delta_v

    h = 1e-5
    np.testing.assert_allclose(
        float(jax.grad(dv)(1.0)), float((dv(1.0 + h) - dv(1.0 - h)) / (2 * h)), rtol=1e-7
    )


def test_an_unbound_start_below_the_target_energy_is_solved():
    # A parabola's specific energy is 0 and a hyperbola's mu (e^2 - 1)/(2 p), p = r0 (1
    # + e cos nu): below the target v_inf^2/2 there is a spiral to fly. Here (mu = r0 = 1,
    # nu = 0) e = 1.5 has energy 1.25/5 = 0.25, so the target v_inf = sqrt(0.5) is the
    # boundary: just below it no spiral is needed, just above a tiny one.
    edge = np.sqrt(0.5)
    e = np.array([1.0, 1.0, 1.5, 1.5, 1.5])
    nu = np.array([0.3, 0.0, 0.0, 0.0, 0.0])
    v = np.array([0.5, 0.0, edge * (1 - 1e-6), edge * (1 + 1e-6), 0.8])
    r = ej.solve(0.05, 1.0, 1.0, v_inf=v, eccentricity=e, true_anomaly=nu, throw=False)
    S = ej.Status
    assert np.asarray(r.status).tolist() == [S.ok, S.no_escape_needed, S.no_escape_needed, 0, 0]
    # Against an independent integration of the same start (Cartesian coordinates in
    # time; the default engine integrates in energy).
    solved = np.array([0, 3, 4])
    cart = ej.solve(
        0.05, 1.0, 1.0, v_inf=v[solved], eccentricity=e[solved], true_anomaly=nu[solved],
        formulation=ej.Cartesian(), rtol=1e-12, atol=1e-12,
    )  # fmt: skip
    for q in ("delta_v", "time", "radius", "revolutions"):
        np.testing.assert_allclose(getattr(r, q)[solved], getattr(cart, q), rtol=1e-8, err_msg=q)
    # The tiny spiral: the energy gain 0.5 (v_inf^2 - edge^2) = 0.25 (2e-6 + 1e-12) at
    # the start speed sqrt(2 (0.25 + 1)) (dE = v dw), so delta_v = 5e-7 / sqrt(2.5).
    np.testing.assert_allclose(float(r.delta_v[3]), 5e-7 / np.sqrt(2.5), rtol=1e-5)
    with pytest.raises(ValueError, match=r"energy 0.25 J/kg is at or above the target"):
        ej.solve(0.05, 1.0, 1.0, eccentricity=1.5, v_inf=0.5)


def test_a_true_anomaly_beyond_the_asymptote_is_refused():
    # 1 + e cos nu <= 0: no point of the hyperbola (the asymptote at acos(-1/e)).
    r = ej.solve(0.05, 1.0, 1.0, eccentricity=1.5, true_anomaly=np.array([2.5, -2.5]))
    assert np.asarray(r.status).tolist() == [ej.Status.invalid_input] * 2
    with pytest.raises(ValueError, match=r"true_anomaly=2.5 is no point .*asymptote"):
        ej.solve(0.05, 1.0, 1.0, eccentricity=1.5, true_anomaly=2.5)


def test_max_steps_takes_numpy_integers_and_refuses_bools(seed):
    r = ej.solve(SEED["a"], SEED["r0"], max_steps=np.int64(2**24), bucket_size=np.int32(8))
    assert float(r.radius) == float(seed.radius)
    for bad in (True, np.bool_(True), 10**20, 2.0**20, 0):
        with pytest.raises(ValueError, match=r"max_steps must be a positive integer"):
            ej.solve(SEED["a"], SEED["r0"], max_steps=bad)
    with pytest.raises(ValueError, match=r"bucket_size must be a positive integer .*False"):
        ej.solve(SEED["a"], SEED["r0"], bucket_size=False)


def test_xarray_inputs_broadcast_by_dimension_name():
    # a along "a" and r0 along "r0": the grid, as with a[:, None] and r0[None, :] (they
    # used to be paired element by element, or refused for different lengths); the
    # units in attrs survive; shared dimensions must agree in their coordinates.
    a, r0 = np.array([4e-3, 5e-3]), np.array([7e6, 8e6, 9e6])
    grid = ej.solve(a[:, None], r0[None, :])
    xa = xr.DataArray(a * 1e3, dims="a", attrs={"units": "mm/s^2"})
    xr0 = xr.DataArray(r0 / 1e3, dims="r0", attrs={"units": "km"})
    r = ej.solve(xa, xr0)
    assert r.shape == (2, 3)
    np.testing.assert_allclose(r.radius, grid.radius, rtol=1e-13)
    same = ej.solve(xr.DataArray(a, dims="x"), xr.DataArray(r0[:2], dims="x"))
    np.testing.assert_array_equal(same.radius, ej.solve(a, r0[:2]).radius)
    c = xr.DataArray([1e4, 2e4], dims="c")
    general = ej.solve(xr.DataArray(a, dims="a"), 7e6, exhaust_velocity=c)
    assert general.shape == (2, 2)
    np.testing.assert_array_equal(
        general.radius, ej.solve(a[:, None], 7e6, exhaust_velocity=c.values[None, :]).radius
    )
    left = xr.DataArray(a, dims="x", coords={"x": [0, 1]})
    right = xr.DataArray(r0[:2], dims="x", coords={"x": [0, 2]})
    with pytest.raises(ValueError, match=r"xarray inputs a\('x',\), r0\('x',\) differ"):
        ej.solve(left, right)
