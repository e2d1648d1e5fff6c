"""``bayeslag design``: the command line, its folder and JSON, and the Fisher path against
simulated realisations (issue 17.2)."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from bayeslag.cli import main

from conftest import REPO_ROOT

CANDIDATES = REPO_ROOT / "examples" / "design" / "candidates.toml"
FLARE = REPO_ROOT / "examples" / "design" / "flare_template.toml"


def _args(tmp_path, *extra):
    return ["design", "--observed", "grb090510_lat", "--candidates", str(CANDIDATES),
            "--out", str(tmp_path / "out"), "--no-progress", *extra]


@pytest.mark.parametrize(("extra", "message"), [
    (["--models", "JP"], "--models: give at least two cards"),
    (["--models", "JP,JP"], "named twice"),
    (["--models", "JP,Nope"], "--models: unknown"),
    (["--models", "JP,DSR"], "free coefficients (DSR)"),
    (["--models", "JP,JP2"], "share one order"),
    (["--observed", "nope"], "--observed: unknown"),
    (["--observed-boost", "0"], "--observed-boost must be positive"),
    (["--scan", "zzz"], "--scan: no candidate 'zzz'"),
    (["--scan-z", "0.1,abc"], "--scan-z: 'abc' is not a finite number"),
    (["--scan-z", "0,1"], "--scan-z: redshifts must be in (0, 20]"),
    (["--sampling-sources", "0"], "each K must be 1..6"),
    (["--prior", "wide"], "--prior: 'default' or a half-width"),
    (["--prior", "-3"], "must be positive and finite"),
    (["--realizations", "1"], "0 (no simulation) or at least 2"),
])
def test_design_bad_options(tmp_path, capsys, extra, message):
    """Bad input: exit 2, one line naming the option; nothing written."""
    assert main(_args(tmp_path, *extra)) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1
    assert not (tmp_path / "out").exists()


def test_design_bad_candidates_file(tmp_path, capsys):
    bad = tmp_path / "c.toml"
    bad.write_text('[[candidate]]\ncard = "grb090510_lat"\nredshift = "far"\n')
    assert main(["design", "--candidates", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "--candidates:" in err and "candidate[0]: redshift 'far' is not a number" in err


@pytest.mark.slow  # ~30 s: Fisher quadratures compiled for two source structures
def test_design_fisher_run_writes_folder_and_json(tmp_path, capsys):
    """The Fisher path end to end: the folder, its provenance, and the JSON per candidate and
    pair; one observed source at one redshift cannot tell the cards apart (Δ = 0 exactly in
    the Fisher model: every card fits μ = λκ_A(z) of a single redshift)."""
    assert main(_args(tmp_path, "--models", "JP,CInd,DSR2", "--scan-z", "0.1,1,3",
                      "--sampling-sources", "1,2", "--toys", "200", "--json")) == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert set(out["candidates"]) == {"observed", "flare_z0.2", "flare_z1", "flare_z3",
                                      "grb090510_like_z2"}
    for g, pairs in out["candidates"].items():
        assert len(pairs) == 6  # ordered pairs of 3 cards
        for v in pairs.values():
            lb = v["log_bayes_factor"]
            assert lb["q16"] <= lb["median"] <= lb["q84"] and lb["n"] == 200
            if g == "observed":
                assert abs(v["asimov_significance"]) < 1e-6
    assert out["sampling"]["1"]["best_min_significance"] == 0.0
    folder = tmp_path / "out"
    for name in ("design.json", "scan.csv", "fig_design_scan.png", "fig_design_scan.pdf",
                 "report.md", "provenance.json"):
        assert (folder / name).is_file(), name
    prov = json.loads((folder / "provenance.json").read_text())
    assert prov["command"].startswith("bayeslag design --observed grb090510_lat")
    assert prov["config"]["models"] == ["JP", "CInd", "DSR2"]
    res = json.loads((folder / "design.json").read_text())
    assert max(res["fisher_quadrature_rel_change"].values()) < 1e-6
    # the same command again: the same folder is accepted (same configuration)
    assert main(_args(tmp_path, "--models", "JP,CInd,DSR2", "--scan-z", "0.1,1,3",
                      "--sampling-sources", "1,2", "--toys", "200")) == 0


@pytest.mark.slow  # ~60 s: 200 simulated realisations of two 2000-event sources per card
def test_fisher_path_matches_simulations():
    """The Fisher and Asimov-curve paths against simulated realisations (study machinery).

    Two smooth flares (examples/design/flare_template.toml) at z = 0.2 and 3 with 2000 events
    each, the JP Planck lag injected under each true card, JP vs CInd. In the linear-Gaussian
    limit the mean of Δ and of ln B over realisations equal the Asimov values; here Δ ≈ 1.4–2.6,
    where the likelihoods are quadratic to well within a few σ (measured: means within 0.3 of
    Asimov, standard deviations within 4 %). Tolerance: 4 standard errors of the simulated
    mean (R = 200, seed 3: false failure ~6e-5 per quantity if the Fisher model were exact)
    plus 10 % of the Asimov value for the non-quadratic remainder; the spread (standard
    deviation) within 25 % (its sampling error at R = 200 is ~5 %, more for a skewed Δ).
    Measured numbers: README *Planning observations*.
    """
    from bayeslag.sources import load_source
    from bayeslag.study import design

    base = load_source(FLARE)
    obs = dataclasses.replace(base, redshift=0.2, num_events=2000, name="f02")
    cand = design.Candidate("f3", dataclasses.replace(base, redshift=3.0, num_events=2000,
                                                      name="f3"), str(FLARE))
    models = ["JP", "CInd"]
    fd = design.fisher_discrimination([obs, cand.card], models, 34.62, num_toys=4000)
    curves = design.asimov_discrimination([obs], [cand], models, 34.62)["f3"]
    sim = design.simulated_discrimination([obs], [cand], models, 34.62, realizations=200,
                                          seed=3)
    for pair, v in fd["pairs"].items():
        s = sim["f3"][pair]
        for q in ("delta", "log_bayes_factor"):
            x = s[q]
            se = x.std(ddof=1) / math.sqrt(x.size)
            for expected in (v["asimov"][q], curves[pair][q]):
                assert abs(x.mean() - expected) < 4 * se + 0.1 * abs(expected), \
                    (pair, q, x.mean(), expected)
            assert x.std(ddof=1) == pytest.approx(v["toys"][q]["std"], rel=0.25)
        assert v["asimov"]["delta"] > 1.0  # the test sees a real discrimination
    assert np.all(np.isfinite(sim["observed"][("JP", "CInd")]["delta"]))


@pytest.mark.slow  # ~15 s: two quadratures compiled
def test_expected_curve_is_minimal_at_the_truth_with_fisher_curvature():
    """The Asimov curve g(μ) = −2 E[ln p(·|μ)] has g'(μ_true) = 0 and g''(μ_true) = 2 i(μ_true).

    Reference: the information identities (the expected score is zero; the expected
    curvature of −ln p is the Fisher information), exact for the likelihood's own density.
    g'' by a central difference of the exact (forward-mode) g' with h = 1e-3 s/TeV (error
    of order h² times the fourth derivative, ≲ 1e-9 relative here); the two quadratures
    differ in their time nodes (64 and 512 panels), measured agreement 1e-9: tolerance 1e-6
    relative, and |g'(μ_true)| below 1e-6 of i × (the scale of μ, mu_range).
    """
    from bayeslag.frequentist import mu_range
    from bayeslag.sources import load_source
    from bayeslag.study import design

    for card, mu in ((load_source("grb090510_lat"), 27.0), (load_source(FLARE), 38.0)):
        h = 1e-3
        _, der = design.expected_curve(card, mu, [mu - h, mu, mu + h])
        info = design.fisher_information(card, mu).info[0]
        assert (der[2] - der[0]) / (2 * h) / 2 == pytest.approx(info, rel=1e-6)
        assert abs(der[1]) < 1e-6 * info * mu_range(card, 1)
