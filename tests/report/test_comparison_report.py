"""The ``bayeslag compare`` report (bayeslag.report.comparison) on hand-made comparisons.

The evidences are set by hand so that the expected reading is known: on one source (GRB
090510, z = 0.903) ln B(JP vs DSR2) is put exactly at ln(|κ_DSR2|/|κ_JP|), the value a common λ
prior gives whatever the data (the likelihood depends on λκ only: PHYSICS.md, "The lag
parameter"; κ_* from :func:`bayeslag.physics.kappa_star`), and then 2 nat away from it. The
report must flag the first as the prior's Occam factor and not the second, keep one sign
convention (ln B(A vs B) = ln Z_A − ln Z_B) in the matrix, the readings and the
prior-sensitivity table, print the prior as a formula, and flag a posterior piled at a prior
edge. Nothing is sampled: the NUTS/quadrature side is tests/compare/test_compare.py.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from markdown_it import MarkdownIt
from report_pages import Page, table_blocks, unescaped_pipes

from bayeslag.cards import load
from bayeslag.compare import Comparison
from bayeslag.evidence import EvidenceResult, jeffreys_reading
from bayeslag.physics import Cosmology, kappa_star
from bayeslag.report import write_comparison_report
from bayeslag.report.comparison import occam_factors, prior_edge_flags, reading

from conftest import GRB, MKN

Z0 = -250.0
PRIOR = (-124.0, 124.0)


def _occam(source_z: float, card: str, ref: str = "JP") -> float:
    """ln(|κ_card| / |κ_ref|) at z: ln B(ref vs card) under a common prior, any data."""
    cosmo = Cosmology.flat(73.0, 0.315)
    k = {m: abs(float(kappa_star(source_z, load(m), None, cosmo))) for m in (card, ref)}
    return math.log(k[card] / k[ref])


OCC_DSR2 = _occam(0.903, "DSR2")


def _comparison(ln_z: dict[str, float], *, sources=(GRB,), posteriors=None) -> Comparison:
    models = list(ln_z)
    ref = models[0]
    ev = {(m, "quadrature"): EvidenceResult("quadrature", z, 1e-6) for m, z in ln_z.items()}
    label = f"uniform(low={PRIOR[0]:g}, high={PRIOR[1]:g}) (configured)"
    sens = []
    for m in models:  # the rows of bayeslag.compare.compare_models: model − reference
        lnb = ln_z[m] - ln_z[ref]
        sens.append({"prior": label, "model": m, "method": "quadrature",
                     "log_evidence": ln_z[m], "log_evidence_error": 1e-6,
                     "log_bayes_factor_vs_reference": lnb, "log_bayes_factor_error": 1.4e-6,
                     "reading": jeffreys_reading(-lnb, (ref, m)) if m != ref else ""})
    cfg = {"lambda_prior": {"dist": "uniform", "low": PRIOR[0], "high": PRIOR[1]},
           "sources": list(sources), "models": models, "methods": ["quadrature"],
           "H0": 73.0, "Om0": 0.315, "notes": [], "timings_s": {"JP/quadrature": 106.0}}
    return Comparison(reference=ref, models=models, methods=["quadrature"],
                      sources=list(sources), evidence=ev, sensitivity=sens,
                      posteriors=posteriors or {}, config=cfg)


def _rows(md: str) -> list[list[str]]:
    tokens = MarkdownIt("commonmark").enable("table").parse(md)
    rows, row, inside = [], [], False
    for tok in tokens:
        if tok.type == "tr_open":
            row = []
        elif tok.type in ("td_open", "th_open"):
            inside = True
        elif tok.type == "inline" and inside:
            row.append(tok.content.replace("\\|", "|"))
        elif tok.type in ("td_close", "th_close"):
            inside = False
        elif tok.type == "tr_close":
            rows.append(row)
    return rows


def _value(cell: str) -> float:
    return float(cell.split(" ± ")[0])


def _write(result, tmp_path):
    paths = write_comparison_report(result, tmp_path / "cmp")
    return paths["markdown"].read_text(encoding="utf-8"), paths


def test_occam_factor_is_flagged_where_it_is_the_whole_bayes_factor(tmp_path):
    # ln B(JP vs DSR2) = the Occam value; SpaM 0.645 nat off its own (not flagged)
    ln_z = {"JP": Z0, "DSR2": Z0 - OCC_DSR2, "SpaM": Z0 - 0.3}
    result = _comparison(ln_z)
    occ = occam_factors(result)
    assert occ["DSR2"]["flagged"] and not occ["SpaM"]["flagged"]
    assert occ["DSR2"]["occam"] == pytest.approx(OCC_DSR2, abs=1e-12)
    md, paths = _write(result, tmp_path)
    assert "## Read this first" in md and "Occam factor" in md
    row = next(r for r in _rows(md) if r[0] == "JP vs DSR2")
    assert _value(row[1]) == pytest.approx(OCC_DSR2, abs=1e-3) and OCC_DSR2 < -3
    assert "strong evidence for DSR2" in row[2] and "Occam factor" in row[2]
    assert f"{OCC_DSR2:#.3g}" in row[2]  # the value it is, to three figures
    spam = next(r for r in _rows(md) if r[0] == "JP vs SpaM")
    assert "Occam" not in spam[2]
    assert spam[2] == "evidence for JP not worth more than a bare mention"
    assert "bare mention evidence" not in md
    assert (tmp_path / "cmp" / "log_bayes_factors.png").stat().st_size > 5000
    for t in Page(paths["html"].read_text(encoding="utf-8")).tables:
        assert len({len(r) for r in t}) == 1


def test_no_flag_when_the_data_move_ln_b(tmp_path):
    result = _comparison({"JP": Z0, "DSR2": Z0 - OCC_DSR2 - 2.0})
    assert not occam_factors(result)["DSR2"]["flagged"]
    md, _ = _write(result, tmp_path)
    row = next(r for r in _rows(md) if r[0] == "JP vs DSR2")
    assert "Occam" not in row[2] and "the data do contribute" in md
    # several sources: the single-source argument does not apply to the combination
    several = _comparison({"JP": Z0, "DSR2": Z0 - OCC_DSR2}, sources=(GRB, MKN))
    assert occam_factors(several) == {}
    md, _ = _write(several, tmp_path / "two")
    assert "Read this first" not in md


def test_one_sign_convention(tmp_path):
    ln_z = {"JP": Z0, "DSR2": Z0 - OCC_DSR2, "SpaM": Z0 + 1.7}
    md, _ = _write(_comparison(ln_z), tmp_path)
    rows = _rows(md)
    header = next(r for r in rows if r[0] == "A \\ B")
    matrix = {r[0].strip("*"): dict(zip(header[1:], r[1:], strict=True)) for r in rows
              if r[0].startswith("**")}
    sens = {r[1]: r for r in rows if r[0].startswith("λ ~ Uniform") and len(r) == 6}
    for m in ("DSR2", "SpaM"):
        want = ln_z["JP"] - ln_z[m]  # ln B(JP vs m) = ln Z_JP − ln Z_m
        reading_row = next(r for r in rows if r[0] == f"JP vs {m}")
        for cell in (matrix["JP"][m], reading_row[1], sens[m][4]):
            assert _value(cell) == pytest.approx(want, abs=1e-3), (m, cell)
        assert _value(matrix[m]["JP"]) == pytest.approx(-want, abs=1e-3)
    assert "ln B(A vs B) = ln Z_A − ln Z_B" in md
    assert any(h == "ln B(JP vs model)" for h in next(r for r in rows if r[0] == "prior"))


def test_priors_are_written_as_formulas(tmp_path):
    md, _ = _write(_comparison({"JP": Z0, "SpaM": Z0}), tmp_path)
    assert "λ ~ Uniform(−124, 124) s TeV⁻¹" in md
    assert "{'dist'" not in md and "'low'" not in md and "uniform(low=" not in md
    assert "| JP/quadrature | 1 min 46 s |" in md
    for block in table_blocks(md):
        assert len({unescaped_pipes(line) for line in block}) == 1, block


def test_posterior_piled_at_a_prior_edge(tmp_path):
    x = np.linspace(-124.0, 124.0, 401)
    inside = np.exp(-0.5 * (x / 10.0) ** 2)
    edge = np.exp((x - 124.0) / 30.0)  # rises to the upper bound
    result = _comparison({"JP": Z0, "SpaM": Z0 - 1.0},
                         posteriors={"JP": (x, inside), "SpaM": (x, edge)})
    flags = prior_edge_flags(result)
    assert list(flags) == ["SpaM"] and flags["SpaM"] == ["upper edge λ = 124"]
    md, _ = _write(result, tmp_path)
    assert "Posterior piled at a prior edge" in md and "SpaM (upper edge λ = 124)" in md
    clean = _comparison({"JP": Z0, "SpaM": Z0 - 1.0},
                        posteriors={"JP": (x, inside), "SpaM": (x, inside)})
    assert prior_edge_flags(clean) == {}


@pytest.mark.parametrize(("ln_b", "text"), [
    (0.4, "evidence for A not worth more than a bare mention"),
    (-2.0, "positive evidence for B"),
    (3.49, "strong evidence for A"),
    (-7.0, "very strong evidence for B"),
    (math.nan, "—"),
])
def test_reading_phrases(ln_b, text):
    assert reading(ln_b, "A", "B") == text
