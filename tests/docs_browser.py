"""The built documentation site, looked at in a real browser with no network.

`make docs-check` builds the site and runs this: `python tests/docs_browser.py SITE OUT`.
It serves `SITE` on a free port of 127.0.0.1, starts Debian's Chromium headless (a fresh
profile, every host but 127.0.0.1 unresolvable, no background connections) and drives it
over the DevTools protocol on a pipe (standard library only). On every page it asserts:

- every formula is laid out as MathML (each `arithmatex` element holds a `<math>`, a
  fraction's numerator is drawn above its denominator), and no TeX (`\\(`, `\\[`, `$$`,
  `\\frac`) or raw Markdown (`**`, `` ` ``, `](`, `#` headings, `|---|`, `!!!`) is left in
  the text a reader sees;
- every image has loaded, and the page asked for nothing outside 127.0.0.1;
- no script error;

on the notebook pages that no code cell is wider than its box (code wraps), and on the
home page that the search finds a word. It writes a screenshot of each page's first
screen to `OUT` (`OUT/physics.png` among them, and `OUT/physics_battin.png` of Battin's
closed forms) and exits non-zero, listing every failure,
if any assertion fails. About 10 s.
"""

import fcntl
import functools
import http.server
import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from base64 import b64decode
from pathlib import Path


PAGES = (
    "",
    "physics/",
    "method/",
    "steering/",
    "study/",
    "cli/",
    "formats/",
    "performance/",
    "api/",
    *(f"notebooks/{p.stem}/" for p in sorted(Path("notebooks").glob("*.ipynb"))),
)
# At least this many formulas on these pages (114 and 138 when this was written).
MINIMUM_FORMULAS = {"physics/": 100, "method/": 100}
CHROMIUM_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--disable-quic",
    # The network is off: no host resolves but the local server's.
    "--host-resolver-rules=MAP * ~NOTFOUND, EXCLUDE 127.0.0.1",
    "--window-size=1280,900",
    "--remote-debugging-pipe",
)

# What a page shows its reader, checked in the page: the text outside code and formulas'
# annotations, the formulas, the images and the code cells.
INSPECT = r"""
(() => {
  const shown = [];
  const walker = document.createTreeWalker(document.querySelector("article") || document.body,
                                           NodeFilter.SHOW_TEXT);
  for (let n = walker.nextNode(); n; n = walker.nextNode()) {
    if (n.parentElement.closest("pre, code, script, style, annotation, .md-clipboard")
        || !n.parentElement.checkVisibility())
      continue;
    shown.push(n.textContent);
  }
  const text = shown.join(" ");
  const raw = [];
  const patterns = {
    "TeX \\(": /\\\(/, "TeX \\[": /\\\[/, "TeX $$": /\$\$/, "TeX \\frac": /\\frac/,
    "Markdown **": /\*\*\S/, "Markdown `": /`/, "Markdown ](": /\]\(/,
    "Markdown heading": /(^|\n)#{1,6} /, "Markdown table": /\|\s*---/,
    "Markdown admonition": /!!! /, "Markdown ::: ": /^:::|\n:::/,
  };
  for (const [name, re] of Object.entries(patterns)) {
    const m = text.match(re);
    if (m) raw.push(name + ": ..." + text.slice(Math.max(0, m.index - 40), m.index + 40) + "...");
  }
  const spans = [...document.querySelectorAll(".arithmatex")];
  const fractions = [...document.querySelectorAll("mfrac")].map(f => {
    const [num, den] = f.children;
    return num && den ? num.getBoundingClientRect().bottom <= den.getBoundingClientRect().top + 1
                      : false;
  });
  const images = [...document.querySelectorAll("img")];
  const cells = [...document.querySelectorAll(".jp-InputArea pre, .jp-OutputArea pre")];
  return JSON.stringify({
    title: document.title,
    raw,
    formulas: spans.length,
    without_math: spans.filter(s => !s.querySelector("math")).length,
    math_elements: document.querySelectorAll("math").length,
    empty_math: [...document.querySelectorAll("math")].filter(
        m => m.getBoundingClientRect().width === 0).length,
    fractions: fractions.length,
    fractions_not_stacked: fractions.filter(x => !x).length,
    images: images.length,
    broken_images: images.filter(i => !i.complete || i.naturalWidth === 0)
                         .map(i => i.getAttribute("src").slice(0, 80)),
    code_cells: cells.length,
    clipped_cells: cells.filter(c => c.scrollWidth > c.clientWidth + 1).length,
  });
})()
"""
SEARCH = r"""
(async () => {
  const input = document.querySelector("input.md-search__input");
  input.focus();
  input.value = "Battin";
  input.dispatchEvent(new Event("focus"));
  input.dispatchEvent(new KeyboardEvent("keyup", {key: "n"}));
  input.dispatchEvent(new Event("input", {bubbles: true}));
  for (let i = 0; i < 100; i++) {
    const items = document.querySelectorAll(".md-search-result__item");
    if (items.length) return items.length;
    await new Promise(r => setTimeout(r, 100));
  }
  return 0;
})()
"""


def _onto_3_and_4(read: int, write: int) -> None:
    # Either pipe end may itself be fd 3 or 4: move both out of the way first.
    read, write = fcntl.fcntl(read, fcntl.F_DUPFD, 10), fcntl.fcntl(write, fcntl.F_DUPFD, 10)
    os.dup2(read, 3)
    os.dup2(write, 4)


class Browser:
    """Chromium driven over the DevTools protocol on a pipe (messages ended by NUL)."""

    def __init__(self, executable: str, profile: str):
        to_chrome_r, self._to_chrome = os.pipe()
        self._from_chrome, from_chrome_w = os.pipe()
        # Chromium reads commands from its fd 3 and writes answers to its fd 4.
        self.process = subprocess.Popen(
            [executable, *CHROMIUM_FLAGS, f"--user-data-dir={profile}", "about:blank"],
            pass_fds=(3, 4),
            preexec_fn=functools.partial(_onto_3_and_4, to_chrome_r, from_chrome_w),
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        os.close(to_chrome_r)
        os.close(from_chrome_w)
        self._buffer = b""
        self._id = 0
        self.events: list[dict] = []
        target = self.call("Target.createTarget", url="about:blank")["targetId"]
        self.session = self.call("Target.attachToTarget", targetId=target, flatten=True)[
            "sessionId"
        ]
        for domain in ("Page", "Runtime", "Network"):
            self.call(f"{domain}.enable", session=True)

    def _read(self) -> dict:
        while b"\0" not in self._buffer:
            chunk = os.read(self._from_chrome, 1 << 16)
            if not chunk:
                raise RuntimeError("Chromium closed its DevTools pipe")
            self._buffer += chunk
        message, self._buffer = self._buffer.split(b"\0", 1)
        return json.loads(message)

    def call(self, method: str, session: bool = False, **params) -> dict:
        self._id += 1
        message = {"id": self._id, "method": method, "params": params}
        if session:
            message["sessionId"] = self.session
        os.write(self._to_chrome, json.dumps(message).encode() + b"\0")
        while True:
            answer = self._read()
            if answer.get("id") == self._id:
                if "error" in answer:
                    raise RuntimeError(f"{method}: {answer['error']}")
                return answer["result"]
            self.events.append(answer)

    def wait_for(self, method: str, timeout: float = 20.0) -> dict:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for i, event in enumerate(self.events):
                if event.get("method") == method:
                    return self.events.pop(i)
            self.events.append(self._read())
        raise TimeoutError(method)

    def evaluate(self, expression: str):
        result = self.call(
            "Runtime.evaluate",
            session=True,
            expression=expression,
            awaitPromise=True,
            returnByValue=True,
        )
        if "exceptionDetails" in result:
            raise RuntimeError(result["exceptionDetails"])
        return result["result"]["value"]

    def open(self, url: str) -> None:
        self.events.clear()
        self.call("Page.navigate", session=True, url=url)
        self.wait_for("Page.loadEventFired")
        self.evaluate("document.fonts.ready.then(() => true)")

    def screenshot(self, path: Path) -> None:
        data = self.call("Page.captureScreenshot", session=True, format="png")["data"]
        path.write_bytes(b64decode(data))

    def close(self) -> None:
        self.process.kill()
        self.process.wait()


def serve(site: Path) -> tuple[http.server.ThreadingHTTPServer, str]:
    class Quiet(http.server.SimpleHTTPRequestHandler):
        def log_message(self, *args):
            pass

    handler = functools.partial(Quiet, directory=str(site))
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    return server, f"http://127.0.0.1:{server.server_address[1]}/"


def check_page(browser: Browser, base: str, page: str, out: Path) -> list[str]:
    browser.open(base + page)
    facts = json.loads(browser.evaluate(INSPECT))
    name = page.strip("/").replace("/", "_") or "index"
    browser.screenshot(out / f"{name}.png")
    failures = [f"raw markup: {r}" for r in facts["raw"]]
    # A page whose formulas went missing altogether must not pass as one without any.
    if facts["formulas"] < MINIMUM_FORMULAS.get(page, 0) or not facts["title"]:
        failures.append(f"{facts['formulas']} formulas, {MINIMUM_FORMULAS.get(page)} expected")
    if facts["without_math"] or facts["math_elements"] < facts["formulas"]:
        failures.append(f"{facts['without_math']} of {facts['formulas']} formulas not MathML")
    if facts["empty_math"]:
        failures.append(f"{facts['empty_math']} formulas laid out with no width")
    if facts["fractions_not_stacked"]:
        failures.append(f"{facts['fractions_not_stacked']} fractions not stacked (no MathML)")
    if facts["broken_images"]:
        failures.append(f"broken images: {facts['broken_images']}")
    if facts["clipped_cells"]:
        failures.append(f"{facts['clipped_cells']} of {facts['code_cells']} code cells clipped")
    for event in browser.events:
        method, params = event.get("method"), event.get("params", {})
        if method == "Network.requestWillBeSent":
            url = params["request"]["url"]
            if not url.startswith((base, "data:", "blob:", "about:")):
                failures.append(f"asked the network for {url}")
        elif method == "Runtime.exceptionThrown":
            failures.append(f"script error: {params['exceptionDetails'].get('text')}")
    print(
        f"{page or '/':40s} {facts['formulas']:4d} formulas ({facts['fractions']} fractions), "
        f"{facts['images']:2d} images, {facts['code_cells']:2d} code cells: "
        + ("ok" if not failures else f"{len(failures)} FAILED")
    )
    return [f"{page or '/'}: {f}" for f in failures]


def main(site: str, out: str, executable: str = "/usr/bin/chromium") -> int:
    site, out = Path(site), Path(out)
    out.mkdir(parents=True, exist_ok=True)
    server, base = serve(site)
    failures = []
    with tempfile.TemporaryDirectory() as profile:
        browser = Browser(executable, profile)
        try:
            for page in PAGES:
                failures += check_page(browser, base, page, out)
            # The closed forms, the page's densest formulas, for a person to look at.
            browser.open(base + "physics/")
            browser.evaluate('document.getElementById("battins-closed-forms").scrollIntoView()')
            browser.screenshot(out / "physics_battin.png")
            browser.open(base)
            found = browser.evaluate(SEARCH)
            print(f"search for 'Battin': {found} results")
            if not found:
                failures.append("/: the search found nothing for 'Battin'")
            browser.screenshot(out / "search.png")
        finally:
            browser.close()
            server.shutdown()
    for failure in failures:
        print("FAILED", failure)
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main(*sys.argv[1:]))
