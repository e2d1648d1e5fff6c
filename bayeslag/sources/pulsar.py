"""Pulsars as sources (PHYSICS.md, "Pulsars (z → 0)"): distance, ephemeris folding, P2 profile.

A Galactic pulsar sits at z ≈ H0 d / c ~ 1e-7, where only the slope k₁ = dκ_*/dz (0) of a
card's light-distance function matters. The delay of a photon of energy E is

    Δt(E) = k₁ · (I+1)/2 · (d/c) · (E^I − E_ref^I) / Λ^I

(H0 drops out). In the project's λ convention (λ = 1/(H0 Λ^I), Δt = λ κ (I+1)/2 (E^I −
E_ref^I)) the pulsar's effective κ is therefore k₁ · z_eff with z_eff = H0 d / c *at the H0
that converts λ to Λ*: λ · k₁ z_eff = k₁ d /(c Λ^I) for every H0 (:func:`pulsar_kappa`,
:func:`pulsar_delay`). A pulsar card stores ``redshift = z_eff`` at the project's default
H0 = 73 km/s/Mpc (:data:`REFERENCE_H0`), so every command that evaluates κ_*(card.redshift)
uses the pulsar unchanged; :func:`for_H0` gives the card at another H0 (the CLI applies it for
``--H0``). κ_*(z_eff) = k₁ z_eff (1 + O(z_eff)), a relative 1e-7 away from the linear limit.

Slopes from the card's own terms (exact): each term adds c (1+z)^(m+p) HI(z)^q to the
integrand of κ_*, and HI(z) = z + O(z²), E(0) = 1, so

    k₁ = κ_*'(0) = Σ_{q=0} c,      κ_*''(0) = Σ_{q=0} c (m + p − 3Ωm/2) + Σ_{q=1} c

(:func:`kappa_slope`, :func:`kappa_curvature`): JP, SpaM, RekaP, κ-Poincaré have k₁ = 1;
CInd, DSR1, DSR2 have k₁ = 0 and κ_*''(0) = 2, 4, −4 (κ_*(0.001) ≈ 1e-6, 2e-6, −2e-6).

Events and phases. Arrival times (barycentred) are folded with the card's ephemeris,
φ = frac(ν Δ + ν̇ Δ²/2 + ν̈ Δ³/6), Δ = t − t0 (:func:`fold`). The likelihood's "time" of a pulsar
event is its *pulse time* τ = φ/ν [s] inside the phase window [φ_min, φ_max] of the card
(:func:`pulse_times`), so the window is [φ_min/ν, φ_max/ν] and a lag Δt(E) is a phase shift
ν Δt(E). The emission profile is periodic: the card's pulse (Gaussians in phase) is turned into
a :class:`~bayeslag.sources.templates.GaussianPulses` template in pulse time with images at
every period over ±:data:`NUM_IMAGES` periods, so a shift wraps around the period exactly (the
mass of the copy leaving the window re-enters from the previous period) for every lag the
frequentist scans and the default priors reach (up to 8 window lengths at E_max); N_s(λ), the
exact simulator and the likelihood then need nothing new. Background: flat in phase, its
fraction of the window's events measured from an off-pulse interval
(:func:`off_pulse_fraction`); the pulse can be fitted to the low-energy photons
(:func:`fit_pulse_profile`), as flare templates are built from the low-energy photons.

The spin-down changes ν by ~4e-4 per year, so converting phase shifts to seconds with the
epoch's ν is exact to that fraction of the lag (negligible against its statistical error).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any, NamedTuple

import numpy as np

from bayeslag._internal.toml import CardError, as_float, check_range, get_float
from bayeslag.physics import DEFAULT_COSMOLOGY, MPC_KM, as_card, as_cosmology
from bayeslag.sources.templates import GaussianPulses

__all__ = [
    "C_KM_S",
    "DISTANCE_RANGE_KPC",
    "KPC_MPC",
    "NO_FIRST_ORDER",
    "NUM_IMAGES",
    "REFERENCE_H0",
    "SECONDS_PER_DAY",
    "Ephemeris",
    "PulsarError",
    "PulsarSpec",
    "check_H0",
    "fit_pulse_profile",
    "fold",
    "for_H0",
    "kappa_curvature",
    "kappa_slope",
    "no_first_order_note",
    "no_first_order_pulsars",
    "off_pulse_fraction",
    "periodic_template",
    "pulsar_delay",
    "pulsar_kappa",
    "pulsar_redshift",
    "pulse_times",
]

#: Speed of light [km/s] (exact, SI).
C_KM_S = 299_792.458
#: One kiloparsec in Mpc.
KPC_MPC = 1e-3
#: Seconds per day (MJD epochs).
SECONDS_PER_DAY = 86_400.0
#: The H0 [km/s/Mpc] at which a pulsar card's ``redshift`` (z_eff = H0 d/c) is stored: the
#: project's default cosmology, used by every command unless ``--H0`` is given.
REFERENCE_H0 = float(DEFAULT_COSMOLOGY.H0)
#: Allowed pulsar distances [kpc]: the Galaxy and the Magellanic Clouds (LMC 50, SMC 62 kpc).
DISTANCE_RANGE_KPC = (1e-3, 100.0)
#: Periods of the pulse copied on each side of the window (the periodic template).
NUM_IMAGES = 5
#: Largest |ν̇/ν| × 1 yr and |ν̈/ν| × 1 yr² allowed: the fastest-spinning-down known pulsars
#: change ν by ~1e-3 per year (Crab 4e-4); 1 is far beyond any real ephemeris.
_YEAR_S = 3.15576e7


class PulsarError(ValueError):
    """A bad ephemeris, phase interval or event time (the message names what and where)."""


class Ephemeris(NamedTuple):
    """A pulsar timing solution: frequency and its derivatives at an epoch.

    Attributes
    ----------
    frequency : float [Hz]
        ν at the epoch (positive).
    frequency_derivative : float [Hz s^-1]
        ν̇ (negative for spin-down).
    frequency_second_derivative : float [Hz s^-2]
        ν̈.
    epoch : float [s]
        t0, in the same time scale and origin as the event times (MJD × 86400 for MJD).
    """

    frequency: float
    frequency_derivative: float = 0.0
    frequency_second_derivative: float = 0.0
    epoch: float = 0.0

    def check(self, where: str = "ephemeris") -> Ephemeris:
        """Return this ephemeris after validation (:class:`PulsarError` names a bad field)."""
        values = {"frequency": self.frequency,
                  "frequency_derivative": self.frequency_derivative,
                  "frequency_second_derivative": self.frequency_second_derivative,
                  "epoch": self.epoch}
        for name, value in values.items():
            try:
                x = float(value)
            except (TypeError, ValueError):
                raise PulsarError(f"{where}.{name}: expected a number, got {value!r}") from None
            if not math.isfinite(x):
                raise PulsarError(f"{where}.{name}: expected a finite number, got {value!r}")
        nu = float(self.frequency)
        if not 1e-3 <= nu <= 2e3:
            raise PulsarError(f"{where}.frequency: {nu!r} Hz is outside [1e-3, 2000] Hz (known "
                              "pulsars spin at 0.001-716 Hz; a period, not a frequency, or a "
                              "unit in mHz/kHz?)")
        if abs(float(self.frequency_derivative)) * _YEAR_S > nu:
            raise PulsarError(f"{where}.frequency_derivative: |ν̇| = "
                              f"{abs(float(self.frequency_derivative)):g} Hz/s would change ν "
                              "by more than itself in a year (units are Hz/s)")
        if abs(float(self.frequency_second_derivative)) * _YEAR_S ** 2 > nu:
            raise PulsarError(f"{where}.frequency_second_derivative: |ν̈| = "
                              f"{abs(float(self.frequency_second_derivative)):g} Hz/s² would "
                              "change ν by more than itself in a year (units are Hz/s²)")
        return self

    @property
    def period(self) -> float:
        """1/ν at the epoch [s]."""
        return 1.0 / float(self.frequency)


def fold(times: Any, ephemeris: Ephemeris, *, where: str = "times") -> np.ndarray:
    """Pulse phases φ = frac(ν Δ + ν̇ Δ²/2 + ν̈ Δ³/6) ∈ [0, 1), Δ = t − t0.

    Parameters
    ----------
    times : array [s]
        Arrival times (barycentred, the ephemeris' time scale and origin).
    ephemeris : Ephemeris

    Each term's whole turns are dropped before the terms are added (ν Δ alone is ~1e10 turns
    for a decade of Crab data), so the phase carries only the rounding of the products,
    ~1e-16 × the cycle count (2e-6 turns after 1e10 turns).
    """
    eph = ephemeris.check()
    t = np.asarray(times, dtype=np.float64)
    if not np.all(np.isfinite(t)):
        bad = int(np.flatnonzero(~np.isfinite(t.reshape(-1)))[0])
        raise PulsarError(f"{where}[{bad}]: expected finite times, got {t.reshape(-1)[bad]!r}")
    dt = t - float(eph.epoch)
    parts = (float(eph.frequency) * dt, 0.5 * float(eph.frequency_derivative) * dt * dt,
             float(eph.frequency_second_derivative) * dt ** 3 / 6.0)
    phase = np.zeros_like(dt)
    for p in parts:
        phase = phase + (p - np.floor(p))
    phase = phase - np.floor(phase)
    return np.where(phase >= 1.0, 0.0, phase)  # 1 − ε rounding up


def pulse_times(phases: Any, frequency: float) -> np.ndarray:
    """Pulse time τ = φ/ν [s] of phases (the likelihood's "time" of a pulsar event)."""
    return np.asarray(phases, dtype=np.float64) / float(frequency)


def pulsar_redshift(distance_kpc: float, H0: float = REFERENCE_H0) -> float:
    """z_eff = H0 d / c (dimensionless): the redshift whose κ_* = k₁ z_eff at first order."""
    return float(H0) * float(distance_kpc) * KPC_MPC / C_KM_S


def kappa_slope(card: Any, params: Any = None) -> float:
    """k₁ = dκ_*/dz (0) = Σ of the coefficients of the terms without HI (exact, any Ωm)."""
    card = as_card(card)
    coeffs = card.term_coefficients(params)
    return float(sum(c for c, t in zip(coeffs, card.terms, strict=True) if t.q == 0))


def no_first_order_pulsars(card: Any, sources: Any, params: Any = None) -> tuple[str, ...]:
    """Names of the pulsar cards among ``sources`` at which ``card`` has k₁ = 0 (exactly).

    At such a source the card predicts no first-order lag: κ_*(z_eff) is only the O(z_eff²)
    remainder of a cosmological formula at a Galactic distance, so no Λ limit is reported
    from it (:func:`no_first_order_note`).
    """
    pulsars = tuple(s.name for s in sources if getattr(s, "pulsar", None) is not None)
    return pulsars if pulsars and kappa_slope(card, params) == 0.0 else ()


#: How the note of a result without a first-order constraint begins (the CLI looks for it).
NO_FIRST_ORDER = "no first-order constraint"


def no_first_order_note(card_name: str, blind: Sequence[str], num_sources: int,
                        sub: float | None = None, sup: float | None = None) -> str:
    """The note of a result with pulsars at which the card has k₁ = 0.

    When every one of the ``num_sources`` sources is such a pulsar (no Λ limit is given),
    the note says why, with the limits ``sub``/``sup`` [GeV] the O(z_eff²) remainder would
    give; otherwise it says that those pulsars add nothing to the limits.
    """
    names = ", ".join(blind)
    if len(blind) < num_sources:
        return (f"the pulsar(s) {names} add no first-order constraint on {card_name} "
                "(k₁ = 0): the limits come from the other sources")
    shown = ", ".join(f"{side} {v:.3g} GeV" for side, v in (("subluminal", sub),
                                                           ("superluminal", sup))
                      if v is not None)
    return (f"{NO_FIRST_ORDER}: k₁ = dκ_*/dz(0) = 0 for {card_name}, so it predicts "
            f"no first-order lag from the pulsar(s) {names}; κ_*(z_eff) is the "
            "O(z_eff²) remainder of a cosmological formula at a Galactic distance "
            "(H0-dependent, not a model of the Galaxy), so no Λ limit is given"
            + (f" (the remainder would give {shown})" if shown else ""))


def kappa_curvature(card: Any, params: Any = None, cosmo: Any = DEFAULT_COSMOLOGY) -> float:
    """κ_*''(0) = Σ_{q=0} c (m+p − 3Ωm/2) + Σ_{q=1} c (exact; E'(0) = 3Ωm/2, HI'(0) = 1)."""
    card = as_card(card)
    om = float(as_cosmology(cosmo).Om0)
    coeffs = card.term_coefficients(params)
    total = 0.0
    for c, t in zip(coeffs, card.terms, strict=True):
        if t.q == 0:
            total += c * (t.power - 1.5 * om)
        elif t.q == 1:
            total += c
    return float(total)


def pulsar_kappa(card: Any, distance_kpc: float, params: Any = None,
                 cosmo: Any = DEFAULT_COSMOLOGY) -> float:
    """The pulsar's effective κ in the λ convention: k₁ · H0 d / c (H0 of ``cosmo``)."""
    H0 = float(as_cosmology(cosmo).H0)
    return kappa_slope(card, params) * pulsar_redshift(distance_kpc, H0)


def pulsar_delay(energy: Any, scale_gev: float, card: Any, distance_kpc: float,
                 e_ref: float = 0.0, params: Any = None) -> np.ndarray:
    """Δt(E) = k₁ (I+1)/2 (d/c) (E^I − E_ref^I)/Λ^I [s]; energies [TeV], Λ [GeV] (no H0)."""
    card = as_card(card)
    order = card.order
    d_over_c = float(distance_kpc) * KPC_MPC * MPC_KM / C_KM_S  # s
    scale_tev = float(scale_gev) * 1e-3
    e = np.asarray(energy, dtype=np.float64)
    return (kappa_slope(card, params) * 0.5 * (order + 1) * d_over_c
            * (e ** order - float(e_ref) ** order) / scale_tev ** order)


# ----------------------------------------------------------------------------------------------
# the card's pulsar section


@dataclass(frozen=True)
class PulsarSpec:
    """What a pulsar card adds to a source card (frozen, hashable).

    Attributes
    ----------
    distance_kpc : float
    ephemeris : Ephemeris
    phase_min, phase_max : float
        The phase window of the likelihood (0 ≤ φ_min < φ_max ≤ 1).
    off_pulse : tuple (float, float) or ()
        Off-pulse phase interval where the flat background rate is measured.
    phases, sigmas, amplitudes : tuple of float
        The pulse profile: Gaussians in phase (centres, widths [phase], peak heights).
    """

    distance_kpc: float
    ephemeris: Ephemeris
    phase_min: float
    phase_max: float
    off_pulse: tuple[float, ...]
    phases: tuple[float, ...]
    sigmas: tuple[float, ...]
    amplitudes: tuple[float, ...]

    @property
    def frequency(self) -> float:
        """ν at the epoch [Hz]."""
        return float(self.ephemeris.frequency)

    def template(self) -> GaussianPulses:
        """The periodic template in pulse time (:func:`periodic_template`)."""
        return periodic_template(self.phases, self.sigmas, self.amplitudes, self.frequency)

    def pulse_times(self, times: Any) -> np.ndarray:
        """Pulse times τ = φ/ν [s] of arrival times [s] folded with the ephemeris."""
        return pulse_times(fold(times, self.ephemeris), self.frequency)


def periodic_template(phases: Sequence[float], sigmas: Sequence[float],
                      amplitudes: Sequence[float], frequency: float,
                      num_images: int = NUM_IMAGES) -> GaussianPulses:
    """Gaussian pulses in phase as a periodic template in pulse time [s].

    Each pulse (centre φ_k, width σ_k in phase) becomes Gaussians at (φ_k + j)/ν, width σ_k/ν,
    for j = −num_images … num_images, so that C(τ − Δt) on the window is the periodic profile
    shifted by ν Δt for |ν Δt| up to ``num_images`` − 1 periods.
    """
    period = 1.0 / float(frequency)
    means, sigs, amps = [], [], []
    for j in range(-num_images, num_images + 1):
        for p, s, a in zip(phases, sigmas, amplitudes, strict=True):
            means.append((float(p) + j) * period)
            sigs.append(float(s) * period)
            amps.append(float(a))
    return GaussianPulses(means=tuple(means), sigmas=tuple(sigs), amplitudes=tuple(amps))


def check_H0(card: Any, H0: float) -> None:
    """Refuse a pulsar card whose stored z_eff = H0 d/c was made for another H0.

    The lag of a pulsar is H0-free only when λ = 1/(H0 Λ^I) and z_eff use the same H0; a card
    loaded by name holds z_eff at :data:`REFERENCE_H0`. Any other card passes.

    Raises
    ------
    ValueError
        Naming the card, both H0 and the fix (:func:`for_H0`, which the commands' ``--H0``
        applies).
    """
    spec = getattr(card, "pulsar", None)
    if spec is None:
        return
    want = pulsar_redshift(spec.distance_kpc, H0)
    if not math.isclose(float(card.redshift), want, rel_tol=1e-9):
        made_for = float(card.redshift) * C_KM_S / (float(spec.distance_kpc) * KPC_MPC)
        raise ValueError(
            f"pulsar card {card.name!r} holds z_eff = H0 d/c = {float(card.redshift):.6g} for "
            f"H0 = {made_for:.6g} km/s/Mpc, but this analysis uses H0 = {float(H0):g}: its Λ "
            f"would be off by a factor (H0 ratio)^(1/I); pass the card through "
            f"bayeslag.sources.pulsar.for_H0(card, {float(H0):g}) (the commands' --H0 does)")


def for_H0(card: Any, H0: float) -> Any:
    """The card with its z_eff at ``H0`` (pulsar cards; any other card is returned as is)."""
    spec = getattr(card, "pulsar", None)
    if spec is None or float(H0) == REFERENCE_H0:
        return card
    return replace(card, redshift=pulsar_redshift(spec.distance_kpc, H0))


_PULSAR_KEYS = {"frequency", "frequency_derivative", "frequency_second_derivative",
                "epoch", "epoch_mjd", "phase_min", "phase_max", "off_pulse"}
_PROFILE_KEYS = {"kind", "phases", "sigmas", "amplitudes"}


def _phase_pair(path: Any, value: Any, key: str) -> tuple[float, float]:
    if not isinstance(value, list) or len(value) != 2:
        raise CardError(path, key, f"expected [phase_start, phase_end], got {value!r}")
    a, b = (as_float(path, v, f"{key}[{i}]") for i, v in enumerate(value))
    for x in (a, b):
        check_range(path, key, x, 0.0, 1.0, "phases lie in [0, 1]")
    if not a < b:
        raise CardError(path, key, f"expected phase_start < phase_end, got {value!r}")
    return a, b


def parse_pulsar(path: Any, data: dict[str, Any], template_table: Any) -> PulsarSpec:
    """The ``distance_kpc``, ``[pulsar]`` and ``[signal.template]`` of a pulsar card.

    Called by :mod:`bayeslag.sources.card`; every error is a :class:`CardError` naming the
    file and the key.
    """
    distance = get_float(path, data, "distance_kpc")
    check_range(path, "distance_kpc", distance, *DISTANCE_RANGE_KPC,
                "a pulsar distance in kpc (Galactic pulsars 0.1-20 kpc, Magellanic Clouds "
                "50-62 kpc)")
    table = data.get("pulsar")
    if not isinstance(table, dict):
        raise CardError(path, "pulsar", "a card with distance_kpc needs a [pulsar] table "
                        "(frequency, its derivatives, epoch, phase_min, phase_max)")
    unknown = sorted(set(table) - _PULSAR_KEYS)
    if unknown:
        raise CardError(path, f"pulsar.{unknown[0]}", f"unknown key; expected one of "
                        f"{', '.join(sorted(_PULSAR_KEYS))}")
    for key in ("frequency", "phase_min", "phase_max"):
        if key not in table:
            raise CardError(path, f"pulsar.{key}", "missing required key")
    if "epoch" in table and "epoch_mjd" in table:
        raise CardError(path, "pulsar.epoch_mjd", "give the epoch once: epoch [s] or "
                        "epoch_mjd [MJD]")
    fields = {k: get_float(path, table, k, "pulsar.", default=0.0)
              for k in ("frequency", "frequency_derivative", "frequency_second_derivative")}
    epoch = (get_float(path, table, "epoch_mjd", "pulsar.") * SECONDS_PER_DAY
             if "epoch_mjd" in table else get_float(path, table, "epoch", "pulsar.",
                                                    default=0.0))
    eph = Ephemeris(fields["frequency"], fields["frequency_derivative"],
                    fields["frequency_second_derivative"], epoch)
    try:
        eph.check("pulsar")
    except PulsarError as exc:
        key, _, msg = str(exc).partition(": ")
        raise CardError(path, key, msg) from None
    phase_min = get_float(path, table, "phase_min", "pulsar.")
    phase_max = get_float(path, table, "phase_max", "pulsar.")
    check_range(path, "pulsar.phase_min", phase_min, 0.0, 1.0, "phases lie in [0, 1]")
    check_range(path, "pulsar.phase_max", phase_max, 0.0, 1.0, "phases lie in [0, 1]")
    if not phase_min < phase_max:
        raise CardError(path, "pulsar.phase_max", f"expected phase_max > phase_min, got "
                        f"{phase_min} and {phase_max}")
    off = (_phase_pair(path, table["off_pulse"], "pulsar.off_pulse")
           if "off_pulse" in table else ())

    where = "signal.template."
    if not isinstance(template_table, dict):
        raise CardError(path, "signal.template", "expected a table [signal.template]")
    if template_table.get("kind") != "phase_gaussians":
        raise CardError(path, f"{where}kind", f"a pulsar card's template is kind = "
                        f"\"phase_gaussians\" (pulses in phase), got "
                        f"{template_table.get('kind')!r}")
    missing = sorted(_PROFILE_KEYS - set(template_table))
    extra = sorted(set(template_table) - _PROFILE_KEYS)
    if missing or extra:
        key = (missing or extra)[0]
        raise CardError(path, f"{where}{key}", "missing required key" if missing else
                        f"unknown key; expected {', '.join(sorted(_PROFILE_KEYS))}")
    lists = {}
    for key in ("phases", "sigmas", "amplitudes"):
        value = template_table[key]
        if not isinstance(value, list) or not value or len(value) > 100:
            raise CardError(path, f"{where}{key}", f"expected 1-100 numbers, got {value!r}")
        lists[key] = tuple(as_float(path, v, f"{where}{key}[{i}]") for i, v in enumerate(value))
    n = len(lists["phases"])
    for key in ("sigmas", "amplitudes"):
        if len(lists[key]) != n:
            raise CardError(path, f"{where}{key}", f"expected {n} values (as many as phases), "
                            f"got {len(lists[key])}")
    for i, (p, s, a) in enumerate(zip(lists["phases"], lists["sigmas"], lists["amplitudes"],
                                      strict=True)):
        check_range(path, f"{where}phases[{i}]", p, 0.0, 1.0, "phases lie in [0, 1)")
        check_range(path, f"{where}sigmas[{i}]", s, 1e-5, 0.25, "a pulse width in phase: "
                    "narrower than 1e-5 is unresolved, wider than 0.25 is not a pulse")
        check_range(path, f"{where}amplitudes[{i}]", a, 1e-30, 1e30, "relative peak heights")
    return PulsarSpec(distance_kpc=distance, ephemeris=eph, phase_min=phase_min,
                      phase_max=phase_max, off_pulse=off, phases=lists["phases"],
                      sigmas=lists["sigmas"], amplitudes=lists["amplitudes"])


# ----------------------------------------------------------------------------------------------
# background and template from data


def off_pulse_fraction(phases: Any, off_pulse: tuple[float, float],
                       window: tuple[float, float]) -> tuple[float, float]:
    """Background fraction of the window's events from the flat off-pulse rate.

    The off-pulse count n_off over a width w_off gives the background count expected in the
    window, n_off · w_win / w_off; divided by the window's count n_win that is the fraction
    w_b of the likelihood (capped below 1). Returns (fraction, its Poisson standard error).
    Where the two intervals overlap the shared events count in both (the estimate is still
    unbiased; its error is then slightly underestimated).
    """
    phi = np.asarray(phases, dtype=np.float64)
    a, b = (float(x) for x in off_pulse)
    lo, hi = (float(x) for x in window)
    if not (0.0 <= a < b <= 1.0 and 0.0 <= lo < hi <= 1.0):
        raise PulsarError(f"off_pulse_fraction: expected phase intervals inside [0, 1] with "
                          f"start < end, got off_pulse = {off_pulse!r}, window = {window!r}")
    n_off = int(np.count_nonzero((phi >= a) & (phi < b)))
    n_win = int(np.count_nonzero((phi >= lo) & (phi < hi)))
    if n_win == 0:
        raise PulsarError(f"off_pulse_fraction: no events in the window {window!r}")
    scale = (hi - lo) / (b - a)
    frac = n_off * scale / n_win
    return min(frac, 1.0 - 1e-9), math.sqrt(max(n_off, 1)) * scale / n_win


def fit_pulse_profile(phases: Any, window: tuple[float, float], guess: tuple[float, float]
                      ) -> dict[str, float]:
    """Unbinned fit of one Gaussian pulse on a flat background to phases in ``window``.

    The template built from the low-energy photons (as flare templates are): maximise
    Σ log[f g(φ; μ, σ)/G + (1 − f)/w] over the window (g wrapped over ±2 periods, G its mass in
    the window, w the window width) with scipy's Nelder–Mead from ``guess`` = (μ, σ).
    Returns μ, σ, the signal fraction f and their standard errors (inverse Hessian).
    """
    from scipy import optimize, special

    phi = np.asarray(phases, dtype=np.float64)
    lo, hi = (float(x) for x in window)
    phi = phi[(phi >= lo) & (phi < hi)]
    if phi.size < 10:
        raise PulsarError(f"fit_pulse_profile: {phi.size} events in the window {window!r}; at "
                          "least 10 are needed")
    shifts = np.arange(-2, 3)

    def nll(x: np.ndarray) -> float:
        mu, log_sig, logit_f = x
        sig, f = math.exp(log_sig), 1.0 / (1.0 + math.exp(-logit_f))
        centres = mu + shifts
        z = (phi[:, None] - centres) / sig
        dens = np.exp(-0.5 * z * z).sum(axis=1) / (sig * math.sqrt(2.0 * math.pi))
        mass = (special.ndtr((hi - centres) / sig) - special.ndtr((lo - centres) / sig)).sum()
        return -float(np.sum(np.log(f * dens / mass + (1.0 - f) / (hi - lo))))

    x0 = np.array([guess[0], math.log(guess[1]), 0.0])
    res = optimize.minimize(nll, x0, method="Nelder-Mead",
                            options={"xatol": 1e-6, "fatol": 1e-6, "maxiter": 4000})
    mu, log_sig, logit_f = res.x
    # standard errors from a finite-difference Hessian in (μ, σ, f)
    sig, f = math.exp(log_sig), 1.0 / (1.0 + math.exp(-logit_f))

    def nll_nat(y: np.ndarray) -> float:
        return nll(np.array([y[0], math.log(y[1]), math.log(y[2] / (1 - y[2]))]))

    y = np.array([mu, sig, f])
    h = np.array([1e-4 * max(sig, 1e-6), 1e-4 * sig, 1e-4 * max(min(f, 1 - f), 1e-6)])
    hess = np.zeros((3, 3))
    for i in range(3):
        for j in range(3):
            ei, ej = np.eye(3)[i] * h[i], np.eye(3)[j] * h[j]
            hess[i, j] = (nll_nat(y + ei + ej) - nll_nat(y + ei - ej) - nll_nat(y - ei + ej)
                          + nll_nat(y - ei - ej)) / (4 * h[i] * h[j])
    try:
        err = np.sqrt(np.diag(np.linalg.inv(hess)))
    except np.linalg.LinAlgError:
        err = np.full(3, np.nan)
    return {"phase": float(mu % 1.0), "sigma": float(sig), "signal_fraction": float(f),
            "phase_error": float(err[0]), "sigma_error": float(err[1]),
            "signal_fraction_error": float(err[2]), "converged": bool(res.success)}
