"""Per-run IRF data sets, the edge form of N_s(μ), and the coverage of the 3.84 interval."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bayeslag.irf.likelihood import (
    irf_signal_normalisation,
    irf_signal_normalisation_segments,
    segment_edge_weights,
)
from bayeslag.irf.simulate import dl3_like_setup

from conftest import PKS


def test_segment_edge_weights_telescope():
    """Shared edges merge; Σ_u D_uk F(τ_u) equals Σ_j v_jk (F(hi_j) − F(lo_j)) for any F."""
    lo = np.array([0.0, 1.0, 2.0, 5.0])
    hi = np.array([1.0, 2.0, 3.0, 6.5])
    v = np.arange(8.0).reshape(4, 2) + 1.0
    edges, d = segment_edge_weights(lo, hi, v)
    np.testing.assert_array_equal(edges, [0.0, 1.0, 2.0, 3.0, 5.0, 6.5])
    f = np.sin(edges)[:, None] * np.array([1.0, 2.0])
    ref = np.sum(v * (np.sin(hi)[:, None] - np.sin(lo)[:, None]) * np.array([1.0, 2.0]), axis=0)
    np.testing.assert_allclose(np.sum(d * f, axis=0), ref, rtol=1e-14)
    np.testing.assert_allclose(d.sum(axis=0), 0.0, atol=1e-12)


@pytest.mark.parametrize("mu", [0.0, 25.0, -300.0, 2000.0, -2000.0])
def test_edge_normalisation_equals_segment_integrals(mu):
    """N_s by antiderivatives on shared edges = N_s by tail-stable segment integrals.

    DL3-like setup (75 segments, GTI gap, 288 nodes); ±2000 s/TeV is ~1.8× the window-crossing
    μ (a shift of the whole window at 2.2 TeV); the bound 1e-12 is ~J ε × C_total / N_s.
    """
    src = dl3_like_setup(PKS).irf_source()
    a = float(irf_signal_normalisation(mu, src.model, 1))
    b = float(irf_signal_normalisation_segments(mu, src.model, 1))
    assert a > 0 and abs(a / b - 1) < 1e-12, (a, b)


@pytest.mark.slow
def test_irf_coverage_dl3_like():
    """Coverage of the IRF 3.84 interval (λ = 0 injected, 40 realisations × 2000 events).

    Seeds 500…539 (deterministic). For random seeds with true coverage 0.95 the count of
    covered intervals is Binomial(40, 0.95); requiring ≥ 34 of 40 (coverage ≥ 0.85) fails with
    probability P(X ≤ 33) = 0.34 % (scipy.stats.binom.cdf(33, 40, 0.95) = 0.0034); the upper
    side is not bounded (over-coverage is not an error of the interval's construction here).
    """
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
    from irf_coverage import coverage

    r = coverage(40, 2000, 0.0, 500)
    print(r)
    assert r["coverage"] >= 0.85, r
    assert math.isfinite(r["lambda_min_mean"])


@pytest.mark.slow
def test_per_run_real_dr1(hess_dir):
    """Per-run data sets of three DR1 runs (33790–33792), blocks templates, JP, no lag injected.

    Asserted: each run's window is its GTI, the IRF data hold exactly the run's fit-band ON
    events, the summed per-run profiles are finite at λ = 0 and ±500 s/TeV, and the combined
    search counts every run's events. The intervals are printed, not asserted (on the
    real runs they are set by the source's spectral variability, see the report of issue 13:
    several per-run minima sit at the scan edge).
    """
    import jax.numpy as jnp

    from bayeslag.building.templates import build_template
    from bayeslag.cards import load
    from bayeslag.events import read_dl3_runs, select_on_region
    from bayeslag.irf import read_run_irfs
    from bayeslag.irf.likelihood import irf_profile_function
    from bayeslag.irf.limits import irf_lag_limits
    from bayeslag.irf.runs import irf_sources_per_run
    from bayeslag.physics import kappa_star

    paths = [hess_dir / f"hess_dl3_dr1_obs_id_0{k}.fits.gz" for k in (33790, 33791, 33792)]
    runs = read_run_irfs(paths)
    ev, _ = select_on_region(read_dl3_runs(paths), 0.11)
    t = np.asarray(ev.time) + ev.meta.timeref_s
    e = np.asarray(ev.energy)
    sets = irf_sources_per_run(
        runs, t, e, fit_band=(0.5, 10.0), template_band=(0.2, 0.5),
        template_builder=lambda x, a, b, ex: build_template(x, "blocks", a, b, exposure=ex),
        spectrum_index=3.4, redshift=0.116, background_fraction=0.05, naive=False)
    assert [s.obs_id for s in sets] == [33790, 33791, 33792]
    for r, s in zip(runs, sets, strict=True):
        assert s.source.card.t_min == r.gti[0, 0] - r.tstart
        assert s.source.card.t_max == r.gti[-1, 1] - r.tstart
        inside = (t >= r.gti[0, 0]) & (t <= r.gti[-1, 1]) & (e >= 0.5) & (e <= 10.0)
        assert int(np.sum(np.asarray(s.data.mask))) == int(np.sum(inside))
    k = float(kappa_star(0.116, load("JP")))
    fns = [irf_profile_function(s.data, s.source.model, 1) for s in sets]
    comb = irf_lag_limits([(s.data, s.source) for s in sets], "JP")
    per = [irf_lag_limits([(s.data, s.source)], "JP") for s in sets]
    for lam in (0.0, 500.0, -500.0):
        total = sum(float(f(jnp.asarray(lam * k))) for f in fns)
        assert np.isfinite(total)
    assert comb["num_events"] == sum(p["num_events"] for p in per)
    for s, p in zip(sets, per, strict=True):
        print(s.obs_id, p["lambda_min"], p["lambda_lim_low"], p["lambda_lim_high"])
    print("combined", comb["lambda_min"], comb["lambda_lim_low"], comb["lambda_lim_high"])
