"""Bridge, nested and Laplace evidences of a 6-D nuisance model held against each other (slow).

The ``mkn`` case of ``benchmarks/bench_evidence_nuisance.py``: Mkn 501 at standard statistics
(1491 events, JP, λ = 0 injected, simulation seed 2027), λ ~ normal(0, 40²) s/TeV and five
nuisance parameters centred on the card values (spectral index, pulse centre and width,
baseline fraction and index).

Criterion (the benchmark's): for every pair, |Δ ln Z| ≤ 4 × the combined stated error, plus
Laplace's leading neglected series term |c₂| for a pair with Laplace (which has no Monte Carlo
error); and |Δ ln Z| ≤ 0.2 nat.

False-failure rate: nested sampling with 1500 live points has σ ≈ √(H/n) ≈ 0.06 here
(H ≈ 5 nats), bridge σ ≈ 0.01, so a 4-σ comparison fails with probability ≈ 6e-5 (≈ 5e-3 if
bridge's error is 1.4× too small, TOOLING.md) and the 0.2-nat bound on the nested pairs is
≥ 3.3 σ (≈ 1e-3 per pair). Laplace is deterministic: its pair with bridge fails only if its
bias exceeds 4 σ_bridge + |c₂|. Seeds are fixed (NUTS 21, bridge 22, nested 23), so every run
is the same.
"""

from __future__ import annotations

import itertools
import math

import pytest

import bayeslag  # noqa: F401  (float64)
from bayeslag.evidence import log_evidence
from bayeslag.inference import sample
from bayeslag.numpyro_models import build_model
from bayeslag.priors import parse_priors

from conftest import MKN, NSIG, simulated_events

PRIORS = {
    "lambda": {"dist": "normal", "loc": 0.0, "scale": 40.0},
    "nuisance": {MKN: {
        "spectrum.index": {"dist": "normal", "loc": 2.4, "scale": 0.2},
        "template.means": {"dist": "normal", "loc": 2004.9, "scale": 50.0},
        "template.sigmas": {"dist": "lognormal", "loc": 5.4004, "scale": 0.2},
        "backgrounds.baseline.fraction": {"dist": "beta", "a": 171.0, "b": 29.0},
        "backgrounds.baseline.index": {"dist": "normal", "loc": 2.7, "scale": 0.2},
    }},
}


# slow: NUTS, nested sampling (1500 live points in 6-D) and the Laplace series compilation on
# 1491 events take a few minutes on two cores
@pytest.mark.slow
def test_mkn501_six_dimensional_bridge_nested_laplace_agree():
    """Mkn 501 6-D nuisance model: bridge (NUTS 4 × 1000 draws), nested (1500 live) and
    Laplace agree within their stated errors and 0.2 nat (module docstring)."""
    model = build_model("JP", [MKN], parse_priors(PRIORS, "test_evidence_nuisance"))
    data = model.data([simulated_events(MKN, 2027, 0.0)])
    assert sum(1 if s.size is None else s.size for s in model.sites) == 6
    dt = sample(model, data, rng_key=21, num_warmup=500, num_samples=1000, num_chains=4,
                chain_method="sequential")
    res = {"bridge": log_evidence(model, data, "bridge", posterior=dt, rng_key=22),
           "nested": log_evidence(model, data, "nested", rng_key=23, num_live=1500),
           "laplace": log_evidence(model, data, "laplace", posterior=dt)}
    assert res["nested"].details["terminated"]
    assert res["laplace"].log_evidence_error is None
    for a, b in itertools.combinations(res, 2):
        ra, rb = res[a], res[b]
        delta = abs(ra.log_evidence - rb.log_evidence)
        sig = math.hypot(ra.log_evidence_error or 0.0, rb.log_evidence_error or 0.0)
        syst = sum(abs(r.details.get("second_order_term", 0.0)) for r in (ra, rb))
        assert delta <= NSIG * sig + syst, (a, b, delta, sig, syst)
        assert delta <= 0.2, (a, b, delta)
