"""Inverse design: the input that gives a target escape time, delta-v, revolutions, ...

`design("time", 30 * 86400, r0=7e6)` finds the thrust acceleration `a` whose spiral
escapes in 30 days. The search runs in `x = log(unknown)`, batched over every element:

1. **Bracket.** Smooth small-eps forms of the quantity (`1 - dv/v0 ~ c1 eps^(1/4)`,
   `t ~ dv/(eps) sqrt(r0^3/mu)`, `N ~ 1/(8 pi eps)`, `r ~ 0.8786 r0/sqrt(eps)`, and
   `1 - exp(-dv/c)` for the propellant) are inverted on a log grid for a first guess,
   widened to a factor 10 in eps either side (or in `c` for `solve_for="exhaust_velocity"`)
   and clipped to eps in [1e-7, 1e3] (`c/v0` in [1e-3, 1e4]). A batched solve at both ends
   checks that they bracket the target; where they do not, the bracket marches towards the
   target, doubling its width, until it does or reaches the end of the range (then
   `Status.unreachable_target`).
2. **Refine.** A safeguarded Newton iteration on `log(quantity) - log(target)` with the
   derivative from `jax.jvp` through `solve` (forward mode, one tangent solve per
   iteration for the whole batch). A Newton step that leaves the bracket is replaced by
   bisection, so it converges even where the ripple bends the curve. It stops when a
   Newton step or the bracket is below `rtol` in `log(unknown)` (`newton_bracketed` of
   `escape_jax._workflows.roots`, shared with `applicability`).
3. **Smallest root.** The outputs carry a ripple of one revolution's period in the
   unknown, so a target close to the trend can be met many times (from an eccentric
   start the radius ripples by several per cent: a target can be crossed a dozen times).
   Below the root found, the residual is sampled `SAMPLES_PER_PERIOD` (16) times per
   ripple period (the period from the revolutions' derivative, then from the
   revolutions at the samples), one batched solve per period, down to the bracket's
   lower end, until a whole period lies on the lower end's side of the target and either
   recedes from it at every sample or stays farther from it than the period's whole
   spread. The lowest crossing seen is refined as in step 2 and returned; `multiple` is
   True where another crossing, or slopes of both signs, were seen (or where the scan
   stopped early: `max_restarts` periods, or a sample that did not solve). A crossing
   pair whose tip passes the target by less than about 2% of the ripple's amplitude can
   fall between two samples: the flag is evidence, not a proof of uniqueness.
"""

import math
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from .._core import x64 as _x64  # noqa: F401 (switches JAX to 64-bit floats; see _x64)
from .._core.bodies import G0, MU_EARTH
from .._core.inputs import as_si, spacecraft, v_inf_of_c3
from .._core.result import EscapeResult, Status, without_answer
from .._solve import solve
from .roots import newton_bracketed


DESIGN_QUANTITIES = ("time", "delta_v", "revolutions", "radius", "path", "propellant_fraction")
"""The outputs `design` can aim at."""

SOLVE_FOR = ("a", "r0", "exhaust_velocity", "thrust", "mass", "isp")
"""The inputs `design` can find: the spacecraft's as `a = thrust/mass` and `c = isp G0`
too (the thrust given the mass, the mass given the thrust, the specific impulse)."""

_FOUND_AS = {"thrust": "a", "mass": "a", "isp": "exhaust_velocity"}

TARGET_UNITS = {
    "time": "s",
    "delta_v": "m/s",
    "revolutions": "1",
    "radius": "m",
    "path": "m",
    "propellant_fraction": "1",
}

EPS_LIMITS = (1e-7, 1e3)
"""The eps range searched when finding `a` or `r0`."""

C_LIMITS = (1e-3, 1e4)
"""The range of `exhaust_velocity / v0` searched when finding the exhaust velocity."""

_C1 = 0.8081  # 1 - dv/v0 ~ c1 eps^(1/4) (asymptotic constant of the exact solution)
_CR = 0.8786  # radius sqrt(eps)/r0 -> 0.8786
_DV_IMPULSIVE = math.sqrt(2.0) - 1.0


@dataclass
class DesignResult:
    """What `design` returns; every array has the broadcast shape of the inputs.

    - `value`: the found input (`a` in m/s^2, `r0` in m, `exhaust_velocity` in m/s,
      `thrust` in N, `mass` in kg or `isp` in s); NaN where no value was found.
    - `solve_for`, `quantity`: what was found, and for which output.
    - `target`: the target in SI units.
    - `solution`: the `EscapeResult` at the found value.
    - `status`: `Status.ok` where found, `Status.unreachable_target` where no value in
      the searched range gives the target, or the solve's status for invalid inputs.
    - `iterations`: solves (batched evaluations) each element took.
    - `multiple`: True where more than one solution was seen (the smallest is returned).
    """

    value: jax.Array
    solve_for: str
    quantity: str
    target: jax.Array
    solution: EscapeResult
    status: jax.Array
    iterations: jax.Array
    multiple: jax.Array

    @property
    def ok(self) -> jax.Array:
        return self.status == Status.ok

    def __getattr__(self, name):  # result.a, result.r0, result.thrust, ...
        if name == self.__dict__.get("solve_for"):
            return self.value
        raise AttributeError(name)


def _approximate(quantity, inputs):
    """Smooth small-eps forms of `quantity` in SI (for the first bracket only)."""
    a, r0, mu, c, v_inf = (inputs[k] for k in ("a", "r0", "mu", "exhaust_velocity", "v_inf"))
    eps = a * r0**2 / mu
    v0 = np.sqrt(mu / r0)
    dv = v0 * np.maximum(1.0 - _C1 * eps**0.25, _DV_IMPULSIVE) + v_inf
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        spent = np.where(np.isinf(c), 0.0, -np.expm1(-dv / c))
        time = np.where(np.isinf(c), dv / a, c * spent / a)
        return {
            "time": time,
            "delta_v": dv,
            "revolutions": 1.0 / (8 * np.pi * eps) + 0.1,
            "radius": r0 * np.maximum(_CR / np.sqrt(eps), 1.0),
            "path": 0.5 * r0 / eps,
            "propellant_fraction": spent,
        }[quantity]


def _unknown_of(solve_for, grid, inputs):
    """The unknown at `grid` (eps for a and r0, c/v0 for the exhaust velocity)."""
    if solve_for == "a":
        return grid * inputs["mu"] / inputs["r0"] ** 2
    if solve_for == "r0":
        return np.sqrt(grid * inputs["mu"] / inputs["a"])
    return grid * np.sqrt(inputs["mu"] / inputs["r0"])


class _Problem:
    """The flattened inputs and the batched residual `log(quantity) - log(target)`."""

    def __init__(self, quantity, solve_for, target, inputs, solve_kwargs):
        self.quantity, self.solve_for = quantity, solve_for
        self.log_target = np.log(target)
        self.inputs = inputs
        self.solve_kwargs = solve_kwargs

    def evaluate(self, x, idx, slope=False):
        """Residual (and its derivative in x), solve status and revolutions (and their
        derivative in x, with `slope`) at `x` for elements `idx`."""
        kw = {k: jnp.asarray(v[idx]) for k, v in self.inputs.items()}

        def run(u):
            args = dict(kw, **{self.solve_for: u})
            r = solve(
                args.pop("a"), args.pop("r0"), args.pop("mu"), throw=False,
                **args, **self.solve_kwargs,
            )  # fmt: skip
            return jnp.log(getattr(r, self.quantity)), r.revolutions, r.status

        u = jnp.exp(jnp.asarray(x, dtype=jnp.float64))
        if slope:
            (value, revs, status), (dvalue, drevs, _) = jax.jvp(run, (u,), (u,))  # d/dx = u d/du
            dvalue, drevs = np.asarray(dvalue), np.asarray(drevs)
        else:
            value, revs, status = run(u)
            dvalue = drevs = None
        with np.errstate(invalid="ignore"):
            g = np.asarray(value) - self.log_target[idx]
        return g, dvalue, np.asarray(status), (np.asarray(revs), drevs)


SAMPLES_PER_PERIOD = 16
"""Residuals sampled per period of the ripple while scanning below a root (`_scan_below`)."""


def _search(problem, k, lo, hi, glo, rtol, max_iterations, max_restarts):
    """The smallest root of each element `k` in its bracket (see the module doc): any root
    by `newton_bracketed`, a scan below it a ripple period at a time for the lowest
    crossing (`_scan_below`), and that crossing refined.

    Returns the roots, whether each converged, the evaluations each took, and `multiple`.
    """
    orient = -np.sign(glo)  # the sign of the slope of a single crossing
    mixed = np.zeros(k.size, bool)
    drevs = np.full(k.size, np.nan)

    def residual_and_slope(xj, j):
        g, s, _, (_, dn) = problem.evaluate(xj, k[j], slope=True)
        mixed[j] |= np.isfinite(s) & (s != 0) & (np.sign(s) != orient[j])
        drevs[j] = dn
        return g, s

    found = newton_bracketed(
        residual_and_slope, lo, hi, glo, xtol=rtol, max_iterations=max_iterations
    )
    x, converged, iterations = found.x.copy(), found.converged.copy(), found.iterations.copy()
    with np.errstate(divide="ignore"):
        period = 1.0 / np.abs(drevs)
    lower, scans, complete = _scan_below(problem, k, x, period, lo, glo, converged, max_restarts)
    iterations += scans
    again = np.nonzero(np.isfinite(lower[:, 0]))[0]
    if again.size:
        refined = newton_bracketed(
            lambda xj, j: problem.evaluate(xj, k[again[j]], slope=True)[:2],
            lower[again, 0], lower[again, 1], glo[again], xtol=rtol,
            max_iterations=max_iterations,
        )  # fmt: skip
        take = refined.converged
        x[again[take]] = refined.x[take]
        iterations[again] += refined.iterations
    multiple = mixed | np.isfinite(lower[:, 0]) | ~complete
    return x, converged, iterations, multiple


def _scan_below(problem, k, root, period, lo, glo, searched, max_rounds):
    """Below each root, the lowest crossing of the target, by sampling.

    The outputs' ripple has a period of one revolution: each round samples the residual
    at `SAMPLES_PER_PERIOD` points over the next period below the last sample (the
    period from the revolutions' derivative at the root, then from the revolutions at
    the samples), one batched solve for every element. A sample on the other side of the
    target from the bracket's lower end `lo` (residual `glo`) followed by one on its side
    marks a crossing. An element stops when a round's residuals all lie on the lower
    end's side, moving away from the target at every sample (no ripple to bring it back
    at this resolution) or closer to it nowhere than the round's whole spread; or at
    `lo`; or after `max_rounds`, or at a sample that does not solve (then `complete` is
    False).

    **Returns:** `(lower, rounds, complete)`: per element the bracket `[lo, hi]` of its
    lowest crossing below the root (NaN where none was seen), the rounds it took, and
    whether the scan ended by the rules above.
    """
    n = k.size
    side = np.sign(glo)
    lower = np.full((n, 2), np.nan)
    rounds = np.zeros(n, int)
    complete = ~searched | (root <= lo)  # nothing lies below a root at the bracket's end
    top = root.copy()
    v_top = np.ones(n)  # the root's own crossing is not a new one
    period = np.where(np.isfinite(period) & (period > 0), period, np.inf)
    active = searched & (top > lo)
    steps = np.arange(1, SAMPLES_PER_PERIOD + 1) / SAMPLES_PER_PERIOD
    for _ in range(max_rounds):
        j = np.nonzero(active)[0]
        if j.size == 0:
            break
        width = np.minimum(period[j], top[j] - lo[j])
        points = top[j, None] - width[:, None] * steps[None, :]
        points[:, -1] = np.maximum(points[:, -1], lo[j])
        g, _, _, (revs, _) = problem.evaluate(points.reshape(-1), np.repeat(k[j], steps.size))
        rounds[j] += 1
        v = side[j, None] * g.reshape(points.shape)  # > 0: the lower end's side
        revs = revs.reshape(points.shape)
        seq = np.concatenate([v_top[j, None], v], axis=1)
        xs = np.concatenate([top[j, None], points], axis=1)
        # Crossings: a sample off the lower end's side, the next one below on it.
        cross = (seq[:, :-1] <= 0) & (seq[:, 1:] > 0)
        has = cross.any(1)
        last = cross.shape[1] - 1 - np.argmax(cross[:, ::-1], 1)  # the lowest crossing
        rows = np.nonzero(has)[0]
        lower[j[rows], 0] = xs[rows, last[rows] + 1]
        lower[j[rows], 1] = xs[rows, last[rows]]
        finite = np.isfinite(v).all(1)
        quiet = finite & (v > 0).all(1)
        receding = quiet & (np.diff(seq, axis=1) > 0).all(1)
        far = quiet & (v.min(1) > v.max(1) - v.min(1))
        bottom = points[:, -1] <= lo[j]
        done = receding | far | bottom
        complete[j] = done
        active[j] = ~done & finite
        with np.errstate(divide="ignore", invalid="ignore"):
            turns = np.abs(revs[:, -1] - revs[:, 0]) * SAMPLES_PER_PERIOD / (steps.size - 1)
            new = width / turns
        period[j] = np.where(np.isfinite(new) & (new > 0), new, period[j])
        top[j], v_top[j] = points[:, -1], v[:, -1]
    return lower, rounds, complete


def _bracket(problem, quantity, solve_for, inputs, target, max_widenings):
    """Initial brackets in x = log(unknown), checked by solves; see the module doc."""
    n = target.size
    grid_scale = np.geomspace(*(EPS_LIMITS if solve_for != "exhaust_velocity" else C_LIMITS), 401)
    rows = {k: v[:, None] for k, v in inputs.items()}
    u_grid = _unknown_of(solve_for, grid_scale[None, :], rows)
    trial = dict(rows, **{solve_for: u_grid})
    with np.errstate(divide="ignore", invalid="ignore"):
        h = np.log(_approximate(quantity, trial)) - np.log(target)[:, None]
    h = np.where(np.isfinite(h), h, np.inf)
    change = np.sign(h[:, 1:]) != np.sign(h[:, :-1])
    first = np.where(change.any(1), np.argmax(change, 1), np.argmin(np.abs(h), 1))
    xlim = np.log(u_grid[:, [0, -1]])
    guess = np.log(u_grid[np.arange(n), first])
    half = 0.5 * np.log(10.0) * (xlim[:, 1] - xlim[:, 0]) / np.log(grid_scale[-1] / grid_scale[0])
    half *= 2.0  # a factor 10 in eps (or c) either side
    lo = np.clip(guess - half, xlim[:, 0], xlim[:, 1])
    hi = np.clip(guess + half, xlim[:, 0], xlim[:, 1])
    everyone = np.arange(n)
    g, _, st, _ = problem.evaluate(np.concatenate([lo, hi]), np.concatenate([everyone, everyone]))
    glo, ghi, slo, shi = g[:n], g[n:], st[:n], st[n:]
    iterations = np.full(n, 2)
    done = np.zeros(n, bool)  # bracketed, or given up
    found = np.zeros(n, bool)
    status = np.full(n, int(Status.unreachable_target))
    width = hi - lo
    for _ in range(max_widenings + 1):
        fin_lo, fin_hi = np.isfinite(glo), np.isfinite(ghi)
        ok = fin_lo & fin_hi & (np.sign(glo) != np.sign(ghi))
        found |= ok & ~done
        done |= ok
        both_bad = ~fin_lo & ~fin_hi
        # Both ends fail to solve: the solve's own status (e.g. invalid input).
        failed = both_bad & ~done & ((slo != Status.ok) | (shi != Status.ok))
        status = np.where(failed, shi, status)
        done |= both_bad
        up = np.zeros(n, bool)
        down = np.zeros(n, bool)
        fin = fin_lo & fin_hi & ~done
        rising = ghi > glo
        up |= fin & ((glo > 0) ^ rising)  # the target lies above hi
        down |= fin & ~((glo > 0) ^ rising)
        at_top = hi >= xlim[:, 1]
        at_bottom = lo <= xlim[:, 0]
        done |= (up & at_top) | (down & at_bottom) | (fin & (ghi == glo))
        up &= ~done
        down &= ~done
        shrink_lo = ~fin_lo & fin_hi & ~done
        shrink_hi = fin_lo & ~fin_hi & ~done
        if not (up | down | shrink_lo | shrink_hi).any():
            break
        width = np.where(up | down, 2 * width, width)
        new_lo = np.where(up, hi, np.where(down, np.maximum(lo - width, xlim[:, 0]), lo))
        new_hi = np.where(up, np.minimum(hi + width, xlim[:, 1]), np.where(down, lo, hi))
        new_lo = np.where(shrink_lo, 0.5 * (lo + hi), new_lo)
        new_hi = np.where(shrink_hi, 0.5 * (lo + hi), new_hi)
        # Reuse the known end: moving up, the old hi becomes lo, and so on.
        glo, ghi = np.where(up, ghi, glo), np.where(down, glo, ghi)
        slo, shi = np.where(up, shi, slo), np.where(down, slo, shi)
        need_lo = np.nonzero(down | shrink_lo)[0]
        need_hi = np.nonzero(up | shrink_hi)[0]
        lo, hi = new_lo, new_hi
        k = np.concatenate([need_lo, need_hi])
        g, _, st, _ = problem.evaluate(np.concatenate([lo[need_lo], hi[need_hi]]), k)
        glo[need_lo], slo[need_lo] = g[: need_lo.size], st[: need_lo.size]
        ghi[need_hi], shi[need_hi] = g[need_lo.size :], st[need_lo.size :]
        iterations[k] += 1
    status = np.where(found, int(Status.ok), status)
    return lo, hi, glo, found, status, iterations


def design(
    quantity: str,
    target,
    *,
    solve_for: str = "a",
    r0=None,
    a=None,
    mu=MU_EARTH,
    exhaust_velocity=math.inf,
    v_inf=0.0,
    eccentricity=0.0,
    true_anomaly=0.0,
    thrust=None,
    mass=None,
    isp=None,
    c3=None,
    rtol: float = 1e-12,
    max_iterations: int = 100,
    max_widenings: int = 8,
    max_restarts: int = 200,
    solve_rtol: float | None = None,
    **solve_kwargs,
) -> DesignResult:
    """The input (`a`, `r0` or `exhaust_velocity`) at which `quantity` equals `target`.

    **Arguments:**

    - `quantity`: `time` (s), `delta_v` (m/s), `revolutions`, `radius` (m), `path` (m)
      or `propellant_fraction` (a fraction of the initial mass).
    - `target`: the value to reach, SI (astropy and pint quantities are converted).
      Scalar or array.
    - `solve_for`: the unknown: `"a"` (default; give `r0`), `"r0"` (give `a`),
      `"exhaust_velocity"` (give `a` and `r0`), or the spacecraft's `"thrust"` (give
      `mass`), `"mass"` (give `thrust`) or `"isp"` (as `exhaust_velocity`).
    - `r0`, `a`, `mu`, `exhaust_velocity`, `v_inf`, `eccentricity`, `true_anomaly`: the
      other inputs, as in `escape_jax.solve` (an `Orbit` unpacked gives `r0`,
      `eccentricity`, `true_anomaly`); everything broadcasts with `target`.
    - `thrust` (N) and `mass` (kg): the spacecraft instead of `a = thrust/mass`, both or
      (when one of them is the unknown) the other; half a spacecraft is refused.
      `isp` (s): instead of `exhaust_velocity = isp G0`. `c3` (m^2/s^2): instead of
      `v_inf = sqrt(c3)`, as in `solve`.
    - `rtol`: relative tolerance of the root in the unknown (default 1e-12).
    - `max_iterations`, `max_widenings`, `max_restarts`: limits of the Newton iteration,
      of the bracket's march, and of the search for a smaller root (the ripple periods
      scanned below the first root found; 0 returns that root).
    - `solve_rtol`: the integrator's `rtol` (`escape_jax.solve`'s `rtol`; this
      function's own `rtol` is the root's).
    - `solve_kwargs`: passed to `escape_jax.solve` (`atol`, budget, engine, ...).

    **Returns:** a `DesignResult`. Targets that no input in the searched range reaches
    (eps in [1e-7, 1e3]; `c/v0` in [1e-3, 1e4]) get `Status.unreachable_target` and
    NaN, e.g. a delta-v at or below the impulsive limit `(sqrt(2) - 1) v0`, or above
    `v0`, for constant acceleration from a circular orbit. Where the ripple makes the
    target reachable more than once, the smallest value in the searched bracket is
    returned and `multiple` is True (see the module documentation for the rule: a scan
    below the first root, 16 samples per revolution of the ripple). The search is in
    the acceleration (or the exhaust velocity): with `solve_for="mass"` the smallest
    acceleration is the largest mass, `thrust/a`.
    """
    if quantity not in DESIGN_QUANTITIES:
        raise ValueError(
            f"quantity must be one of {', '.join(DESIGN_QUANTITIES)}, got quantity={quantity!r}"
        )
    if solve_for not in SOLVE_FOR:
        raise ValueError(f"solve_for must be one of {', '.join(SOLVE_FOR)}, got {solve_for!r}")
    asked = solve_for
    a, exhaust_velocity, found_as = _spacecraft(solve_for, a, thrust, mass, exhaust_velocity, isp)
    solve_for = _FOUND_AS.get(solve_for, solve_for)
    v_inf = v_inf_of_c3(v_inf, c3, throw=True)
    needed = {"a": ("r0",), "r0": ("a",), "exhaust_velocity": ("a", "r0")}[solve_for]
    given = {"a": a, "r0": r0}
    for name in needed:
        if given[name] is None:
            raise ValueError(f"design(solve_for={solve_for!r}) needs {name}")
    if solve_for in given and given[solve_for] is not None:
        raise ValueError(f"{solve_for} is the unknown (solve_for={solve_for!r}); do not pass it")
    c_given = np.asarray(as_si("exhaust_velocity", exhaust_velocity))
    if solve_for == "exhaust_velocity" and not np.all(np.isinf(c_given)):
        raise ValueError("exhaust_velocity is the unknown (solve_for='exhaust_velocity')")
    if not (isinstance(rtol, (int, float)) and 0 < rtol < 1):
        raise ValueError(f"rtol must be a number between 0 and 1, got rtol={rtol!r}")
    if solve_rtol is not None:
        solve_kwargs = dict(solve_kwargs, rtol=solve_rtol)
    target = np.asarray(as_si("target", target, TARGET_UNITS[quantity]), dtype=np.float64)
    values = {
        "a": 1.0 if a is None else a,
        "r0": 1.0 if r0 is None else r0,
        "mu": mu,
        "exhaust_velocity": 1.0 if solve_for == "exhaust_velocity" else exhaust_velocity,
        "v_inf": v_inf,
        "eccentricity": eccentricity,
        "true_anomaly": true_anomaly,
    }
    arrays = [np.asarray(as_si(k, v), dtype=np.float64) for k, v in values.items()]
    shape = np.broadcast_shapes(target.shape, *(x.shape for x in arrays))
    target = np.broadcast_to(target, shape).reshape(-1)
    inputs = {k: np.broadcast_to(x, shape).reshape(-1).copy() for k, x in zip(values, arrays)}
    n = target.size

    good_target = _good_targets(quantity, target, shape, solve_kwargs)
    x = np.full(n, np.nan)
    iterations = np.zeros(n, int)
    multiple = np.zeros(n, bool)
    status = np.full(n, int(Status.invalid_input))
    idx = np.nonzero(good_target)[0]
    if idx.size:
        sub = {k: v[idx] for k, v in inputs.items()}
        sub_problem = _Problem(quantity, solve_for, target[idx], sub, solve_kwargs)
        lo, hi, glo, found, st, its = _bracket(
            sub_problem, quantity, solve_for, sub, target[idx], max_widenings
        )
        status[idx] = st
        iterations[idx] = its
        k = np.nonzero(found)[0]
        xk, conv, its, mult = _search(
            sub_problem, k, lo[k], hi[k], glo[k], rtol, max_iterations, max_restarts
        )
        x[idx[k]] = xk
        iterations[idx[k]] += its
        multiple[idx[k]] = mult
        status[idx[k]] = np.where(conv, Status.ok, Status.unreachable_target)

    ok = status == Status.ok
    value = np.where(ok, np.exp(x), np.nan)
    # The solution at the found values (a harmless stand-in where none was found).
    known = dict(inputs, **{solve_for: np.where(ok, value, 1.0 if solve_for != "a" else 1e-3)})
    known = {k: jnp.asarray(v.reshape(shape)) for k, v in known.items()}
    r = solve(
        known.pop("a"), known.pop("r0"), known.pop("mu"), throw=False, **known, **solve_kwargs
    )
    solution = without_answer(r, ~ok.reshape(shape), status.reshape(shape))
    return DesignResult(
        value=jnp.asarray(found_as(value.reshape(shape))),
        solve_for=asked,
        quantity=quantity,
        target=jnp.asarray(target.reshape(shape)),
        solution=solution,
        status=jnp.asarray(np.where(ok, np.asarray(r.status).reshape(-1), status).reshape(shape)),
        iterations=jnp.asarray(iterations.reshape(shape)),
        multiple=jnp.asarray(multiple.reshape(shape)),
    )


def _spacecraft(solve_for, a, thrust, mass, exhaust_velocity, isp):
    """`a` and `exhaust_velocity` of a design given by its spacecraft (`thrust`, `mass`,
    `isp`), and the map from the found `a` or `c` to the asked unknown."""
    given = [n for n, x in (("thrust", thrust), ("mass", mass)) if x is not None]
    if solve_for in ("thrust", "mass"):
        other = "mass" if solve_for == "thrust" else "thrust"
        if solve_for in given:
            raise ValueError(
                f"{solve_for} is the unknown (solve_for={solve_for!r}); do not pass it"
            )
        if a is not None:
            raise ValueError(f"design(solve_for={solve_for!r}) finds a = thrust/mass: leave out a")
        if other not in given:
            raise ValueError(f"design(solve_for={solve_for!r}) needs the {other}")
        known = np.asarray(as_si(other, thrust if other == "thrust" else mass), np.float64)
        if not np.all((known > 0) & np.isfinite(known)):
            raise ValueError(f"{other} must be positive and finite, got {other}={known!r}")
        if solve_for == "thrust":
            return None, exhaust_velocity, lambda found: found * known  # thrust = a m
        return None, exhaust_velocity, lambda found: known / found  # mass = T / a
    if solve_for in ("exhaust_velocity", "isp") and isp is not None:
        raise ValueError(f"isp is the unknown (solve_for={solve_for!r}); do not pass it")
    a, exhaust_velocity = spacecraft(a, thrust, mass, exhaust_velocity, isp)
    if solve_for == "isp":
        return a, exhaust_velocity, lambda found: found / G0
    return a, exhaust_velocity, lambda found: found


def _good_targets(quantity, target, shape, solve_kwargs) -> np.ndarray:
    """Which targets can be reached at all: positive and finite, and a propellant
    fraction below 1 and below `max_propellant_fraction` (refused at once, rather than
    searched for until every solve runs out of propellant). A scalar target that cannot
    be is refused with a `ValueError`; in an array, its element gets
    `Status.invalid_input`."""
    good = np.isfinite(target) & (target > 0)
    why = "a positive, finite number"
    if quantity == "propellant_fraction":
        bound = np.asarray(as_si("max_propellant_fraction", solve_kwargs.get(
            "max_propellant_fraction", 1.0)), dtype=np.float64)  # fmt: skip
        bound = np.broadcast_to(np.minimum(bound, 1.0), shape).reshape(-1)
        good &= target < bound
        why = (
            "a fraction of the initial mass in (0, 1), below max_propellant_fraction "
            "(a spiral never spends all of it)"
        )
    if shape == () and not bool(good[0]):
        raise ValueError(
            f"target must be {why} for quantity={quantity!r}, got target={float(target[0])!r}"
        )
    return good
