"""Battin's closed forms and the seed's relative errors."""

import math

import numpy as np

import escape_jax as ej


def test_battin_by_hand_at_the_seed_case():
    # The SI forms exactly as written on the seed's slide "Приближенный метод Бэттина",
    # evaluated with plain `math`, against the package's dimensionless implementation.
    a, r0, mu = 0.005, 7.0e6, 3.986004418e14
    v0 = math.sqrt(mu / r0)
    k = (20 * a**2 * r0**2) ** 0.25
    expected = {
        "radius": r0 * v0 / k,
        "path": v0**2 / (2 * a) * (1 - k / v0),
        "time": v0 / a * (1 - (20 * a**2 * r0**2 / v0**4) ** 0.125),
        "revolutions": v0**2 / (8 * math.pi * a * r0) * (1 - math.sqrt(20) * a * r0 / v0**2),
    }
    expected["delta_v"] = a * expected["time"]
    b = ej.battin(a, r0, mu)
    for q, value in expected.items():
        np.testing.assert_allclose(float(getattr(b, q)), value, rtol=1e-13, err_msg=q)
    # And the numbers themselves (computed by hand from the forms above).
    np.testing.assert_allclose(float(b.radius), 1.335138707e8, rtol=1e-9)
    np.testing.assert_allclose(float(b.revolutions), 64.55596817, rtol=1e-9)
    assert math.isnan(float(b.flight_path_angle))


def test_path_error_is_analytic():
    # (S_num - S_Battin) / S_num = 20^(1/4) sqrt(eps), since S_num = 1/(2 eps) exactly.
    eps = np.array([1e-6, 1e-4, 1e-2, 0.2])
    err = ej.relative_error(ej.solve(eps, 1.0, 1.0), ej.battin(eps, 1.0, 1.0))["path"]
    np.testing.assert_allclose(err, 20**0.25 * np.sqrt(eps), rtol=1e-12)


def test_battin_outside_validity_is_flagged_not_negative():
    eps = np.array([0.1, ej.EPS_BATTIN_MAX, 0.3, 10.0])
    b = ej.battin(eps, 1.0, 1.0)
    status = np.asarray(b.status)
    assert status[0] == ej.Status.ok
    assert np.all(status[1:] == ej.Status.outside_validity)
    for q in ej.QUANTITIES:
        assert np.all(np.isnan(np.asarray(getattr(b, q))[1:])), q
        assert np.asarray(getattr(b, q))[0] > 0, q
    assert "1/sqrt(20)" in ej.Status.outside_validity.message


def test_radius_error_stays_large_for_small_eps():
    # Battin's radius is about 46% low for small eps (docs/physics.md, Battin's closed forms).
    eps = np.array([1e-5, 1e-3])
    err = ej.relative_error(ej.solve(eps, 1.0, 1.0), ej.battin(eps, 1.0, 1.0))["radius"]
    assert np.all((0.45 < err) & (err < 0.47))
