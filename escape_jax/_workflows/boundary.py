"""Where Battin's closed forms can be trusted: applicability intervals in eps.

For a quantity and a tolerance, the set `{eps : |relative error(eps)| <= tol}` is found
in two passes: a batched solve on a log grid brackets every crossing of `|err| = tol`,
then all crossings are refined together by a safeguarded Newton iteration in `log eps`
that uses the autodiff derivative (forward mode through the solver; `newton_bracketed`
of `escape_jax._workflows.roots`, shared with `design`). A Newton step that leaves the
current bracket is replaced by bisection, so the iteration converges even where the
ripple bends the error curve.
"""

import math
from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np

from .._core import x64 as _x64  # noqa: F401 (switches JAX to 64-bit floats; see _x64)
from .._core.defaults import DEFAULT_EPS_MIN
from .._core.inputs import as_si
from .._core.result import QUANTITIES
from .._io.progress import logger, progress_bar
from .._physics.battin import EPS_BATTIN_MAX
from .compare import compare
from .roots import newton_bracketed


CHOICES = (*QUANTITIES, "all")


@dataclass
class Crossing:
    """One refined crossing of `|relative error| = tol`."""

    eps: float
    quantity: str
    iterations: int
    newton_steps: int
    bracket: tuple[float, float]


@dataclass
class Applicability:
    """The eps intervals where `|relative error| <= tol`, and how they were found."""

    quantity: str
    tol: float
    eps_range: tuple[float, float]
    intervals: list[tuple[float, float]]
    crossings: list[Crossing] = field(default_factory=list)
    grid_points: int = 0

    def acceleration(self, r0, mu) -> list[tuple]:
        """The intervals as thrust accelerations, `a = eps mu / r0^2`, m/s^2.

        `r0` may be an array: each interval's ends are then the boundary curves
        `a(r0)` in the (r0, a) plane (lines of slope -2 in log-log).
        """
        k = np.asarray(as_si("mu", mu), float) / np.asarray(as_si("r0", r0), float) ** 2
        if k.ndim == 0:
            k = float(k)
        return [(lo * k, hi * k) for lo, hi in self.intervals]


def _check(quantity, tol, eps_range):
    if quantity not in CHOICES:
        raise ValueError(f"quantity must be one of {', '.join(CHOICES)}, got quantity={quantity!r}")
    if not (isinstance(tol, (int, float)) and math.isfinite(tol) and tol > 0):
        raise ValueError(f"tol must be a positive number, got tol={tol!r}")
    lo, hi = eps_range
    if not (0 < lo < hi and math.isfinite(hi)):
        raise ValueError(
            f"eps_range must be (lo, hi) with 0 < lo < hi, got eps_range={eps_range!r}"
        )
    if hi > EPS_BATTIN_MAX:
        raise ValueError(
            f"eps_range must end at or below 1/sqrt(20) = {EPS_BATTIN_MAX:.6g}, where "
            f"Battin's forms stop making sense; got eps_range={eps_range!r}"
        )


def relative_errors(eps, **solve_kwargs) -> dict[str, jax.Array]:
    """Battin's relative errors at dimensionless `eps` (differentiable in eps)."""
    return compare(eps, 1.0, 1.0, with_corrected=False, throw=False, **solve_kwargs).relative_error


def applicability(
    quantity: str,
    tol: float,
    eps_range: tuple[float, float] = (DEFAULT_EPS_MIN, EPS_BATTIN_MAX),
    *,
    points_per_decade: int = 12,
    xtol: float = 1e-10,
    max_iterations: int = 60,
    progress: bool = False,
    **solve_kwargs,
) -> Applicability:
    """The set of eps where Battin's `quantity` is within `tol` of the numeric solution.

    **Arguments:**

    - `quantity`: one of `path, radius, time, delta_v, revolutions`, or `all` (every
      quantity at once: the intersection of their sets).
    - `tol`: the tolerance on `|(numeric - Battin) / numeric|`, e.g. `0.01`.
    - `eps_range`: where to look (default from 1e-8 to 1/sqrt(20)).
    - `points_per_decade`: density of the bracketing grid. Crossings closer together
      than the grid spacing can be missed; the ripple makes such pairs possible only
      where `|err|` stays within the ripple amplitude of `tol`.
    - `xtol`: the relative width in eps to which each crossing is refined.
    - `progress`: show a progress bar over the refinement's iterations (tqdm).
    - `solve_kwargs`: passed to `escape_jax.solve` (tolerances, budget, devices).

    **Returns:** an `Applicability` with the `intervals` (a list of `(lo, hi)` in eps,
    possibly empty, or the whole range) and the refined `crossings` with their
    iteration counts.
    """
    tol = as_si("tol", tol, "1")
    return applicability_table(
        [quantity],
        [tol],
        eps_range,
        points_per_decade=points_per_decade,
        xtol=xtol,
        max_iterations=max_iterations,
        progress=progress,
        **solve_kwargs,
    )[(quantity, tol)]


def applicability_table(
    quantities,
    tols,
    eps_range: tuple[float, float] = (DEFAULT_EPS_MIN, EPS_BATTIN_MAX),
    *,
    points_per_decade: int = 12,
    xtol: float = 1e-10,
    max_iterations: int = 60,
    progress: bool = False,
    **solve_kwargs,
) -> dict[tuple[str, float], Applicability]:
    """`applicability` for every `(quantity, tol)` pair, sharing one grid solve and one
    batched refinement of all crossings. Returns a dict keyed by `(quantity, tol)`."""
    tols = [as_si("tol", tol, "1") for tol in tols]
    eps_range = tuple(as_si("eps_range", x, "1") for x in eps_range)
    for q in quantities:
        for tol in tols:
            _check(q, tol, eps_range)
    lo, hi = map(float, eps_range)
    n = max(2, int(math.ceil(points_per_decade * math.log10(hi / lo))) + 1)
    grid = np.geomspace(lo, hi, n)
    # Battin's forms are zero at exactly 1/sqrt(20): evaluate just inside the open end.
    grid[-1] = min(grid[-1], EPS_BATTIN_MAX * (1 - 1e-12))
    errs = relative_errors(grid, **solve_kwargs)
    table = {q: np.asarray(errs[q]) for q in QUANTITIES}
    bad = ~np.all([np.isfinite(v) for v in table.values()], axis=0)
    if np.any(bad):
        raise RuntimeError(f"no numeric solution at eps={grid[bad][0]:.6g} (see escape_jax.solve)")

    # Every sign change of |err| - tol between grid neighbours, once per (quantity, tol).
    needed = {
        (name, tol)
        for q in quantities
        for tol in tols
        for name in (QUANTITIES if q == "all" else (q,))
    }
    brackets = []
    for name, tol in sorted(needed):
        err = table[name]
        inside = np.abs(err) <= tol
        for i in np.nonzero(inside[1:] != inside[:-1])[0]:
            side = float(np.sign(err[i] if abs(err[i]) > tol else err[i + 1]))
            # The residual's sign at the bracket's lower end, from the grid solve.
            sign_lo = float(np.sign(err[i] - side * tol))
            brackets.append((name, tol, side * tol, grid[i], grid[i + 1], sign_lo))
    logger.info("applicability: %d grid points solved, %d crossings to refine", n, len(brackets))
    refined = _refine(brackets, xtol, max_iterations, solve_kwargs, progress)
    by_key: dict = {}
    for (name, tol, *_), crossing in zip(brackets, refined):
        by_key.setdefault((name, tol), []).append(crossing)

    out = {}
    for q in quantities:
        for tol in tols:
            names = QUANTITIES if q == "all" else (q,)
            crossings = sorted(
                (c for name in names for c in by_key.get((name, tol), [])), key=lambda c: c.eps
            )
            starts = {name: bool(abs(table[name][0]) <= tol) for name in names}
            out[(q, tol)] = Applicability(
                q, float(tol), (lo, hi), _intervals(lo, hi, starts, crossings), crossings, n
            )
    return out


def _intervals(lo, hi, starts, crossings) -> list[tuple[float, float]]:
    """Each quantity's membership is known at `lo` and flips at each of its crossings;
    the set is where every quantity is inside."""
    points = np.unique(np.concatenate([[lo, hi], [c.eps for c in crossings]]))
    intervals: list[tuple[float, float]] = []
    for left, right in zip(points[:-1], points[1:]):
        ok = all(
            start ^ (sum(c.quantity == name and c.eps <= left for c in crossings) % 2 == 1)
            for name, start in starts.items()
        )
        if ok and intervals and intervals[-1][1] == left:
            intervals[-1] = (intervals[-1][0], float(right))
        elif ok:
            intervals.append((float(left), float(right)))
    return intervals


def _refine(brackets, xtol, max_iterations, solve_kwargs, progress=False) -> list[Crossing]:
    """Safeguarded Newton in log eps on `err(eps) - target`, all crossings at once
    (`newton_bracketed`; a Newton step must also be below `xtol / 4`)."""
    if not brackets:
        return []
    names = [b[0] for b in brackets]
    target = np.array([b[2] for b in brackets])
    lo = np.log(np.array([b[3] for b in brackets]))
    hi = np.log(np.array([b[4] for b in brackets]))
    sign_lo = np.array([b[5] for b in brackets])

    with progress_bar(
        progress, total=max_iterations, desc="applicability", unit=" iteration"
    ) as bar:

        def residual_and_slope(x, k):
            bar.set_postfix_str(f"{k.size} of {len(brackets)} crossings left")
            bar.update(1)
            eps = jnp.exp(jnp.asarray(x))

            def f(e):
                errs = relative_errors(e, **solve_kwargs)
                return jnp.stack([errs[names[i]][j] for j, i in enumerate(k)])

            value, deps = jax.jvp(f, (eps,), (eps,))  # d/dlog(eps) = eps d/deps
            return np.asarray(value) - target[k], np.asarray(deps)

        roots = newton_bracketed(
            residual_and_slope, lo, hi, sign_lo, xtol=xtol, step_tol=0.25 * xtol,
            max_iterations=max_iterations,
        )  # fmt: skip
    return [
        Crossing(
            float(np.exp(roots.x[i])),
            names[i],
            int(roots.iterations[i]),
            int(roots.newton_steps[i]),
            (float(np.exp(roots.lo[i])), float(np.exp(roots.hi[i]))),
        )
        for i in range(len(brackets))
    ]
