"""Dense trajectories for plots: the spiral in the orbit plane."""

import diffrax as dfx
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._core import x64 as _x64  # noqa: F401 (switches JAX to 64-bit floats; see _x64)
from .._core.bodies import MU_EARTH
from .._core.defaults import DEFAULT_ATOL, DEFAULT_MAX_STEPS, DEFAULT_RTOL
from .._core.inputs import as_inputs, eps_of, law_inputs
from .._core.problem import Problem
from .._physics.arclength import ArcLength
from .._physics.cartesian import Cartesian
from .._physics.estimates import estimated_revolutions
from .._solve import solve


@eqx.filter_jit
def _dense(eps, ts, max_steps):
    controller = dfx.PIDController(rtol=DEFAULT_RTOL, atol=DEFAULT_ATOL)
    sol = ArcLength().integrate(
        Problem(eps), dfx.Dopri8(), controller, max_steps, dfx.SaveAt(ts=ts)
    )
    return sol.ys, sol.result == dfx.RESULTS.successful


@eqx.filter_jit
def _dense_in_time(problem, ts, max_steps):
    controller = dfx.PIDController(rtol=DEFAULT_RTOL, atol=DEFAULT_ATOL)
    sol = Cartesian().integrate(
        problem, dfx.Dopri8(), controller, max_steps, dfx.SaveAt(ts=ts), until=ts[-1]
    )
    return sol.ys, sol.result == dfx.RESULTS.successful


def trajectory(
    a, r0, mu=MU_EARTH, points_per_revolution: int = 200, *, steering=None
) -> dict[str, np.ndarray]:
    """The escape spiral of one `(a, r0, mu)`, sampled along the path.

    `steering`: a steering law, as for `escape_jax.solve` (default: along the velocity).
    With another law the spiral is integrated in time (the Cartesian formulation) up to
    the escape time that `solve` finds, and sampled uniformly in time.

    **Returns:** a dict of NumPy arrays in SI units: `s` (path), `x`, `y` (m, the start
    on the +x axis, motion counter-clockwise), `r`, `theta` (rad), `t` (s), and
    `flight_path_angle` (rad).
    """
    a, r0, mu, code = as_inputs(a, r0, mu, throw=True)
    if a.shape != ():
        raise ValueError(f"trajectory takes one (a, r0, mu), got shape {a.shape}")
    laws, *_ = law_inputs({"steering": steering}, a, r0, mu, {}, code, throw=True)
    if laws:
        return _steered(a, r0, mu, laws, steering, points_per_revolution)
    eps = eps_of(a, r0, mu)
    n = int(min(2_000_000, max(400, points_per_revolution * float(estimated_revolutions(eps)))))
    sigma = jnp.linspace(0.0, 1.0, n)
    ys, ok = _dense(eps, sigma, DEFAULT_MAX_STEPS)
    if not bool(ok):
        raise RuntimeError(f"trajectory integration failed for eps={float(eps):.6g}")
    radius, yy, time, theta = (np.asarray(c) for c in ys.T)
    r0f, v0 = float(r0), float(jnp.sqrt(mu / r0))
    r = radius * r0f
    return {
        "s": np.asarray(sigma) * float(0.5 / eps) * r0f,
        "x": r * np.cos(theta),
        "y": r * np.sin(theta),
        "r": r,
        "theta": theta,
        "t": time * r0f / v0,
        "flight_path_angle": np.arcsin(yy),
    }


def _steered(a, r0, mu, laws, steering, points_per_revolution):
    end = solve(a, r0, mu, steering=steering)  # raises where the law does not escape
    r0f, v0 = float(r0), float(jnp.sqrt(mu / r0))
    n = int(min(2_000_000, max(400, points_per_revolution * float(end.revolutions))))
    ts = jnp.linspace(0.0, float(end.time) * v0 / r0f, n)
    problem = jax.tree.map(lambda x: x[0], Problem.from_si(a, r0, mu, {}, laws))
    ys, ok = _dense_in_time(problem, ts, DEFAULT_MAX_STEPS)
    if not bool(ok):
        raise RuntimeError(f"trajectory integration failed for {steering!r}")
    x, y, vx, vy, s, theta = (np.asarray(c) for c in ys.T)
    r = np.hypot(x, y)
    return {
        "s": s * r0f,
        "x": x * r0f,
        "y": y * r0f,
        "r": r * r0f,
        "theta": theta,
        "t": np.asarray(ts) * r0f / v0,
        "flight_path_angle": np.arctan2(x * vx + y * vy, x * vy - y * vx),
    }
