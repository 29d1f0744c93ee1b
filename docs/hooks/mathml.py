"""An mkdocs hook: every formula rendered to MathML when the site is built.

`pymdownx.arithmatex` (generic mode) leaves each formula of a page as TeX in
`<span class="arithmatex">\\(...\\)</span>` (inline) or `<div class="arithmatex">\\[...\\]</div>`
(display). This hook replaces the TeX with the MathML that `latex2mathml` makes of it, so
the built site shows its formulas with no script and no network: every current browser
lays MathML out natively (Chromium since version 109, Firefox and Safari for longer),
whether the site is served or opened straight from `site/`.

Why MathML made at build time rather than MathJax or KaTeX run in the browser: the site
then carries no typesetting script (MathJax's smallest self-contained bundle is about
2 MB, and KaTeX needs its style sheet and fonts beside it), nothing is fetched or run
before a formula appears, and so nothing is left for a page to get wrong offline; the
formulas are text, found by the browser's find and copied with the TeX (kept in each
formula's annotation).

`latex2mathml` is lenient: it writes an unknown command as a variable named like it and
a fraction with one part as it stands. The build stops instead, naming the page and the
formula, for what it cannot read, an unknown command, or an element with the wrong
number of parts (`make docs` builds in strict mode; `make docs-check` looks at the pages
in a browser).
"""

import html
import re
import xml.etree.ElementTree as ET

from latex2mathml.converter import convert
from mkdocs.exceptions import PluginError


FORMULA = re.compile(
    r'<(?P<tag>span|div) class="arithmatex">\s*'
    r"(?:\\\((?P<inline>.*?)\\\)|\\\[(?P<display>.*?)\\\])"
    r"\s*</(?P=tag)>",
    re.DOTALL,
)
NS = "{http://www.w3.org/1998/Math/MathML}"
# The MathML elements with a fixed number of children (MathML Core).
ARITY = {
    "mfrac": 2,
    "mroot": 2,
    "msub": 2,
    "msup": 2,
    "msubsup": 3,
    "munder": 2,
    "mover": 2,
    "munderover": 3,
}


def check(mathml: str) -> None:
    """Raise `ValueError` for what shows that `latex2mathml` did not read its input."""
    for element in ET.fromstring(mathml).iter():
        name = element.tag.removeprefix(NS)
        if name in ARITY and len(element) != ARITY[name]:
            raise ValueError(f"<{name}> with {len(element)} parts, not {ARITY[name]}")
        if name in ("mi", "mo") and (element.text or "").startswith("\\"):
            raise ValueError(f"unknown command {element.text}")


def to_mathml(match: re.Match, where: str) -> str:
    display = match["display"] is not None
    tex = html.unescape(match["display"] if display else match["inline"]).strip()
    try:
        mathml = convert(tex, display="block" if display else "inline")
        check(mathml)
    except Exception as error:  # latex2mathml raises its own types, some with no message
        reason = f"{type(error).__name__} {error}".strip()
        raise PluginError(f"{where}: cannot render the formula {tex!r} to MathML: {reason}")
    # TeX sets a slash as an ordinary symbol; MathML's operator table would space it.
    mathml = mathml.replace("<mo>&#x0002F;</mo>", '<mo lspace="0" rspace="0">/</mo>')
    annotation = f'<annotation encoding="application/x-tex">{html.escape(tex)}</annotation>'
    mathml = re.sub(
        r"(<math[^>]*>)(.*)(</math>)",
        lambda m: f"{m[1]}<semantics><mrow>{m[2]}</mrow>{annotation}</semantics>{m[3]}",
        mathml,
        count=1,
        flags=re.DOTALL,
    )
    tag = "div" if display else "span"
    return f'<{tag} class="arithmatex">{mathml}</{tag}>'


def on_page_content(html_text: str, page, **kwargs) -> str:
    return FORMULA.sub(lambda m: to_mathml(m, page.file.src_uri), html_text)
