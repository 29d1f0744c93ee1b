import numpy as np

import escape_jax as ej


def dimensionless(r: ej.EscapeResult, a, r0, mu) -> dict[str, np.ndarray]:
    """Divide an SI result by the scales of `(a, r0, mu)`."""
    v0 = np.sqrt(mu / r0)
    return {
        "path": np.asarray(r.path) / r0,
        "radius": np.asarray(r.radius) / r0,
        "time": np.asarray(r.time) * v0 / r0,
        "delta_v": np.asarray(r.delta_v) / v0,
        "revolutions": np.asarray(r.revolutions),
        "flight_path_angle": np.asarray(r.flight_path_angle),
    }


def assert_close(actual: dict, expected: dict, rtol: float, angle_atol: float):
    """Relative agreement of every quantity; absolute for the flight-path angle."""
    for q in ej.QUANTITIES:
        np.testing.assert_allclose(actual[q], expected[q], rtol=rtol, atol=0, err_msg=q)
    np.testing.assert_allclose(
        actual["flight_path_angle"], expected["flight_path_angle"], rtol=0, atol=angle_atol
    )
