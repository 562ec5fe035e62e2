"""The documentation site as a reader sees it: built from this tree, its landing page, the
method, a scenario page, the errata, the equation index and a notebook opened from file:// in
headless Chromium. Their equations are typeset by the MathJax copy the build put into the site
(nothing fetched from elsewhere), the errata are a rendered page (no Markdown markers left),
commands keep their double dashes, and the wide tables fit the window. Skipped, with the
reason, where no Chromium is installed."""

import re
import subprocess
import sys
import time
import urllib.parse
from pathlib import Path

import pytest

from cvdrake.diagrams.browser import BrowserError, Chromium, find_chromium

ROOT = Path(__file__).resolve().parents[1]
SITE = ROOT / "docs" / "site"
PAGES = ("index.html", "method.html", "generated/scenarios/demo.html", "errata.html",
         "generated/equations.html", "generated/notebooks/02_compare_attitude_laws.html")
WITH_EQUATIONS = ("index.html", "method.html", "errata.html", "generated/equations.html",
                  "generated/notebooks/02_compare_attitude_laws.html")

pytestmark = pytest.mark.skipif(
    find_chromium() is None,
    reason="no Chromium on this machine (Debian: apt-get install chromium; or set "
           "CVDRAKE_CHROMIUM): the site's browser check needs one")

# what the page shows, once MathJax (where the page loads it) has typeset it
_READ = """(async () => {
  if (window.MathJax && MathJax.startup) { await MathJax.startup.promise; }
  const literal = [...document.querySelectorAll('pre, code')].map(e => e.textContent);
  const prose = [...document.querySelectorAll('div.body p, div.body li, div.body h1, '
                 + 'div.body h2, div.body h3')]
    .map(e => { const c = e.cloneNode(true);
                c.querySelectorAll('code, pre, mjx-container').forEach(x => x.remove());
                return c.textContent; });
  return {typeset: document.querySelectorAll('mjx-container').length,
          math_errors: document.querySelectorAll('mjx-merror').length,
          math_sources: document.querySelectorAll('div.math, span.math').length,
          mathjax: window.MathJax && MathJax.version || null,
          literal: literal, prose: prose,
          headings: [...document.querySelectorAll('div.body h2, div.body h3')].length,
          width: [document.documentElement.scrollWidth, document.documentElement.clientWidth]};
})()"""


def _read_pages(html: Path) -> tuple[dict, list]:
    """(page -> what `_READ` saw, every URL the pages asked for)."""
    seen = {}
    with Chromium(width=1280, height=900) as chromium:
        session = chromium.new_tab(1280, 900)
        for page in PAGES:
            chromium.send("Page.navigate", {"url": (html / page).as_uri()}, session)
            deadline = time.monotonic() + 60.0
            while chromium.evaluate("document.readyState", session) != "complete":
                if time.monotonic() > deadline:
                    raise BrowserError(f"{page} did not load in 60 s")
                time.sleep(0.05)
            seen[page] = chromium.evaluate(_READ, session)
        requests = [e["params"]["request"]["url"] for e in chromium.events
                    if e.get("method") == "Network.requestWillBeSent"]
    return seen, requests


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("site")
    out = tmp / "html"
    done = subprocess.run([sys.executable, "-m", "sphinx", "-W", "-E", "-q", "-b", "html",
                           str(SITE), str(out), "-d", str(tmp / "trees")],
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-3000:]
    return out, *_read_pages(out)


@pytest.mark.slow
def test_the_equations_are_typeset_by_the_sites_own_mathjax(site):
    html, seen, requests = site
    for page in WITH_EQUATIONS:
        shown = seen[page]
        assert shown["mathjax"] and shown["mathjax"].startswith("3"), page
        assert shown["math_sources"] >= 1, page
        # every formula typeset (a display equation is one container, an inline one too)
        assert shown["typeset"] == shown["math_sources"], (page, shown["typeset"])
        assert shown["math_errors"] == 0, page
    # nothing but the site's own files: MathJax from _static/mathjax, no network
    schemes = {urllib.parse.urlsplit(u).scheme for u in requests}
    assert schemes <= {"file", "data"}, sorted(set(requests))[:5]
    assert any(u.endswith("_static/mathjax/tex-chtml.js") for u in requests)
    assert all(Path(urllib.parse.urlsplit(u).path).is_relative_to(html)
               for u in requests if u.startswith("file:"))


@pytest.mark.slow
def test_the_errata_are_a_rendered_page_with_every_item(site):
    _, seen, _ = site
    errata = (ROOT / "docs" / "ERRATA.md").read_text()
    headings = len(re.findall(r"^#{2,3} ", errata, re.M))
    shown = seen["errata.html"]
    assert shown["headings"] == headings  # each section and item a heading of the page
    # its formulas are maths, typeset: as many as the Markdown has $...$ and $$...$$
    formulas = len(re.findall(r"\$\$.+?\$\$|\$[^$\n]+?\$", errata, re.S))
    assert formulas >= 200 and shown["math_sources"] == formulas
    assert not any("$" in text for text in shown["prose"])
    for page, shown in seen.items():
        for text in shown["prose"]:  # no Markdown left in the prose
            assert not re.search(r"(^|\s)#{1,6} \S|\*\*\S|\S\*\*(\s|$)|`", text), (page, text)


@pytest.mark.slow
def test_commands_keep_their_double_dashes_and_the_pages_fit_the_window(site):
    _, seen, _ = site
    dashes = 0
    for page, shown in seen.items():
        for text in shown["literal"]:
            assert "\u2013" not in text and "\u2014" not in text, (page, text)
            dashes += text.count("--set")
        width, window = shown["width"]
        assert width <= window, (page, width, window)  # no horizontal scrollbar
    assert dashes >= 2  # the landing page's commands, at least
