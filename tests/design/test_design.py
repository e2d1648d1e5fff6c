"""``bayeslag.study.design``: planning observations (issue 17.2).

Reference values: closed forms (Gaussian integrals; the Fisher information of a Gaussian pulse
with a lag linear in E), scipy quadrature and optimisation, and the linear-Gaussian theory of
the likelihood ratio (E[Δ] equals the Asimov Δ when both fits have one free parameter).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy import integrate, optimize, stats

from bayeslag.sources import load_source
from bayeslag.study import design

# --------------------------------------------------------------------------------------------
# closed forms of Gaussian-in-μ sources (numpy only: fast)


def _toy(seed: int):
    rng = np.random.default_rng(seed)
    fisher = rng.uniform(0.01, 0.5, 3)
    mu_hat = rng.normal(20.0, 5.0, 3)
    kappa = rng.uniform(-0.3, 2.0, (4, 3))
    half_width = rng.uniform(60.0, 200.0, 4)
    return fisher, mu_hat, kappa, half_width


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_gaussian_evidence_matches_scipy(seed):
    """ln Z and min −2 ln L of Σ F_S (λκ_S − μ̂_S)² under U(−w, w) against scipy.

    Reference: scipy.integrate.quad of exp(−L/2)/(2w) over [−w, w] (abs. error 1e-12 relative
    to its maximum, breakpoints at the minimum) and scipy.optimize.minimize_scalar; the closed
    form is exact, so the tolerance is quad's (1e-9 in ln Z).
    """
    fisher, mu_hat, kappa, w = _toy(seed)
    res = design.gaussian_evidence(fisher, mu_hat, kappa, w)
    for m in range(kappa.shape[0]):
        def neg2(lam, m=m):
            return float(np.sum(fisher * (lam * kappa[m] - mu_hat) ** 2))

        opt = optimize.minimize_scalar(neg2, bracket=(-10.0, 10.0), tol=1e-12)
        assert res["neg2logL_min"][m] == pytest.approx(opt.fun, rel=1e-9, abs=1e-9)
        assert res["lambda_min"][m] == pytest.approx(opt.x, rel=1e-6, abs=1e-6)
        top = opt.fun
        peak = float(np.clip(opt.x, -w[m], w[m]))
        val, _ = integrate.quad(lambda lam, m=m, top=top: math.exp(-0.5 * (neg2(lam) - top)),
                                -w[m],
                                w[m], points=[peak], epsabs=0.0, epsrel=1e-12, limit=500)
        ref = -0.5 * top + math.log(val) - math.log(2 * w[m])
        assert res["log_evidence"][m] == pytest.approx(ref, abs=1e-9)


def test_gaussian_evidence_tails_and_flat_card():
    """A posterior far outside the prior (both tails) stays finite; κ = 0 gives Z = e^{−c/2}.

    Reference: with λ̂ far beyond +w, Φ(u) − Φ(l) = Φ(−l) − Φ(−u), both ~1e-300 and below:
    scipy.stats.norm.logsf of the standardised edges (the exact asymptotic form).
    """
    f = np.asarray([1.0])
    res = design.gaussian_evidence(f, np.asarray([100.0]), np.asarray([[1.0], [0.0]]),
                                   np.asarray([10.0, 10.0]))
    lam_hat, a, w = 100.0, 1.0, 10.0
    lo, hi = math.sqrt(a) * (-w - lam_hat), math.sqrt(a) * (w - lam_hat)
    ref = 0.5 * math.log(2 * math.pi / a) - math.log(2 * w) + float(
        stats.norm.logsf(-hi) + np.log1p(-np.exp(stats.norm.logsf(-lo) - stats.norm.logsf(-hi))))
    assert res["log_evidence"][0] == pytest.approx(ref, rel=1e-12)
    assert res["log_evidence"][1] == pytest.approx(-0.5 * 100.0 ** 2, rel=1e-15)


def test_fisher_toys_mean_equals_asimov():
    """In the linear-Gaussian limit E[Δ] over realisations equals the Asimov Δ.

    Δ = (e_A·y)² − (e_B·y)², y ~ N(λ u_A, I): E[Δ] = λ²|u_A|²(1 − cos²θ) exactly. 20 000
    realisations (seed 5): the standard error of the mean is < 0.5 % of Δ here, the
    tolerance 5 standard errors (false failure ~6e-7).
    """
    fisher = np.asarray([0.4, 0.2, 0.05])
    kappa = np.asarray([[0.1, 0.5, 2.0], [0.09, 0.4, 1.2]])
    mu = 30.0 * kappa[0]
    rng = np.random.default_rng(5)
    toys = mu + rng.standard_normal((20_000, 3)) / np.sqrt(fisher)
    w = np.asarray([300.0, 300.0])
    asimov = design.gaussian_evidence(fisher, mu, kappa, w)["neg2logL_min"]
    res = design.gaussian_evidence(fisher, toys, kappa, w)["neg2logL_min"]
    delta = res[:, 1] - res[:, 0]
    u_a = np.sqrt(fisher) * kappa[0]
    u_b = np.sqrt(fisher) * kappa[1]
    cos2 = (u_a @ u_b) ** 2 / ((u_a @ u_a) * (u_b @ u_b))
    exact = 30.0 ** 2 * (u_a @ u_a) * (1 - cos2)
    assert asimov[1] - asimov[0] == pytest.approx(exact, rel=1e-12)
    se = delta.std(ddof=1) / math.sqrt(delta.size)
    assert abs(delta.mean() - exact) < 5 * se


@pytest.mark.slow  # κ_* by JAX: ~4 s of compilation
def test_redshift_sampling_one_redshift_cannot_discriminate():
    """All events at one redshift: every card fits μ = λκ_A(z) exactly, Δ = 0 for every pair.

    And the best two-redshift sampling's score is the smallest √Δ over the ordered pairs of
    the Gaussian evidences of those two sources (:func:`gaussian_evidence`, checked above).
    """
    from bayeslag.sources import load_source

    card = load_source("grb090510_lat")
    z = [0.1, 0.5, 1.0, 2.0]
    models = ["JP", "CInd", "DSR1"]
    infos = np.full((3, 4), 1e-3)
    res = design.redshift_sampling(card, models, 30.0, z, 1000, (1, 2), infos=infos)
    assert res["by_num_sources"]["1"]["best_min_significance"] == 0.0
    best = res["by_num_sources"]["2"]
    kap, _ = design.card_kappas(models, [dataclasses.replace(card, redshift=x)
                                         for x in best["best_redshifts"]])
    worst = math.inf
    for i in range(3):
        f = np.full(2, 500 * 1e-3)
        lmin = design.gaussian_evidence(f, 30.0 * kap[i], kap, np.full(3, 1e3))["neg2logL_min"]
        worst = min(worst, *(math.sqrt(lmin[j]) for j in range(3) if j != i))
    assert best["best_min_significance"] == pytest.approx(worst, rel=1e-10)
    assert best["samplings_evaluated"] == 10  # C(4 + 2 − 1, 2)


# --------------------------------------------------------------------------------------------
# candidates files: bad input


def _write(tmp_path, text, name="cand.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_candidates_toml_and_csv(tmp_path):
    p = _write(tmp_path, '[[candidate]]\nname = "a"\ncard = "grb090510_lat"\nredshift = 2.0\n'
               'num_events = 600\n')
    (c,) = design.load_candidates(p)
    assert (c.name, c.card.redshift, c.card.num_events, c.base) == ("a", 2.0, 600,
                                                                    "grb090510_lat")
    q = _write(tmp_path, "name,card,redshift,num_events\nb,mkn501_magic2005,0.5,\n",
               "cand.csv")
    (d,) = design.load_candidates(q)
    assert (d.card.redshift, d.card.num_events) == (0.5, 1491)  # the card's own events


def test_candidate_states_its_own_template_spectrum_background(tmp_path):
    """A candidate's own tables replace the card's (the rest kept), and are validated."""
    base = load_source("grb090510_lat")
    p = _write(tmp_path, '[[candidate]]\nname = "soft"\ncard = "grb090510_lat"\n'
               'redshift = 2.0\nnum_events = 600\n'
               '[candidate.window]\ne_max = 0.05\n'
               '[candidate.signal.spectrum]\nkind = "power_law"\nindex = 2.2\n'
               '[[candidate.backgrounds]]\nname = "flat"\nfraction = 0.3\n'
               '[candidate.backgrounds.spectrum]\nkind = "power_law"\nindex = 2.5\n')
    (c,) = design.load_candidates(p)
    assert c.card.spectrum.index == 2.2 and c.card.e_max == 0.05
    assert (c.card.t_min, c.card.t_max, c.card.e_min) == (base.t_min, base.t_max, base.e_min)
    assert c.card.template == base.template  # not replaced
    assert [(n, f, s.index) for n, f, s in c.card.backgrounds] == [("flat", 0.3, 2.5)]
    assert base.spectrum.index == 1.6  # the built-in card itself is unchanged
    bad = _write(tmp_path, '[[candidate]]\ncard = "grb090510_lat"\nredshift = 2.0\n'
                 '[candidate.signal.spectrum]\nkind = "power_law"\nindex = "soft"\n', "b.toml")
    with pytest.raises(design.DesignError) as err:
        design.load_candidates(bad)
    assert "candidate[0]" in str(err.value) and "index" in str(err.value)


@pytest.mark.parametrize(("text", "message"), [
    ('[[candidate]]\ncard = "nope"\nredshift = 1.0\n', "candidate[0]: card 'nope': unknown"),
    ('[[candidate]]\ncard = "grb090510_lat"\n', "candidate[0]: missing 'redshift'"),
    ('[[candidate]]\ncard = "grb090510_lat"\nredshift = nan\n', "redshift nan must be in"),
    ('[[candidate]]\ncard = "grb090510_lat"\nredshift = -1.0\n', "must be in (0, 20]"),
    ('[[candidate]]\ncard = "grb090510_lat"\nredshift = 1.0\nnum_events = 0\n',
     "num_events must be >= 1"),
    ('[[candidate]]\ncard = "grb090510_lat"\nredshift = 1.0\ncolour = 1\n',
     "unknown key(s) colour"),
    ('[[candidate]]\nname = "x"\ncard = "grb090510_lat"\nredshift = 1.0\n'
     '[[candidate]]\nname = "x"\ncard = "grb090510_lat"\nredshift = 2.0\n',
     "duplicate candidate name(s) x"),
    ("[source]\n", "unknown top-level key(s) source"),
    ("candidate = [[[\n", "not valid TOML"),
    ("", "no candidates"),
])
def test_candidates_bad_input(tmp_path, text, message):
    p = _write(tmp_path, text)
    with pytest.raises(design.DesignError) as err:
        design.load_candidates(p)
    assert message in str(err.value)
    assert str(p) in str(err.value)


def test_candidates_bad_file(tmp_path):
    with pytest.raises(design.DesignError, match="not found"):
        design.load_candidates(tmp_path / "none.toml")
    with pytest.raises(design.DesignError, match=r"\.toml or \.csv"):
        design.load_candidates(_write(tmp_path, "x", "c.txt"))


def test_cards_must_be_lambda_only():
    with pytest.raises(design.DesignError, match="free coefficients"):
        design.card_kappas(["JP", "DSR"], [])
    with pytest.raises(design.DesignError, match="different orders"):
        design.card_kappas(["JP", "JP2"], [])


# --------------------------------------------------------------------------------------------
# JAX paths (compiled: slow)

_PULSE = """name = "pulse_toy"
redshift = 0.5
num_events = 100
[window]
t_min = -10.0
t_max = 10.0
e_min = 0.1
e_max = 1.0
[signal.template]
kind = "gaussians"
means = [0.0]
sigmas = [0.5]
amplitudes = [1.0]
[signal.spectrum]
kind = "power_law"
index = 2.0
"""


@pytest.mark.slow
def test_fisher_information_of_a_gaussian_pulse(tmp_path):
    """i(μ) = <E²>/σ² for a Gaussian pulse delayed by μE (I = 1) with no window losses.

    Reference: p = Γ(E) N(t; μE, σ²), ∂μ ln p = E (t − μE)/σ², so i = E_Γ[E²]/σ²; for
    Γ ∝ E^-2 on [0.1, 1] TeV, E_Γ[E²] = 0.9/9 = 0.1 TeV², σ = 0.5 s: i = 0.4. The window
    edges are ≥ 18σ from the pulse for |μ| ≤ 1 (losses ~e^-160) and Gauss–Legendre with
    0.08-s panels is exact to rounding on this integrand: tolerance 1e-9.
    """
    from bayeslag.sources import load_source

    card = load_source(_write(tmp_path, _PULSE, "pulse.toml"))
    fi = design.fisher_information(card, [-1.0, 0.0, 0.5, 1.0])
    np.testing.assert_allclose(fi.info, 0.4, rtol=1e-9)
    np.testing.assert_allclose(fi.mass, 1.0, rtol=1e-10)
    assert np.all(fi.rel_change < 1e-9)


@pytest.mark.slow
def test_study_analysis_of_gaussian_grids_matches_closed_form():
    """The study's stage 2 on exactly quadratic L_S(μ) gives the closed-form Δ and ln B.

    Reference: the Gaussian-in-μ toy (two sources, F = 0.3 and 0.05 (s/TeV)^-2 at κ_JP of
    z = 0.3 and 2, the JP Planck lag); min −2 ln L = c − b²/a and ln Z by the erf formula of
    the module doc, computed here with scipy.stats.norm. The Hermite interpolant of a quadratic
    is exact and the study's quadrature is accurate to ≤ 2e-5 in ln Z (module doc of
    bayeslag.study): tolerance 1e-4 in ln B and 1e-6 in Δ.
    """
    from bayeslag.cards import load
    from bayeslag.frequentist import mu_range
    from bayeslag.sources import load_source

    models = ["JP", "CInd", "DSR1"]
    card = load_source("grb090510_lat")
    srcs = [dataclasses.replace(card, redshift=0.3, name="s0"),
            dataclasses.replace(card, redshift=2.0, name="s1")]
    kap, _ = design.card_kappas(models, srcs)
    lam = 34.62
    fisher = np.asarray([0.3, 0.05])
    mu_true = lam * kap[0]
    grids = {}
    for j, s in enumerate(srcs):
        half = 4.05 * mu_range(s, 1)
        g = np.sinh(np.linspace(-6.0, 6.0, 513)) / np.sinh(6.0) * half
        grids[f"k{j}"] = {"grid": g, "values": (fisher[j] * (g - mu_true[j]) ** 2)[None],
                          "derivatives": (2 * fisher[j] * (g - mu_true[j]))[None]}
    res = design.analyse_grids(grids, {"all": (srcs, ["k0", "k1"])}, models)
    w = design.prior_half_widths([load(m) for m in models], srcs, "default")
    for m in range(3):
        a = np.sum(fisher * kap[m] ** 2)
        b = np.sum(fisher * kap[m] * mu_true)
        c = np.sum(fisher * mu_true ** 2)
        lmin = c - b * b / a
        lam_hat = b / a
        log_z = (-0.5 * lmin + 0.5 * math.log(2 * math.pi / a) - math.log(2 * w[m])
                 + math.log(stats.norm.cdf(math.sqrt(a) * (w[m] - lam_hat))
                            - stats.norm.cdf(math.sqrt(a) * (-w[m] - lam_hat))))
        assert res["all/neg2logL_min"][0, m] == pytest.approx(lmin, abs=1e-6)
        assert res["all/log_evidence"][0, m] == pytest.approx(log_z, abs=1e-4)
