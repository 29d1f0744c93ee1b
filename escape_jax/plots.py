"""matplotlib figures: the seed's study and the new results.

Every function takes precomputed results (so one solve serves several figures), draws
into the given Axes if any, and returns the matplotlib Figure.
"""

import matplotlib.pyplot as plt
import numpy as np

from ._core.fields import field
from ._core.result import EscapeResult, QUANTITIES, relative_error


# Units the figures show each quantity in, and the factor from SI (labels: the fields table).
DISPLAY = {
    "path": ("km", 1e-3),
    "radius": ("km", 1e-3),
    "time": ("days", 1 / 86400),
    "delta_v": ("km/s", 1e-3),
    "revolutions": ("", 1.0),
}
A_LABEL = field("a").axis_label("m/s$^2$")
R0_LABEL = field("r0").axis_label("km")
COLORS = {"path": "C0", "radius": "C1", "time": "C2", "delta_v": "C3", "revolutions": "C4"}


def _figure(ax, **kwargs):
    if ax is None:
        fig, ax = plt.subplots(**kwargs)
    return ax.figure, ax


def plot_trajectory(traj: dict, *, title: str | None = None, ax=None):
    """(i) The spiral in the orbit plane, km, with start and escape points.

    The line's colour gives the revolution count: the inner turns lie closer together
    than a line is wide at this scale (the radius grows by about 1% a turn at the start),
    so only the colour tells them apart there. Without `ax`, two panels beside the spiral
    show them: a zoom where the turns cross the +x axis, one line a turn, and the radius
    against the revolution count.
    """
    from matplotlib.collections import LineCollection
    from matplotlib.patches import Rectangle

    if ax is None:
        fig, axes = plt.subplot_mosaic(
            [["spiral", "zoom"], ["spiral", "radius"]],
            figsize=(12.5, 6.6),
            width_ratios=(1.25, 1),
            layout="constrained",
        )
        ax = axes["spiral"]
    else:
        fig, axes = ax.figure, None
    x, y, r = traj["x"] / 1e3, traj["y"] / 1e3, np.asarray(traj["r"]) / 1e3
    revolutions = (np.asarray(traj["theta"]) - traj["theta"][0]) / (2 * np.pi)

    def spiral(into, lw):
        points = np.column_stack([x, y])
        line = LineCollection(np.stack([points[:-1], points[1:]], axis=1), cmap="viridis", lw=lw)
        line.set_array(revolutions[:-1])
        line.set_clim(0, revolutions[-1])
        into.add_collection(line)
        into.autoscale_view()
        return line

    line = spiral(ax, 0.6)
    fig.colorbar(line, ax=ax, label="revolutions since the start", shrink=0.7)
    ax.plot(x[0], y[0], "o", color="C3", mec="w", ms=7, label="start (circular orbit)")
    ax.plot(x[-1], y[-1], "*", color="C3", ms=14, label="escape: $v = \\sqrt{2\\mu/r}$")
    ax.plot(0, 0, "o", color="k", ms=4)
    ax.set_aspect("equal")
    ax.set_xlabel("x, km")
    ax.set_ylabel("y, km")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left", fontsize=9)
    if axes is None:
        ax.set_title(title or "Escape spiral under tangential thrust")
        return fig
    # The zoom: from the start out to the radius of three quarters of the turns, about
    # the +x axis, where each turn crosses once.
    outer = float(np.interp(0.75 * revolutions[-1], revolutions, r))
    x0, x1 = 0.98 * r[0], 1.02 * outer
    half = 0.2 * (x1 - x0)
    zoom = axes["zoom"]
    spiral(zoom, 0.8)
    zoom.plot(x[0], y[0], "o", color="C3", mec="w", ms=7)
    zoom.set_xlim(x0, x1)
    zoom.set_ylim(-half, half)
    zoom.set_xlabel("x, km")
    zoom.set_ylabel("y, km")
    zoom.set_title(
        f"zoom: each line one turn, {0.75 * revolutions[-1]:.0f} of them within {outer:,.0f} km",
        fontsize=10,
    )
    ax.add_patch(Rectangle((x0, -half), x1 - x0, 2 * half, fill=False, color="C3", lw=1))
    side = axes["radius"]
    side.plot(revolutions, r, color="C0", lw=1)
    side.plot(revolutions[-1], r[-1], "*", color="C3", ms=14)
    side.set_yscale("log")
    side.set_xlabel("revolutions since the start")
    side.set_ylabel("radius $r$, km")
    side.grid(alpha=0.3, which="both")
    fig.suptitle(title or "Escape spiral under tangential thrust")
    return fig


def plot_revolutions(a, numeric: EscapeResult, battin: EscapeResult, *, ax=None):
    """(ii) Revolutions to escape against the thrust acceleration, N(a)."""
    fig, ax = _figure(ax, figsize=(7, 4.5))
    ax.loglog(a, numeric.revolutions, "-", color="C4", label="numeric")
    ax.loglog(a, battin.revolutions, "--", color="k", lw=1, label="Battin")
    ax.set_xlabel(A_LABEL)
    ax.set_ylabel(field("revolutions").axis_label())
    ax.grid(alpha=0.3, which="both")
    ax.legend()
    ax.set_title("Revolutions to escape, N(a)")
    return fig


def plot_quantity(quantity: str, a, numeric: EscapeResult, battin: EscapeResult, *, axes=None):
    """(iii)-(vii) Numeric (solid) and Battin (dashed) against a; relative error below."""
    if axes is None:
        fig, axes = plt.subplots(
            2, 1, figsize=(7, 6), sharex=True, gridspec_kw={"height_ratios": [2, 1]}
        )
    top, bottom = axes
    fig = top.figure
    unit, scale = DISPLAY[quantity]
    name = field(quantity).label
    num = np.asarray(getattr(numeric, quantity)) * scale
    bat = np.asarray(getattr(battin, quantity)) * scale
    color = COLORS[quantity]
    top.loglog(a, num, "-", color=color, label="numeric")
    top.loglog(a, bat, "--", color="k", lw=1, label="Battin")
    top.set_ylabel(field(quantity).axis_label(unit))
    top.grid(alpha=0.3, which="both")
    top.legend()
    rel = np.asarray(relative_error(numeric, battin)[quantity]) * 100
    bottom.semilogx(a, rel, color=color)
    bottom.axhline(0, color="k", lw=0.5)
    bottom.set_ylabel("relative error, %")
    bottom.set_xlabel(A_LABEL)
    bottom.grid(alpha=0.3, which="both")
    top.set_title(f"{name[0].upper()}{name[1:]}: numeric and Battin")
    return fig


def plot_relative_errors(eps, numeric: EscapeResult, approximations: dict, *, ax=None):
    """|relative error| of every quantity against eps, for each approximation given.

    `approximations` maps a label (`"Battin"`, `"corrected"`) to an `EscapeResult`.
    A log axis has no place for an error of exactly 0 (the corrected path is exact):
    such points are drawn as markers on a dotted floor line a decade below the smallest
    nonzero error, and a curve that is 0 throughout says so in the legend, which sits
    below the axes.
    """
    fig, ax = _figure(ax, figsize=(7.5, 6.2), layout="constrained")
    styles = ["-", "--", ":"]
    series = []
    for (label, approx), style in zip(approximations.items(), styles):
        rel = {q: np.abs(np.asarray(v)) for q, v in relative_error(numeric, approx).items()}
        # delta_v = a t on both sides, so their relative errors coincide: draw one line.
        same = np.allclose(rel["time"], rel["delta_v"], rtol=1e-9, atol=0, equal_nan=True)
        for q in QUANTITIES:
            if same and q == "time":
                continue
            name = "delta_v and time" if same and q == "delta_v" else q
            series.append((f"{name} ({label})", rel[q], style, COLORS[q]))
    nonzero = np.concatenate([r[np.isfinite(r) & (r > 0)] for _, r, _, _ in series])
    floor = 10 ** (np.floor(np.log10(nonzero.min())) - 1) if nonzero.size else 1e-16
    for name, rel, style, color in series:
        zero = rel == 0
        if zero.any():
            step = max(1, zero.sum() // 12)
            on_floor = (eps[zero][::step], np.full(zero.sum(), floor)[::step])
            marks = {"color": color, "marker": "v", "ms": 6, "ls": "none"}
            if zero[np.isfinite(rel)].all():  # nothing for the log axis: markers stand in
                ax.plot(*on_floor, **marks, label=f"{name}: exactly 0, on the floor")
                continue
            ax.plot(*on_floor, **marks)
        ax.plot(eps, np.where(zero, np.nan, rel), style, color=color, label=name)
    if any((rel == 0).any() for _, rel, _, _ in series):
        ax.axhline(floor, color="grey", lw=0.8, ls=":")
        ax.set_ylim(bottom=floor / 3)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.axvline(1 / np.sqrt(20), color="grey", lw=0.8, ls="-.")
    ax.text(
        1 / np.sqrt(20),
        0.45,
        r"$\varepsilon = 1/\sqrt{20}$ ",
        color="grey",
        ha="right",
        va="center",
        rotation=90,
        transform=ax.get_xaxis_transform(),
    )
    ax.set_xlabel(field("eps").axis_label())
    ax.set_ylabel("|relative error|")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8, ncol=2, loc="upper center", bbox_to_anchor=(0.5, -0.12))
    ax.set_title("How far the closed forms are from the numeric solution")
    return fig


def plot_sweep_heatmap(
    a, r0, values, *, label: str, title: str | None = None, log: bool = True, ax=None
):
    """A heat map over the (r0, a) plane, e.g. a relative error from a sweep."""
    from matplotlib.colors import LogNorm

    fig, ax = _figure(ax, figsize=(7.5, 5.5))
    values = np.asarray(values)
    norm = LogNorm() if log else None
    mesh = ax.pcolormesh(
        np.asarray(r0) / 1e3,
        a,
        np.abs(values) if log else values,
        shading="nearest",
        norm=norm,
        cmap="viridis",
    )
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel(R0_LABEL)
    ax.set_ylabel(A_LABEL)
    fig.colorbar(mesh, ax=ax, label=label)
    ax.set_title(title or label)
    return fig


def plot_boundary(
    r0, boundaries: dict, *, body: str = "Earth", mu: float, eps_min: float | None = None, ax=None
):
    """The applicability boundary in the (r0, a) plane: `a* = eps* mu / r0^2`.

    `boundaries` maps a label (e.g. `"delta_v 5%"`) to a list of eps intervals; each
    interval's ends become lines of slope -2 in log-log, and the band where Battin's form
    is within the tolerance is shaded. An interval that starts at `eps_min` (the lower end
    of the search) is shaded down to the search's lower end, itself a line of slope -2
    (dotted): below it nothing was searched.
    """
    fig, ax = _figure(ax, figsize=(7.5, 5.5))
    r0 = np.asarray(r0, float)
    k = mu / r0**2
    searched_below = False
    for i, (label, intervals) in enumerate(boundaries.items()):
        color = f"C{i}"
        if not intervals:
            ax.plot([], [], color=color, ls=":", label=f"{label}: nowhere in range")
        for j, (lo, hi) in enumerate(intervals):
            open_below = eps_min is not None and lo <= eps_min
            searched_below |= open_below
            ax.fill_between(r0 / 1e3, lo * k, hi * k, color=color, alpha=0.12, lw=0)
            ax.plot(r0 / 1e3, hi * k, color=color, label=label if j == 0 else None)
            if not open_below:
                ax.plot(r0 / 1e3, lo * k, color=color, lw=0.8, ls="--")
    if searched_below:
        ax.plot(
            r0 / 1e3,
            eps_min * k,
            color="k",
            lw=1,
            ls=":",
            label=f"lower end of the search, $\\varepsilon$ = {eps_min:.0e}: not searched below",
        )
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel(R0_LABEL)
    ax.set_ylabel(A_LABEL)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    ax.set_title(f"Where Battin's forms hold ({body}): shaded = within tolerance")
    return fig


def _eps_axis(ax, r0: float, mu: float):
    """A second x axis on top: the thrust a = eps mu / r0^2 of an eps axis."""
    k = mu / r0**2
    top = ax.secondary_xaxis("top", functions=(lambda e: e * k, lambda a: a / k))
    top.set_xlabel(f"{A_LABEL} at {field('r0').symbol} = {r0 / 1e3:.0f} km")
    return top


def plot_isp_study(a, r0: float, mu: float, results: dict, *, axes=None):
    """Escape time, delta-v and propellant fraction against eps, a curve per engine.

    `results` maps a label (`"Isp = 1600 s"`, `"constant acceleration"`) to an
    `EscapeResult` over the thrust values `a` (the initial acceleration) at `r0`;
    a second x axis on top gives `a`. `axes`: three Axes side by side, if given.
    """
    if axes is None:
        fig, axes = plt.subplots(1, 3, figsize=(15, 4.8), sharex=True, layout="constrained")
    fig = axes[0].figure
    eps = np.asarray(a) * r0**2 / mu
    panels = (
        ("time", "days", 1 / 86400, "log"),
        ("delta_v", "km/s", 1e-3, "linear"),
        ("propellant_fraction", "", 1.0, "linear"),
    )
    for ax, (q, unit, scale, yscale) in zip(axes, panels):
        for i, (label, r) in enumerate(results.items()):
            constant = np.all(np.asarray(r.propellant_fraction)[np.asarray(r.ok)] == 0)
            style = {"color": "k", "ls": "--", "lw": 1.2} if constant else {"color": f"C{i}"}
            ax.plot(eps, np.asarray(getattr(r, q)) * scale, label=label, **style)
        ax.set_xscale("log")
        ax.set_yscale(yscale)
        ax.set_xlabel(field("eps").axis_label())
        ax.set_ylabel(field(q).axis_label(unit))
        ax.grid(alpha=0.3, which="both")
        _eps_axis(ax, r0, mu)
    axes[2].set_ylim(bottom=-0.02)  # constant acceleration's zero stays in view
    axes[0].legend(fontsize=9)
    fig.suptitle(
        f"Escape from a circular orbit r$_0$ = {r0 / 1e3:.0f} km (Earth) with a real engine: "
        "the acceleration grows as propellant is spent"
    )
    return fig


def plot_v_inf_study(a, r0: float, mu: float, results: dict, *, ax=None):
    """Delta-v against eps for each target hyperbolic excess speed (a label per result)."""
    fig, ax = _figure(ax, figsize=(7.5, 5.2), layout="constrained")
    eps = np.asarray(a) * r0**2 / mu
    for i, (label, r) in enumerate(results.items()):
        ax.plot(eps, np.asarray(r.delta_v) / 1e3, color=f"C{i}", label=label)
    ax.set_xscale("log")
    ax.set_xlabel(field("eps").axis_label())
    ax.set_ylabel(field("delta_v").axis_label("km/s"))
    ax.grid(alpha=0.3, which="both")
    _eps_axis(ax, r0, mu)
    ax.legend(fontsize=9)
    ax.set_title(
        f"What a target C$_3$ adds: constant acceleration from r$_0$ = {r0 / 1e3:.0f} km (Earth)"
    )
    return fig


def plot_start_comparison(a, results: dict, *, zoom: tuple | None = None, axes=None):
    """Delta-v and time to escape against a, a curve per start (label -> result).

    `zoom`: `(a_zoom, results_zoom)`, the same starts sampled finely over a narrow range
    of a, drawn as a third panel: each start's delta-v less its value at `a_zoom[0]` (the
    zoom's range shaded on the first panel). A start
    from an ellipse wiggles: each wiggle is one revolution fewer before the energy
    reaches zero, at another phase on the orbit, and where the wiggles are narrower than
    the spacing of `a` they are aliased; the zoom shows them resolved.
    `axes`: two Axes (three with `zoom`), if given.
    """
    if axes is None:
        if zoom is None:
            fig, axes = plt.subplots(1, 2, figsize=(12, 4.8), sharex=True, layout="constrained")
        else:
            fig, axes = plt.subplots(1, 3, figsize=(16, 4.8), layout="constrained")
    fig = axes[0].figure
    panels = (("delta_v", "km/s", 1e-3, "linear"), ("time", "days", 1 / 86400, "log"))
    for ax, (q, unit, scale, yscale) in zip(axes, panels):
        for i, (label, r) in enumerate(results.items()):
            ax.plot(a, np.asarray(getattr(r, q)) * scale, color=f"C{i}", label=label)
        ax.set_xscale("log")
        ax.set_yscale(yscale)
        ax.set_xlabel(A_LABEL)
        ax.set_ylabel(field(q).axis_label(unit))
        ax.grid(alpha=0.3, which="both")
    axes[0].legend(fontsize=9)
    title = "Escape from a GTO (from perigee) and from a circular orbit at its perigee"
    if zoom is not None:
        a_zoom, results_zoom = zoom
        a_zoom = np.asarray(a_zoom)
        ax = axes[2]
        for i, (label, r) in enumerate(results_zoom.items()):
            dv = np.asarray(r.delta_v)
            ax.plot(a_zoom, dv - dv[0], ".-", color=f"C{i}", ms=2, lw=0.8)
        ax.set_xlabel(A_LABEL)
        ax.set_ylabel(f"{field('delta_v').label} from its value at a = {a_zoom[0]:.2g}, m/s")
        ax.grid(alpha=0.3, which="both")
        ax.set_title(
            f"zoom: a = {a_zoom[0]:.2g} to {a_zoom[-1]:.2g} m/s$^2$, {a_zoom.size} points",
            fontsize=10,
        )
        axes[0].axvspan(a_zoom[0], a_zoom[-1], color="grey", alpha=0.25, lw=0)
        title += (
            "\nthe GTO's wiggles are real, a revolution fewer from one to the next: at low "
            "thrust they are narrower than the sampling (left, aliased), resolved in the zoom"
        )
    fig.suptitle(title)
    return fig


def plot_tradeoff(fronts: dict, *, optima: dict | None = None, limit: float | None = None, ax=None):
    """Propellant against time to escape for thrust arcs around perigee: a front per
    label (`label -> (half_width [rad], propellant_fraction, time [s], pareto)`, the
    samples over the half-width), its Pareto points joined, each sample annotated with
    its half-width in degrees at the ends; `optima` (`label -> (propellant, time)`) are
    marked, and `limit` (a time, s) drawn as a vertical line."""
    fig, ax = _figure(ax, figsize=(8, 5.2), layout="constrained")
    for i, (label, (w, spent, t, pareto)) in enumerate(fronts.items()):
        w, spent, t, pareto = (np.asarray(x) for x in (w, spent, t, pareto))
        days, pct = t / 86400, 100 * spent
        ax.plot(days, pct, "o", color=f"C{i}", ms=3, alpha=0.5)
        order = np.argsort(days[pareto])
        ax.plot(days[pareto][order], pct[pareto][order], "-", color=f"C{i}", label=label)
        for k in (0, len(w) - 1):
            if np.isfinite(days[k]):
                ax.annotate(f"{np.degrees(w[k]):.0f}°", (days[k], pct[k]), fontsize=8,
                            xytext=(4, 2), textcoords="offset points", color=f"C{i}")  # fmt: skip
        if optima and label in optima:
            p, tt = optima[label]
            ax.plot(tt / 86400, 100 * p, "*", color=f"C{i}", ms=12, mec="k", mew=0.6)
    if limit is not None:
        ax.axvline(limit / 86400, color="k", ls="--", lw=0.8, label="time limit")
    ax.set_xscale("log")
    ax.set_xlabel(field("time").axis_label("days"))
    ax.set_ylabel("propellant spent, % of the initial mass")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=9)
    ax.set_title(
        "Thrust on arcs around perigee: propellant against time\n(dots: half-widths sampled; "
        "lines: their Pareto front; stars: the least propellant within the limit)",
        fontsize=10,
    )
    return fig


def plot_steering_costs(eps, results: dict, reference: EscapeResult, *, ax=None):
    """Delta-v of each steering law over tangential thrust's, against eps (circular
    start): `results` maps a label to its `EscapeResult` over `eps`; elements that do not
    escape (radial thrust below eps = 1/8) are left out."""
    fig, ax = _figure(ax, figsize=(8, 5), layout="constrained")
    base = np.asarray(reference.delta_v)
    for i, (label, r) in enumerate(results.items()):
        ratio = np.where(np.asarray(r.status) == 0, np.asarray(r.delta_v) / base, np.nan)
        ax.plot(eps, ratio, ".-", color=f"C{i}", label=label)
    ax.axhline(1.0, color="k", lw=0.8)
    ax.set_xscale("log")
    ax.set_xlabel(field("eps").axis_label())
    ax.set_ylabel("delta-v over tangential thrust's")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=9)
    ax.set_title("What each steering law costs against tangential thrust (circular start)")
    return fig
