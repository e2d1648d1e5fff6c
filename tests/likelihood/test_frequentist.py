"""The paper's frequentist analysis (bayeslag.frequentist, bayeslag._rootfind; arXiv:2412.16048
sec. III.B): λ_min and the limits L(λ_lim) = L(λ_min) + 3.84.

References are independent of the code under test: a brute-force scan of the general-path
likelihood (``likelihood.neg2_log_likelihood``, not the fast ``profile_function`` the scans
use) on fine uniform grids with linear interpolation of the crossings, closed forms and scipy
(``brentq``, ``minimize_scalar``) for analytic profiles, and the λ ↔ Λ relation of PHYSICS.md
with H0 converted by astropy.units.

Data: one simulation of GRB 090510 (Fermi-LAT; JP, λ = 34.6 s/TeV = Λ_P for H0 = 73, boosted ×10
to 600 events; seed ``SEED``), 100 realisations, the batch of the χ² test in
tests/likelihood/test_likelihood.py (simulated once: conftest.simulated_batch). Every lag_limits
call here uses 600-slot EventData (smaller sets are masked), so the scan is compiled once per
card structure. Statistical checks state their false-failure rates.
"""

from __future__ import annotations

import math

import astropy.units as u
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.optimize import brentq, minimize_scalar

import bayeslag  # noqa: F401  (float64)
from bayeslag import frequentist as fq
from bayeslag import likelihood as lk
from bayeslag._internal.rootfind import profile_search
from bayeslag.cards import load
from bayeslag.physics import kappa_star, scale_from_lambda
from bayeslag.simulate import simulate
from bayeslag.sources import load_source

from conftest import GRB, MODELS_DIR, simulated_batch

SEED = 20260101  # realisations used: 0–4 (recovery), 1, 2 and 13 (scans)
LAM_PLANCK = 34.6  # s/TeV, Λ = E_P in JP with H0 = 73 (PHYSICS.md; the paper's 36 is H0 = 70)
E_PLANCK_GEV = 1.22089e19  # PHYSICS.md
DELTA = 3.84
CARD_TEXT = (MODELS_DIR / "sources" / f"{GRB}.toml").read_text()
H0_PER_S = (73.0 * u.km / u.s / u.Mpc).to_value(1 / u.s)


def batch():
    """100 realisations of 600 events of GRB 090510 with JP and λ = 34.6 s/TeV (the batch of
    tests/likelihood/test_likelihood.py's χ² test, simulated once: conftest.simulated_batch)."""
    return simulated_batch(GRB, SEED, LAM_PLANCK, boost=10, num_realizations=100)


def realisation(i, keep=None):
    """EventData of realisation i (600 slots); ``keep`` masks events out instead of slicing."""
    b = batch()
    mask = b.mask[i] if keep is None else b.mask[i] & keep(b.time[i], b.energy[i])
    return lk.EventData(jnp.asarray(b.time[i]), jnp.asarray(b.energy[i]), jnp.asarray(mask))


@pytest.fixture(scope="module")
def copies(tmp_path_factory):
    """GRB 090510 copies at other redshifts (same structure, so the same compiled scan):
    z = 0.034 (Mkn 501's, where κ_DSR2 < 0) and z = 0.7 (a second source for combinations)."""
    folder = tmp_path_factory.mktemp("cards")
    out = {}
    for name, z in (("grb090510_at_z0034", 0.034), ("grb090510_at_z07", 0.7)):
        text = CARD_TEXT.replace(f'name = "{GRB}"', f'name = "{name}"')
        text = text.replace("redshift = 0.903", f"redshift = {z}")
        assert name in text and f"redshift = {z}" in text
        path = folder / f"{name}.toml"
        path.write_text(text)
        out[z] = load_source(path)
    return out


# ----------------------------------------------------------------------------------------------
# the brute-force reference

_GRID_N = 2001
_L_grid = jax.jit(jax.vmap(lk.neg2_log_likelihood, (0, None, None, None, None)),
                  static_argnums=(4,))


def summed_profile(parts, order=1):
    """λ-grid ↦ Σ_S L_S(λ) by the general-path likelihood; parts = [(data, card, κ_S)]."""
    def f(lams):
        lams = jnp.asarray(lams)
        return sum(np.asarray(_L_grid(lams, d, c.model(), k, order)) for d, c, k in parts)
    return f


def scan_range(cards_kappas, order=1, span=4.0):
    """±span windows at E_max for the tightest source (PHYSICS.md lag, E_ref = 0), in λ."""
    return min(span * (c.t_max - c.t_min) / (0.5 * (order + 1) * c.e_max ** order) / abs(k)
               for c, k in cards_kappas)


def brute_force(f, lo, hi, delta=DELTA):
    """Minimum and Δ-crossings of f on [lo, hi] by grids of 2001 points.

    A coarse grid locates the global minimum; a fine grid (spacing (hi − lo)/4e6) between its
    neighbours and a parabola through the best three fine points give x_min and f_min; the
    first coarse points left and right of the minimum that reach f_min + Δ bracket each
    crossing, which a fine grid and linear interpolation locate. A side that never reaches
    f_min + Δ inside [lo, hi] is None (unbounded).
    """
    x = np.linspace(lo, hi, _GRID_N)
    y = f(x)
    i = int(np.argmin(y))
    xf = np.linspace(x[max(i - 1, 0)], x[min(i + 1, _GRID_N - 1)], _GRID_N)
    yf = f(xf)
    j = int(np.argmin(yf))
    if 0 < j < _GRID_N - 1:
        a, b, c = yf[j - 1], yf[j], yf[j + 1]
        h = xf[1] - xf[0]
        step = 0.5 * h * (a - c) / (a - 2 * b + c)
        x_min, f_min = xf[j] + step, b - 0.25 * (a - c) * step / h
    else:
        x_min, f_min = xf[j], yf[j]
    target = f_min + delta

    def crossing(k_out, k_in):
        xs = np.linspace(x[k_in], x[k_out], _GRID_N)  # from inside (below) to outside (above)
        ys = f(xs)
        m = int(np.argmax(ys >= target))
        return xs[m - 1] + (target - ys[m - 1]) * (xs[m] - xs[m - 1]) / (ys[m] - ys[m - 1])

    right = np.flatnonzero(y[i + 1:] >= target)
    left = np.flatnonzero(y[:i] >= target)
    x_high = crossing(i + 1 + right[0], i + right[0]) if right.size else None
    x_low = crossing(left[-1], left[-1] + 1) if left.size else None
    return x_min, f_min, x_low, x_high


#: Tolerances against brute_force for ~3 s/TeV half-widths. Crossings: the fine spacing
#: h ≈ 6e-5 s/TeV bounds linear interpolation by h² max|L''| / (8 |L'|) ≲ 1e-9 s/TeV, and L is
#: accurate to ~1e-10 (sums of 600 logs), i.e. ~1e-10/|L'| in λ; 1e-6 s/TeV leaves a wide
#: margin. Minimum: its location is limited by the flatness of L there, δλ ≈ w √(δL / Δ) ≈ 1e-5
#: s/TeV for δL ~ 1e-10; we allow 1e-4. f_min: 1e-8 absolute.
ATOL_CROSS = 1e-6
ATOL_MIN = 1e-4
ATOL_FMIN = 1e-8


def assert_matches(res, ref, scale=1.0):
    """LagLimits ``res`` against a brute-force tuple (λ values scaled by ``scale`` in tol)."""
    x_min, f_min, x_low, x_high = ref
    assert res.lambda_min == pytest.approx(x_min, abs=ATOL_MIN * scale)
    assert res.neg2logL_min == pytest.approx(f_min, abs=ATOL_FMIN)
    for got, want in ((res.lambda_lim_low, x_low), (res.lambda_lim_high, x_high)):
        if want is None:
            assert got is None
        else:
            assert got == pytest.approx(want, abs=ATOL_CROSS * scale)
    low = -math.inf if res.lambda_lim_low is None else res.lambda_lim_low
    high = math.inf if res.lambda_lim_high is None else res.lambda_lim_high
    assert low < res.lambda_min < high


def _kappa(card, model="JP"):
    return float(kappa_star(card.redshift, load(model)))


# ----------------------------------------------------------------------------------------------
# limits of one source against the brute-force scan

DATASETS = {
    # realisation 1, all 600 events: bounded on both sides, interval excludes λ = 0
    "full": (1, None),
    # realisation 13: the Δ-interval's left end lies between two scan-grid points and the best
    # grid point is above f_min + 3.84 (see test_profile_search_interval_narrower_than_grid_
    # spacing); the first of realisations 0–29 where lag_limits disagreed with the scan
    "realisation_13": (13, None),
    # events below 0.3 GeV only (292 of 600): the missing high-energy photons are best
    # explained by pushing them out of the window, so the minimum sits at the scan edge and
    # one side is unbounded
    "low_energy": (1, lambda t, e: e < 3e-4),
    # the three lowest-energy events: L changes by < 3.84 over the whole scan (both unbounded)
    "three_events": (1, lambda t, e: e <= np.sort(e)[2]),
}


@pytest.mark.parametrize("case", [  # the three ~10 s cases: slow, run by .ci/run (5-min bar)
    pytest.param(c, marks=pytest.mark.slow) if c in ("full", "low_energy", "realisation_13")
    else c
    for c in sorted(DATASETS)])
def test_lag_limits_match_brute_force(case):
    """lag_limits on one source (JP) against brute_force on the general-path L over the same
    λ range (±4 windows at E_max); unbounded sides must be None and say so in the notes."""
    card = load_source(GRB)
    kappa = _kappa(card)
    index, keep = DATASETS[case]
    data = realisation(index, keep)
    res = fq.lag_limits([(data, GRB)], "JP")
    width = scan_range([(card, kappa)])
    ref = brute_force(summed_profile([(data, card, kappa)]), -width, width)
    assert_matches(res, ref)
    assert res.num_events == int(np.sum(np.asarray(data.mask)))
    assert res.sources == (GRB,) and res.kappa_star == (pytest.approx(kappa, rel=1e-14),)
    if ref[2] is None:
        assert any("λ_lim,low unbounded" in n for n in res.notes)
        assert res.Lambda_limit_superluminal_GeV is None
    if ref[3] is None:
        assert any("λ_lim,high unbounded" in n for n in res.notes)
        assert res.Lambda_limit_subluminal_GeV is None
    if case == "full":  # the injected lag is found: the interval excludes λ ≤ 0
        assert res.notes == ("λ_lim,low ≥ 0: the interval excludes every superluminal λ",)
        assert not res.minimum_at_scan_edge
    if case == "three_events":  # the "unbounded" case: both sides
        assert res.lambda_lim_low is None and res.lambda_lim_high is None
        assert res.Lambda_limit_subluminal_EP is None and res.Lambda_limit_superluminal_EP is None
    if case == "low_energy":
        assert res.minimum_at_scan_edge
        assert any("edge of the scanned range" in n for n in res.notes)


def test_combined_L_is_the_sum_and_scan_range(copies):
    """Fast part of the combination: L_comb from likelihood.combined_neg2_log_likelihood equals
    L_1(λκ_1) + L_2(λκ_2) of the general path, and frequentist.lambda_grid spans ±4 windows
    at E_max of the tightest source divided by its κ_* (PHYSICS.md lag, E_ref = 0)."""
    card1, card2 = load_source(GRB), copies[0.7]
    k1, k2 = _kappa(card1), _kappa(card2)
    d1, d2 = realisation(1), realisation(2)
    f = summed_profile([(d1, card1, k1), (d2, card2, k2)])
    lams = np.array([-50.0, 0.0, 30.0, 41.0])
    comb = [float(lk.combined_neg2_log_likelihood(x, [d1, d2], [card1.model(), card2.model()],
                                                  [k1, k2], 1)) for x in lams]
    np.testing.assert_allclose(comb, f(lams), rtol=1e-13)
    grid = np.asarray(fq.lambda_grid([card1, card2], [k1, k2], 1))
    width = scan_range([(card1, k1), (card2, k2)])
    assert grid[0] == pytest.approx(-width, rel=1e-14)
    assert grid[-1] == pytest.approx(width, rel=1e-14)


@pytest.mark.slow
def test_combined_limits_match_brute_force_on_summed_L(copies):
    """lag_limits with two sources (GRB 090510 at z = 0.903 and a copy at z = 0.7, different
    realisations and κ_*) against brute_force of L_1(λκ_1) + L_2(λκ_2) (slow: the two-source
    scan compiles for ~15 s)."""
    card1, card2 = load_source(GRB), copies[0.7]
    k1, k2 = _kappa(card1), _kappa(card2)
    d1, d2 = realisation(1), realisation(2)
    res = fq.lag_limits([(d1, GRB), (d2, card2)], "JP")
    width = scan_range([(card1, k1), (card2, k2)])
    f = summed_profile([(d1, card1, k1), (d2, card2, k2)])
    assert res.sources == (GRB, card2.name) and res.num_events == 1200
    assert res.kappa_star == (pytest.approx(k1, rel=1e-14), pytest.approx(k2, rel=1e-14))
    assert_matches(res, brute_force(f, -width, width))


# ----------------------------------------------------------------------------------------------
# sign handling where κ_* < 0 (DSR2 at z = 0.034)


@pytest.mark.slow  # 10-45 s on the 2-core AMD machine: run by .ci/run (5-minute bar)
def test_dsr2_negative_kappa_swaps_limits(copies):
    """For κ_DSR2(0.034) < 0 the λ limits are the μ limits divided by κ with low and high
    swapped: checked against source_profile + lambda_result directly, against the JP result of
    the same data (κ_JP > 0), and against brute_force of L(λ κ_DSR2) in λ."""
    card = copies[0.034]
    k_dsr2, k_jp = _kappa(card, "DSR2"), _kappa(card, "JP")
    assert k_dsr2 < 0 < k_jp
    data = realisation(1)
    model = card.model()
    grid = fq.mu_grid(card, 1)
    res_mu = jax.jit(fq.source_profile, static_argnums=(2,))(data, model, 1, grid)
    mu_low, mu_min, mu_high = (float(res_mu.x_low), float(res_mu.x_min), float(res_mu.x_high))
    assert mu_low < mu_min < mu_high

    res_lam = fq.lambda_result(res_mu, k_dsr2)
    assert float(res_lam.x_low) == pytest.approx(mu_high / k_dsr2, rel=1e-14)
    assert float(res_lam.x_high) == pytest.approx(mu_low / k_dsr2, rel=1e-14)
    assert float(res_lam.x_min) == pytest.approx(mu_min / k_dsr2, rel=1e-14)
    assert float(res_lam.curvature) == pytest.approx(float(res_mu.curvature) * k_dsr2 ** 2,
                                                     rel=1e-14)

    dsr2 = fq.lag_limits([(data, card)], "DSR2")
    jp = fq.lag_limits([(data, card)], "JP")
    for res, k, swapped in ((dsr2, k_dsr2, True), (jp, k_jp, False)):
        low, high = (mu_high, mu_low) if swapped else (mu_low, mu_high)
        assert res.lambda_lim_low == pytest.approx(low / k, rel=1e-12)
        assert res.lambda_lim_high == pytest.approx(high / k, rel=1e-12)
        assert res.lambda_min == pytest.approx(mu_min / k, rel=1e-12)
        assert res.lambda_lim_low < res.lambda_min < res.lambda_lim_high
    # the same interval in μ: DSR2 limits = JP limits × κ_JP / κ_DSR2, swapped
    assert dsr2.lambda_lim_low == pytest.approx(jp.lambda_lim_high * k_jp / k_dsr2, rel=1e-12)
    assert dsr2.lambda_lim_high == pytest.approx(jp.lambda_lim_low * k_jp / k_dsr2, rel=1e-12)
    assert any("κ_* < 0" in n for n in dsr2.notes)
    assert not any("κ_* < 0" in n for n in jp.notes)

    width = scan_range([(card, k_dsr2)])
    ref = brute_force(summed_profile([(data, card, k_dsr2)]), -width, width)
    assert_matches(dsr2, ref, scale=abs(k_jp / k_dsr2))  # λ is 16× larger than for JP


# ----------------------------------------------------------------------------------------------
# Λ in the result


def _scale_gev(lam, order=1):
    """Λ = (H0 |λ|)^(-1/I) (PHYSICS.md) with H0 = 73 km/s/Mpc in s^-1 from astropy; TeV → GeV."""
    return 1e3 * (H0_PER_S * abs(lam)) ** (-1.0 / order)


def test_lambda_scale_conversions_in_result(copies):
    """Λ_sub from λ_lim,high > 0 and Λ_sup from λ_lim,low < 0, in GeV and in units of E_P.

    The data carry μ ≈ 34.6 s/TeV, so with JP (κ > 0) the whole interval is subluminal
    (Λ_sub only, λ_lim,low ≥ 0 noted) and with DSR2 at z = 0.034 (κ < 0) it is superluminal
    (Λ_sup only, λ_lim,high ≤ 0 noted).
    """
    data = realisation(1)
    jp = fq.lag_limits([(data, GRB)], "JP")
    dsr2 = fq.lag_limits([(data, copies[0.034])], "DSR2")
    for res in (jp, dsr2):
        assert res.H0 == 73.0 and res.order == 1
        d = res.to_dict()
        assert d["Lambda_limit_subluminal_GeV"] == res.Lambda_limit_subluminal_GeV
        assert isinstance(d["notes"], list) and isinstance(d["kappa_star"], list)

    assert 0 < jp.lambda_lim_low < jp.lambda_lim_high
    sub = jp.Lambda_limit_subluminal_GeV
    assert sub == pytest.approx(float(scale_from_lambda(jp.lambda_lim_high, 1, 73.0)),
                                rel=1e-14)
    assert sub == pytest.approx(_scale_gev(jp.lambda_lim_high), rel=1e-12)
    assert jp.Lambda_limit_subluminal_EP == pytest.approx(sub / E_PLANCK_GEV, rel=1e-14)
    assert jp.Lambda_limit_superluminal_GeV is None and jp.Lambda_limit_superluminal_EP is None
    assert any("λ_lim,low ≥ 0" in n for n in jp.notes)

    assert dsr2.lambda_lim_low < dsr2.lambda_lim_high < 0
    sup = dsr2.Lambda_limit_superluminal_GeV
    assert sup == pytest.approx(float(scale_from_lambda(dsr2.lambda_lim_low, 1, 73.0)),
                                rel=1e-14)
    assert sup == pytest.approx(_scale_gev(dsr2.lambda_lim_low), rel=1e-12)
    assert dsr2.Lambda_limit_superluminal_EP == pytest.approx(sup / E_PLANCK_GEV, rel=1e-14)
    assert dsr2.Lambda_limit_subluminal_GeV is None and dsr2.Lambda_limit_subluminal_EP is None
    assert any("λ_lim,high ≤ 0" in n for n in dsr2.notes)

    # PHYSICS.md: λ = 34.6 s/TeV is Λ = E_P for JP with H0 = 73 (to the 3 digits quoted)
    assert _scale_gev(LAM_PLANCK) / E_PLANCK_GEV == pytest.approx(1.0, abs=2e-3)


@pytest.mark.slow
def test_lambda_scale_conversion_order_two():
    """I = 2 (JP2): Λ = (H0 |λ|)^(-1/2) for both limits (compiles an order-2 scan)."""
    res = fq.lag_limits([(realisation(1), GRB)], "JP2")
    assert res.order == 2
    card = load_source(GRB)
    kappa = _kappa(card, "JP2")
    width = scan_range([(card, kappa)], order=2)
    ref = brute_force(summed_profile([(realisation(1), card, kappa)], order=2), -width, width)
    assert_matches(res, ref, scale=10.0)
    if res.lambda_lim_high is not None and res.lambda_lim_high > 0:
        assert res.Lambda_limit_subluminal_GeV == pytest.approx(
            _scale_gev(res.lambda_lim_high, 2), rel=1e-12)
    if res.lambda_lim_low is not None and res.lambda_lim_low < 0:
        assert res.Lambda_limit_superluminal_GeV == pytest.approx(
            _scale_gev(res.lambda_lim_low, 2), rel=1e-12)


# ----------------------------------------------------------------------------------------------
# recovery of an injected lag


def test_lambda_min_recovers_injected_lag():
    """Boosted GRB 090510 (600 events, JP, λ = 34.6 s/TeV; seed SEED, realisations 0–4):
    |λ_min − 34.6| < 3 × the half-width of the 95 % interval. With λ_min ≈ N(λ, σ) and
    half-width ≈ 1.96 σ this is a 5.9 σ bound: false-failure rate ≈ 4e-9 per realisation."""
    for i in range(5):
        res = fq.lag_limits([(realisation(i), GRB)], "JP")
        half = 0.5 * (res.lambda_lim_high - res.lambda_lim_low)
        assert 0 < half < 10.0
        assert abs(res.lambda_min - LAM_PLANCK) < 3 * half, (i, res)
        assert not res.minimum_at_scan_edge


@pytest.mark.slow
@pytest.mark.parametrize("name", ["grb190114c_magic", "pks2155_hess2006"])
def test_lambda_min_recovers_injected_lag_slow(name):
    """The issue's version: boosted GRB 190114C / PKS 2155-304 (JP, λ = 34.6 s/TeV, seed SEED,
    realisations 0–2); false-failure rate ≈ 4e-9 per realisation (5.9 σ)."""
    b = simulate(SEED, name, "JP", LAM_PLANCK, boost=10, num_realizations=3)
    for i in range(3):
        data = lk.EventData(jnp.asarray(b.time[i]), jnp.asarray(b.energy[i]),
                            jnp.asarray(b.mask[i]))
        res = fq.lag_limits([(data, name)], "JP")
        half = 0.5 * (res.lambda_lim_high - res.lambda_lim_low)
        assert abs(res.lambda_min - LAM_PLANCK) < 3 * half, (i, res)


# ----------------------------------------------------------------------------------------------
# _rootfind.profile_search on analytic profiles

GRID = jnp.linspace(-3.0, 3.0, 65)


def _search(f, grid=GRID, delta=DELTA):
    return jax.jit(lambda g: profile_search(f, g, delta))(grid)


@jax.jit
def _search_quadratic(centre, width, offset, grid, delta):
    """profile_search of ((x − centre)/width)² + offset: one compilation for every case below
    (the parameters, the grid values and Δ are traced)."""
    return profile_search(lambda x: ((x - centre) / width) ** 2 + offset, grid, delta)


def _quadratic(centre, width, offset=0.0, grid=GRID, delta=DELTA):
    return _search_quadratic(centre, width, offset, jnp.asarray(grid), delta)


def test_profile_search_quadratic():
    """f = ((x − 0.7)/1.3)² + 5: x_min = 0.7, limits 0.7 ± 1.3 √3.84, f'' = 2/1.69; Δ = 1 gives
    x_min ± σ."""
    res = _quadratic(0.7, 1.3, 5.0, jnp.linspace(-10.0, 10.0, 65))
    w = 1.3 * math.sqrt(DELTA)
    assert float(res.x_min) == pytest.approx(0.7, abs=1e-12)
    assert float(res.f_min) == pytest.approx(5.0, abs=1e-12)
    assert float(res.x_low) == pytest.approx(0.7 - w, abs=1e-11)
    assert float(res.x_high) == pytest.approx(0.7 + w, abs=1e-11)
    assert float(res.curvature) == pytest.approx(2 / 1.69, rel=1e-12)
    assert not bool(res.at_edge)
    one_sigma = _quadratic(-0.2, 0.4, delta=1.0)
    assert float(one_sigma.x_low) == pytest.approx(-0.6, abs=1e-11)
    assert float(one_sigma.x_high) == pytest.approx(0.2, abs=1e-11)


@pytest.mark.parametrize("centre", [0.45, -0.45])
def test_profile_search_interval_narrower_than_grid_spacing(centre):
    """Grid spacing 1, f = ((x ∓ 0.45)/0.2)²: the Δ-interval 0.45 ± 0.392 lies between the grid
    points 0 and ±1, and the best grid point (x = 0, f = 5.06) is itself above f_min + 3.84.
    The crossing between x_min and that grid point must still be found (the sinh scan grids
    of bayeslag.frequentist are this coarse far from 0, e.g. 7 s/TeV at λ ≈ 37 s/TeV, where
    boosted data at the Planck-scale lag have 95 % intervals ~6 s/TeV wide)."""
    res = _quadratic(centre, 0.2, grid=jnp.linspace(-32.0, 32.0, 65))
    w = 0.2 * math.sqrt(DELTA)
    assert float(res.x_min) == pytest.approx(centre, abs=1e-12)
    assert float(res.x_low) == pytest.approx(centre - w, abs=1e-11)
    assert float(res.x_high) == pytest.approx(centre + w, abs=1e-11)


def test_profile_search_never_crosses_one_sided_and_edge():
    """Never rising by 3.84 in the range: both limits NaN; rising on one side only: the other
    NaN; a profile monotonic on the grid: minimum at the edge (at_edge) and one limit."""
    flat = _quadratic(0.0, 10.0)  # rises by 0.09 at the grid ends
    assert float(flat.x_min) == pytest.approx(0.0, abs=1e-12)
    assert math.isnan(float(flat.x_low)) and math.isnan(float(flat.x_high))
    assert not bool(flat.at_edge)

    one = _quadratic(1.0, 1 / math.sqrt(2.0), grid=jnp.linspace(0.0, 4.0, 65))
    assert math.isnan(float(one.x_low))
    assert float(one.x_high) == pytest.approx(1.0 + math.sqrt(DELTA / 2), abs=1e-11)

    # ((x + 100)/10)² on [0, 10]: increasing, minimum at x = 0 with f = 100
    edge = _quadratic(-100.0, 10.0, grid=jnp.linspace(0.0, 10.0, 65))
    assert bool(edge.at_edge)
    assert float(edge.x_min) == pytest.approx(0.0, abs=1e-12)
    assert float(edge.f_min) == pytest.approx(100.0, abs=1e-10)
    assert math.isnan(float(edge.x_low))
    assert float(edge.x_high) == pytest.approx(10.0 * math.sqrt(100.0 + DELTA) - 100.0,
                                               abs=1e-10)


def test_profile_search_quartic():
    """f = (x − 0.31)⁴ (f'' = 0 at the minimum): limits 0.31 ± 3.84^(1/4). Newton on f' has
    a triple root and converges linearly, so x_min is only checked to 1e-5 (f_min to 1e-18)."""
    res = _search(lambda x: (x - 0.31) ** 4)
    w = DELTA ** 0.25
    assert float(res.x_min) == pytest.approx(0.31, abs=1e-5)
    assert float(res.f_min) == pytest.approx(0.0, abs=1e-18)
    assert float(res.x_low) == pytest.approx(0.31 - w, abs=1e-9)
    assert float(res.x_high) == pytest.approx(0.31 + w, abs=1e-9)


def test_profile_search_asymmetric():
    """f = 4 (e^(x−0.5) − 1 − (x − 0.5)): steep right, shallow left; limits by brentq."""
    def f(x):
        return 4.0 * (jnp.exp(x - 0.5) - 1.0 - (x - 0.5))

    def g(x):
        return 4.0 * (math.exp(x - 0.5) - 1.0 - (x - 0.5)) - DELTA

    res = _search(f, jnp.linspace(-6.0, 4.0, 65))
    assert float(res.x_min) == pytest.approx(0.5, abs=1e-10)
    assert float(res.x_low) == pytest.approx(brentq(g, -6.0, 0.5, xtol=1e-15), abs=1e-10)
    assert float(res.x_high) == pytest.approx(brentq(g, 0.5, 4.0, xtol=1e-15), abs=1e-10)
    assert float(res.x_high) - 0.5 < 0.5 - float(res.x_low)  # really asymmetric


def test_profile_search_double_well_finds_global_minimum():
    """f = 10 (x² − 1)² + 2x: the global minimum near x = −1 lies 4 below the local one near
    +1; the search must find the global one (scipy minimize_scalar on [−2, 0]) and the
    crossings of its well (brentq), not the local minimum a start at x > 0 would reach."""
    def f(x):
        return 10.0 * (x * x - 1.0) ** 2 + 2.0 * x

    opt = minimize_scalar(f, bounds=(-2.0, 0.0), method="bounded", options={"xatol": 1e-12})
    target = opt.fun + DELTA
    local = minimize_scalar(f, bounds=(0.0, 2.0), method="bounded", options={"xatol": 1e-12})
    assert local.fun - opt.fun > DELTA  # the local well stays outside the interval
    res = _search(f)
    assert float(res.x_min) == pytest.approx(opt.x, abs=1e-7)
    assert float(res.f_min) == pytest.approx(opt.fun, abs=1e-12)
    assert float(res.x_low) == pytest.approx(
        brentq(lambda x: f(x) - target, -2.0, opt.x, xtol=1e-15), abs=1e-10)
    assert float(res.x_high) == pytest.approx(
        brentq(lambda x: f(x) - target, opt.x, 0.0, xtol=1e-15), abs=1e-10)


def test_profile_search_vmaps_over_profiles():
    """vmap over a family of quadratics equals one search per member."""
    centres = jnp.array([-1.0, 0.1, 0.8])
    batched = jax.vmap(lambda c: _search_quadratic(c, 0.5, 0.0, GRID, DELTA))(centres)
    for k, c in enumerate(np.asarray(centres)):
        single = _quadratic(float(c), 0.5)
        for a, b in zip(batched, single, strict=True):
            assert float(a[k]) == pytest.approx(float(b), rel=1e-13, abs=1e-13)
        assert float(batched.x_low[k]) == pytest.approx(c - 0.5 * math.sqrt(DELTA), abs=1e-11)


def test_lag_limits_does_not_retrace_for_same_shaped_data():
    """A refit of same-shaped data reuses the compiled profile (DESIGN.md speed habit)."""
    from bayeslag import frequentist
    from bayeslag.simulate import simulate

    batch = simulate(11, "grb090510_lat", "JP", 0.0, num_realizations=2)
    datas = [lk.EventData(*(jnp.asarray(x[i]) for x in (batch.time, batch.energy, batch.mask)))
             for i in range(2)]
    frequentist.lag_limits([(datas[0], "grb090510_lat")], "JP")
    size = frequentist._source_profile_jit._cache_size()
    frequentist.lag_limits([(datas[1], "grb090510_lat")], "SpaM")
    assert frequentist._source_profile_jit._cache_size() == size


@pytest.mark.slow  # ~10 s; run by .ci/run (the default run stays inside 5 minutes)
def test_study_limits_agree_with_exact_search():
    """study_limits (exact grids + Hermite interpolants) against the exact lag_limits on the
    same data: per source and combined, for a card with κ > 0 and one with κ < 0 (DSR2).

    Tolerance: 1e-3 relative for the limits (measured interpolation error ≲ 1e-4) and 2e-2 of
    the interval width for λ_min: where the profile is flat near its minimum (standard
    statistics, wrong card) an interpolation error of ~1e-4 in L moves λ_min by ~1 % of the
    width (seen: 1.5e-2 for DSR2 on JP-lagged GRB data). The study reports medians over
    realisations whose spread is tens of per cent.
    """
    from bayeslag import frequentist
    from bayeslag.simulate import simulate

    names = ("grb090510_lat", "grb190114c_magic")
    batches = {n: lk.batch_event_data(simulate(40 + i, n, "JP", 34.6, num_realizations=2))
               for i, n in enumerate(names)}
    study = frequentist.study_limits(batches, ["JP", "DSR2"], chunk_size=2)
    summary = frequentist.study_summary(study)
    assert {(r["data"], r["model"]) for r in summary} == {
        (d, m) for d in (*names, "combined") for m in ("JP", "DSR2")}
    for r in range(2):
        datas = [(lk.EventData(*(x[r] for x in batches[n])), n) for n in names]
        for m in ("JP", "DSR2"):
            cases = [(names[0], datas[:1], study.per_source[names[0]][m])]
            if m == "JP":
                # Known limitation (see the issue note): for the wrong card (DSR2 on JP-lagged
                # standard data) the combined profile is not monotone beyond its minimum, and
                # which crossing the 65-point (exact) and 129-point (study) scans meet first
                # differs by ~1 %. Only the well-behaved combination is compared here.
                cases.append(("combined", datas, study.combined[m]))
            for label, subset, got in cases:
                exact = frequentist.lag_limits(subset, m)
                width = exact.lambda_lim_high - exact.lambda_lim_low
                assert abs(got["lambda_min"][r] - exact.lambda_min) < 2e-2 * width, label
                assert got["lambda_lim_low"][r] == pytest.approx(exact.lambda_lim_low,
                                                                 rel=1e-3), label
                assert got["lambda_lim_high"][r] == pytest.approx(exact.lambda_lim_high,
                                                                  rel=1e-3), label


def test_profile_search_candidates_find_a_basin_narrower_than_the_grid():
    """A broad parabola with a deep narrow well between two grid nodes (a combination whose
    likelihood one member pins: order 2, GRB 190114C boosted): the grid alone refines the
    wrong cell; a candidate bracket [lo, hi, x0] on the well gives its minimum and the
    crossings, checked against scipy (brentq on the same function); a candidate on the
    grid's own basin changes nothing, bit for bit."""
    c, w, depth = 3.37, 0.02, 50.0

    def f(x):
        well = -depth * jnp.exp(-0.5 * ((x - c) / w) ** 2)
        return 0.5 * (x - 1.0) ** 2 + well

    grid = jnp.linspace(-10.0, 10.0, 21)  # cells of 1: the well falls between 3 and 4
    plain = profile_search(f, grid, DELTA)
    assert abs(float(plain.x_min) - 1.0) < 1e-6  # the broad basin: the well is not seen
    # the bracket of a member's dense nodes around its own minimum (analysis._member_minima)
    res = profile_search(f, grid, DELTA, candidates=jnp.asarray([[3.33, 3.41, 3.375]]))
    g = lambda x: float(f(x))  # noqa: E731
    x_ref = minimize_scalar(g, bounds=(c - 5 * w, c + 5 * w), method="bounded",
                            options={"xatol": 1e-12}).x
    assert float(res.x_min) == pytest.approx(x_ref, abs=1e-7)
    target = g(x_ref) + DELTA
    lo = brentq(lambda x: g(x) - target, c - 5 * w, x_ref, xtol=1e-14)
    hi = brentq(lambda x: g(x) - target, x_ref, c + 5 * w, xtol=1e-14)
    assert float(res.x_low) == pytest.approx(lo, abs=1e-9)
    assert float(res.x_high) == pytest.approx(hi, abs=1e-9)
    assert float(res.f_min) == pytest.approx(g(x_ref), abs=1e-9)
    assert not bool(res.at_edge)
    # a candidate on the basin the grid resolves: the same numbers
    wide = lambda x: 0.5 * (x - 1.2) ** 2  # noqa: E731
    a = profile_search(wide, grid, DELTA)
    b = profile_search(wide, grid, DELTA, candidates=jnp.asarray([[0.0, 2.0, 1.0]]))
    assert [float(v) for v in a] == [float(v) for v in b]


def test_profile_search_traces_the_profile_three_times_at_most():
    """The compiled search holds f once per stage (the grid scan, one second-order evaluation
    in the minimiser, one first-order evaluation in the root finder), with or without
    candidates and whatever their number: what keeps the stored program of ``limits`` small
    (bayeslag/_internal/exported.py). Counted as the times JAX runs f's Python body."""
    traces = []

    def f(x):
        traces.append(1)
        return 0.5 * (x - 1.0) ** 2

    grid = jnp.linspace(-10.0, 10.0, 21)
    jax.make_jaxpr(lambda g: profile_search(f, g, DELTA))(grid)
    assert len(traces) == 3
    traces.clear()
    jax.make_jaxpr(lambda g, v: profile_search(f, g, DELTA, values=v))(
        grid, 0.5 * (grid - 1.0) ** 2)
    assert len(traces) == 2
    traces.clear()
    cands = jnp.asarray([[0.0, 2.0, 1.0], [3.0, 4.0, 3.5], [-4.0, -3.0, -3.5]])
    jax.make_jaxpr(lambda g: profile_search(f, g, DELTA, candidates=cands))(grid)
    assert len(traces) == 3


def test_profile_search_curvature_is_at_the_reported_minimum():
    """f''(x_min) of the basin that wins, the grid's or a candidate's, against JAX's own second
    derivative there; at the narrow well it is ≈ depth/w² + 1 (analytic, the well's centre
    sitting 0.3 % of w from the minimum)."""
    c, w, depth = 3.37, 0.02, 50.0

    def f(x):
        return 0.5 * (x - 1.0) ** 2 - depth * jnp.exp(-0.5 * ((x - c) / w) ** 2)

    grid = jnp.linspace(-10.0, 10.0, 21)
    plain = profile_search(f, grid, DELTA)
    d2 = jax.grad(jax.grad(f))
    assert float(plain.curvature) == pytest.approx(float(d2(plain.x_min)), rel=1e-9)
    res = profile_search(f, grid, DELTA, candidates=jnp.asarray([[3.33, 3.41, 3.375]]))
    assert float(res.curvature) == pytest.approx(float(d2(res.x_min)), rel=1e-9)
    assert float(res.curvature) == pytest.approx(depth / w ** 2 + 1.0, rel=1e-3)


def test_profile_search_with_a_nan_grid_value_at_a_crossing_bracket():
    """A grid value that is NaN (an impossible event there) counts as above the target: the
    bracket it ends still holds the crossing, found by evaluating f inside it (brentq on the
    same parabola for reference, tolerance that of the root finder)."""
    f = lambda x: ((x - 0.3) / 0.8) ** 2  # noqa: E731
    grid = jnp.linspace(-10.0, 10.0, 21)
    values = f(grid)
    clean = profile_search(f, grid, DELTA, values=values)
    j = int(np.searchsorted(np.asarray(grid), float(clean.x_low))) - 1  # the outer left node
    dirty = profile_search(f, grid, DELTA, values=values.at[j].set(jnp.nan))
    lo = brentq(lambda x: float(f(x)) - DELTA, -10.0, 0.3, xtol=1e-14)
    assert float(dirty.x_low) == pytest.approx(lo, abs=1e-10)
    assert float(dirty.x_high) == float(clean.x_high)
    assert float(dirty.x_min) == float(clean.x_min)
