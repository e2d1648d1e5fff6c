"""``bayeslag reproduce --order 2``: the study at I = 2 (JP2, SpaM2), its report and its errors.

Reference values: the conversion λ ↔ Λ₂ by hand with astropy's units (H0 = 73 km/s/Mpc →
s⁻¹, Λ in TeV → GeV), independently of :mod:`bayeslag.physics`; the published quadratic
limits as given in their papers (H.E.S.S. 2011, MAGIC 2008, Fermi-LAT / Vasileiou 2013); the
order-1 configuration hash from the committed ``results/paper`` tables (order 1 unchanged).
κ_* of JP2 and SpaM2 against ``scipy.integrate.quad`` of ∫(1+z)²/E and ∫1/E is tested in
``tests/physics/test_physics.py`` (``test_kappa_matches_scipy_from_card_terms`` and the paper's
integrands ``PAPER_INTEGRANDS["JP2"]``, ``["SpaM2"]``), not repeated here.

The report tests read the committed ``results/paper-order2`` (nothing recomputed); the
end-to-end run (2 realisations, 2 sources, ≈ 1 min) is marked slow.
"""

from __future__ import annotations

import json
import math
import shlex

import numpy as np
import pytest
from astropy import units as u

from bayeslag.cli import main
from bayeslag.physics import lambda_from_scale, scale_from_lambda
from bayeslag.report.paper import fig2_figure, load_tables, paper_report_markdown
from bayeslag.report.paper_checks import PUBLISHED_QUADRATIC_LIMITS, paper_checks
from bayeslag.study import StudyConfigError
from bayeslag.workflows.reproduce import reproduce_config

from conftest import REPO_ROOT

ORDER2 = REPO_ROOT / "results" / "paper-order2"
PAPER = REPO_ROOT / "results" / "paper"
RECORD = {"command": "bayeslag reproduce --order 2 --out x", "git_revision": "abc",
          "versions": {}}
FIGURES = {s: f"{s}.png" for s in ("fig1_kappa", "fig2_limits", "fig3_injected",
                                   "fig4_discrimination")}
H0 = (73.0 * u.km / u.s / u.Mpc).to(1 / u.s)  # by hand: astropy's Mpc, not physics.MPC_KM


def _scale_by_hand(lam_s_per_tev2: float) -> float:
    """Λ₂ [GeV] = (H0 |λ|)^(-1/2) with astropy units: λ in s TeV⁻², H0 in s⁻¹."""
    lam = abs(lam_s_per_tev2) * u.s / u.TeV**2
    return float(((H0 * lam) ** -0.5).to(u.GeV).value)


# ----------------------------------------------------------------------------------------------
# the analytic case: λ ↔ Λ₂


def test_lambda_of_the_injected_quadratic_scale_by_hand():
    """Λ₂ = 1e11 GeV = 1e8 TeV: λ = 1/(H0 Λ₂²) = 1/(2.3658e-18 s⁻¹ × 1e16 TeV²) = 42.27 s
    TeV⁻² (astropy, to 1e-12: both are float64 products of the same constants); Λ₂ = E_P
    gives ≈ 2.8e-15 s TeV⁻², the invisible lag of the old default."""
    by_hand = float((1 / (H0 * (1e8 * u.TeV) ** 2)).to(u.s / u.TeV**2).value)
    assert by_hand == pytest.approx(42.2696, rel=1e-5)
    assert float(lambda_from_scale(1e11, 2, 73.0)) == pytest.approx(by_hand, rel=1e-12)
    assert float(scale_from_lambda(by_hand, 2, 73.0)) == pytest.approx(1e11, rel=1e-12)
    assert float(lambda_from_scale(1.22089e19, 2, 73.0)) == pytest.approx(2.836e-15, rel=1e-3)
    config, extra = reproduce_config(order=2)
    assert config.injected_lambda == pytest.approx(by_hand, rel=1e-12)
    assert extra == {"order": 2, "injected_scale_GeV": 1e11}


def test_committed_single_source_limits_convert_by_hand():
    """For each single source of results/paper-order2, every realisation's Λ₂ [GeV] is
    (H0 λ_lim)^(-1/2) of its own λ limit (subluminal from λ_lim,high, superluminal from
    |λ_lim,low|), computed here with astropy: rtol 1e-12 (float64, same formula)."""
    tables = load_tables(ORDER2)
    per = tables.per_realization
    if not per:
        pytest.skip("results/paper-order2/tables/study_per_realization.npz is not committed "
                    "(bulky: .gitignore) and is made by the command; the same conversion is "
                    "checked per realisation by test_tiny_order2_run_end_to_end (slow)")
    checked = 0
    for src in tables.config["sources"]:
        for model in ("JP2", "SpaM2"):
            base = f"none/standard/{src}/{model}/"
            for lam_key, big_key, sign in (("lambda_lim_high", "Lambda_subluminal_GeV", 1),
                                           ("lambda_lim_low", "Lambda_superluminal_GeV", -1)):
                lam, big = per[base + lam_key], per[base + big_key]
                ok = np.isfinite(lam) & (sign * lam > 0)
                # not every realisation has a limit of that sign (Mkn 501 at I = 2: 74 % a
                # positive λ_lim,high; the others unbounded in the scan or below zero)
                assert ok.sum() >= 50, (base, lam_key, ok.mean())
                want = np.array([_scale_by_hand(x) for x in lam[ok][:50]])
                np.testing.assert_allclose(big[ok][:50], want, rtol=1e-12)
                assert np.all(np.isnan(big[~ok]))
                checked += 1
    assert checked == 4 * 2 * 2


# ----------------------------------------------------------------------------------------------
# the configuration: order 1 unchanged, order 2's defaults, the errors


def test_order_1_is_the_committed_paper_configuration():
    """Without --order, and with --order 1, the configuration (and so its hash, which names
    the study directory and is stored in the tables) is that of results/paper."""
    committed = json.loads((PAPER / "tables" / "study_summary.json").read_text())["config"]
    for order in (None, 1):
        config, extra = reproduce_config(order=order)
        assert config.hash == committed["hash"] and extra == {}
        assert config.injected_lambda is None and config.injected_model == "JP"


def test_order_2_defaults_and_the_order_of_models():
    config, _ = reproduce_config(order=2)
    assert config.models == ("JP2", "SpaM2") and config.order == 2
    assert config.injected_model == config.reference_model == "JP2"
    # --models of order 2 without --order: the order-2 defaults (not Λ = E_P)
    inferred, extra = reproduce_config(models=["SpaM2", "JP2"])
    assert inferred.order == 2 and inferred.injected_model == "JP2"
    assert inferred.reference_model == "JP2" and extra["injected_scale_GeV"] == 1e11
    # an explicit λ wins over the default scale; a scale sets λ
    given, extra = reproduce_config(order=2, injected_lambda=10.0)
    assert given.injected_lambda == 10.0 and extra["injected_scale_GeV"] is None
    scaled, _ = reproduce_config(order=2, injected_scale=2e11)
    assert scaled.injected_lambda == pytest.approx(42.2696 / 4, rel=1e-5)


@pytest.mark.parametrize("args, names", [
    (["--order", "2", "--models", "JP,SpaM"], ["--order", "--models", "JP", "JP2"]),
    (["--order", "1", "--models", "JP2"], ["--order", "--models", "JP2"]),
    (["--order", "2", "--injected-model", "JP"], ["--injected-model", "order 1"]),
    (["--models", "JP,JP2"], ["--models", "share one order"]),
    (["--order", "2", "--injected-lambda", "5", "--injected-scale", "1e11"],
     ["--injected-lambda", "--injected-scale", "not both"]),
    (["--order", "2", "--injected-scale", "-1"], ["--injected-scale", "positive"]),
])
def test_mixed_orders_are_refused_before_anything_is_written(tmp_path, capsys, args, names):
    out = tmp_path / "never"
    assert main(["reproduce", *args, "--realizations", "2", "--no-progress",
                 "--out", str(out)]) == 2
    err = capsys.readouterr().err
    for name in names:
        assert name in err, (name, err)
    assert not out.exists() and not any(tmp_path.iterdir())


def test_order_3_is_refused(capsys, tmp_path):
    assert main(["reproduce", "--order", "3", "--out", str(tmp_path / "x")]) == 2
    assert "--order" in capsys.readouterr().err
    with pytest.raises(StudyConfigError, match="order"):
        reproduce_config(order=3)


# ----------------------------------------------------------------------------------------------
# the report of the committed order-2 run


@pytest.fixture(scope="module")
def order2():
    tables = load_tables(ORDER2)
    return tables, paper_checks(tables)


def test_report_names_order_2_and_the_published_limits(order2):
    tables, checks = order2
    md = paper_report_markdown(tables, checks, FIGURES, RECORD, {})
    assert "Λ₂ (order I = 2)" in md and "in units of the Planck energy" not in md
    assert "None of the paper's statements applies at I = 2" in md
    assert "statements of the paper agree" not in md
    # the template-cliff caveat of GRB 190114C's injected sets is in the finding, and only
    # where that source is in the run
    assert "**Caveat for the injected sets (Figs. 3–4):** GRB 190114C" in md
    import copy

    without = copy.deepcopy(tables)
    without.config["sources"] = [s for s in without.config["sources"]
                                 if s != "grb190114c_magic"]
    assert "Caveat for the injected sets" not in paper_report_markdown(
        without, checks, FIGURES, RECORD, {})
    assert "s TeV⁻²" in md and "s TeV⁻¹" not in md
    assert "Λ₂ = (H0 λ)^(-1/2) = 1.00e11 GeV" in md
    for src, pub in PUBLISHED_QUADRATIC_LIMITS.items():
        row = tables.select(injection="none", statistics="standard", data=src, model="JP2")[0]
        ratio = row["Lambda_subluminal_GeV_median"] / pub["GeV"]
        cell = f"{pub['GeV']:.2g}".replace("e+", "e") + f" ({pub['who']})"
        line = next(ln for ln in md.splitlines() if cell in ln and "| JP2 |" in ln)
        assert line.rstrip().endswith(f"| {ratio:#.3g} |".replace(".|", " |")), line
        assert pub["reference"] in md
    assert {"6.4e10 (H.E.S.S. 2011)", "2.6e10 (MAGIC 2008)", "1.3e11 (Fermi-LAT 2013)"} <= {
        f"{v['GeV']:.2g}".replace("e+", "e") + f" ({v['who']})"
        for v in PUBLISHED_QUADRATIC_LIMITS.values()}
    assert all(not c["paper_counterpart"] for c in checks)


def test_order2_checks_follow_the_tables(order2):
    """The published-limit verdict turns when the table's limit is moved by a factor 10."""
    import copy

    tables, checks = order2
    key = next(c for c in checks if "H.E.S.S. 2011" in c["statement"])
    edited = copy.deepcopy(tables)
    row = edited.select(injection="none", statistics="standard", data="pks2155_hess2006",
                        model="JP2")[0]
    row["Lambda_subluminal_GeV_median"] *= 10 if key["agrees"] else 0.1
    after = next(c for c in paper_checks(edited) if "H.E.S.S. 2011" in c["statement"])
    assert after["agrees"] is (not key["agrees"])
    names = [c["statement"] for c in checks]
    assert any(n.startswith("the injected JP2 lag is reconstructed by JP2") for n in names)
    assert any(n.startswith("ln B(JP2 vs X) > 0") for n in names)


def test_fig2_of_order_2_draws_GeV_and_the_published_stars(order2):
    import matplotlib.pyplot as plt

    fig = fig2_figure(order2[0])
    try:
        labels = {a.get_ylabel() for a in fig.axes}
        assert "Λ₂ lower limit, subluminal [GeV]" in labels
        titles = [a.get_title() for a in fig.axes if a.get_visible()]
        assert any(t.startswith("I = 2, standard") for t in titles)
        stars = [ln for a in fig.axes for ln in a.lines if ln.get_marker() == "*"]
        assert stars and sorted(stars[0].get_ydata()) == sorted(
            v["GeV"] for v in PUBLISHED_QUADRATIC_LIMITS.values())
        assert not any(ln.get_label() == "Λ = E_P" for a in fig.axes for ln in a.lines)
    finally:
        plt.close(fig)


def test_committed_order2_run_records_its_order():
    prov = json.loads((ORDER2 / "provenance.json").read_text())
    assert prov["config"]["order"] == 2 and prov["config"]["injected_scale_GeV"] == 1e11
    assert shlex.split(prov["command"])[:4] == ["bayeslag", "reproduce", "--order", "2"]
    md = (ORDER2 / "report.md").read_text(encoding="utf-8")
    assert "## Timings" in md and "I = 2" in md


# ----------------------------------------------------------------------------------------------
# end to end (slow): a tiny order-2 run in-process


@pytest.mark.slow
def test_tiny_order2_run_end_to_end(tmp_path):
    out = tmp_path / "o2"
    args = ["reproduce", "--order", "2", "--realizations", "2", "--chunk-size", "2",
            "--sources", "pks2155_hess2006,grb090510_lat", "--seed", "3", "--workers", "1",
            "--no-progress", "--out", str(out)]
    assert main(args) == 0
    md = (out / "report.md").read_text(encoding="utf-8")
    assert "Λ₂ (order I = 2)" in md and "6.4e10 (H.E.S.S. 2011)" in md
    assert "1.3e11 (Fermi-LAT 2013)" in md and "MAGIC 2008" not in md
    prov = json.loads((out / "provenance.json").read_text())
    assert prov["config"]["order"] == 2 and prov["config"]["models"] == ["JP2", "SpaM2"]
    assert prov["config"]["lambda_injected"] == pytest.approx(42.2696, rel=1e-5)
    tables = load_tables(out)
    for src in ("pks2155_hess2006", "grb090510_lat"):
        row = tables.select(injection="none", statistics="standard", data=src, model="JP2")[0]
        lam = row["lambda_lim_high_median"]
        assert math.isfinite(lam) and lam > 0
        # two realisations: the median of Λ₂ is Λ₂ of neither, so compare each realisation
        lam_r = tables.per_realization[f"none/standard/{src}/JP2/lambda_lim_high"]
        big_r = tables.per_realization[f"none/standard/{src}/JP2/Lambda_subluminal_GeV"]
        np.testing.assert_allclose(big_r, [_scale_by_hand(x) for x in lam_r], rtol=1e-12)
    checks = json.loads((out / "tables" / "checks.json").read_text())
    assert checks and all(not c["paper_counterpart"] for c in checks)
