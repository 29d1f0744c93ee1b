"""The propellant-time trade of thrusting on arcs around perigee.

From an eccentric orbit, thrusting only near periapsis (`PerigeeArcs(half_width)`)
spends less propellant than thrusting all the way round (the Oberth effect) and takes
longer. `tradeoff` maps that trade over the half-width, batched over spacecraft and
starting orbits, and finds its constrained optima:

```python
gto = ej.Orbit(perigee=6678e3, apogee=42164e3)
t = ej.tradeoff(0.2 / 500, isp=1600, **gto, time_limit=365 * 86400, max_apoapsis=384.4e6)
t.half_width, t.solution.propellant_fraction, t.front.pareto
```

1. **The front.** Every element is solved at `samples` half-widths evenly spaced over
   the searched range (one batched solve); the samples that no other sample beats in
   both propellant and time are its Pareto front (`TradeFront.pareto`).
2. **The constraint.** With `time_limit`, the least propellant that escapes within it;
   with `propellant_limit` (a fraction of the initial mass) or `delta_v_limit`, the
   shortest time within it. On the trend the time falls with the half-width and the
   delta-v rises, so the optimum lies by the first feasible sample (least propellant)
   or the last (least time).
3. **The sawtooth.** The outputs are not smooth in the half-width: each time the
   escape moves to the next arc, the time jumps by a coast and the delta-v by the
   thrust it saves. Inside each tooth (one arc wide: about 1e-3 rad from GTO at
   `1e-3` m/s^2, tenths of a radian at `eps = 2e-2`) the time rises with the
   half-width and the delta-v falls, the other way from the trend. So the feasible set
   is a union of intervals, one per tooth, and the best point of a tooth is where its
   constrained output meets the limit. The two sample spacings on the infeasible side
   of the frontier are sampled again (`refine` points); in the pairs of neighbours
   where the constrained output drops (a jump between them), bisection on the output
   finds the jump, where the next tooth starts at its least value (`teeth` such pairs
   nearest the frontier, and the frontier pair itself, to `xtol`).
4. **The polish, by gradients.** From the best feasible point, a safeguarded descent
   along the derivative of the objective (`jax.jvp` through `solve`): where the step
   tightens the limit, the Newton step to where it is met exactly; where it loosens
   it, a trial step, doubled after a success and halved after a failure; a step is
   taken only where it lowers the objective and stays feasible.

The optimum is the best point seen. A tooth narrower than the window's spacing that is
not next to a drop can be missed: the answer is then within that tooth's ripple of the
best (a per cent or two of delta-v from GTO with `max_apoapsis`; tested against dense
scans), not proven global.
"""

import math
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from .._core import x64 as _x64  # noqa: F401 (switches JAX to 64-bit floats; see _x64)
from .._core.bodies import MU_EARTH
from .._core.inputs import as_si, spacecraft, v_inf_of_c3
from .._core.result import EscapeResult, Status, without_answer
from .._core.throttle import PerigeeArcs
from .._io.progress import progress_bar
from .._solve import solve
from .roots import newton_bracketed


OBJECTIVES = ("front", "propellant", "time")
"""What `tradeoff` minimises: nothing (the front only), the propellant within a time
limit, the time within a propellant limit."""


@dataclass
class TradeFront:
    """The trade sampled over the half-width; arrays `[*shape, samples]`.

    - `half_width`: the samples (rad), `[samples]`.
    - `delta_v` (m/s), `propellant_fraction`, `time` (s), `revolutions`, `status`: the
      solves at the samples.
    - `pareto`: True at the samples that no other escaping sample of the element beats
      in both propellant and time.
    """

    half_width: np.ndarray
    delta_v: np.ndarray
    propellant_fraction: np.ndarray
    time: np.ndarray
    revolutions: np.ndarray
    status: np.ndarray
    pareto: np.ndarray


@dataclass
class Tradeoff:
    """What `tradeoff` returns; arrays have the broadcast shape of the inputs.

    - `objective`: `"propellant"` (the least propellant within `limit`, a time in s),
      `"time"` (the shortest time within `limit`, a delta-v in m/s) or `"front"`.
    - `limit`: the constraint (s or m/s), or None.
    - `half_width`: the optimal half-width (rad); NaN where there is none.
    - `solution`: the `EscapeResult` there (None for the front alone).
    - `status`: `Status.ok`; `Status.unreachable_target` where no half-width in the
      range meets the limit; or the solve's status where no sample escapes.
    - `at_bound`: True where the optimum is the range's end that the limit would
      otherwise move it from (the limit is not active: even the narrowest arcs escape
      in time, or the widest stay within the propellant).
    - `front`: the `TradeFront`.
    - `evaluations`: solves each element took.
    """

    objective: str
    limit: np.ndarray | None
    half_width: jax.Array
    solution: EscapeResult | None
    status: jax.Array
    at_bound: jax.Array
    front: TradeFront
    evaluations: jax.Array

    @property
    def ok(self) -> jax.Array:
        return self.status == Status.ok

    def __repr__(self) -> str:
        status = np.asarray(self.status).reshape(-1)
        names = ", ".join(sorted({Status(int(x)).name for x in status}))
        limit = "" if self.limit is None else f", limit={_short(self.limit)}"
        return (
            f"Tradeoff(objective={self.objective!r}{limit}, half_width={_short(self.half_width)}"
            f" rad, status: {int((status == Status.ok).sum())} of {status.size} ok ({names}), "
            f"{self.front.half_width.size} samples)"
        )


def _short(x) -> str:
    return np.array2string(np.asarray(x), precision=6, threshold=6, separator=", ")


def pareto_mask(cost: np.ndarray, time: np.ndarray) -> np.ndarray:
    """Along the last axis, the points that no other finite point beats in both `cost`
    and `time` (ties kept once)."""
    cost = np.where(np.isfinite(cost) & np.isfinite(time), cost, np.inf)
    order = np.lexsort((time, cost), axis=-1)
    t_sorted = np.take_along_axis(np.where(np.isfinite(cost), time, np.inf), order, -1)
    best = np.minimum.accumulate(t_sorted, axis=-1)
    earlier = np.concatenate([np.full(best.shape[:-1] + (1,), np.inf), best[..., :-1]], -1)
    keep_sorted = np.isfinite(t_sorted) & (t_sorted < earlier)
    mask = np.zeros_like(keep_sorted)
    np.put_along_axis(mask, order, keep_sorted, -1)
    return mask


class _Trade:
    """The flattened inputs of a trade and its batched evaluations."""

    def __init__(self, inputs: dict, max_apoapsis, steering, solve_kwargs):
        self.inputs, self.max_apoapsis = inputs, max_apoapsis
        self.steering, self.solve_kwargs = steering, solve_kwargs

    def solve(self, w, idx, *, tangent=False, progress=False):
        """`(delta_v, time, revolutions, status)` at half-widths `w` of the elements
        `idx` (any shape ending with theirs), and with `tangent` their derivatives in
        `w` too."""
        w = jnp.asarray(w, dtype=jnp.float64)
        kw = {k: jnp.broadcast_to(jnp.asarray(v[idx]), w.shape) for k, v in self.inputs.items()}
        limit = None
        if self.max_apoapsis is not None:
            limit = jnp.broadcast_to(jnp.asarray(self.max_apoapsis[idx]), w.shape)

        def run(width):
            law = PerigeeArcs(width, max_apoapsis=limit)
            r = solve(
                kw["a"], kw["r0"], kw["mu"], throw=False, throttle=law, steering=self.steering,
                progress=progress, **{k: kw[k] for k in _PASSED}, **self.solve_kwargs,
            )  # fmt: skip
            return r.delta_v, r.time, r.revolutions, r.status, r

        if not tangent:
            dv, t, n, status, r = run(w)
            return [np.asarray(x) for x in (dv, t, n, status)], None, r
        primal, tangents = jax.jvp(run, (w,), (jnp.ones_like(w),))
        dv, t, n, status, r = primal
        return [np.asarray(x) for x in (dv, t, n, status)], [np.asarray(x) for x in tangents[:2]], r


_PASSED = ("exhaust_velocity", "v_inf", "eccentricity", "true_anomaly")


def tradeoff(
    a=None,
    *,
    r0,
    mu=MU_EARTH,
    thrust=None,
    mass=None,
    exhaust_velocity=math.inf,
    isp=None,
    v_inf=0.0,
    c3=None,
    eccentricity=0.0,
    true_anomaly=0.0,
    time_limit=None,
    propellant_limit=None,
    delta_v_limit=None,
    half_width=(0.2, math.pi),
    max_apoapsis=None,
    steering=None,
    samples: int = 16,
    refine: int = 8,
    teeth: int = 3,
    xtol: float = 1e-4,
    max_iterations: int = 40,
    polish_steps: int = 8,
    progress: bool = False,
    **solve_kwargs,
) -> Tradeoff:
    """The propellant-time trade of `PerigeeArcs` over the half-width (see the module
    documentation for the method).

    **Arguments:**

    - `a` (m/s^2), or `thrust` (N) with `mass` (kg); `r0`, `mu`, `exhaust_velocity` or
      `isp` (s), `v_inf` or `c3`, `eccentricity`, `true_anomaly`: as in
      `escape_jax.solve` (an `Orbit` unpacked gives the orbit); everything broadcasts.
    - `time_limit` (s): find the least propellant that escapes within it; or
      `propellant_limit` (a fraction of the initial mass) or `delta_v_limit` (m/s):
      find the shortest time within it. At most one; none gives the front alone.
    - `half_width`: the searched range `(low, high)`, rad (default `(0.2, pi)`; `pi` is
      continuous thrust).
    - `max_apoapsis` (m): passed to `PerigeeArcs` (continuous thrust beyond it);
      broadcasts with the inputs.
    - `steering`: the steering law during the arcs (default tangential).
    - `samples`: half-widths sampled for the front (at least 2).
    - `refine`: half-widths sampled again in the window by the optimum (at least 1).
    - `teeth`: brackets by the feasibility frontier searched for the edge of a tooth.
    - `xtol`: the bisection's final bracket, rad.
    - `max_iterations`, `polish_steps`: limits of the bisection and of the polish (0:
      no polish, and no derivatives taken).
    - `progress`: progress bars over the solves.
    - `solve_kwargs`: passed to `escape_jax.solve` (tolerances, budget, engine, ...).

    **Returns:** a `Tradeoff`.
    """
    limits = dict(
        time_limit=time_limit, propellant_limit=propellant_limit, delta_v_limit=delta_v_limit
    )
    named = [k for k, v in limits.items() if v is not None]
    if len(named) > 1:
        raise ValueError(
            "give at most one of time_limit, propellant_limit and delta_v_limit, got "
            + ", ".join(named)
        )
    lo_w, hi_w = _range(half_width)
    if not (isinstance(samples, (int, np.integer)) and samples >= 2):
        raise ValueError(f"samples must be an integer of at least 2, got samples={samples!r}")
    for name, value in (("refine", refine), ("teeth", teeth)):
        if not (isinstance(value, (int, np.integer)) and value >= 1):
            raise ValueError(f"{name} must be an integer of at least 1, got {name}={value!r}")
    if not (isinstance(xtol, (int, float)) and 0 < xtol < hi_w - lo_w):
        raise ValueError(
            f"xtol must be a positive number below the range's width, got xtol={xtol!r}"
        )
    a, exhaust_velocity = spacecraft(a, thrust, mass, exhaust_velocity, isp)
    if a is None:
        raise ValueError("tradeoff needs the thrust acceleration: a, or thrust with mass")
    v_inf = v_inf_of_c3(v_inf, c3, throw=True)
    values = {
        "a": a, "r0": r0, "mu": mu, "exhaust_velocity": exhaust_velocity, "v_inf": v_inf,
        "eccentricity": eccentricity, "true_anomaly": true_anomaly,
    }  # fmt: skip
    arrays = {k: np.asarray(as_si(k, v), dtype=np.float64) for k, v in values.items()}
    objective, limit = "front", None
    if named:
        name = named[0]
        unit = {"time_limit": "s", "propellant_limit": "1", "delta_v_limit": "m/s"}[name]
        limit = np.asarray(as_si(name, limits[name], unit), dtype=np.float64)
        if not np.all(np.isfinite(limit) & (limit > 0)):
            raise ValueError(f"{name} must be positive and finite, got {name}={limits[name]!r}")
        if name == "propellant_limit" and not np.all(limit < 1):
            raise ValueError(
                f"propellant_limit must be a fraction of the mass below 1, got "
                f"propellant_limit={limits[name]!r}"
            )
        objective = "propellant" if name == "time_limit" else "time"
    apo = None
    if max_apoapsis is not None:
        apo = np.asarray(as_si("max_apoapsis", max_apoapsis, "m"), dtype=np.float64)
    shapes = [x.shape for x in arrays.values()] + [() if limit is None else limit.shape]
    shape = np.broadcast_shapes(*shapes, () if apo is None else apo.shape)
    flat = {k: np.broadcast_to(x, shape).reshape(-1).copy() for k, x in arrays.items()}
    n = int(np.prod(shape, dtype=int))
    if apo is not None:
        apo = np.broadcast_to(apo, shape).reshape(-1).copy()
    trade = _Trade(flat, apo, steering, solve_kwargs)
    idx = np.arange(n)

    widths = np.linspace(lo_w, hi_w, samples)
    grid = np.broadcast_to(widths, (n, samples))
    (dv, t, revs, st), _, _ = trade.solve(grid, idx[:, None], progress=progress)
    good = st == Status.ok
    propellant = _propellant(dv, flat["exhaust_velocity"][:, None])
    front = TradeFront(
        half_width=widths,
        delta_v=dv.reshape(*shape, samples),
        propellant_fraction=propellant.reshape(*shape, samples),
        time=t.reshape(*shape, samples),
        revolutions=revs.reshape(*shape, samples),
        status=st.reshape(*shape, samples),
        pareto=pareto_mask(np.where(good, dv, np.nan), np.where(good, t, np.nan)).reshape(
            *shape, samples
        ),
    )
    evaluations = np.full(n, samples)
    if objective == "front":
        nan = jnp.full(shape, jnp.nan)
        none_ok = ~good.any(axis=1)
        status = np.where(none_ok, st[:, 0], Status.ok).reshape(shape)
        return Tradeoff("front", None, nan, None, jnp.asarray(status), jnp.zeros(shape, bool),
                        front, jnp.asarray(evaluations.reshape(shape)))  # fmt: skip

    limit = np.broadcast_to(limit, shape).reshape(-1)
    given_limit = limit.reshape(shape)
    if named[0] == "propellant_limit":  # the same limit on the delta-v, by the rocket equation
        c = flat["exhaust_velocity"]  # (constant acceleration spends no propellant)
        limit = np.where(np.isinf(c), np.inf, -c * np.log1p(-limit))
    least_propellant = objective == "propellant"
    best = _Incumbent(n, limit, least_propellant)
    best.consider(idx, grid, dv, t, st)
    status = np.where(best.found, Status.ok, Status.unreachable_target)
    status = np.where(good.any(axis=1), status, st[:, 0])
    # The trend: the time falls with the half-width, the delta-v rises, so the optimum
    # lies by the first feasible sample (least propellant) or the last (least time). A
    # window of two sample spacings on its infeasible side is sampled again, `refine`
    # times, for the teeth of the sawtooth that dip below the limit between samples.
    feasible = best.feasible(dv, t, st, limit[:, None])
    if least_propellant:
        edge = np.argmax(feasible, axis=1)
        ends = np.stack([np.maximum(edge - 2, 0), np.maximum(edge, 1)], -1)
        at_end = edge == 0
    else:
        edge = samples - 1 - np.argmax(feasible[:, ::-1], axis=1)
        ends = np.stack([np.minimum(edge, samples - 2), np.minimum(edge + 2, samples - 1)], -1)
        at_end = edge == samples - 1
    window = widths[ends]
    constrained = np.where(good, t if least_propellant else dv, np.inf)
    k = np.nonzero(best.found)[0]
    if k.size:
        fine = window[k, :1] + (window[k, 1:] - window[k, :1]) * np.linspace(0, 1, refine + 2)
        (dv2, t2, _, st2), _, _ = trade.solve(fine[:, 1:-1], k[:, None], progress=progress)
        evaluations[k] += refine
        best.consider(k, fine[:, 1:-1], dv2, t2, st2)
        # The teeth by the feasibility frontier: in a pair of neighbouring window points
        # where the constrained output drops (a jump between them: inside a tooth it
        # rises away from the trend's optimum), bisect for the jump, where the next tooth
        # starts at its least value; in the frontier pair, for the limit itself. Ordered
        # from the window's infeasible end to the first feasible point.
        w2 = np.concatenate([window[k, :1], fine[:, 1:-1], window[k, 1:]], 1)
        q_fine = np.where(st2 == Status.ok, t2 if least_propellant else dv2, np.inf)
        q_ends = np.take_along_axis(constrained[k], ends[k], 1)
        q2 = np.concatenate([q_ends[:, :1], q_fine.reshape(k.size, -1), q_ends[:, 1:]], 1)
        if not least_propellant:
            w2, q2 = w2[:, ::-1], q2[:, ::-1]
        fits = q2 <= limit[k, None]
        first = np.argmax(fits, axis=1)
        m = w2.shape[1]
        before = np.arange(m - 1)[None, :] < (first - 1)[:, None]  # left of the frontier
        drop = before & (q2[:, 1:] < q2[:, :-1]) & (q2[:, :-1] > limit[k, None])
        drop &= np.isfinite(q2[:, :-1])
        # The `teeth - 1` drops nearest the frontier, and the frontier pair itself.
        nearest = np.cumsum(drop[:, ::-1], axis=1)[:, ::-1] <= teeth - 1
        frontier = np.arange(m - 1)[None, :] == (first - 1)[:, None]
        rows, i = np.nonzero(((drop & nearest) | frontier) & ~at_end[k, None])
        theta = np.where(i == first[rows] - 1, limit[k[rows]], q2[rows, i])
        if rows.size:
            its = _bisect(trade, k[rows], w2[rows, i], w2[rows, i + 1], theta, best, xtol,
                          max_iterations, progress)  # fmt: skip
            np.add.at(evaluations, k[rows], its)
        h0 = (window[k, 1] - window[k, 0]) / (refine + 1)
        if polish_steps:
            evaluations[k] += _polish(trade, k, best, (lo_w, hi_w), h0, xtol, polish_steps,
                                      progress)  # fmt: skip
    best_w = best.w
    ok = status == Status.ok
    at_bound = best_w <= lo_w if least_propellant else best_w >= hi_w
    where = np.where(ok, best_w, 0.5 * (lo_w + hi_w))
    (_, _, _, final_status), _, r = trade.solve(where, idx)
    status = np.where(ok, final_status, status)
    solution = without_answer(r, ~ok, status)
    solution = jax.tree_util.tree_map(lambda f: f.reshape(shape), solution)
    return Tradeoff(
        objective=objective,
        limit=given_limit,
        half_width=jnp.asarray(np.where(ok, best_w, np.nan).reshape(shape)),
        solution=solution,
        status=jnp.asarray(status.reshape(shape)),
        at_bound=jnp.asarray((ok & at_bound).reshape(shape)),
        front=front,
        evaluations=jnp.asarray(evaluations.reshape(shape)),
    )


def _range(half_width) -> tuple[float, float]:
    try:
        lo, hi = (float(as_si("half_width", x, "rad")) for x in half_width)
    except (TypeError, ValueError):
        raise ValueError(
            f"half_width must be a range (low, high) in rad, got half_width={half_width!r}"
        ) from None
    if not (0 < lo < hi <= math.pi):
        raise ValueError(
            f"half_width must be a range 0 < low < high <= pi, got half_width={half_width!r}"
        )
    return lo, hi


def _propellant(dv, c):
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(np.isinf(c), 0.0, -np.expm1(-dv / c))


class _Incumbent:
    """The best feasible half-width seen per element, and its objective."""

    def __init__(self, n, limit, least_propellant):
        self.w = np.full(n, np.nan)
        self.cost = np.full(n, np.inf)
        self.limit, self.least_propellant = limit, least_propellant

    @property
    def found(self):
        return np.isfinite(self.cost)

    def feasible(self, dv, t, st, limit):
        return (st == Status.ok) & ((t if self.least_propellant else dv) <= limit)

    def objective(self, dv, t):
        return dv if self.least_propellant else t

    def consider(self, j, w, dv, t, st):
        """Take the best feasible of the points `w` (`[len(j), m]` or `[len(j)]`) of the
        elements `j` where it beats the incumbent; returns which points were feasible."""
        w, dv, t, st = (np.asarray(x).reshape(len(j), -1) for x in (w, dv, t, st))
        fits = self.feasible(dv, t, st, self.limit[j, None])
        cost = np.where(fits, self.objective(dv, t), np.inf)
        m = np.argmin(cost, axis=1)
        c, at = cost[np.arange(len(j)), m], w[np.arange(len(j)), m]
        least = self.cost.copy()
        np.minimum.at(least, j, c)  # an element may come more than once
        take = (c < self.cost[j]) & (c == least[j])
        self.w[j[take]], self.cost = at[take], least
        return fits[:, 0] if fits.shape[1] == 1 else fits


def _bisect(trade, k, above, below, theta, best, xtol, iterations, progress):
    """Bisection of each bracket `[above, below]` (either order) on whether the
    constrained output (the time, or the delta-v) is at most `theta`: false at `above`,
    true at `below`. Every feasible point met is offered to `best`. Returns the solves
    each bracket took."""

    def residual(x, j):
        (dv, t, _, st), _, _ = trade.solve(x, k[j])
        best.consider(k[j], x, dv, t, st)
        q = t if best.least_propellant else dv
        bar.update(1)
        # The side of theta, as a residual without a slope: every step bisects.
        return np.where((st == Status.ok) & (q <= theta[j]), -1.0, 1.0), np.full(x.shape, np.nan)

    lo, hi = np.minimum(above, below), np.maximum(above, below)
    sign_lo = np.where(above < below, 1.0, -1.0)
    with progress_bar(progress, desc="bisection", total=iterations, leave=False) as bar:
        roots = newton_bracketed(residual, lo, hi, sign_lo, xtol=xtol, max_iterations=iterations)
    return roots.iterations


def _polish(trade, k, best, bounds, h0, xtol, steps, progress):
    """A safeguarded descent from each element's incumbent along the derivative of the
    objective in the half-width (`jax.jvp` through `solve`): where the step tightens the
    limit, the Newton step to where it is met exactly; where it loosens it, a trial
    step, doubled after a success and halved after a failure. A step is taken only if it
    lowers the objective and stays feasible. Returns the solves taken."""
    evaluations = np.zeros(k.size, int)
    step = np.full(k.size, np.nan)
    trial = np.array(h0, dtype=np.float64)

    def propose(x, j):
        (dv, t, _, st), (ddv, dt), _ = trade.solve(x, k[j], tangent=True)
        evaluations[j] += 1
        fits = best.consider(k[j], x, dv, t, st)
        q, dq = (t, dt) if best.least_propellant else (dv, ddv)
        dcost = ddv if best.least_propellant else dt
        direction = -np.sign(dcost)
        with np.errstate(divide="ignore", invalid="ignore"):
            newton = (np.log(best.limit[k[j]]) - np.log(q)) * q / dq  # to q = limit
        tightens = dq * direction > 0
        s = np.where(tightens, newton, direction * trial[j])
        return fits, np.where(fits & np.isfinite(s) & (dcost != 0), s, np.nan)

    j = np.arange(k.size)
    _, step = propose(best.w[k], j)
    with progress_bar(progress, desc="polish", total=steps, leave=False) as bar:
        for _ in range(steps):
            j = np.nonzero(np.isfinite(step) & (np.abs(step) > 1e-3 * xtol))[0]
            if not j.size:
                break
            before = best.cost[k[j]].copy()
            x = np.clip(best.w[k[j]] + step[j], *bounds)
            _, s = propose(x, j)
            took = best.cost[k[j]] < before
            trial[j] = np.where(took, 2.0 * trial[j], 0.5 * trial[j])
            step[j] = np.where(took, s, 0.5 * step[j])
            bar.update(1)
    return evaluations
