"""The report pages as a browser renders them: headless Chromium (Debian's ``chromium``).

How: each page is copied with a ``<base>`` of its folder and a small script that runs on the
``load`` event, measures the laid-out page and writes the result into the DOM; Chromium is run
with ``--headless --dump-dom --virtual-time-budget`` (it returns the DOM once the page and its
images have loaded) and the result is read back from the dump (tests/report/report_pages.py).
That needs no WebDriver and no screenshot comparison.

Checked at a 1000 px wide window — narrower than the figures' natural width (~1500 px at
150 dpi), so a page without ``max-width: 100%`` on images fails: every ``<img>`` loaded
(``naturalWidth > 0``), lies within the viewport, the page has no horizontal overflow, every
table cell has a solid border of at least 1 px, the body font is a sans-serif family, and no
literal ``**`` is left. A page without the stylesheet and one with a missing image are
measured too, and must fail those checks (so the checks can fail).

Without Chromium the tests install it with apt-get when running as root, and skip with the
reason when that is not possible (``BAYESLAG_NO_APT=1`` forbids the installation).
"""

from __future__ import annotations

import pytest
from report_pages import COMMITTED, chromium, render

from bayeslag.report.html import STYLESHEET, markdown_to_html

WIDTH = 1000


@pytest.fixture(scope="module")
def browser(tmp_path_factory):
    try:
        return chromium(tmp_path_factory.mktemp("chromium"))
    except LookupError as exc:
        pytest.skip(str(exc))


def _problems(res: dict) -> list[str]:
    out = []
    if not res["images"]:
        out.append("no image on the page")
    for im in res["images"]:
        if not im["complete"] or im["naturalWidth"] <= 0:
            out.append(f"image {im['src']} did not load")
        if im["right"] > res["viewport"] + 0.5:
            out.append(f"image {im['src']} ends at {im['right']:.0f} px, beyond the "
                       f"{res['viewport']} px viewport")
    if res["scrollWidth"] > res["viewport"] + 1:
        out.append(f"page {res['scrollWidth']} px wide in a {res['viewport']} px viewport")
    if not res["tables"]:
        out.append("no table")
    if res["cellsWithoutBorder"]:
        out.append(f"{res['cellsWithoutBorder']} of {res['cells']} table cells without a "
                   "border")
    if "sans-serif" not in res["font"]:
        out.append(f"body font {res['font']!r}")
    if res["literalStars"]:
        out.append("literal ** in the text")
    return out


@pytest.mark.parametrize("folder", COMMITTED, ids=[f.name for f in COMMITTED])
def test_committed_pages_render(browser, folder, tmp_path):
    res = render(browser, folder / "report.html", tmp_path, width=WIDTH)
    assert res["viewport"] <= WIDTH
    assert not _problems(res), (folder.name, _problems(res))


def test_broken_pages_fail_the_checks(browser, tmp_path):
    """Without the stylesheet: cells without borders, figures beyond the page; with a
    missing image: an image that did not load."""
    folder = COMMITTED[0]
    md = (folder / "report.md").read_text(encoding="utf-8")
    bare = tmp_path / "bare" / "report.html"
    bare.parent.mkdir()
    bare.write_text(markdown_to_html(md, "t").replace(STYLESHEET, ""), encoding="utf-8")
    found = _problems(render(browser, bare, tmp_path, width=WIDTH, base=folder))
    assert any("without a border" in p for p in found), found
    assert any("beyond the" in p for p in found), found
    missing = tmp_path / "missing" / "report.html"
    missing.parent.mkdir()
    missing.write_text(markdown_to_html("| a |\n|---|\n| b |\n\n![x](no_such.png)\n", "t"),
                       encoding="utf-8")
    found = _problems(render(browser, missing, tmp_path, width=WIDTH))
    assert found == ["image no_such.png did not load"], found
