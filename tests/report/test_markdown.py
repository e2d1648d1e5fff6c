"""The Markdown building blocks of the reports (bayeslag.report.markdown).

Tables are checked by parsing them back with markdown-it-py's GFM table rule (the parser of the
HTML pages, and the same table grammar as GitHub's): a ``|`` or a line break inside a cell must
neither drop nor shift a cell. The number and duration formats are checked against values
worked out by hand from their definitions (three significant figures; minutes and seconds).
"""

from __future__ import annotations

import math

import pytest
from markdown_it import MarkdownIt

from bayeslag.report.markdown import band, code, duration, escape_cell, prior_text, sig, table


def _cells(lines: list[str]) -> list[list[str]]:
    """The table's rows (header first) as markdown-it reads them: the text of each cell."""
    tokens = MarkdownIt("commonmark").enable("table").parse("\n".join(lines) + "\n")
    rows, row, inside = [], None, False
    for tok in tokens:
        if tok.type == "tr_open":
            row = []
        elif tok.type in ("th_open", "td_open"):
            inside = True
        elif tok.type == "inline" and inside:
            row.append(tok.content)
        elif tok.type in ("th_close", "td_close"):
            inside = False
        elif tok.type == "tr_close":
            rows.append(row)
    return rows


def _unescape(text: str) -> str:
    return text.replace("\\|", "|")


def test_a_pipe_in_a_cell_keeps_every_cell():
    header = ["statement", "criterion", "agrees"]
    rows = [["the lag with JP", "|median λ_min − λ_inj| < 5 % of λ_inj", "yes"],
            ["a | b | c", "x", "**no**"]]
    parsed = _cells(table(header, rows))
    assert [len(r) for r in parsed] == [3, 3, 3]
    assert [_unescape(c) for c in parsed[1]] == rows[0]
    assert [_unescape(c) for c in parsed[2]] == rows[1]
    # the unescaped table loses the verdict: what the helper prevents
    naive = ["| " + " | ".join(header) + " |", "|---|---|---|",
             "| " + " | ".join(rows[0]) + " |"]
    assert _cells(naive)[1][-1] != "yes"


def test_line_breaks_and_none_in_cells():
    lines = table(["a", "b"], [["two\nlines", None], [1.23456, "x\r\ny"]])
    assert len(lines) == 4  # header, rule, two rows: no row split by a break
    parsed = _cells(lines)
    assert parsed[1] == ["two lines", "—"]
    assert parsed[2] == ["1.23", "x y"]


def test_escape_is_not_doubled():
    assert escape_cell("a \\| b") == "a \\| b"
    assert escape_cell("a | b") == "a \\| b"


def test_alignment_and_bad_tables():
    assert table(["x", "y"], [], align=["left", "right"])[1] == "|:---|---:|"
    with pytest.raises(ValueError, match=r"row 1 \('b'\) has 1 cells, the header 2"):
        table(["x", "y"], [["a", 1], ["b"]])
    with pytest.raises(ValueError, match="no column"):
        table([], [])
    with pytest.raises(ValueError, match="unknown alignment"):
        table(["x"], [], align=["middle"])


@pytest.mark.parametrize(("x", "text"), [
    (0.1304, "0.130"),       # trailing zero kept: three significant figures
    (14.74, "14.7"),
    (4.2399, "4.24"),
    (-171.3, "-171"),
    (1234.6, "1235"),         # whole number beyond 10^3
    (999.96, "1000"),         # rounds up past 10^3
    (7.584e-4, "7.58e-4"),
    (2.5e7, "2.50e7"),
    (0.0, "0"),
    (3, "3.00"),
    (math.nan, "—"),
    (None, "—"),
    (math.inf, "∞"),
    (True, "yes"),
])
def test_significant_figures(x, text):
    assert sig(x) == text


def test_sig_four_figures_and_band():
    assert sig(34.6219, 4) == "34.62"
    assert band(4.2399, 2.087, 10.2) == "4.24 [2.09, 10.2]"
    with pytest.raises(ValueError, match="digits"):
        sig(1.0, 0)


@pytest.mark.parametrize(("seconds", "text"), [
    (4.5, "4.5 s"), (0.42, "0.42 s"), (45.2, "45 s"), (106.0, "1 min 46 s"),
    (660.4, "11 min"), (59.7, "1 min"), (3725.0, "1 h 02 min"), (0, "0 s"),
])
def test_duration(seconds, text):
    assert duration(seconds) == text


def test_duration_rejects_bad_input():
    for bad in (-1.0, math.nan, math.inf):
        with pytest.raises(ValueError, match="seconds"):
            duration(bad)


def test_prior_text():
    assert prior_text({"dist": "uniform", "low": -124.0, "high": 124.0}, 1) == \
        "λ ~ Uniform(−124, 124) s TeV⁻¹"
    assert prior_text({"dist": "normal", "loc": 0, "scale": 50}, 2) == \
        "λ ~ Normal(μ = 0, σ = 50) s TeV⁻²"
    # the text of Prior.describe() with compare's label behind it
    assert prior_text("uniform(low=-4010, high=4010) (10x wider)", 1) == \
        "λ ~ Uniform(−4010, 4010) s TeV⁻¹ (10x wider)"
    # Λ-based: 1e-3 and 1e3 E_P in GeV (E_P = 1.22089e19 GeV, PHYSICS.md)
    assert prior_text({"dist": "loguniform_scale", "Lambda_min_GeV": 1.22089e16,
                       "Lambda_max_GeV": 1.22089e22}) == \
        "|Λ| ~ LogUniform(0.001, 1000) E_P, either sign of λ"
    assert prior_text("not a prior") == "not a prior"
    with pytest.raises(ValueError, match="no 'dist'"):
        prior_text({"low": 1})


def test_inline_code_survives_backticks():
    assert code("a b") == "`a b`"
    assert code("x `y` z") == "``x `y` z``"
    html = MarkdownIt("commonmark").render(code("x `y` z"))
    assert "<code>x `y` z</code>" in html
