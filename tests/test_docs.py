"""The documentation site builds with `mkdocs build --strict`, as `make docs` does.

Strict mode turns every warning into an error: a link to a missing page or anchor, a
page left out of the navigation, an API object mkdocstrings cannot find. The tests build
the real site into a temporary folder and check its pages, that every public name of
`escape_jax/__init__.py` has its entry in the API reference, and that the notebooks are
rendered with their outputs, that the site asks nothing of the network (its formulas are
MathML made at build time, its search index is built in); then they break copies of the
docs and check that the same strict build fails, naming what broke.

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

import pytest
from mkdocs.exceptions import PluginError


ROOT = Path(__file__).resolve().parent.parent
PAGES = ("index", "physics", "method", "study", "cli", "formats", "performance", "api")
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
    assert len(NOTEBOOKS) == 6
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
