"""λ-only models on the μ interpolant of L_S (issue 15): the same posterior and ln Z as exact.

The λ-only likelihood of a source depends on λ only through μ = λκ_S, so
:func:`bayeslag.numpyro_models.prepared_data` (``likelihood="auto"``) evaluates it on the
interpolant of :func:`interpolated_data`: error ≤ DEFAULT_TOL = 1e-3 in −2 ln L near the
minimum (checked on every node interval when it is built; dense checks in test_intrinsic.py).
That bounds the error of ln L by 5e-4 where the posterior lives, hence of ln Z and of any
posterior expectation by a factor e^±5e-4 — far below Monte Carlo errors.

References: the exact path of the same model (the per-event likelihood, itself checked against
brute force and the NumPy reference), by deterministic quadrature (agreement within 1e-3 in
ln Z: the bound above with margin for the tails where the interpolant's error is allowed to
grow) and by NUTS and bridge sampling with seeds 3 and 5 (4-σ Monte Carlo bounds: false-failure
rate ≈ 6e-5 per comparison).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import bayeslag  # noqa: F401  (float64)
from bayeslag.evidence import log_evidence
from bayeslag.inference import sample
from bayeslag.numpyro_models import build_model, prepared_data
from bayeslag.numpyro_models.interpolant import DEFAULT_TOL, InterpolantError
from bayeslag.priors import parse_priors

from conftest import FAST_NUTS, GRB, GRB19, NSIG, simulated_events


@pytest.fixture(scope="module")
def two_sources():
    return [simulated_events(GRB, 31, 6.0), simulated_events(GRB19, 31, 6.0)]


@pytest.mark.slow  # 10–14 s each; run by .ci/run (test_auto_policy stays in the default run)
@pytest.mark.parametrize(("card", "names"), [("JP", (GRB,)), ("DSR2", (GRB, GRB19))])
def test_quadrature_evidence_equal_exact(two_sources, card, names):
    model = build_model(card, list(names))
    exact = model.data(two_sources[:len(names)])
    fast, infos = prepared_data(model, exact)
    assert fast.interpolants is not None and all(i is not None for i in infos)
    assert all(i["max_error"] <= DEFAULT_TOL for i in infos)
    z_exact = log_evidence(model, exact)
    z_fast = log_evidence(model, fast)
    assert abs(z_fast.log_evidence - z_exact.log_evidence) <= 1e-3, (
        z_fast.log_evidence, z_exact.log_evidence)


@pytest.mark.slow  # ~10 s of NUTS and bridge twice; run by .ci/run
def test_nuts_and_bridge_equal_exact(grb_lag6):
    """Same posterior mean and sd of λ (4 σ of the combined MCSE) and ln Z (bridge)."""
    model = build_model("JP", [GRB])
    exact = model.data([grb_lag6])
    fast, _ = prepared_data(model, exact, "interpolated")
    runs = {}
    for label, data in (("exact", exact), ("fast", fast)):
        tree = sample(model, data, rng_key=3, pointwise="source", **FAST_NUTS)
        lam = np.asarray(tree["posterior"]["lam"]).reshape(-1)
        z = log_evidence(model, data, "bridge", posterior=tree, rng_key=5)
        runs[label] = (lam, z)
    (le, ze), (lf, zf) = runs["exact"], runs["fast"]
    # MCSE of the mean from the draws' spread (ESS ≥ 100 of 200 draws seen: use 50 to be safe)
    se = math.hypot(le.std(), lf.std()) / math.sqrt(50)
    assert abs(le.mean() - lf.mean()) <= NSIG * se
    assert lf.std() == pytest.approx(le.std(), rel=0.35)  # sd of a sd with ESS 50: ~10 %
    err = math.hypot(ze.log_evidence_error, zf.log_evidence_error)
    assert abs(ze.log_evidence - zf.log_evidence) <= NSIG * err + 1e-3


def test_auto_policy():
    """auto interpolates λ-only and fixed-profile sources; sampled κ_S or nuisances stay
    exact; exact never interpolates; interpolated refuses a sampled card parameter."""
    data_events = [simulated_events(GRB, 31, 6.0)]
    model = build_model("JP", [GRB])
    data = model.data(data_events)
    assert prepared_data(model, data, "exact") == (data, None)
    sampled = build_model("DSR", [GRB], parse_priors(
        {"parameters": {"eta3": {"dist": "uniform", "low": 0.0, "high": 2.0}}}, "test"))
    assert prepared_data(sampled, sampled.data(data_events))[1] is None
    with pytest.raises(ValueError, match="card parameters fixed"):
        prepared_data(sampled, sampled.data(data_events), "interpolated")
    nuisance = build_model("JP", [GRB], parse_priors(
        {"nuisance": {GRB: {"spectrum.index": {"dist": "normal", "loc": 1.6,
                                               "scale": 0.2}}}}, "test"))
    assert prepared_data(nuisance, nuisance.data(data_events))[1] is None
    with pytest.raises(ValueError, match="likelihood must be one of"):
        prepared_data(model, data, "fast")
    # a prior reaching lags that push every photon out of the window (Λ down to 1e10 GeV):
    # the interpolant cannot be built there; auto falls back to exact, interpolated refuses
    far = build_model("JP", [GRB], parse_priors(
        {"lambda": {"dist": "loguniform_scale", "Lambda_min_GeV": 1e10,
                    "Lambda_max_GeV": 1e25}}, "test"))
    far_data = far.data(data_events)
    assert prepared_data(far, far_data) == (far_data, None)
    with pytest.raises(InterpolantError):
        prepared_data(far, far_data, "interpolated")


@pytest.mark.slow  # ~24 s (three cards, exact and shared quadrature); run by .ci/run
def test_cards_share_one_interpolant_per_source(two_sources):
    """prepared_data_many: one interpolant per source over the union of the cards' μ ranges,
    serving every card; ln Z by quadrature as on each card's own interpolant (1e-3)."""
    from bayeslag.numpyro_models import prepared_data_many

    cards = ["JP", "DSR1", "DSR2"]
    models = [build_model(c, [GRB, GRB19]) for c in cards]
    shared = prepared_data_many(models, [m.data(two_sources) for m in models])
    first = shared[0][0].interpolants
    assert all(d.interpolants is first for d, _ in shared)
    for m, (d, infos) in zip(models, shared, strict=True):
        for (lo, hi), info in zip(m.mu_ranges(), infos, strict=True):
            a, b = info["mu_range"]
            assert a <= lo and hi <= b  # covers this card's range
        own, _ = prepared_data(m, m.data(two_sources))
        assert abs(log_evidence(m, d).log_evidence - log_evidence(m, own).log_evidence) <= 1e-3
