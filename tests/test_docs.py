"""The documentation site builds with `mkdocs build --strict`, as `make docs` does.

Strict mode turns every warning into an error: a link to a missing page or anchor, a
page left out of the navigation, an API object mkdocstrings cannot find. The tests build
the real site into a temporary folder and check its pages, that every public name of
`escape_jax/__init__.py` has its entry in the API reference, and that the notebooks are
rendered with their outputs, that the site asks nothing of the network (its formulas are
MathML made at build time, its search index is built in); then they break copies of the
docs and check that the same strict build fails, naming what broke. The last tests check
the study's figures that the docs show, on small inputs: each defect once seen in them
(a curve of exactly 0 errors invisible on a log axis, a legend over the curves, shading
down to an invented floor, turns or wiggles too close to be seen) against its numbers.

What a browser shows of the built site (formulas laid out, images loaded, no raw markup,
the search answering) is checked by `make docs-check` (tests/docs_browser.py, headless
Chromium, installed by that target): Chromium is a system package, not one `make test`
installs.
"""

import ast
import importlib.util
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from mkdocs.exceptions import PluginError


ROOT = Path(__file__).resolve().parent.parent
PAGES = ("index", "physics", "method", "steering", "study", "cli", "formats", "performance", "api")
NOTEBOOKS = sorted(p.stem for p in (ROOT / "notebooks").glob("*.ipynb"))


def build(config: Path, site: Path) -> subprocess.CompletedProcess:
    """`mkdocs build --strict` of `config` into `site`, in a subprocess."""
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1"}
    return subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict"]
        + ["--config-file", str(config), "--site-dir", str(site)],
        cwd=config.parent,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )


def public_names() -> list[str]:
    """The names `escape_jax/__init__.py` exports lazily (the keys of its `_MODULES`)."""
    tree = ast.parse((ROOT / "escape_jax" / "__init__.py").read_text())
    (table,) = [
        node.value
        for node in tree.body
        if isinstance(node, ast.Assign) and getattr(node.targets[0], "id", "") == "_MODULES"
    ]
    return list(ast.literal_eval(table))


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("docs") / "site"
    result = build(ROOT / "mkdocs.yml", out)
    assert result.returncode == 0, f"mkdocs build --strict failed:\n{result.stderr}"
    return out


def test_every_page_is_built(site):
    for page in PAGES:
        html = site / ("index.html" if page == "index" else f"{page}/index.html")
        assert html.is_file(), page
    assert len(NOTEBOOKS) == 7
    for name in NOTEBOOKS:
        html = (site / "notebooks" / name / "index.html").read_text()
        # Rendered from the committed outputs (not executed): printed text and figures.
        assert "data:image/png;base64" in html, name
    seed = (site / "notebooks" / "01_seed_study" / "index.html").read_text()
    assert "eps = a r0^2 / mu = 6.1465e-04" in seed


def test_every_public_name_is_in_the_api_reference(site):
    html = (site / "api" / "index.html").read_text()
    names = public_names()
    assert "solve" in names and "run_sweep" in names
    missing = [n for n in [*names, "plots"] if f'id="escape_jax.{n}"' not in html]
    assert not missing, f"public names without an entry in docs/api.md: {missing}"
    # The docstrings' Markdown lists are rendered as lists, not as raw text.
    assert "<strong>Arguments:</strong>" in html


def test_figures_are_referenced_and_copied(site):
    study = (site / "study" / "index.html").read_text()
    for png in sorted((ROOT / "docs" / "figures").glob("*.png")):
        assert (site / "figures" / png.name).is_file(), png.name
        assert f"figures/{png.name}" in study, png.name


def test_the_notebooks_use_only_public_names():
    public = set(public_names()) | {"plots", "cli"}
    used = {}
    for name in NOTEBOOKS:
        nb = json.loads((ROOT / "notebooks" / f"{name}.ipynb").read_text())
        for cell in nb["cells"]:
            if cell["cell_type"] != "code":
                continue
            tree = ast.parse("".join(cell["source"]))
            for node in ast.walk(tree):
                if isinstance(node, ast.ImportFrom) and (node.module or "").startswith(
                    "escape_jax"
                ):
                    names = [f"{node.module}.{a.name}" for a in node.names]
                elif isinstance(node, ast.Import):
                    names = [a.name for a in node.names if a.name.startswith("escape_jax")]
                elif isinstance(node, ast.Attribute) and getattr(node.value, "id", "") == "ej":
                    names = [f"escape_jax.{node.attr}"]
                else:
                    continue
                used.setdefault(name, set()).update(names)
    assert "escape_jax.solve" in used["01_seed_study"]
    private = {
        nb: sorted(n for n in names if n != "escape_jax" and n.split(".")[1] not in public)
        for nb, names in used.items()
    }
    assert not any(private.values()), private


def pages(site: Path) -> dict[str, str]:
    return {str(p.relative_to(site)): p.read_text() for p in sorted(site.rglob("*.html"))}


def test_the_site_asks_nothing_of_the_network(site):
    # Scripts, style sheets, images and fonts come from the site itself (links to other
    # sites, `<a href>`, are fine: they are followed only when clicked).
    loads = re.compile(r'<(?:script|link|img|iframe|source)\b[^>]*\b(?:src|href)="([^"]*)"')
    outside = {
        name: urls
        for name, text in pages(site).items()
        if (urls := [u for u in loads.findall(text) if re.match(r"(https?:)?//", u)])
    }
    assert not outside, outside
    for css in site.rglob("*.css"):
        assert not re.search(r"url\(\s*['\"]?(https?:)?//", css.read_text()), css.name
    # No formula waits for a script (mkdocs-jupyter's template keeps an empty, inert
    # `<script src="">` where it would load MathJax).
    scripts = re.findall(r'<script\b[^>]*\bsrc="([^"]*)"', "".join(pages(site).values()))
    assert not [s for s in scripts if "mathjax" in s.lower()]


def test_every_formula_is_mathml(site):
    counts = {}
    for name, text in pages(site).items():
        formulas = re.findall(r'<(span|div) class="arithmatex">(<math\b)?', text)
        counts[name] = len(formulas)
        assert all(math for _, math in formulas), f"{name}: a formula left as TeX"
        # What a reader sees: no TeX delimiters outside code and the formulas' annotations.
        shown = re.sub(r"<(pre|code|annotation|script)\b.*?</\1>", "", text, flags=re.DOTALL)
        assert not re.search(r"\\[(\[]|\$\$", shown), name
    # The pages' formulas as written (docs/physics.md has over 100), all of them MathML.
    assert counts["physics/index.html"] > 100 and counts["method/index.html"] > 100
    physics = (site / "physics" / "index.html").read_text()
    assert (
        '<annotation encoding="application/x-tex">\\varepsilon = \\frac{a\\, r_0^2}{\\mu},'
        in physics
    )


def test_the_search_index_is_built(site):
    index = json.loads((site / "search" / "search_index.json").read_text())
    locations = {doc["location"].split("#")[0] for doc in index["docs"]}
    assert {"physics/", "method/", "performance/", "notebooks/01_seed_study/"} <= locations
    assert any("Battin" in doc["text"] for doc in index["docs"])


def test_the_math_hook_refuses_what_it_cannot_read():
    spec = importlib.util.spec_from_file_location("mathml", ROOT / "docs" / "hooks" / "mathml.py")
    hook = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(hook)
    page = type("Page", (), {"file": type("File", (), {"src_uri": "x.md"})})()
    good = hook.on_page_content(
        '<p><span class="arithmatex">\\(\\frac{1}{2} &lt; x\\)</span></p>', page
    )
    assert "<mfrac><mrow><mn>1</mn></mrow><mrow><mn>2</mn></mrow></mfrac>" in good
    assert "<mo>&#x0003C;</mo>" in good and "\\(" not in good
    for tex in (r"\frac{1}", r"\nosuchmacro x", "x^"):
        with pytest.raises(PluginError, match=re.escape(repr(tex))):
            hook.on_page_content(f'<span class="arithmatex">\\({tex}\\)</span>', page)


BREAKAGES = {
    "link to a missing page": (
        "study.md",
        "\nSee [nowhere](no-such-page.md).\n",
        "no-such-page.md",
    ),
    "link to a missing anchor": (
        "cli.md",
        "\nSee [the ripple](physics.md#no-such-section).\n",
        "no-such-section",
    ),
    "missing API object": ("api.md", "\n::: escape_jax.no_such_function\n", "no_such_function"),
    "unreadable formula": ("physics.md", "\nSee \\(\\nosuchmacro x\\).\n", "nosuchmacro"),
}


@pytest.mark.parametrize("case", sorted(BREAKAGES))
def test_a_broken_doc_fails_the_build(tmp_path, case):
    # A copy of what the build reads: the configuration, the pages (notebooks included,
    # through the link), and the package source that mkdocstrings reads.
    shutil.copy(ROOT / "mkdocs.yml", tmp_path / "mkdocs.yml")
    shutil.copytree(ROOT / "docs", tmp_path / "docs", symlinks=False)
    shutil.copytree(ROOT / "escape_jax", tmp_path / "escape_jax")
    page, text, named = BREAKAGES[case]
    with open(tmp_path / "docs" / page, "a") as f:
        f.write(text)
    result = build(tmp_path / "mkdocs.yml", tmp_path / "site")
    assert result.returncode != 0, f"{case}: the strict build passed"
    assert named in result.stderr, result.stderr


# The study's figures (escape_jax.plots, drawn by `escape-jax study`).


@pytest.fixture(scope="module")
def plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    yield plt
    plt.close("all")


def test_an_error_of_exactly_zero_is_drawn_and_the_legend_clears_the_curves(plt):
    import escape_jax as ej
    from escape_jax import plots

    eps = np.geomspace(1e-5, 0.2, 24)
    numeric = ej.solve(eps, 1.0, 1.0)
    approx = {"Battin": ej.battin(eps, 1.0, 1.0), "corrected": ej.corrected(eps, 1.0, 1.0)}
    fig = plots.plot_relative_errors(eps, numeric, approx)
    ax = fig.axes[0]
    # The corrected path is the exact 1/(2 eps): its error is 0 wherever it is defined.
    path = np.asarray(ej.relative_error(numeric, approx["corrected"])["path"])
    assert np.all(path[np.isfinite(path)] == 0) and np.isfinite(path).sum() > 10
    lines = {ln.get_label(): ln for ln in ax.get_lines() if not ln.get_label().startswith("_")}
    zero = lines["path (corrected): exactly 0, on the floor"]
    others = np.concatenate(
        [np.asarray(ln.get_ydata(), float) for n, ln in lines.items() if n != zero.get_label()]
    )
    smallest = np.nanmin(others[others > 0])
    floor = 10 ** (np.floor(np.log10(smallest)) - 1)
    # Markers on the floor line, a decade below the smallest error drawn, inside the axes.
    np.testing.assert_array_equal(zero.get_ydata(), floor)
    assert len(zero.get_xdata()) >= 6 and ax.get_ylim()[0] < floor
    fig.canvas.draw()
    legend = ax.get_legend().get_window_extent()
    assert not legend.overlaps(ax.get_window_extent())  # below the axes, off the curves
    label = [t for t in ax.texts if "sqrt{20}" in t.get_text()][0]
    assert label.get_rotation() == 90


def test_a_band_open_below_ends_at_the_search_limit(plt):
    from escape_jax import plots

    r0, mu, eps_min = np.geomspace(7e6, 4e7, 9), 3.986004418e14, 1e-6
    fig = plots.plot_boundary(r0, {"path 5%": [(eps_min, 5.6e-4)]}, mu=mu, eps_min=eps_min)
    ax = fig.axes[0]
    (band,) = ax.collections
    vertices = band.get_paths()[0].vertices
    # The lower edge of the band is eps_min mu / r0^2 (slope -2), not a constant floor.
    bottom = np.array([min(y for x, y in vertices if np.isclose(x, xr)) for xr in r0 / 1e3])
    np.testing.assert_allclose(bottom, eps_min * mu / r0**2, rtol=1e-12)
    (limit,) = [ln for ln in ax.get_lines() if "lower end of the search" in ln.get_label()]
    np.testing.assert_allclose(limit.get_ydata(), eps_min * mu / r0**2, rtol=1e-12)


def test_the_gto_zoom_resolves_the_wiggles():
    # One wiggle of the GTO's delta-v per revolution fewer (the phase of escape moves
    # once round the orbit): over the zoom's range, how many, and how many points each.
    import escape_jax as ej
    from escape_jax._core.defaults import DEFAULT_STUDY_REAL_POINTS
    from escape_jax._workflows import study

    ends = ej.solve(
        np.array(study.GTO_ZOOM_A),
        study.GTO_PERIGEE,
        ej.MU_EARTH,
        eccentricity=study.GTO_ECCENTRICITY,
        true_anomaly=0.0,
    )
    wiggles = float(ends.revolutions[0] - ends.revolutions[1])
    assert 5 < wiggles < 12
    assert 8 * DEFAULT_STUDY_REAL_POINTS / wiggles >= 20


def test_the_spiral_zoom_shows_each_turn(plt):
    import escape_jax as ej
    from escape_jax import plots

    traj = ej.trajectory(0.05, 7e6)
    fig = plots.plot_trajectory(traj)
    spiral, zoom, radius = fig.axes[:3]
    turns = (traj["theta"][-1] - traj["theta"][0]) / (2 * np.pi)
    # The zoom covers the +x axis from the start out to 3/4 of the turns, as its title
    # says: each of them crosses it once inside (y changes sign upwards).
    x0, x1 = zoom.get_xlim()
    x, y = traj["x"] / 1e3, traj["y"] / 1e3
    up = (y[:-1] < 0) & (y[1:] >= 0) & (x[1:] > x0) & (x[1:] < x1)
    assert up.sum() == round(0.75 * turns) == 5  # 6.59 turns
    assert "each line one turn, 5 of them" in zoom.get_title()
    assert zoom.get_ylim()[0] < 0 < zoom.get_ylim()[1]
    assert radius.get_yscale() == "log" and radius.get_lines()[0].get_ydata()[-1] == (
        traj["r"][-1] / 1e3
    )
