"""Pulsar sources (issue 17.3): folding, k₁ per card, H0-independence, the card, its errors.

References are analytic cases, exact rational arithmetic, astropy units and the values
PHYSICS.md quotes; the code under test never supplies an expected value.
"""

from __future__ import annotations

import math
from fractions import Fraction

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from bayeslag.cards import load as load_card
from bayeslag.physics import Cosmology, check_kappa, kappa_star, lambda_from_scale
from bayeslag.sources import CardError, load_file, load_source
from bayeslag.sources.pulsar import (
    NUM_IMAGES,
    Ephemeris,
    PulsarError,
    fit_pulse_profile,
    fold,
    for_H0,
    kappa_curvature,
    kappa_slope,
    off_pulse_fraction,
    periodic_template,
    pulsar_delay,
    pulsar_kappa,
    pulsar_redshift,
)

PAPER = ("JP", "SpaM", "RekaP", "CInd", "DSR1", "DSR2")

# ----------------------------------------------------------------------------------------------
# folding


def test_fold_analytic_spin_down():
    """ν = 1 Hz, ν̇ = 1e-9 Hz/s: N(Δ) = Δ + 5e-10 Δ², so N(1e5) = 100005 (phase 0) and
    N(20000.25) = 20000.25 + 0.20000500003125 (phase 0.45000500003125); the epoch shifts Δ.
    Tolerance 1e-10 turns: float64 rounding of ~1e5 turns."""
    eph = Ephemeris(1.0, 1e-9, 0.0, epoch=50.0)
    phases = fold([100_050.0, 20_050.25, 50.0], eph)
    assert min(phases[0], 1 - phases[0]) < 1e-10
    np.testing.assert_allclose(phases[1:], [0.45000500003125, 0.0], atol=1e-10)


def test_fold_against_exact_rationals():
    """A Crab-like ephemeris over ten years against the cycle count in exact rational
    arithmetic of the same float inputs. Tolerance 1e-5 turns: the products round at
    ~1e-16 × 1e10 turns = 1e-6 (P2 is 0.0125 wide)."""
    eph = Ephemeris(29.7, -3.7e-10, 1.2e-20, epoch=56000.0 * 86400.0)
    rng = np.random.default_rng(17)
    times = eph.epoch + rng.uniform(-5 * 3.156e7, 5 * 3.156e7, 50)
    got = fold(times, eph)
    for t, g in zip(times, got, strict=True):
        d = Fraction(float(t)) - Fraction(eph.epoch)
        n = (Fraction(eph.frequency) * d + Fraction(eph.frequency_derivative) * d * d / 2
             + Fraction(eph.frequency_second_derivative) * d ** 3 / 6)
        exact = float(n - math.floor(n))
        diff = abs(g - exact)
        assert min(diff, 1 - diff) < 1e-5, (t, g, exact)
    assert np.all((got >= 0) & (got < 1))


@pytest.mark.parametrize(("eph", "field"), [
    (Ephemeris(0.0), "frequency"), (Ephemeris(-29.7), "frequency"),
    (Ephemeris(float("nan")), "frequency"), (Ephemeris(5e3), "frequency"),
    (Ephemeris(29.7, -1e-3), "frequency_derivative"),
    (Ephemeris(29.7, 0.0, 1e-10), "frequency_second_derivative"),
    (Ephemeris(29.7, 0.0, 0.0, float("inf")), "epoch"),
    (Ephemeris("fast"), "frequency"),  # type: ignore[arg-type]
])
def test_bad_ephemeris_names_the_field(eph, field):
    with pytest.raises(PulsarError, match=rf"ephemeris\.{field}:"):
        fold([0.0], eph)


def test_fold_refuses_non_finite_times():
    with pytest.raises(PulsarError, match=r"times\[1\]: expected finite"):
        fold([0.0, float("nan")], Ephemeris(29.7))


# ----------------------------------------------------------------------------------------------
# k₁ and the z → 0 limit


_SLOPES = [("JP", 1), ("SpaM", 1), ("RekaP", 1), ("CInd", 0), ("DSR1", 0), ("DSR2", 0),
           ("kappa_poincare", 1), ("JP2", 1), ("SpaM2", 1)]


@pytest.mark.parametrize(("name", "k1"), _SLOPES)
def test_kappa_slope_per_card(name, k1):
    """k₁ as PHYSICS.md states it, and equal to the Richardson-extrapolated difference quotient
    of the quadrature κ_* (plain numpy, :func:`bayeslag.physics.check_kappa`; an independent
    route: Gauss–Legendre nodes, no term bookkeeping). Error O(h²) = 1e-8 at h = 1e-4;
    tolerance 1e-7."""
    assert kappa_slope(name) == k1
    h = 1e-4
    k_h, k_h2 = (float(check_kappa(load_card(name), x)) for x in (h, h / 2))
    slope = 2 * k_h2 / (h / 2) - k_h / h  # g(h) = κ(h)/h = k₁ + κ''h/2 + O(h²)
    assert slope == pytest.approx(k1, abs=1e-7)


@pytest.mark.slow
@pytest.mark.parametrize(("name", "k1"), _SLOPES)
def test_kappa_slope_autodiff(name, k1):
    """k₁ against the autodiff derivative of the jitted κ_* at z = 0 (rounding: 1e-12)."""
    slope = float(jax.grad(lambda z: kappa_star(z, name))(jnp.float64(0.0)))
    assert slope == pytest.approx(k1, abs=1e-12)


@pytest.mark.parametrize(("name", "quoted"), [("JP", 0.0010003), ("SpaM", 0.0009998),
                                              ("RekaP", 0.0009993), ("CInd", 1e-6),
                                              ("DSR1", 2e-6), ("DSR2", -2e-6)])
def test_second_order_matches_physics_md(name, quoted):
    """k₁ z + κ''(0) z²/2 at z = 0.001 reproduces the values PHYSICS.md quotes to their last
    digit (half a unit: 5e-8); and κ''(0) agrees with the second difference of the
    quadrature κ_* (numpy; relative 1e-2: the O(z³) term is ~1e-3 relative at h = 1e-3)."""
    z = 1e-3
    approx = kappa_slope(name) * z + 0.5 * kappa_curvature(name) * z * z
    assert approx == pytest.approx(quoted, abs=5e-8)
    h = 1e-3
    k = float(check_kappa(load_card(name), h))
    second = 2 * (k - kappa_slope(name) * h) / h ** 2
    assert second == pytest.approx(kappa_curvature(name), rel=1e-2, abs=1e-2)


def test_dsr_family_slope_follows_eta1():
    """DSR family: B_1 = η1 is the only term without HI, so k₁ = η1."""
    assert kappa_slope("DSR", {"eta1": 0.7, "eta2": 3.0, "eta3": -2.0}) == pytest.approx(0.7)


def test_pulsar_delay_is_h0_free_and_analytic():
    """Δt = (d/c) E/E_P for JP at 2 kpc, 1 TeV, Λ = E_P (astropy units for d/c), and
    λ(H0) · κ_eff(H0) gives the same delay for H0 = 60, 73, 80 (relative 1e-13: rounding)."""
    import astropy.constants as const
    import astropy.units as u

    d_over_c = (2 * u.kpc / const.c).to_value(u.s)
    expected = d_over_c * 1e3 / 1.22089e19
    assert float(pulsar_delay(1.0, 1.22089e19, "JP", 2.0)) == pytest.approx(expected,
                                                                          rel=1e-12)
    for h0 in (60.0, 73.0, 80.0):
        lam = float(lambda_from_scale(1.22089e19, 1, h0))
        kap = pulsar_kappa("JP", 2.0, cosmo=Cosmology.flat(H0=h0))
        assert lam * kap == pytest.approx(expected, rel=1e-13)
    # quadratic: Δt = 3/2 (d/c) E²/Λ² (E = 2 TeV, Λ = 1e11 GeV)
    assert float(pulsar_delay(2.0, 1e11, "JP2", 2.0)) == pytest.approx(
        1.5 * d_over_c * (2e3 / 1e11) ** 2, rel=1e-12)
    assert float(pulsar_delay(1.0, 1.22089e19, "DSR1", 2.0)) == 0.0


# ----------------------------------------------------------------------------------------------
# the card


def test_crab_card_values():
    """z_eff = H0 d/c (astropy), the window is the phase window in pulse time, the template
    is periodic (C(τ) = C(τ + jP) for |j| < NUM_IMAGES; relative 1e-12)."""
    import astropy.constants as const
    import astropy.units as u

    card = load_source("crab_magic")
    z_eff = (73 * u.km / u.s / u.Mpc * 2 * u.kpc / const.c).to_value(u.one)
    assert card.redshift == pytest.approx(z_eff, rel=1e-12)
    assert card.distance_kpc == 2.0 and card.source_class == "pulsar"
    nu = card.pulsar.frequency
    assert (card.t_min, card.t_max) == pytest.approx((0.30 / nu, 0.50 / nu), rel=1e-15)
    assert card.e_min == 0.4 and card.approximate
    period = 1 / nu
    tau = np.linspace(card.t_min, card.t_max, 101)
    base = np.asarray(card.template.density(tau))
    for j in range(-(NUM_IMAGES - 1), NUM_IMAGES):
        np.testing.assert_allclose(np.asarray(card.template.density(tau + j * period)), base,
                                   rtol=1e-12, atol=1e-300)
    # the pulse peaks at its phase, with its width in phase
    assert float(card.template.density(0.3985 * period)) == pytest.approx(1.0, rel=1e-12)
    assert float(card.template.density((0.3985 + 0.0125) * period)) == pytest.approx(
        math.exp(-0.5), rel=1e-12)
    assert card.signal_fraction * card.num_events == pytest.approx(544, abs=1)


def test_for_h0_rescales_only_pulsars():
    card = load_source("crab_magic")
    other = for_H0(card, 67.4)
    assert other.redshift == pytest.approx(pulsar_redshift(2.0, 67.4), rel=1e-15)
    assert other.redshift / card.redshift == pytest.approx(67.4 / 73.0, rel=1e-15)
    assert for_H0(card, 73.0) is card
    grb = load_source("grb090510_lat")
    assert for_H0(grb, 67.4) is grb


_CARD = """
name = "psr_test"
distance_kpc = 1.0
num_events = 1000
[window]
e_min = 0.4
e_max = 7.0
[pulsar]
frequency = 10.0
frequency_derivative = -1e-12
epoch = 0.0
phase_min = 0.2
phase_max = 0.8
[signal.template]
kind = "phase_gaussians"
phases = [0.5]
sigmas = [0.02]
amplitudes = [1.0]
[signal.spectrum]
kind = "power_law"
index = 2.5
[[backgrounds]]
name = "flat"
fraction = 0.5
[backgrounds.spectrum]
kind = "power_law"
index = 2.5
"""


def _write(tmp_path, text):
    path = tmp_path / "psr.toml"
    path.write_text(text)
    return path


def test_minimal_pulsar_card_loads(tmp_path):
    card = load_file(_write(tmp_path, _CARD))
    assert card.pulsar.ephemeris.frequency == 10.0
    assert (card.t_min, card.t_max) == pytest.approx((0.02, 0.08))


@pytest.mark.parametrize(("old", "new", "key", "message"), [
    ('distance_kpc = 1.0', 'distance_kpc = 1.0\nredshift = 0.1', "redshift",
     "not a redshift"),
    ('distance_kpc = 1.0', 'distance_kpc = -1.0', "distance_kpc", "outside"),
    ('distance_kpc = 1.0', '', "distance_kpc", "needs distance_kpc"),
    ('frequency = 10.0', 'frequency = 0.0', "pulsar.frequency", "outside"),
    ('frequency = 10.0', 'frequency = nan', "pulsar.frequency", "finite"),
    ('frequency = 10.0', 'frequency = "10 Hz"', "pulsar.frequency", "string"),
    ('frequency = 10.0\n', '', "pulsar.frequency", "missing"),
    ('frequency_derivative = -1e-12', 'frequency_derivative = -1.0',
     "pulsar.frequency_derivative", "in a year"),
    ('phase_max = 0.8', 'phase_max = 0.1', "pulsar.phase_max", "phase_max > phase_min"),
    ('phase_max = 0.8', 'phase_max = 1.5', "pulsar.phase_max", "outside"),
    ('epoch = 0.0', 'epoch = 0.0\nepoch_mjd = 5.0', "pulsar.epoch_mjd", "once"),
    ('epoch = 0.0', 'epoch = 0.0\nperiod = 0.1', "pulsar.period", "unknown key"),
    ('kind = "phase_gaussians"', 'kind = "gaussians"', "signal.template.kind",
     "phase_gaussians"),
    ('sigmas = [0.02]', 'sigmas = [0.02, 0.03]', "signal.template.sigmas", "as many"),
    ('sigmas = [0.02]', 'sigmas = [0.5]', "signal.template.sigmas[0]", "outside"),
    ('phases = [0.5]', 'phases = ["half"]', "signal.template.phases[0]", "string"),
    ('epoch = 0.0', 'epoch = 0.0\noff_pulse = [0.9, 0.5]', "pulsar.off_pulse", "start <"),
    ('epoch = 0.0', 'epoch = 0.0\noff_pulse = [0.5, true]', "pulsar.off_pulse[1]",
     "expected a number"),
    ('e_max = 7.0', 'e_max = 7.0\nt_min = 0.0', "window.t_min", "unknown key"),
])
def test_bad_pulsar_card(tmp_path, old, new, key, message):
    assert old in _CARD
    path = _write(tmp_path, _CARD.replace(old, new, 1))
    with pytest.raises(CardError, match=message) as info:
        load_file(path)
    assert info.value.key == key
    assert str(path) in str(info.value)


def test_pulsar_table_without_distance(tmp_path):
    text = _CARD.replace("distance_kpc = 1.0", 'redshift = 0.1')
    with pytest.raises(CardError, match=r"not a redshift|needs distance_kpc"):
        load_file(_write(tmp_path, text))


# ----------------------------------------------------------------------------------------------
# background and template from the photons


def test_off_pulse_fraction_and_profile_fit():
    """Seeded (2026): 5 000 flat phases + 500 in a pulse N(0.4, 0.02). The off-pulse
    estimate of the flat fraction in [0.3, 0.5] (true 1000/1500) and the unbinned fit (μ, σ)
    agree with the truth within 5 of their standard errors (false-failure rate ~1e-6 per check)."""
    rng = np.random.default_rng(2026)
    phases = np.concatenate([rng.uniform(0, 1, 5000), rng.normal(0.4, 0.02, 500) % 1])
    frac, err = off_pulse_fraction(phases, (0.52, 0.87), (0.3, 0.5))
    n_win = np.count_nonzero((phases >= 0.3) & (phases < 0.5))
    true = 5000 * 0.2 / n_win
    assert abs(frac - true) < 5 * err
    fit = fit_pulse_profile(phases, (0.3, 0.5), (0.41, 0.03))
    assert abs(fit["phase"] - 0.4) < 5 * fit["phase_error"]
    assert abs(fit["sigma"] - 0.02) < 5 * fit["sigma_error"]
    assert 0 < fit["phase_error"] < 0.005
    with pytest.raises(PulsarError, match="off_pulse"):
        off_pulse_fraction(phases, (0.9, 0.5), (0.3, 0.5))
    with pytest.raises(PulsarError, match="at least 10"):
        fit_pulse_profile(phases[:5], (0.3, 0.5), (0.4, 0.02))


def test_periodic_template_wraps():
    """A pulse at phase 0.98 (width 0.01) seen in the window [0, 0.1]: its image at −0.02
    shows there, so C(0.0) = exp(−2) of the peak (analytic)."""
    tpl = periodic_template([0.98], [0.01], [1.0], frequency=2.0)
    assert float(tpl.density(0.0)) == pytest.approx(math.exp(-2.0), rel=1e-12)
    assert float(tpl.density(-0.01)) == pytest.approx(1.0, rel=1e-12)  # phase −0.02 / 2 Hz


def test_a_pulsar_card_made_for_another_H0_is_refused_not_silently_off():
    """A card loaded by name holds z_eff = H0 d/c at H0 = 73: simulation, limits and the NumPyro
    model refuse it under H0 = 67.4 (Λ would be off by (73/67.4)^(1/I), 8 % at I = 1), naming
    the fix, and accept it once rescaled with for_H0 (z_eff ∝ H0, checked by hand)."""
    from bayeslag.frequentist import lag_limits
    from bayeslag.likelihood import event_data
    from bayeslag.numpyro_models import build_model
    from bayeslag.simulate import simulate
    from bayeslag.sources.pulsar import check_H0, for_H0

    crab = load_source("crab_magic")
    planck = Cosmology(H0=67.4)
    with pytest.raises(ValueError, match=r"crab_magic.*H0 = 73 km/s/Mpc.*H0 = 67.4.*for_H0"):
        simulate(0, crab, "JP", 0.0, cosmo=planck)
    with pytest.raises(ValueError, match="for_H0"):
        build_model("JP", [crab], cosmo=planck)
    from bayeslag.events import EventList

    inside = np.linspace(crab.t_min, crab.t_max, 6)[1:-1]  # four photons inside the window
    events = EventList(time=inside, energy=np.full(inside.size, 1.0))
    with pytest.raises(ValueError, match="for_H0"):
        lag_limits([(event_data(events, crab), crab)], "JP", cosmo=planck)
    rescaled = for_H0(crab, 67.4)
    assert rescaled.redshift == pytest.approx(crab.redshift * 67.4 / 73.0, rel=1e-12)
    check_H0(rescaled, 67.4)
    check_H0(load_source("grb090510_lat"), 67.4)  # not a pulsar: any H0
