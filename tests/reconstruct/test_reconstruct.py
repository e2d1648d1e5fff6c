"""Reconstruction of κ_*(z) from family coefficients (issue 17.1).

Exact reference: a Gaussian-in-μ toy. Each source's −2 ln L is ((μ − m_S)/σ_S)², μ_S is linear
in the coefficients θ (μ = λ_ref(offset + basis θ)) and θ ~ N(0, s² I): the posterior is the
Gaussian of Bayesian linear regression and ln Z = ln[(2π)^{S/2} |D|^{1/2} N(m; λ o, A Σ0 Aᵀ + D)]
with A = λ_ref basis, D = diag(σ_S²) (Bishop 2006, eqs. 3.53–3.54 and 3.86; the factor
(2π)^{S/2}|D|^{1/2} because L here is not normalised over m). The cubic-Hermite interpolant
of a quadratic is exact up to its slopes' central differences (step 1e-7 of the range), so the
tolerances below are set by the estimators, not by the interpolant.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from bayeslag.cards import load
from bayeslag.inference import reconstruct as rc
from bayeslag.numpyro_models.interpolant import function_interpolant

from conftest import MODELS_DIR

ZS = (0.2, 0.9, 2.5)
SIGMA_MU = (0.8, 1.5, 3.0)  # [s/TeV]
OFFSETS = (0.3, -0.5, 1.1)  # noise of the toy "measurements" m_S [s/TeV]


def _toy(model: rc.ShapeModel, truth: np.ndarray, which=None):
    """Interpolants of ((μ − m_S)/σ_S)² with m_S = μ_S(truth) + a fixed offset."""
    which = range(len(ZS)) if which is None else which
    mus = model.lam_ref * (model.offset + model.basis @ truth)
    m = np.array([mu + OFFSETS[i] for mu, i in zip(mus, which, strict=True)])
    sig = np.array([SIGMA_MU[i] for i in which])
    interps = [function_interpolant(lambda x, c=c, s=s: ((x - c) / s) ** 2, c - 80 * s,
                                    c + 80 * s)[0] for c, s in zip(m, sig, strict=True)]
    return rc.stack_interpolants(interps), m, sig


def _analytic(model: rc.ShapeModel, m: np.ndarray, sig: np.ndarray):
    a = model.lam_ref * model.basis
    y = m - model.lam_ref * model.offset
    prior = np.diag(model.scale**2)
    d = np.diag(sig**2)
    precision = np.linalg.inv(prior) + a.T @ np.linalg.inv(d) @ a
    cov = np.linalg.inv(precision)
    mean = cov @ a.T @ np.linalg.inv(d) @ y
    lnz = (0.5 * len(m) * math.log(2 * math.pi) + 0.5 * np.log(np.linalg.det(d))
           + stats.multivariate_normal(np.zeros(len(m)), a @ prior @ a.T + d).logpdf(y))
    return mean, cov, float(lnz)


@pytest.mark.slow  # compiles the mode search and the estimators: 8-30 s on 2 cores
def test_gaussian_toy_family_posterior_and_evidence_are_exact():
    """DSR family (3 coefficients), three sources: mode, covariance and ln Z against the
    closed form. Mode and Laplace are exact for a Gaussian posterior (tolerance: the Newton
    iteration's convergence, 1e-6 relative); importance sampling (8192 draws) within 5 of
    its stated standard errors plus 2e-3 (the error estimate itself is noisy; README:
    bridge-type estimates 1.1–1.4× too small), seed 0 (deterministic)."""
    fam = rc.family_model(load("DSR"), ZS, scale=3.0)
    truth = np.array([0.0, 0.0, 1.0])
    interps, m, sig = _toy(fam, truth)
    mean, cov, lnz = _analytic(fam, m, sig)
    found = rc.mode(fam, interps)
    np.testing.assert_allclose(found["theta"], mean, rtol=1e-6, atol=1e-8)
    np.testing.assert_allclose(np.linalg.inv(found["hessian"]), cov, rtol=1e-5, atol=1e-10)
    ev = rc.log_evidence(fam, interps, rng_key=0)
    assert ev["method"] == "importance"
    assert abs(ev["laplace"] - lnz) < 1e-5
    assert abs(ev["log_evidence"] - lnz) < 5 * ev["log_evidence_error"] + 2e-3


@pytest.mark.slow  # compiles the mode search and the estimators: 8-30 s on 2 cores
def test_posterior_is_proper_with_fewer_sources_than_coefficients():
    """One source fixes one combination of (η1, η2, η3): the other two directions keep exactly
    the prior N(0, 3²) (posterior variance 9 along the basis' null space) and ln Z is finite and
    equal to the closed form — the λ-scale degeneracy removed by fixing λ = λ_ref leaves no
    flat direction."""
    fam = rc.family_model(load("DSR"), ZS[1:2], scale=3.0)
    interps, m, sig = _toy(fam, np.array([0.0, 0.0, 1.0]), which=[1])
    _, _, lnz = _analytic(fam, m, sig)
    found = rc.mode(fam, interps)
    post_cov = np.linalg.inv(found["hessian"])
    _, _, vt = np.linalg.svd(fam.basis)
    null = vt[1:]  # the two directions the source does not see
    np.testing.assert_allclose(null @ post_cov @ null.T, 9.0 * np.eye(2), rtol=1e-6, atol=1e-9)
    ev = rc.log_evidence(fam, interps, rng_key=1)
    assert math.isfinite(ev["log_evidence"])
    assert abs(ev["log_evidence"] - lnz) < 5 * ev["log_evidence_error"] + 2e-3


@pytest.mark.slow  # compiles the mode search and the estimators: 8-30 s on 2 cores
def test_fixed_card_quadrature_matches_the_closed_form():
    """A fixed card (one amplitude s = λ/λ_ref): quadrature ln Z within 1e-6 of the closed form
    (801-point trapezoid over ±12 sd of a Gaussian: error far below 1e-6)."""
    card = rc.card_model(load("JP"), ZS, scale=3.0)
    interps, m, sig = _toy(card, np.array([1.0]))
    _, _, lnz = _analytic(card, m, sig)
    ev = rc.log_evidence(card, interps)
    assert ev["method"] == "quadrature"
    assert abs(ev["log_evidence"] - lnz) < 1e-6
    assert ev["log_evidence_error"] < 1e-6


# ----------------------------------------------------------------------------------------------
# bad input


def test_improper_or_bad_prior_scale_is_refused():
    """A flat (infinite), zero or NaN prior scale, and a bad λ_ref, are refused by name."""
    card = load("DSR")
    for bad in (float("inf"), 0.0, float("nan"), -1.0):
        with pytest.raises(rc.ReconstructionError, match="prior scale must be finite"):
            rc.family_model(card, ZS, scale=bad)
    with pytest.raises(rc.ReconstructionError, match="lam_ref"):
        rc.card_model(load("JP"), ZS, lam_ref=float("nan"))
    with pytest.raises(rc.ReconstructionError, match="redshifts must be finite"):
        rc.card_model(load("JP"), (0.1, float("nan")))
    with pytest.raises(rc.ReconstructionError, match="no free coefficients"):
        rc.family_model(load("JP"), ZS)


def test_mask_and_shape_errors_name_what_is_wrong():
    """A mask of the wrong length or values, a stack of the wrong size and NaN θ."""
    fam = rc.family_model(load("mixed"), ZS)
    interps, _, _ = _toy(fam, np.array([1.0, -1.0]))
    with pytest.raises(rc.ReconstructionError, match="mask must be 3 values"):
        rc.log_likelihood(fam, [1.0, -1.0], interps, mask=[1, 0])
    with pytest.raises(rc.ReconstructionError, match="mask must be 3 values"):
        rc.log_likelihood(fam, [1.0, -1.0], interps, mask=[1, 0.5, 1])
    with pytest.raises(rc.ReconstructionError, match="selects no source"):
        rc.log_likelihood(fam, [1.0, -1.0], interps, mask=[0, 0, 0])
    with pytest.raises(rc.ReconstructionError, match="theta must be finite"):
        rc.log_likelihood(fam, [float("nan"), 0.0], interps)
    other = rc.family_model(load("mixed"), ZS[:2])
    with pytest.raises(rc.ReconstructionError, match="has 2 sources"):
        rc.log_likelihood(other, [1.0, -1.0], interps)
    with pytest.raises(rc.ReconstructionError, match="pad size"):
        rc.pad_interpolant(interps._replace(nodes=interps.nodes[0], values=interps.values[0],
                                            slopes=interps.slopes[0]), 8)


@pytest.mark.slow  # compiles the mode search and the estimators: 8-30 s on 2 cores
def test_padding_keeps_the_interpolant_inside_its_range():
    """Padded nodes lie beyond μ_hi; inside the range the values are unchanged (exact)."""
    from bayeslag.numpyro_models.interpolant import interpolant_value

    it, _ = function_interpolant(lambda x: np.sin(x) + x**2, -3.0, 4.0)
    padded = rc.pad_interpolant(it, 1024)
    assert padded.nodes.shape == (1024,)
    x = np.linspace(-3.0, 4.0, 301)
    np.testing.assert_array_equal(np.asarray(interpolant_value(padded, x)),
                                  np.asarray(interpolant_value(it, x)))
    assert np.all(np.diff(np.asarray(padded.nodes)) > 0)


def test_sample_file_errors_name_the_file_and_key(tmp_path):
    """Malformed sample files: missing key, bad redshift, unknown source, unknown key."""
    from bayeslag._internal.toml import CardError
    from bayeslag.workflows.reconstruct import load_sample

    cases = {
        'name = "x"\nredshifts = [0.1]\n': "source",
        'name = "x"\nsource = "grb090510_lat"\nredshifts = [0.1, -2.0]\n': r"redshifts\[1\]",
        'name = "x"\nsource = "grb090510_lat"\nredshifts = [0.1, 0.1]\n': "appear once",
        'name = "x"\nsource = "no_such_source"\nredshifts = [0.1]\n': "source",
        'name = "x"\nsource = "grb090510_lat"\nredshifts = [0.1]\ncolour = 1\n': "colour",
        'name = "x"\nsource = "grb090510_lat"\nredshifts = "0.1"\n': "redshifts",
    }
    for k, (text, key) in enumerate(cases.items()):
        path = tmp_path / f"s{k}.toml"
        path.write_text(text)
        with pytest.raises(CardError, match=key) as err:
            load_sample(path)
        assert str(path) in str(err.value)


@pytest.mark.slow  # compiles the mode search and the estimators: 8-30 s on 2 cores
def test_committed_sample_and_basis_card():
    """The synthetic sample spans 0.03 ≤ z ≤ 4 with 16 sources; Bbasis holds JP, SpaM, RekaP
    and CInd exactly (κ_* within 1e-9 on a grid) and not DSR1 (its HI³, HI⁴ terms)."""
    from bayeslag.workflows.reconstruct import BBASIS_CARD, _truth_coefficients, load_sample

    sources, _ = load_sample()
    zs = sorted(s.redshift for s in sources)
    assert len(sources) == 16 and zs[0] == 0.03 and zs[-1] == 4.0
    assert BBASIS_CARD.startswith(str(MODELS_DIR))
    basis = load(BBASIS_CARD)
    grid = np.linspace(0.05, 4.0, 40)
    assert _truth_coefficients(basis, load("JP"), grid) == [1.0, 0.0, 0.0, 0.0, 0.0]
    assert _truth_coefficients(basis, load("CInd"), grid) == [1.0, 0.0, -1.0, 0.0, 0.0]
    assert _truth_coefficients(basis, load("DSR1"), grid) is None
    assert _truth_coefficients(load("DSR"), load("DSR2"), grid) == [0.0, 4.0, -3.0]


def test_cli_rejects_bad_arguments(capsys):
    """Bad --realisations / --subsets / --families fail with a usage error before any work."""
    from bayeslag.cli.main import main

    for argv, text in ((["--realisations", "0"], "--realisations"),
                       (["--subsets", "2,x"], "--subsets"),
                       (["--families", ","], "--families")):
        assert main(["reconstruct", "--out", "never", *argv]) == 2
        assert text in capsys.readouterr().err


# ----------------------------------------------------------------------------------------------
# slow: NUTS, simulated data, the command


@pytest.mark.slow
def test_nuts_matches_the_gaussian_toy():
    """NUTS (2 × (500 + 1000), seed 3) means within 5 Monte Carlo standard errors
    (sd/sqrt(ESS)) of the closed form per coefficient: false-failure rate ~6e-7 each for a
    calibrated sampler."""
    fam = rc.family_model(load("DSR"), ZS, scale=3.0)
    interps, m, sig = _toy(fam, np.array([0.0, 0.0, 1.0]))
    mean, cov, _ = _analytic(fam, m, sig)
    post = rc.sample_posterior(fam, interps, rng_key=3, num_warmup=500, num_samples=1000)
    draws = post["draws"].reshape(-1, 3)
    se = np.sqrt(np.diag(cov)) / np.sqrt(np.asarray(post["ess_bulk"]))
    assert np.all(np.abs(draws.mean(0) - mean) < 5 * se)
    assert max(post["r_hat"]) < 1.02 and post["divergences"] == 0


@pytest.mark.slow
def test_dsr_family_recovers_dsr1_from_dsr1_data():
    """DSR1 injected (λ = λ_ref = 34.62 s/TeV) into eight synthetic sources (×10 events, seed
    11 + i): the DSR-family posterior holds (η1, η2, η3) = (0, 0, 1) inside its 99.9 % region,
    Mahalanobis d² < χ²_3(0.999) = 16.27 (false-failure rate 1e-3 for a Gaussian posterior,
    Bernstein–von Mises), and ln B(DSR1 vs JP) > 3 (a wrong card is not preferred)."""
    from bayeslag.likelihood import EventData
    from bayeslag.simulate import simulate
    from bayeslag.workflows.reconstruct import load_sample

    sources, _ = load_sample()
    sources = sources[:8]
    zs = [s.redshift for s in sources]
    interps = []
    for i, src in enumerate(sources):
        batch = simulate(11 + i, src, "DSR1", rc.LAMBDA_REF, boost=10)
        ev = EventData(batch.time[0], batch.energy[0], batch.mask[0])
        top = 3.0 * rc.LAMBDA_REF * 3.93 + 30.0
        interps.append(rc.source_interpolant(ev, src, 1, -top / 3, top)[0])
    stacked = rc.stack_interpolants(interps)
    fam = rc.family_model(load("DSR"), zs)
    ev = rc.log_evidence(fam, stacked, rng_key=0, return_draws=True)
    draws, w = ev["draws"], ev["weights"]
    mean = w @ draws
    cov = (draws - mean).T @ ((draws - mean) * w[:, None])
    delta = np.array([0.0, 0.0, 1.0]) - mean
    assert delta @ np.linalg.solve(cov, delta) < stats.chi2(3).ppf(0.999)
    z_dsr1 = rc.log_evidence(rc.card_model(load("DSR1"), zs), stacked)["log_evidence"]
    z_jp = rc.log_evidence(rc.card_model(load("JP"), zs), stacked)["log_evidence"]
    assert z_dsr1 - z_jp > 3.0


@pytest.mark.slow
def test_reconstruct_command_quick(tmp_path):
    """``bayeslag reconstruct --quick`` writes the folder with provenance and figures, and
    JP, injected, is recovered on the full synthetic sample (ln B > 3 against DSR1)."""
    import json

    from bayeslag.cli.main import main

    out = tmp_path / "rq"
    assert main(["reconstruct", "--quick", "--out", str(out)]) == 0
    res = json.loads((out / "results.json").read_text())
    for name in ("results.md", "results.html", "provenance.json", "kappa_bands_paper.png",
                 "kappa_bands_synthetic16.png"):
        assert (out / name).is_file()
    prov = json.loads((out / "provenance.json").read_text())
    assert prov["command"].startswith("bayeslag reconstruct --quick")
    assert res["truths"]["JP"]["recovery"]["synthetic16"]["fraction"] == 1.0
    assert res["truths"]["JP"]["ln_b_vs_truth"]["synthetic16"]["DSR1"]["median"] < -3.0
