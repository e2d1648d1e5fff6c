"""Model comparison (bayeslag.compare): evidences per estimator, ln B, prior sensitivity, the
report and the ``--json`` object (the ``bayeslag compare`` command: tests/cli/test_cli_compare.py).

Data: GRB 090510 (60 events, seed 41) simulated with JP and a strong lag (λ = 60 s/TeV, about
4 posterior σ from 0), so that the cards' evidences differ and the no-lag model is disfavoured.
The estimator-agreement tolerances are those of tests/evidence/test_evidence.py (|Δ ln Z| ≤ 0.1
nat and within 4 stated errors); the checks here are of the wiring: the same numbers in the
JSON, the CSV and the report, ln B antisymmetric and additive, the reference first, and bad
input named.
"""

from __future__ import annotations

import csv
import json
import math

import pytest

from bayeslag.compare import compare_models, result_json
from bayeslag.report import write_comparison_report
from bayeslag.sources import load_source

from conftest import GRB, simulated_events

FAST = dict(num_warmup=300, num_samples=500, num_chains=2)


@pytest.fixture(scope="module")
def grb_result(grb_lag60):
    pairs = [(grb_lag60, load_source(GRB))]
    return compare_models(pairs, ["JP", "DSR1", "nolag"], methods=["quadrature", "bridge"],
                          lambda_prior="uniform:-400:400", seed=3, **FAST)


@pytest.mark.slow  # 10-45 s on the 2-core AMD machine: run by .ci/run (5-minute bar)
def test_estimators_agree_and_json_shape(grb_result, tmp_path):
    r = grb_result
    for name in ("JP", "DSR1"):
        zq, eq = r.log_z(name, "quadrature")
        zb, eb = r.log_z(name, "bridge")
        assert abs(zq - zb) <= max(0.1, 4 * math.hypot(eq, eb)), (name, zq, zb, eb)
        assert eq < 1e-6  # quadrature converged
    obj = result_json(r)
    assert obj["reference"] == "JP"
    # one source: the note says that ln B between cards is the κ ratio (issue 13)
    assert list(obj) == ["reference", "results", "notes"]
    assert obj["notes"][0].startswith("one source (z = 0.903)")
    for row in obj["results"]:
        assert set(row) == {"model", "method", "log_evidence", "log_evidence_error",
                            "log_bayes_factor_vs_reference"}
        ref = next(x for x in obj["results"] if x["model"] == "JP"
                   and x["method"] == (row["method"] if row["method"] != "exact"
                                       else "quadrature"))
        assert row["log_bayes_factor_vs_reference"] == pytest.approx(
            row["log_evidence"] - ref["log_evidence"], abs=1e-12)
    nolag = [x for x in obj["results"] if x["model"] == "nolag"]
    assert len(nolag) == 1 and nolag[0]["method"] == "exact"
    assert nolag[0]["log_evidence_error"] == 0.0
    # a 4σ lag: the no-lag model loses against JP
    assert nolag[0]["log_bayes_factor_vs_reference"] < -2.0
    # ln B antisymmetric and additive
    ab, _ = r.log_bayes_factor("JP", "DSR1")
    ba, _ = r.log_bayes_factor("DSR1", "JP")
    bc, _ = r.log_bayes_factor("DSR1", "nolag")
    ac, _ = r.log_bayes_factor("JP", "nolag")
    assert ab == pytest.approx(-ba, abs=1e-12) and ac == pytest.approx(ab + bc, abs=1e-12)


@pytest.mark.slow  # 10-45 s on the 2-core AMD machine: run by .ci/run (5-minute bar)
def test_prior_sensitivity_and_savage_dickey(grb_result):
    r = grb_result
    priors = {row["prior"] for row in r.sensitivity}
    assert len(priors) >= 3  # configured, 10x wider, Λ-based
    # card vs card: both λ posteriors sit well inside both uniform priors, so 10× wider
    # changes both ln Z by −ln 10 and leaves ln B(JP vs DSR1) unchanged (to quadrature error)
    rows = {(row["prior"], row["model"]): row for row in r.sensitivity}
    conf = next(p for p in priors if "configured" in p)
    wide = next(p for p in priors if "10x wider" in p)
    assert rows[(wide, "JP")]["log_evidence"] == pytest.approx(
        rows[(conf, "JP")]["log_evidence"] - math.log(10.0), abs=1e-5)
    assert rows[(wide, "DSR1")]["log_bayes_factor_vs_reference"] == pytest.approx(
        rows[(conf, "DSR1")]["log_bayes_factor_vs_reference"], abs=1e-5)
    # ... while the no-lag model gains ln 10 against JP
    assert rows[(wide, "nolag")]["log_bayes_factor_vs_reference"] == pytest.approx(
        rows[(conf, "nolag")]["log_bayes_factor_vs_reference"] + math.log(10.0), abs=1e-5)
    # Savage–Dickey: the quadrature density ratio is ln Z(nolag) − ln Z(card) (exact in 1-D:
    # the same numbers by another route); the KDE of the NUTS draws is the cheap estimate
    for name in ("JP", "DSR1"):
        sd = r.savage_dickey[name]
        zq, _ = r.log_z(name, "quadrature")
        exact = r.log_z("nolag")[0] - zq
        assert sd["log_bayes_factor_nolag_vs_model_quadrature"] == pytest.approx(exact,
                                                                                  abs=1e-6)
        kde = sd["log_bayes_factor_nolag_vs_model_kde"]
        assert math.isfinite(kde) and abs(kde - exact) <= max(0.5, 4 * sd["error_kde"]), sd


@pytest.mark.slow  # 10-45 s on the 2-core AMD machine: run by .ci/run (5-minute bar)
def test_report_files_agree_with_the_result(grb_result, tmp_path):
    paths = write_comparison_report(grb_result, tmp_path / "cmp")
    for key in ("markdown", "html", "evidence", "comparison", "evidence_csv",
                "sensitivity_csv", "provenance"):
        assert paths[key].stat().st_size > 100, key
    assert (tmp_path / "cmp" / "log_bayes_factors.png").stat().st_size > 5000
    assert (tmp_path / "cmp" / "lambda_posteriors.png").stat().st_size > 5000
    obj = json.loads(paths["evidence"].read_text())
    assert obj == json.loads(json.dumps(result_json(grb_result)))
    with paths["evidence_csv"].open() as f:
        rows = list(csv.DictReader(f))
    assert [float(x["log_evidence"]) for x in rows] == pytest.approx(
        [x["log_evidence"] for x in obj["results"]], rel=1e-12)
    md = paths["markdown"].read_text()
    assert "Prior sensitivity" in md and "Savage–Dickey" in md and "Kass & Raftery" in md
    assert "<table>" in paths["html"].read_text()


def test_compare_bad_input(tmp_path):
    pairs = [(simulated_events(GRB, 41, 0.0), load_source(GRB))]
    with pytest.raises(ValueError, match="at least two models"):
        compare_models(pairs, ["JP"], methods=["quadrature"])
    with pytest.raises(ValueError, match="unknown method"):
        compare_models(pairs, ["JP", "SpaM"], methods=["laplace"])
    with pytest.raises(ValueError, match="listed twice"):
        compare_models(pairs, ["JP", "jp"], methods=["quadrature"])
    with pytest.raises(ValueError, match="different orders"):
        compare_models(pairs, ["JP", "JP2"], methods=["quadrature"])
    with pytest.raises(KeyError, match="NoSuchCard"):
        compare_models(pairs, ["JP", "NoSuchCard"], methods=["quadrature"])


def test_reading_changes_compares_the_reading_not_its_number():
    """Two priors that give 'very strong evidence for JP' with different |ln B| do not change
    the conclusion; a move from 'positive' to 'strong' does (the rows' words, from
    jeffreys_reading)."""
    from types import SimpleNamespace

    from bayeslag.compare import reading_changes
    from bayeslag.evidence.bayes_factors import jeffreys_reading

    rows = [{"model": "JP", "reading": ""}]
    rows += [{"model": "DSR2", "reading": jeffreys_reading(x, ("JP", "DSR2"))} for x in (7., 9.)]
    rows += [{"model": "SpaM", "reading": jeffreys_reading(x, ("JP", "SpaM"))} for x in (2., 4.)]
    out = reading_changes(SimpleNamespace(sensitivity=rows, reference="JP"))
    assert out == {"DSR2": False, "SpaM": True}


@pytest.mark.slow  # ~26 s of one worker: run by .ci/run (the default run's 5-minute bar)
def test_on_progress_counts_every_unit_and_changes_no_number(grb_lag60):
    """compare_models' on_progress: planned with done = 0, then 1, 2, ... up to its total, the
    evidences equal to those without it; an exception from it propagates."""
    pairs = [(grb_lag60, load_source(GRB))]
    kw = dict(methods=["quadrature"], lambda_prior="uniform:-400:400", seed=3, **FAST)
    calls = []
    with_cb = compare_models(pairs, ["JP", "DSR1", "nolag"],
                             on_progress=lambda d, t, w: calls.append((d, t, w)), **kw)
    plain = compare_models(pairs, ["JP", "DSR1", "nolag"], **kw)
    total = calls[0][1]
    assert calls[0][0] == 0 and [c[0] for c in calls] == list(range(total + 1))
    assert {c[1] for c in calls} == {total}
    assert any("JP: ln Z (quadrature)" in c[2] for c in calls)
    assert set(with_cb.evidence) == set(plain.evidence)
    for name, method in plain.evidence:
        assert with_cb.log_z(name, method) == plain.log_z(name, method), (name, method)

    def stop(done, total, what):
        if done == 2:
            raise KeyboardInterrupt
    with pytest.raises(KeyboardInterrupt):
        compare_models(pairs, ["JP", "DSR1"], on_progress=stop, **kw)
    with pytest.raises(ValueError, match="on_progress"):
        compare_models(pairs, ["JP", "DSR1"], on_progress=3, **kw)


@pytest.mark.slow  # a short NUTS run (~10 s on the 2-core AMD machine): run by .ci/run
def test_savage_dickey_estimates_fail_one_at_a_time(grb_lag60, monkeypatch):
    """A Savage–Dickey estimate that cannot be made is noted by its method and takes the other
    estimate with it no more: with the KDE refused, the exact quadrature ratio is still
    ln Z(nolag) − ln Z(card) (the same number by the evidence route, to 1e-6), and with the
    quadrature refused the KDE row stays."""
    import bayeslag.evidence as evidence

    real = evidence.savage_dickey
    pairs = [(grb_lag60, load_source(GRB))]
    settings = dict(methods=["quadrature", "bridge"], lambda_prior="uniform:-400:400", seed=3,
                    num_warmup=150, num_samples=200, num_chains=1)
    for refused in ("kde", "quadrature"):
        def fake(model, data, posterior=None, *, method="kde", _refused=refused, **kw):
            if method == _refused:
                raise ValueError(f"{_refused} refused by the test")
            return real(model, data, posterior, method=method, **kw)

        monkeypatch.setattr(evidence, "savage_dickey", fake)
        r = compare_models(pairs, ["JP", "nolag"], **settings)
        notes = r.config["notes"]
        label = {"kde": "KDE", "quadrature": "quadrature"}[refused]
        assert any(f"Savage–Dickey by {label} not applicable ({refused} refused" in n
                   for n in notes), notes
        sd = r.savage_dickey["JP"]
        if refused == "kde":
            assert set(sd) == {"log_bayes_factor_nolag_vs_model_quadrature",
                               "log_posterior_density_at_0", "log_prior_density_at_0"}
            exact = r.log_z("nolag")[0] - r.log_z("JP", "quadrature")[0]
            assert sd["log_bayes_factor_nolag_vs_model_quadrature"] == pytest.approx(
                exact, abs=1e-6)
        else:
            assert set(sd) == {"log_bayes_factor_nolag_vs_model_kde", "error_kde"}
            assert math.isfinite(sd["log_bayes_factor_nolag_vs_model_kde"])
