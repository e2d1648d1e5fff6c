"""The HTML pages of the reports, read with Python's html.parser (no browser).

A page made by :func:`bayeslag.report.html.markdown_to_html` must keep its whole stylesheet,
turn inline Markdown and code fences into markup (no literal ``**``), and render every table
with as many cells per row as its header. Every committed results folder with a
``report.md`` must have a ``report.html`` that is the rendering of that Markdown, whose
images exist in the folder and whose Markdown tables have the same number of unescaped
``|`` on every line (GitHub drops or shifts cells otherwise).
"""

from __future__ import annotations

import re

import pytest
from report_pages import COMMITTED, Page, table_blocks, unescaped_pipes

from bayeslag.report.html import STYLESHEET, markdown_to_html, write_report
from bayeslag.report.markdown import table

SAMPLE = "\n".join([
    "# Title", "",
    "Some *emphasis*, **no** and `code` inline.", "",
    *table(["statement", "criterion", "agrees"],
           [["JP lag", "|median λ_min − λ_inj| < 5 % of λ_inj", "yes"],
            ["other", "< 5σ", "**no**"]]), "",
    "```", "{\"study_s\": 4.5}", "```", "",
    "![Fig. 1](fig.png)", ""])


def test_page_keeps_the_stylesheet_and_renders_markdown(tmp_path):
    page = markdown_to_html(SAMPLE, "a <title>")
    # every rule of the stylesheet is on the page (the old writer dropped all after `body`)
    for rule in ("table {", "th, td {", "img {", "code {", "pre {"):
        assert rule in STYLESHEET and rule in page, rule
    css = re.search(r"<style>(.*?)</style>", page, flags=re.S).group(1)
    assert re.search(r"th, td \{[^}]*border: 1px solid", css)
    assert re.search(r"img \{[^}]*max-width: 100%", css)
    assert "<title>a &lt;title&gt;</title>" in page
    p = Page(page)
    assert len(p.tables) == 1
    assert [len(r) for r in p.tables[0]] == [3, 3, 3]
    assert p.tables[0][1][1] == "|median λ_min − λ_inj| < 5 % of λ_inj"
    assert p.tables[0][2][2] == "no" and p.strong >= 2  # **no** in a cell and in the text
    assert "**" not in "".join(p.text) and "*emphasis*" not in "".join(p.text)
    assert "<em>emphasis</em>" in page and "<code>code</code>" in page
    assert "<pre><code>" in page and "```" not in page
    assert p.images == ["fig.png"]
    md, html_path = write_report(tmp_path, SAMPLE, "t")
    assert md.read_text(encoding="utf-8") == SAMPLE  # already ends with a newline
    assert html_path.read_text(encoding="utf-8") == markdown_to_html(SAMPLE, "t")


def test_raw_html_is_text_and_bad_input_is_named():
    page = markdown_to_html("a <script>alert(1)</script> b\n", "t")
    assert "<script>alert" not in page and "&lt;script&gt;" in page
    with pytest.raises(TypeError, match="markdown must be str"):
        markdown_to_html(b"# x", "t")


def test_the_checks_can_fail():
    """The page reader sees what the checks look for: a broken table, literal stars."""
    broken = "| a | b |\n|---|---|\n| x \\| y | **z |\n"
    p = Page(markdown_to_html(broken, "t"))
    assert "**" in "".join(p.text)
    unescaped = "| a | b |\n|---|---|\n| x | y | z |\n"
    assert {unescaped_pipes(line) for line in table_blocks(unescaped)[0]} == {3, 4}


@pytest.mark.parametrize("folder", COMMITTED, ids=[f.name for f in COMMITTED])
def test_committed_report_pages(folder):
    md = (folder / "report.md").read_text(encoding="utf-8")
    page_path = folder / "report.html"
    assert page_path.is_file(), f"{folder.name}: report.md without report.html"
    page = page_path.read_text(encoding="utf-8")
    assert page == markdown_to_html(md, "bayeslag reproduce"), (
        f"{page_path} is not the rendering of its report.md: write it again "
        "(python -m bayeslag.report.paper results/...)")
    for block in table_blocks(md):
        counts = {unescaped_pipes(line) for line in block}
        assert len(counts) == 1, f"{folder.name}: a table with rows of {counts} pipes: {block}"
    p = Page(page)
    assert p.tables, folder.name
    for t in p.tables:
        assert len({len(r) for r in t}) == 1, (folder.name, t[0])
    assert "**" not in "".join(p.text), folder.name
    linked = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", md)
    assert p.images == linked and p.images, folder.name
    for src in p.images:
        assert not re.match(r"^[a-z]+:|^/", src), f"{folder.name}: {src} is not relative"
        assert (folder / src).is_file(), f"{folder.name}: image {src} missing"
