"""The batched event simulator (bayeslag.simulate).

The reference distributions are written here with scipy, independently of bayeslag.sources:
truncated normals (scipy.special.ndtr, scipy.stats.truncnorm), the power-law CDF in closed
form, uniform for backgrounds; delays come from bayeslag.physics.delay (the one delay function,
tested in the physics tests). Every statistical check states its seed. KS tests use the
threshold p > 1e-3, so a correct simulator fails a given check for 0.1 % of seeds; the checks
with a 4-standard-error band fail for 6e-5 of seeds (two-sided normal tail).
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import integrate, special, stats

import bayeslag.simulate as sim
from bayeslag._internal.jaxtools import as_key
from bayeslag.cards import load
from bayeslag.physics import delay, kappa_star, lambda_planck
from bayeslag.simulate import SimulatedBatch, simulate
from bayeslag.sources import load_source

from conftest import KS_P_MIN

Z_MAX = 4.0  # |z| < 4: false-failure rate 6e-5 per check

MKN = load_source("mkn501_magic2005")
LAT = load_source("grb090510_lat")
MKN_MU, MKN_SIGMA = 2004.9, 221.51  # the Mkn 501 card's pulse (issue table)


def power_law_cdf(energy, index, e_min, e_max):
    """CDF of E^-index on [e_min, e_max] in closed form (index ≠ 1)."""
    b = 1.0 - index
    return (np.asarray(energy) ** b - e_min ** b) / (e_max ** b - e_min ** b)


def gaussians_cdf(means, sigmas, amplitudes):
    """Unnormalised ∫_{-∞}^t Σ a exp(−(t−μ)²/2σ²) with scipy's ndtr."""
    def cdf(t):
        t = np.asarray(t, dtype=np.float64)[..., None]
        return np.sum(np.asarray(amplitudes) * np.asarray(sigmas)
                      * special.ndtr((t - np.asarray(means)) / np.asarray(sigmas)), axis=-1)
    return cdf


def conditional_pit(time, energy, card, lam, kappa, order, cdf):
    """Probability integral transform of t given E: C(t − Δt(E)) restricted to the window."""
    dt = np.asarray(delay(jnp.asarray(energy), lam, kappa, order, card.e_ref))
    lo, hi = cdf(card.t_min - dt), cdf(card.t_max - dt)
    return (cdf(time - dt) - lo) / (hi - lo)


def energy_marginal_cdf(card, index, lam, kappa, order, cdf, num=20001):
    """CDF of the observed signal energy: ∝ ∫ Γ(E) [C(t_max − Δt) − C(t_min − Δt)] dE.

    Cumulative Simpson on a log-energy grid of 20 001 points: error ≪ 1e-6, far below the
    KS resolution of ~1e-2.
    """
    log_e = np.linspace(math.log(card.e_min), math.log(card.e_max), num)
    energy = np.exp(log_e)
    dt = np.asarray(delay(jnp.asarray(energy), lam, kappa, order, card.e_ref))
    density = energy ** -index * (cdf(card.t_max - dt) - cdf(card.t_min - dt)) * energy
    cum = integrate.cumulative_simpson(density, x=log_e, initial=0.0)
    cum /= cum[-1]
    return lambda e: np.interp(np.log(e), log_e, cum)


def band_mean_time(card, index, lam, kappa, order, e_lo, e_hi):
    """E[t | e_lo < E < e_hi] of the Mkn 501 signal inside the window (exact).

    Inner integral over t in closed form (truncated-normal mass and first moment), outer over
    E by scipy quad: ∫ Γ M1 dE / ∫ Γ m dE.
    """
    def parts(e):
        shift = MKN_MU + float(delay(e, lam, kappa, order, card.e_ref))
        a = (card.t_min - shift) / MKN_SIGMA
        b = (card.t_max - shift) / MKN_SIGMA
        mass = special.ndtr(b) - special.ndtr(a)
        phi = stats.norm.pdf
        return mass, shift * mass + MKN_SIGMA * (phi(a) - phi(b))

    opts = dict(epsabs=0.0, epsrel=1e-10, limit=200)
    m0 = integrate.quad(lambda e: e ** -index * parts(e)[0], e_lo, e_hi, **opts)[0]
    m1 = integrate.quad(lambda e: e ** -index * parts(e)[1], e_lo, e_hi, **opts)[0]
    return m1 / m0


# ----------------------------------------------------------------------------------------------
# fixtures: one simulation per configuration, shared by the tests that read it


@pytest.fixture(scope="module")
def mkn_nolag() -> SimulatedBatch:
    """Mkn 501 at λ = 0, boosted ×10, one realisation, seed 20240601."""
    return simulate(20240601, "mkn501_magic2005", "JP", 0.0, boost=10)


@pytest.fixture(scope="module")
def mkn_lag() -> SimulatedBatch:
    """Mkn 501 with JP λ = 2000 s/TeV, boosted ×10, one realisation, seed 20240602.

    Same shapes as ``mkn_nolag`` (the candidate count lands in the same bucket), so the
    compiled kernel is shared.
    """
    return simulate(20240602, MKN, "JP", 2000.0, boost=10)


@pytest.fixture(scope="module")
def lat_poisson() -> SimulatedBatch:
    """GRB 090510 at λ = 0, Poisson counts (mean 60), 2000 realisations, seed 20240604."""
    return simulate(20240604, "grb090510_lat", "JP", 0.0, num_realizations=2000,
                    mode="poisson")


# ----------------------------------------------------------------------------------------------
# counts and structure


def test_fixed_mode_exact_counts(mkn_nolag):
    b = mkn_nolag
    assert b.time.shape == (1, 14910) and b.mask.all()
    assert b.counts.tolist() == [14910]
    assert b.component_names == ("signal", "baseline")
    assert set(np.unique(b.component)) == {0, 1}
    assert (b.time >= MKN.t_min).all() and (b.time <= MKN.t_max).all()
    assert (b.energy >= MKN.e_min).all() and (b.energy <= MKN.e_max).all()
    assert (b.source, b.model, b.lam, b.order, b.boost, b.mode, b.seed) == \
        ("mkn501_magic2005", "JP", 0.0, 1, 10.0, "fixed", 20240601)
    assert b.kappa == pytest.approx(float(kappa_star(0.034, load("JP"))), rel=1e-15)
    assert not b.time.flags.writeable


def test_class_fractions(mkn_nolag):
    """The number of signal events is Binomial(14910, 0.145): within 4 standard deviations."""
    n = mkn_nolag.num_slots
    num_signal = int((mkn_nolag.component == 0).sum())
    w = MKN.signal_fraction
    assert abs(num_signal - n * w) < Z_MAX * math.sqrt(n * w * (1 - w))


def test_poisson_counts(lat_poisson):
    """Counts ~ Poisson(60): sample mean and variance over 2000 realisations within 4 SE.

    SE of the mean sqrt(60/2000) = 0.17; SE of the sample variance
    sqrt(2·60²/1999 + 60/2000) = 1.9 (Poisson: μ4 − σ⁴ = 2μ² + μ).
    """
    counts = lat_poisson.counts
    assert abs(counts.mean() - 60) < Z_MAX * math.sqrt(60 / 2000)
    assert abs(counts.var(ddof=1) - 60) < Z_MAX * math.sqrt(2 * 60 ** 2 / 1999 + 60 / 2000)
    assert lat_poisson.num_slots % sim.PAD_MULTIPLE == 0
    assert lat_poisson.num_slots >= counts.max()
    # padding last: the mask of every row is a prefix
    slots = np.arange(lat_poisson.num_slots)
    assert (lat_poisson.mask == (slots[None, :] < counts[:, None])).all()
    pad = ~lat_poisson.mask
    assert (lat_poisson.component[pad] == -1).all()
    assert (lat_poisson.time[pad] == LAT.t_max).all()
    assert (lat_poisson.energy[pad] == LAT.e_min).all()


def test_no_background_card_is_signal_only(lat_poisson):
    assert set(np.unique(lat_poisson.component[lat_poisson.mask])) == {0}
    assert lat_poisson.component_names == ("signal",)


# ----------------------------------------------------------------------------------------------
# distributions at λ = 0


def test_mkn501_signal_energy_ks(mkn_nolag):
    """Signal energies (component 0) against E^-2.4 on [0.15, 12] TeV; seed 20240601."""
    e = mkn_nolag.energy[mkn_nolag.component == 0]
    assert stats.kstest(e, lambda x: power_law_cdf(x, 2.4, 0.15, 12.0)).pvalue > KS_P_MIN


def test_mkn501_signal_time_ks(mkn_nolag):
    """Signal times against the Gaussian pulse restricted to [0, 2750] s (scipy truncnorm)."""
    t = mkn_nolag.time[mkn_nolag.component == 0]
    ref = stats.truncnorm((0.0 - MKN_MU) / MKN_SIGMA, (2750.0 - MKN_MU) / MKN_SIGMA,
                          loc=MKN_MU, scale=MKN_SIGMA)
    assert stats.kstest(t, ref.cdf).pvalue > KS_P_MIN


def test_mkn501_background_flat_and_its_spectrum(mkn_nolag):
    """Baseline events: uniform on the window, energies E^-2.7; seed 20240601."""
    bg = mkn_nolag.component == 1
    assert stats.kstest(mkn_nolag.time[bg], stats.uniform(0.0, 2750.0).cdf).pvalue > KS_P_MIN
    assert stats.kstest(mkn_nolag.energy[bg],
                        lambda x: power_law_cdf(x, 2.7, 0.15, 12.0)).pvalue > KS_P_MIN


def test_grb090510_pulses_ks(lat_poisson):
    """120 000 pooled events against the two-pulse template on [0.5, 1.45] s and E^-1.6.

    Seed 20240604; KS p > 1e-3 each.
    """
    ok = lat_poisson.mask
    cdf = gaussians_cdf((0.80, 0.95), (0.05, 0.15), (1.0, 0.8))
    lo, hi = cdf(0.5), cdf(1.45)
    assert stats.kstest(lat_poisson.time[ok], lambda t: (cdf(t) - lo) / (hi - lo)).pvalue \
        > KS_P_MIN
    assert stats.kstest(lat_poisson.energy[ok],
                        lambda x: power_law_cdf(x, 1.6, 1e-4, 0.031)).pvalue > KS_P_MIN


@pytest.mark.slow
@pytest.mark.parametrize("name", ["pks2155_hess2006", "grb190114c_magic"])
def test_other_templates_ks_slow(name):
    """PKS 2155-304 (asymmetric pulses) and GRB 190114C (power-law decay) at λ = 0.

    Signal times against the template's closed-form CDF on the window (the templates' own
    antiderivatives are checked against quad in test_sources), energies against the power
    law; seed 20240605, boost 2, 5 realisations pooled.
    """
    card = load_source(name)
    b = simulate(20240605, card, "JP", 0.0, boost=2, num_realizations=5)
    sig = b.component == 0
    f = card.template.antiderivative
    lo, hi = float(f(card.t_min)), float(f(card.t_max))
    cdf = jax.jit(lambda t: (f(t) - lo) / (hi - lo))
    assert stats.kstest(b.time[sig], lambda t: np.asarray(cdf(jnp.asarray(t)))).pvalue \
        > KS_P_MIN
    index = card.spectrum.index
    assert stats.kstest(b.energy[sig], lambda x: power_law_cdf(x, index, card.e_min,
                                                               card.e_max)).pvalue > KS_P_MIN
    bg = b.component == 1
    assert stats.kstest(b.time[bg], stats.uniform(card.t_min, card.t_max - card.t_min).cdf
                        ).pvalue > KS_P_MIN


# ----------------------------------------------------------------------------------------------
# the injected lag


def test_lag_shifts_high_energy_mean_time(mkn_lag):
    """Mean time of E > 2 TeV minus E < 0.3 TeV signal events = predicted, within 4 SE.

    Mkn 501, JP, λ = 2000 s/TeV (κ_* = 0.0343: Δt ≈ 69 s per TeV), seed 20240602, ~2160
    signal events. The prediction integrates the delayed pulse over each band and the window
    exactly (band_mean_time; the window edge is ≥ 2.2 σ from the delayed high-energy pulse and
    moves its mean by ~9 s). SE from the sample variances of the two bands. The test has
    power: the predicted difference is > 4 SE from zero.
    """
    b = mkn_lag
    assert b.num_slots == 14910 and b.lam == 2000.0
    sig = b.component == 0
    t, e = b.time[sig], b.energy[sig]
    high, low = t[e > 2.0], t[e < 0.3]
    observed = high.mean() - low.mean()
    se = math.sqrt(high.var(ddof=1) / high.size + low.var(ddof=1) / low.size)
    predicted = (band_mean_time(MKN, 2.4, b.lam, b.kappa, 1, 2.0, 12.0)
                 - band_mean_time(MKN, 2.4, b.lam, b.kappa, 1, 0.15, 0.3))
    assert abs(observed - predicted) < Z_MAX * se
    assert predicted > Z_MAX * se  # a missing lag would fail
    # Without the window the prediction would be the mean Δt difference of the bands, λ κ_*
    # times the difference of their mean energies under E^-2.4 (closed form). The window end
    # can only remove late (high-energy, most delayed) events, so the prediction lies below
    # that, by 11 % here (the 12 TeV photons are delayed by 820 s, past t_max).
    def mean_energy(lo, hi):
        return ((lo ** -0.4 - hi ** -0.4) / 0.4) / ((lo ** -1.4 - hi ** -1.4) / 1.4)

    mean_delay = b.lam * b.kappa * (mean_energy(2.0, 12.0) - mean_energy(0.15, 0.3))
    assert 0.8 * mean_delay < predicted < mean_delay


def test_lag_conditional_time_distribution(mkn_lag):
    """Given E, t − Δt(E) follows the pulse restricted to the shifted window (PIT uniform).

    Exact check of the joint density Γ(E) C(t − Δt(E)) on the window at any λ; seed 20240602,
    KS p > 1e-3.
    """
    b = mkn_lag
    sig = b.component == 0
    cdf = gaussians_cdf((MKN_MU,), (MKN_SIGMA,), (1.0,))
    u = conditional_pit(b.time[sig], b.energy[sig], MKN, b.lam, b.kappa, 1, cdf)
    assert stats.kstest(u, "uniform").pvalue > KS_P_MIN


def test_lag_leaves_background_flat(mkn_lag):
    bg = mkn_lag.component == 1
    assert stats.kstest(mkn_lag.time[bg], stats.uniform(0.0, 2750.0).cdf).pvalue > KS_P_MIN


def test_order_two_lag():
    """JP2 (I = 2), λ = 1000 s/TeV²: Δt = λ κ_2 (3/2) E² (209 s at 2 TeV) pushes E ≳ 3 TeV
    out of the window.

    Seed 20240603, boost 10. Checks: the conditional time PIT, the observed energy marginal
    Γ(E) × window mass (which loses the high energies), and the band-mean shift (4 SE).
    """
    lam = 1000.0
    b = simulate(20240603, MKN, "JP2", lam, boost=10)
    assert b.order == 2 and b.model == "JP2"
    assert b.kappa == pytest.approx(float(kappa_star(0.034, load("JP2"))), rel=1e-15)
    sig = b.component == 0
    t, e = b.time[sig], b.energy[sig]
    cdf = gaussians_cdf((MKN_MU,), (MKN_SIGMA,), (1.0,))
    assert stats.kstest(conditional_pit(t, e, MKN, lam, b.kappa, 2, cdf), "uniform").pvalue \
        > KS_P_MIN
    marginal = energy_marginal_cdf(MKN, 2.4, lam, b.kappa, 2, cdf)
    assert stats.kstest(e, marginal).pvalue > KS_P_MIN
    band = (1.0, 2.5)
    high, low = t[(e > band[0]) & (e < band[1])], t[e < 0.3]
    observed = high.mean() - low.mean()
    se = math.sqrt(high.var(ddof=1) / high.size + low.var(ddof=1) / low.size)
    predicted = (band_mean_time(MKN, 2.4, lam, b.kappa, 2, *band)
                 - band_mean_time(MKN, 2.4, lam, b.kappa, 2, 0.15, 0.3))
    assert abs(observed - predicted) < Z_MAX * se
    assert predicted > Z_MAX * se


@pytest.mark.slow
def test_shortfall_is_redrawn_exactly(monkeypatch):
    """Too few candidates on the first attempt: short realisations are redrawn, still exact.

    GRB 090510, JP at Λ = E_P (λ = 34.6 s/TeV, Δt up to 1.07 s on a 0.95 s window), 300
    realisations of 60 events, seed 20240606; the candidate count is forced to 40 < 60 so
    every realisation needs the redraw (80 candidates). Checks: exact counts, the conditional
    time PIT and the energy marginal (KS p > 1e-3 each).
    """
    monkeypatch.setattr(sim, "_num_candidates", lambda n, p: 40)
    lam = lambda_planck(1)
    b = simulate(20240606, LAT, "JP", lam, num_realizations=300)
    assert (b.counts == 60).all() and (b.component == 0).all()
    assert (b.time >= 0.5).all() and (b.time <= 1.45).all()
    cdf = gaussians_cdf((0.80, 0.95), (0.05, 0.15), (1.0, 0.8))
    t, e = b.time.ravel(), b.energy.ravel()
    assert stats.kstest(conditional_pit(t, e, LAT, lam, b.kappa, 1, cdf), "uniform").pvalue \
        > KS_P_MIN
    assert stats.kstest(e, energy_marginal_cdf(LAT, 1.6, lam, b.kappa, 1, cdf)).pvalue \
        > KS_P_MIN


def test_shortfall_loop_redraws_only_short_realisations(monkeypatch):
    """The host loop (fast, a stand-in kernel): short rows are redrawn with the next attempt
    index and twice the candidates; the other rows are kept."""
    calls = []

    def fake_kernel(keys, counts, attempt, model, lam, kappa, *, order, num_slots,
                    num_candidates, background_sizes, batch_size):
        attempt = int(attempt)
        calls.append((len(counts), attempt, num_candidates, background_sizes))
        rows = len(counts)
        value = np.full((rows, num_slots), float(attempt))
        comp = np.zeros((rows, num_slots), np.int32)
        enough = np.ones(rows, bool)
        if attempt == 0:
            enough[1::2] = False  # odd realisations come up short once
        return value, value + 1.0, comp, enough

    monkeypatch.setattr(sim, "_simulate_batch", fake_kernel)
    b = simulate(1, "mkn501_magic2005", "JP", 0.0, num_realizations=5)
    assert [c[:2] for c in calls] == [(5, 0), (2, 1)]
    assert calls[1][2] == sim._bucket(2 * calls[0][2])
    assert calls[1][3] == tuple(sim._bucket(2 * n) for n in calls[0][3])
    assert (b.time[0::2] == 0.0).all() and (b.time[1::2] == 1.0).all()


# ----------------------------------------------------------------------------------------------
# reproducibility and compiled-code reuse


def test_seed_reproduces_bit_for_bit(mkn_nolag):
    traces = sim._TRACE_COUNT
    again = simulate(20240601, "mkn501_magic2005", "JP", 0.0, boost=10)
    assert np.array_equal(again.time, mkn_nolag.time)
    assert np.array_equal(again.energy, mkn_nolag.energy)
    assert np.array_equal(again.component, mkn_nolag.component)
    assert again.description == mkn_nolag.description
    # a typed key and raw key data give the same stream as the int seed
    typed = simulate(jax.random.key(20240601), MKN, "JP", 0.0, boost=10)
    raw = simulate(jax.random.PRNGKey(20240601), MKN, "JP", 0.0, boost=10)
    assert np.array_equal(typed.time, mkn_nolag.time) and np.array_equal(raw.time, typed.time)
    other = simulate(20240600, "mkn501_magic2005", "JP", 0.0, boost=10)
    assert not np.array_equal(other.time, mkn_nolag.time)
    assert other.description == mkn_nolag.description  # seed-independent
    assert sim._TRACE_COUNT == traces  # same shapes: the compiled kernel was reused


@pytest.mark.slow
def test_realisation_does_not_depend_on_batch_size():
    """Realisation i uses fold_in(key, i): the first 3 of 5 equal a run of 3 (fixed mode),
    and vmapped chunks (the accelerator path) give the scan's numbers."""
    three = simulate(7, LAT, "JP", 10.0, num_realizations=3)
    five = simulate(7, LAT, "JP", 10.0, num_realizations=5)
    assert np.array_equal(three.time, five.time[:3])
    assert np.array_equal(three.energy, five.energy[:3])
    key = as_key(7)
    keys = sim._realization_keys(key, jnp.arange(4))
    model, counts = LAT.model(), jnp.full(4, 60, jnp.int32)
    args = (keys, counts, jnp.int32(0), model, jnp.float64(10.0), jnp.float64(1.0))
    static = dict(order=1, num_slots=60, num_candidates=128, background_sizes=())
    scan = sim._simulate_batch(*args, batch_size=None, **static)
    chunks = sim._simulate_batch(*args, batch_size=3, **static)
    for a, c in zip(scan, chunks, strict=True):
        assert np.array_equal(np.asarray(a), np.asarray(c))


# ----------------------------------------------------------------------------------------------
# event lists


def test_event_list_and_to_event_list(lat_poisson):
    from bayeslag.events import EventList

    b = lat_poisson
    el = b.event_list(3)
    assert isinstance(el, EventList)
    assert len(el) == b.counts[3]
    assert np.all(np.diff(el.time) >= 0)  # sorted by time
    assert np.array_equal(np.sort(el.time), np.sort(b.time[3][b.mask[3]]))
    assert el.meta.origin == "simulated" and el.meta.source == "grb090510_lat"
    assert el.meta.instrument == "Fermi-LAT" and b.description in el.meta.notes
    assert np.array_equal(b.event_list(-1).time, b.event_list(b.num_realizations - 1).time)
    everything = b.to_event_list()
    assert len(everything) == b.counts.sum()
    assert everything.num_realizations == b.num_realizations
    assert np.array_equal(np.bincount(everything.realization), b.counts)
    for i in (0, 3, 1999):
        part = everything.split_realizations()[i]
        assert np.array_equal(part.time, b.event_list(i).time)
        assert np.array_equal(part.energy, b.event_list(i).energy)
    with pytest.raises(IndexError, match="out of range"):
        b.event_list(2000)


# ----------------------------------------------------------------------------------------------
# bad input


@pytest.mark.parametrize("kwargs, message", [
    (dict(mode="bogus"), "mode must be 'fixed' or 'poisson'"),
    (dict(num_realizations=0), "num_realizations must be a positive integer"),
    (dict(boost=-1.0), "boost must be a positive number"),
])
def test_bad_arguments(kwargs, message):
    with pytest.raises(ValueError, match=message):
        simulate(0, LAT, "JP", 0.0, **kwargs)


def test_lag_without_model():
    with pytest.raises(ValueError, match="needs a dispersion model"):
        simulate(0, LAT, None, 1.0)


def test_unknown_names():
    with pytest.raises(KeyError, match="unknown source 'vega'"):
        simulate(0, "vega", "JP", 0.0)
    with pytest.raises(KeyError, match="unknown model 'JP7'"):
        simulate(0, LAT, "JP7", 0.0)
