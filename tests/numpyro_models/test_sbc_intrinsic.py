"""Simulation-based calibration of the hierarchical intrinsic-lag model (issue 14, item 4).

Talts, Betancourt, Simpson, Vehtari & Gelman 2018 (arXiv:1804.06788), as in
``tests/inference/test_sbc.py``: for each simulation i, θ_i ~ prior, D_i ~ p(D | θ_i) from
the package's simulator, L thinned NUTS draws from p(θ | D_i), and the rank
r_i = #{draws < θ_i} ∈ {0..L} of every checked parameter; for a calibrated pipeline (simulator,
likelihood, priors, aligned coordinates, interpolant and sampler agreeing) the ranks are
uniform.

Model: JP with three sources in two classes, ``[intrinsic] mode = "hierarchical"`` (default
"aligned" coordinates: NUTS samples λ, the class hyperparameters and each source's total lag
μ_S = λκ_S + μ_int,S; τ_S is derived, :meth:`LagModel.derived_draws`):

* GRB 090510 (class ``grb``, z = 0.903, 60 events), Mkn 501 (``agn_flare``, z = 0.034,
  1491 events), PKS 2155-304 (``agn_flare``, z = 0.116, 3500 events), standard statistics;
* priors (:data:`PRIORS`): λ ~ N(0, 10²) s/TeV; ``grb``: mean ~ N(0, 2²), scale ~
  lognormal(log 1, 0.5); ``agn_flare``: mean ~ N(0, 20²), scale ~ lognormal(log 10, 0.5)
  [s/TeV, source frame]; τ_S ~ N(mean_c, scale_c²). Prior sd of μ_S: 13, 25 and 30 s/TeV,
  against one-σ likelihood widths in μ of about 3, 30 and 13 s/TeV, so the data move the
  posteriors (κ_S = 1.00, 0.034, 0.119 and μ_int,S = 3.62, 1.07, 1.25 × τ_S: the GRB fixes
  λ + 3.62 τ_GRB, the AGN flares mostly their own τ_S).
  Narrower priors (λ sd 5, grb 1 / 0.5, agn 10 / 5) left the posteriors at 0.64-1.1 of the
  prior widths and passed with the τ(1+z) mutation below: no power. Every prior draw can be
  simulated: at the ends of the interpolant ranges (:meth:`LagModel.mu_ranges`, ±343, ±861,
  ±1007 s/TeV) 78-98 % of each source's signal stays inside its window (``simulate`` refuses
  below 1e-6), and the drawn |μ_S| stay below 33, 82 and 85 s/TeV.

Pipeline per simulation: ``simulate(seed, source, "JP", λ_i, intrinsic_lag=τ_S,i)`` for each
source, :func:`interpolated_data` (the likelihood interpolant of each source in μ, 1e-3 in
−2 ln L), then one NUTS chain (:func:`sample_batch`, target acceptance 0.95, 400 warm-up
steps + 500 draws thinned by 10 to L = 49, so 50 ranks in 10 equal bins).

Checks (11 parameters: λ, tau_mean.grb, tau_scale.grb, tau_mean.agn_flare,
tau_scale.agn_flare, the derived tau.S of the three sources and the sampled total lags
lag_mu.S, which the data constrain most and so carry most of the power against a
simulator/likelihood mismatch): Pearson χ² of the ranks on 10 bins and Kolmogorov–Smirnov of
the randomised ranks (r + U)/(L + 1) (exactly uniform for a calibrated sampler), p > 1e-3
each: 22 checks, false-failure rate ≤ 2.2 % over seeds (0.1 % per check; the checks are
correlated, so less); divergent transitions < 1 % of the draws. Seeds fixed (:data:`SEED`),
so the test is deterministic and fails only if the code changes.

Power (measured once, not part of the test) is limited: the hyperparameters of classes with
one or two sources stay near their priors (posterior sd 0.6-1.0 of the prior sd) and the
posteriors of μ_S contract to 0.39-0.67 of the prior. The same test with the simulator given
τ_S (1+z) instead of τ_S (an observed-frame/source-frame mix-up, ×1.9 for the GRB) still
passed: smallest p 0.0026 (χ² of tau.grb090510_lat), then 0.016 and 0.025 (Mkn 501). A
coarser error (a sign, a missing κ_S or (1+z)² factor) moves the ranks much more; a subtle
one needs more simulations or boosted statistics than this test can afford.
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from scipy import stats

import bayeslag  # noqa: F401  (float64)
from bayeslag.inference import sample_batch
from bayeslag.likelihood import EventData
from bayeslag.numpyro_models import build_model, interpolated_data
from bayeslag.physics import intrinsic_mu
from bayeslag.priors import parse_priors
from bayeslag.simulate import simulate

from conftest import GRB, MKN, PKS
from conftest import KS_P_MIN as P_MIN

SOURCES = (GRB, MKN, PKS)
LAM_SD = 10.0  # s/TeV
#: class → (sd of the mean's normal prior, median of the scale's lognormal prior) [s/TeV]
HYPER = {"grb": (2.0, 1.0), "agn_flare": (20.0, 10.0)}
SCALE_LOG_SD = 0.5
PRIORS = {
    "lambda": {"dist": "normal", "loc": 0.0, "scale": LAM_SD},
    "intrinsic": {"mode": "hierarchical", "population": {
        cls: {"mean": {"dist": "normal", "loc": 0.0, "scale": m_sd},
              "scale": {"dist": "lognormal", "loc": math.log(s_med), "scale": SCALE_LOG_SD}}
        for cls, (m_sd, s_med) in HYPER.items()}},
}
SEED = 1804
NUM_SIMS = 100
NUM_WARMUP, NUM_DRAWS, THIN = 400, 500, 10
BINS = 10


def _chi2_uniform(ranks, num_ranks, bins):
    """Pearson χ² p-value of ranks in {0..num_ranks−1} against uniform, ``bins`` equal bins."""
    assert num_ranks % bins == 0
    counts = np.bincount(np.asarray(ranks) * bins // num_ranks, minlength=bins)
    return stats.chisquare(counts).pvalue


def _prior_draws(rng, model, num):
    """Prior draws for ``num`` simulations: λ, per class mean and scale, then τ_S; and the
    total lags μ_S = λκ_S + μ_int,S (the ``lag_mu`` sites). Also the prior sd of each."""
    s2 = SCALE_LOG_SD**2
    truth = {"lam": rng.normal(0.0, LAM_SD, num)}
    sd = {"lam": LAM_SD}
    for cls, (m_sd, s_med) in HYPER.items():
        truth[f"tau_mean.{cls}"] = rng.normal(0.0, m_sd, num)
        truth[f"tau_scale.{cls}"] = rng.lognormal(math.log(s_med), SCALE_LOG_SD, num)
        sd[f"tau_mean.{cls}"] = m_sd
        sd[f"tau_scale.{cls}"] = s_med * math.sqrt((math.exp(s2) - 1) * math.exp(s2))
    kappas = np.asarray(model.kappas({}, model.data_kappas()))
    for j, (name, cls) in enumerate(zip(SOURCES, model.source_classes, strict=True)):
        truth[f"tau.{name}"] = rng.normal(truth[f"tau_mean.{cls}"], truth[f"tau_scale.{cls}"])
        m_sd, s_med = HYPER[cls]
        sd[f"tau.{name}"] = math.sqrt(m_sd**2 + s_med**2 * math.exp(2 * s2))
        f = float(intrinsic_mu(1.0, model.sources[j].redshift, model.order))
        truth[f"lag_mu.{name}"] = truth["lam"] * kappas[j] + f * truth[f"tau.{name}"]
        sd[f"lag_mu.{name}"] = math.hypot(LAM_SD * kappas[j], f * sd[f"tau.{name}"])
    return truth, sd


# slow: 300 simulations, 300 interpolants and 100 NUTS chains, ~3.5 min of CPU
# (8.5 min wall at load average 5-14 on 2 shared cores)
@pytest.mark.slow
def test_sbc_hierarchical_intrinsic():
    """Ranks of λ, the class hyperparameters, τ_S and μ_S: χ² (10 bins) and KS, p > 1e-3.

    Seed 1804: prior draws from numpy ``default_rng(1804)`` (in the order of
    :func:`_prior_draws`), events of simulation i and source j from ``simulate`` seed
    1804000 + 10 i + j, NUTS keys from ``rng_key=1804``.
    """
    model = build_model("JP", list(SOURCES), parse_priors(PRIORS, "test"))
    assert model.aligned and model.source_classes == ("grb", "agn_flare", "agn_flare")
    truth, prior_sd = _prior_draws(np.random.default_rng(SEED), model, NUM_SIMS)

    start = time.perf_counter()
    datas, errors = [], []
    for i in range(NUM_SIMS):
        events = []
        for j, name in enumerate(SOURCES):
            batch = simulate(SEED * 1000 + 10 * i + j, name, "JP", float(truth["lam"][i]),
                             intrinsic_lag=float(truth[f"tau.{name}"][i]))
            events.append(EventData(batch.time[0], batch.energy[0], batch.mask[0]))
        data, infos = interpolated_data(model, model.data(events))
        errors.append([(info["max_error"], info["unresolved"]) for info in infos])
        datas.append(data)
    prepared = time.perf_counter()
    shapes = {tuple(len(interp.nodes) for interp in d.interpolants) for d in datas}
    samples, diverging = sample_batch(model, datas, rng_key=SEED, num_warmup=NUM_WARMUP,
                                      num_samples=NUM_DRAWS, target_accept_prob=0.95)
    sampled = time.perf_counter()
    draws = {**samples, **model.derived_draws(samples)}

    keep = NUM_DRAWS // THIN - 1  # L = 49 draws: 50 ranks, a multiple of the bins
    num_ranks = keep + 1
    u = np.random.default_rng(SEED + 1).uniform(size=(len(truth), NUM_SIMS))
    results = {}
    for k, (name, value) in enumerate(truth.items()):
        post = np.asarray(draws[name])[:, ::THIN][:, :keep]
        ranks = np.sum(post < value[:, None], axis=1)
        results[name] = (_chi2_uniform(ranks, num_ranks, BINS),
                         stats.kstest((ranks + u[k]) / num_ranks, "uniform").pvalue,
                         float(np.mean(np.std(draws[name], axis=1)) / prior_sd[name]))
    report = {name: f"chi2 p={a:.3g}, KS p={b:.3g}, mean posterior sd / prior sd={c:.2f}"
              for name, (a, b, c) in results.items()}
    print(f"\nSBC hierarchical intrinsic lags, {NUM_SIMS} simulations, seed {SEED}, "
          f"L = {keep}: prepare {prepared - start:.0f} s, NUTS {sampled - prepared:.0f} s "
          f"({len(shapes)} interpolant shape(s): {sorted(shapes)}), divergent "
          f"{np.mean(diverging):.4f}, largest interpolant error "
          f"{max(e for row in errors for e, _ in row):.2g}, unresolved intervals "
          f"{sum(n for row in errors for _, n in row)}")
    for name, line in report.items():
        print(f"  {name}: {line}")
    failed = {name: report[name] for name, (a, b, _) in results.items()
              if not (a > P_MIN and b > P_MIN)}
    assert not failed, failed
    assert np.mean(diverging) < 0.01, float(np.mean(diverging))
