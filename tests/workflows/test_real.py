"""The real-data workflow (``bayeslag real``) and the pieces it adds to the library.

* ``grid_posterior_values`` (one −2 ln L scan, any prior) against ``grid_posterior`` (the exact
  grid posterior of a λ-only NumPyro model) on simulated GRB 090510 data: the same ln Z and
  quantiles to the grids' resolution;
* ``lambda_neg2_log_likelihood`` against ``bayeslag.likelihood.neg2_log_likelihood`` (the
  paper's formula, independent code path) for one source and a combination;
* ``single_source_notes``: ln B → ln(|κ_ref|/|κ|) for one source, checked against the grid
  evidences of two cards under a prior wide enough to hold the likelihood;
* the CLI's errors, and (slow, needs ../shared/data) the GRB 090510 part end to end.
"""

from __future__ import annotations

import json
import math

import jax.numpy as jnp
import numpy as np
import pytest

from bayeslag.cli import main
from bayeslag.physics import kappa_star

from conftest import GRB, GRB19, simulated_events


def test_lambda_neg2_matches_the_likelihood():
    from bayeslag.cards import load
    from bayeslag.frequentist import lambda_neg2_log_likelihood
    from bayeslag.likelihood import neg2_log_likelihood
    from bayeslag.sources import load_source

    a, b = simulated_events(GRB, 3, 0.0), simulated_events(GRB19, 4, 0.0)
    lam = np.array([-20.0, 0.0, 3.5, 40.0])
    card = load("JP")
    got = lambda_neg2_log_likelihood([(a, GRB), (b, GRB19)], "JP", lam)
    want = []
    for x in lam:
        total = 0.0
        for d, s in ((a, GRB), (b, GRB19)):
            src = load_source(s)
            k = float(kappa_star(src.redshift, card))
            total += float(neg2_log_likelihood(jnp.asarray(x), d, src.model(), k, card.order))
        want.append(total)
    np.testing.assert_allclose(got, want, rtol=1e-10)


def test_grid_posterior_values_matches_grid_posterior():
    from bayeslag.frequentist import lambda_neg2_log_likelihood
    from bayeslag.inference import grid_posterior, grid_posterior_values
    from bayeslag.numpyro_models import build_model
    from bayeslag.priors import PriorConfig

    data = simulated_events(GRB, 31, 6.0)
    model = build_model("JP", [GRB], PriorConfig())
    exact = grid_posterior(model, [data], num=4001)
    prior = model.lambda_prior
    lo, hi = prior.support()
    lam = np.linspace(lo, hi, 6001)
    neg2 = lambda_neg2_log_likelihood([(data, GRB)], "JP", lam)
    got = grid_posterior_values(lam, neg2, prior, 1, 73.0)
    # both are trapezoid rules of one smooth integrand; the posterior σ is ~ 10 s/TeV and the
    # uniform grid spacing (hi - lo)/6000 ≈ 0.7 s/TeV, so they agree to ~1e-3 in ln Z
    assert abs(got.log_evidence - exact.log_evidence) < 2e-3
    q = [0.05, 0.5, 0.95]
    np.testing.assert_allclose(got.quantile(q), exact.quantile(q), atol=1.0)


def test_grid_posterior_values_errors():
    from bayeslag.inference import grid_posterior_values
    from bayeslag.priors import Prior

    prior = Prior("uniform", {"low": -1.0, "high": 1.0}, key="lambda")
    with pytest.raises(ValueError, match="fewer than 3 grid nodes"):
        grid_posterior_values([5.0, 6.0, 7.0], [0.0, 0.0, 0.0], prior, 1, 73.0)
    with pytest.raises(ValueError, match="exclude each other"):
        grid_posterior_values([-0.5, 0.0, 0.5], [np.inf] * 3, prior, 1, 73.0)


@pytest.mark.slow  # ~6 s: two 12 001-point likelihood scans
def test_single_source_bayes_factor_is_the_kappa_ratio():
    """One source, one wide prior: ln B(DSR2 vs JP) = ln(|κ_JP|/|κ_DSR2|) to the grid's accuracy.

    The likelihood depends on μ = λκ only, so Z_card = ∫ L(μ) dμ / (|κ_card| · 2W) as long as
    L vanishes inside ±W κ_card (here: a 60-event simulated burst with a wide prior).
    """
    from bayeslag.cards import load
    from bayeslag.compare import single_source_notes
    from bayeslag.frequentist import lambda_neg2_log_likelihood
    from bayeslag.inference import grid_posterior_values
    from bayeslag.priors import Prior
    from bayeslag.sources import load_source

    data = simulated_events(GRB, 31, 0.0)
    src = load_source(GRB)
    k_jp = abs(float(kappa_star(src.redshift, load("JP"))))
    k_d2 = abs(float(kappa_star(src.redshift, load("DSR2"))))
    w = 3000.0
    prior = Prior("uniform", {"low": -w, "high": w}, key="lambda")
    z = {}
    for m in ("JP", "DSR2"):
        lam = np.linspace(-w, w, 12001)  # 0.5 s/TeV apart; the posterior σ is ~10
        z[m] = grid_posterior_values(lam, lambda_neg2_log_likelihood([(data, GRB)], m, lam),
                                     prior, 1, 73.0).log_evidence
    assert abs((z["DSR2"] - z["JP"]) - math.log(k_jp / k_d2)) < 0.02
    notes = single_source_notes(["JP", "DSR2"], {"JP": load("JP"), "DSR2": load("DSR2")},
                                [src], prior)
    assert len(notes) == 1 and f"DSR2 {math.log(k_jp / k_d2):+.3f}" in notes[0]
    assert single_source_notes(["JP", "DSR2"], {"JP": load("JP"), "DSR2": load("DSR2")},
                               [src, load_source(GRB19)], prior) == []


def test_real_cli_errors(tmp_path, capsys):
    assert main(["real", "--out", str(tmp_path / "o"), "--data", str(tmp_path / "none")]) == 2
    assert "--data" in capsys.readouterr().err
    assert main(["real", "--out", str(tmp_path / "o"), "--data", str(tmp_path),
                 "--parts", "grb090510-lat,nope"]) == 2
    assert "unknown part(s) nope" in capsys.readouterr().err


@pytest.mark.slow
def test_real_grb090510_end_to_end(data_dir, tmp_path, capsys):
    out = tmp_path / "real"
    assert main(["real", "--data", str(data_dir), "--out", str(out), "--parts",
                 "grb090510-lat", "--models", "JP,DSR2", "--json", "--progress"]) == 0
    captured = capsys.readouterr()
    doc = json.loads(captured.out)
    # the forced status line counts real_data's units: the card, then limits and posterior of
    # each card (1 + 2 × 2), the last one at 5/5
    assert "real: grb090510-lat: card done [1/5" in captured.err, captured.err
    assert "grb090510-lat: posterior DSR2 done [5/5" in captured.err, captured.err
    res = doc["grb090510-lat"]
    assert [r["model"] for r in res["limits"]] == ["JP", "DSR2"]
    folder = out / "grb090510-lat"
    for name in ("card.toml", "events.csv", "limits.csv", "posterior.csv", "provenance.json",
                 "light_curve.png", "posterior_lambda.png", "profiles/profile_JP.csv",
                 "report.md", "report.html"):
        assert (folder / name).is_file(), name
    # the written card and events give the same limits through the limits command
    assert main(["limits", "--events", str(folder / "events.csv"), "--source",
                 str(folder / "card.toml"), "--model", "JP", "--json"]) == 0
    lim = json.loads(capsys.readouterr().out)
    assert lim["lambda_lim_high"] == pytest.approx(res["limits"][0]["lambda_lim_high"],
                                                   rel=1e-9)
    assert any(n.startswith("one source") for n in res["notes"])


def test_hess_datasets_refuses_a_run_without_its_file(hess_dir):
    """``hess_datasets(runs=...)``: an OBS_ID with no file in the folder is named, with the
    runs that are there, before anything is read (the notebook's fast mode picks three runs)."""
    from bayeslag.workflows.real import HESS_PKS2155, hess_datasets

    data = hess_dir.parents[1]
    with pytest.raises(FileNotFoundError, match=r"runs 12345: no file .*there: 33787, 33788"):
        hess_datasets(HESS_PKS2155, data, None, print, runs=[33790, 12345])
    with pytest.raises(FileNotFoundError, match=r"\(none given\)"):
        hess_datasets(HESS_PKS2155, data, None, print, runs=[])
