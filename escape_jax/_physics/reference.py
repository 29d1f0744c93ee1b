"""An independent reference: scipy's DOP853 on the seed's arc-length system.

Used by the tests and benchmarks as a cross-check that shares no code with the diffrax
path (needs scipy, in the `test` extra). Dimensionless: `mu = r0 = 1`, thrust `eps`.
"""

import math

import numpy as np


def scipy_escape(eps: float, rtol: float = 1e-13, atol: float = 1e-13) -> dict[str, float]:
    """Dimensionless escape values for one `eps`, integrated by `scipy.integrate`."""
    from scipy.integrate import solve_ivp

    def rhs(s, state):
        radius, y, _, _ = state
        w = 2.0 * eps * s - 1.0
        v2 = w + 2.0 / radius
        return [
            y,
            (1.0 - y * y) / radius * (w + 1.0 / radius) / v2,
            v2**-0.5,
            math.sqrt(max(1.0 - y * y, 0.0)) / radius,
        ]

    path = 0.5 / eps
    sol = solve_ivp(rhs, (0.0, path), [1.0, 0.0, 0.0, 0.0], method="DOP853", rtol=rtol, atol=atol)
    if not sol.success:
        raise RuntimeError(f"scipy DOP853 failed at eps={eps}: {sol.message}")
    radius, y, time, theta = sol.y[:, -1]
    return {
        "path": path,
        "radius": float(radius),
        "time": float(time),
        "delta_v": float(eps * time),
        "revolutions": float(theta / (2.0 * np.pi)),
        "flight_path_angle": float(np.arcsin(y)),
    }
