"""A batched safeguarded Newton iteration inside brackets: the root finder of `design`
and `applicability`.

Every element has a bracket `[lo, hi]` across which its residual changes sign. Each
iteration evaluates the residual and its slope at the current point of every element
still searched (one batched call), keeps the half of the bracket where the sign still
changes, and takes the Newton step from there; a step that would leave the bracket (or
a zero or non-finite slope) is replaced by bisection, so the iteration converges where
Newton alone would not, e.g. where a ripple bends the residual. An element stops when
its residual is exactly zero, its bracket is at most `xtol` wide, or a Newton step in
the bracket is at most `step_tol` long; its root is then that last step (or the bracket's
middle), which is not evaluated again.

A non-finite residual leaves the bracket as it was (the element bisects it again; where
the middle itself does not evaluate, the element runs out of iterations unconverged).
"""

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np


@dataclass
class Roots:
    """What `newton_bracketed` returns, one entry per element.

    - `x`: the roots.
    - `converged`: whether the element met a stopping rule within `max_iterations`.
    - `iterations`: the residual evaluations the element took.
    - `newton_steps`: how many of its steps were Newton steps (the others bisected).
    - `slope`: the slope at the element's last evaluation.
    - `lo`, `hi`: the final brackets.
    """

    x: np.ndarray
    converged: np.ndarray
    iterations: np.ndarray
    newton_steps: np.ndarray
    slope: np.ndarray
    lo: np.ndarray
    hi: np.ndarray


def newton_bracketed(
    residual_and_slope: Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]],
    lo,
    hi,
    sign_lo,
    *,
    xtol: float,
    step_tol: float | None = None,
    max_iterations: int,
) -> Roots:
    """Roots of a batch of residuals, each inside its bracket (see the module doc).

    **Arguments:**

    - `residual_and_slope(x, k)`: the residuals and their derivatives in `x` at the
      points `x` of the elements `k` (indices into the batch; only the elements still
      searched are asked for), two arrays of the shape of `k`.
    - `lo`, `hi`: the brackets, 1-D arrays (not modified).
    - `sign_lo`: the residual (or just its sign) at `lo`, per element.
    - `xtol`: the bracket width below which an element stops.
    - `step_tol`: the Newton step length below which an element stops (default `xtol`).
    - `max_iterations`: evaluations at most per element.

    **Returns:** a `Roots`.
    """
    lo = np.array(lo, dtype=np.float64)
    hi = np.array(hi, dtype=np.float64)
    sign_lo = np.sign(np.asarray(sign_lo, dtype=np.float64))
    step_tol = xtol if step_tol is None else step_tol
    x = 0.5 * (lo + hi)
    slope = np.zeros_like(x)
    iterations = np.zeros(x.shape, int)
    newton_steps = np.zeros(x.shape, int)
    active = np.ones(x.shape, bool)
    for _ in range(max_iterations):
        if not active.any():
            break
        k = np.nonzero(active)[0]
        xk = x[k]
        g, s = residual_and_slope(xk, k)
        g, s = np.asarray(g, dtype=np.float64), np.asarray(s, dtype=np.float64)
        iterations[k] += 1
        slope[k] = s
        # Keep the bracket: the root lies where the residual changes sign.
        bad = ~np.isfinite(g)
        same = (np.sign(g) == sign_lo[k]) & ~bad
        lo[k] = np.where(same, xk, lo[k])
        hi[k] = np.where(same | bad, hi[k], xk)
        with np.errstate(divide="ignore", invalid="ignore"):
            step = xk - g / np.where(s == 0, np.nan, s)
        ok = np.isfinite(step) & (step > lo[k]) & (step < hi[k])
        newton_steps[k] += ok
        converged = (hi[k] - lo[k] <= xtol) | (g == 0) | (ok & (np.abs(step - xk) <= step_tol))
        x[k] = np.where(g == 0, xk, np.where(ok, step, 0.5 * (lo[k] + hi[k])))
        active[k] = ~converged
    return Roots(x, ~active, iterations, newton_steps, slope, lo, hi)
