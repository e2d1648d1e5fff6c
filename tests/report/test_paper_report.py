"""The ``bayeslag reproduce`` report (bayeslag.report.paper) on the committed study tables.

The tables of results/paper (JP injected, JP reference, both statistics) and of
results/discrimination-dsr2 (DSR2 injected and reference, no no-lag study) are read with
:func:`load_tables` — nothing is recomputed. Expected numbers are taken from
``tables/study_summary.json`` itself and formatted here to three significant figures; the
verdict counts from the checks, the approximate cards from the source cards.
"""

from __future__ import annotations

import copy
import json
import math
import shutil

import pytest
from markdown_it import MarkdownIt
from report_pages import table_blocks, unescaped_pipes

from bayeslag.report.paper import (
    fig2_figure,
    fig4_figure,
    load_tables,
    paper_report_markdown,
    rerender_report,
    stored_timings,
)
from bayeslag.report.paper_checks import Check, paper_checks
from bayeslag.sources import load_source

from conftest import REPO_ROOT

PAPER = REPO_ROOT / "results" / "paper"
DSR2 = REPO_ROOT / "results" / "discrimination-dsr2"
FIGURES = {s: f"{s}.png" for s in ("fig1_kappa", "fig2_limits", "fig3_injected",
                                   "fig4_discrimination")}
RECORD = {"command": "bayeslag reproduce --out x", "git_revision": "abc", "versions": {}}


@pytest.fixture(scope="module")
def paper():
    tables = load_tables(PAPER)
    return tables, paper_checks(tables)


@pytest.fixture(scope="module")
def dsr2():
    tables = load_tables(DSR2)
    return tables, paper_checks(tables)


def _three(x: float) -> str:
    """Three significant figures, trailing zeros kept (the report's format), for 1e-3..1e3."""
    return f"{x:#.3g}".rstrip(".")


def _rows(md: str) -> list[list[str]]:
    """Every table row of the Markdown as markdown-it reads it (cells' source text)."""
    tokens = MarkdownIt("commonmark").enable("table").parse(md)
    rows, row, inside = [], [], False
    for tok in tokens:
        if tok.type == "tr_open":
            row = []
        elif tok.type in ("td_open", "th_open"):
            inside = True
        elif tok.type == "inline" and inside:
            row.append(tok.content)
        elif tok.type in ("td_close", "th_close"):
            inside = False
        elif tok.type == "tr_close":
            rows.append(row)
    return rows


def test_the_finding_comes_first(paper):
    tables, checks = paper
    md = paper_report_markdown(tables, checks, FIGURES, RECORD, {"study_s": 106.0})
    head = md[:md.index("## Fig. 1")]
    assert md.index("## Finding") < md.index("## This run") < md.index("## Fig. 1")
    # the combined limits in E_P, from the stored summary
    doc = json.loads((PAPER / "tables" / "study_summary.json").read_text())
    row = next(r for r in doc["rows"] if r["injection"] == "none" and r["data"] == "all"
               and r["statistics"] == "boosted" and r["model"] == "JP")
    key = "Lambda_subluminal_EP"
    want = (f"{_three(row[key + '_median'])} [{_three(row[key + '_q16'])}, "
            f"{_three(row[key + '_q84'])}]")
    assert want in head and "E_P" in head
    # verdicts: the paper's statements apart from the checks without counterpart
    own = [c for c in checks if c["paper_counterpart"]]
    extra = [c for c in checks if not c["paper_counterpart"]]
    assert extra and own
    ok = sum(1 for c in own if c["agrees"])
    assert f"**{ok} of {len(own)} statements of the paper agree with this run**" in head
    assert f"{len(extra)} further check" in head
    # the approximate-card caveat and what the brackets are, near the top
    approx = [s for s in tables.config["sources"] if load_source(s).approximate]
    assert approx and "approximate source cards" in head
    for s in approx:
        assert f"`{s}`" in head
    assert "16–84 %" in head and "median [16 %, 84 %]" in head
    # timings human-readable: 106 s is 1 min 46 s
    assert "| 1 min 46 s |" in md and '"study_s"' not in md


def test_tables_keep_their_cells(paper):
    tables, checks = paper
    md = paper_report_markdown(tables, checks, FIGURES, RECORD, {})
    for block in table_blocks(md):
        assert len({unescaped_pipes(line) for line in block}) == 1, block
    rows = _rows(md)
    jp = next(c for c in checks if c["statement"].startswith("the lag reconstructed with JP"))
    assert "|" in jp["criterion"]  # the cell that used to lose its verdict
    row = next(r for r in rows if r[0] == jp["statement"])
    assert len(row) == 5 and row[-1] == ("yes" if jp["agrees"] else "**no**")
    assert row[3].replace("\\|", "|") == jp["criterion"]


def test_a_report_with_another_reference_names_it(dsr2):
    tables, checks = dsr2
    assert tables.config["reference_model"] == "DSR2" and not tables.config["statistics"]
    figures = {k: v for k, v in FIGURES.items() if k != "fig2_limits"}
    md = paper_report_markdown(tables, checks, figures, RECORD, {})
    assert "JP lag" not in md and "ln B(JP" not in md and "against JP" not in md
    assert "ln B(DSR2 vs card)" in md and "Discrimination against DSR2" in md
    fig2 = md[md.index("## Fig. 2"):md.index("## Fig. 3")]
    assert "not run" in fig2 and "fig2_limits" not in md
    # no statement of the paper applies: none is counted as agreeing
    assert not any(c["paper_counterpart"] for c in checks)
    assert "statements of the paper agree" not in md
    assert "None of the paper's statements applies to this run" in md
    held = sum(1 for c in checks if c["agrees"])
    assert f"{len(checks)} further checks" in md and f"{held} of {len(checks)} hold" in md


def test_committed_reports_name_their_reference():
    md = (DSR2 / "report.md").read_text(encoding="utf-8")
    assert "JP lag" not in md and "ln B(JP" not in md and "fig2_limits.png" not in md
    md = (PAPER / "report.md").read_text(encoding="utf-8")
    assert md.index("## Finding") < md.index("## Fig. 1") and '"study_s"' not in md


def test_counting_with_and_without_counterpart(paper):
    tables, _ = paper
    checks = [Check(figure="Fig. 2", statement="s1", paper=1.0, ours=1.0, criterion="c",
                    agrees=True, paper_counterpart=True),
              Check(figure="Fig. 2", statement="s2", paper=1.0, ours=3.0, criterion="c",
                    agrees=False, paper_counterpart=True),
              Check(figure="Fig. 4", statement="x1", paper="—", ours="a", criterion="c",
                    agrees=True, paper_counterpart=False),
              Check(figure="Fig. 4", statement="x2", paper="—", ours="b", criterion="c",
                    agrees=False, paper_counterpart=False)]
    md = paper_report_markdown(tables, checks, FIGURES, RECORD, {})
    assert "**1 of 2 statements of the paper agree with this run**; 1 do not: s2" in md
    assert "2 further checks" in md and "1 of 2 holds" in md


def test_fig2_shows_the_combination_apart(paper):
    import matplotlib.pyplot as plt

    tables, _ = paper
    fig = fig2_figure(tables)
    try:
        zs = [load_source(s).redshift for s in tables.config["sources"]]
        per_source = [a for a in fig.axes if a.get_visible() and a.get_xscale() == "log"]
        combined = [a for a in fig.axes if a.get_visible() and a.get_xscale() == "linear"]
        assert len(per_source) == len(combined) == 4  # 2 statistics × (freq., Bayes)
        for a in combined:
            assert [t.get_text() for t in a.get_xticklabels()] == ["all sources\ncombined"]
            assert all(line.get_xdata().size == 0 or max(abs(line.get_xdata())) < 0.5
                       for line in a.lines if line.get_linestyle() == "None")
        for a in per_source:  # every point at (near) a source's redshift: no fake z
            xs = [x for line in a.lines for x in line.get_xdata()
                  if line.get_linestyle() == "None"]
            assert xs and all(min(abs(math.log(x / z)) for z in zs) < 0.2 for x in xs)
    finally:
        plt.close(fig)
    bare = copy.deepcopy(tables)
    bare.config["statistics"] = []
    with pytest.raises(ValueError, match="--statistics"):
        fig2_figure(bare)


def test_fig4_explains_its_reference_lines(paper):
    import matplotlib.pyplot as plt

    fig = fig4_figure(paper[0])
    try:
        labels = [t.get_text() for a in fig.axes for t in a.get_legend().get_texts()]
    finally:
        plt.close(fig)
    for want in ("3σ", "5σ", "ln B = 3: strong", "ln B = 5: very strong", "all sources"):
        assert want in labels, labels


def test_counterpart_flags(paper, dsr2):
    by = {c["statement"]: c["paper_counterpart"] for c in paper[1]}
    assert sum(1 for v in by.values() if not v) == 1
    assert not next(v for s, v in by.items() if s.startswith("ln B(JP vs X) > 0"))
    assert all(v for s, v in by.items() if "no paper counterpart" not in s)


def test_rerender_from_the_stored_tables(tmp_path):
    work = tmp_path / "dsr2"
    work.mkdir()
    shutil.copytree(DSR2 / "tables", work / "tables")
    for name in ("provenance.json", "fig1_kappa.png"):
        shutil.copy(DSR2 / name, work / name)
    (work / "tables" / "timings.json").unlink(missing_ok=True)
    (work / "report.md").write_text("# old\n\n## Timings\n\n```\n{\"study_s\": 4.5, "
                                    "\"figures_and_tables_s\": 2.0}\n```\n", encoding="utf-8")
    written = {p.name for p in rerender_report(work)}
    assert {"report.md", "report.html", "checks.json", "timings.json", "fig3_injected.png",
            "fig4_discrimination.png"} <= written and "fig2_limits.png" not in written
    stored = json.loads((DSR2 / "tables" / "checks.json").read_text())
    again = json.loads((work / "tables" / "checks.json").read_text())
    assert [c["agrees"] for c in again] == [c["agrees"] for c in stored]
    md = (work / "report.md").read_text(encoding="utf-8")
    assert "| 4.5 s |" in md and "| 2.0 s |" in md
    # the legacy timings block was kept in tables/timings.json: a second pass keeps them
    assert stored_timings(work) == {"study_s": 4.5, "figures_and_tables_s": 2.0}
    rerender_report(work, draw=False)
    assert "| 4.5 s |" in (work / "report.md").read_text(encoding="utf-8")


def test_load_tables_names_what_is_wrong(tmp_path):
    with pytest.raises(FileNotFoundError, match=r"study_summary\.json"):
        load_tables(tmp_path)
    (tmp_path / "study_summary.json").write_text("{\"config\": {}}")
    with pytest.raises(ValueError, match="missing rows"):
        load_tables(tmp_path)
    assert stored_timings(tmp_path / "nowhere") == {}
