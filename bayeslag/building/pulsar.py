"""A pulsar card and its folded events from real photon data (``bayeslag source build-pulsar``).

The steps of :func:`build_pulsar_source`, on an event list with absolute times (an
``MJDREF`` and a ``TIMESYS``, as DL3 and FT1 files have):

1. :func:`seconds_since_epoch`: the arrival times as seconds since the ephemeris epoch in TDB
   (the time scale of pulsar timing solutions), *barycentred* with astropy when the times
   were recorded at the observatory (``Time.light_travel_time`` to the solar-system
   barycentre with astropy's built-in ERFA ephemeris, for the site's geodetic position and the
   pulsar's direction; no download), or taken as barycentric TDB already (files with
   ``TIMEREF = 'SOLARSYSTEM'``, e.g. after Fermi's ``gtbary``);
2. the phases φ = frac(ν Δ + ν̇ Δ²/2 + ν̈ Δ³/6) (:func:`bayeslag.sources.pulsar.fold`) with the
   ephemeris of a pulsar card (``--ephemeris``: frequency, its derivatives, ``epoch_mjd``,
   the phase window, the off-pulse interval and a first guess of the pulse);
3. the pulse from the *template-band* (low-energy) photons in the phase window: one Gaussian
   in phase on a flat background, fitted unbinned
   (:func:`bayeslag.sources.pulsar.fit_pulse_profile`), as flare templates are built from the
   low-energy photons, and ``e_ref`` = their mean energy (the template photons are themselves
   delayed by about Δt(⟨E⟩), the lever :mod:`bayeslag.building.pipeline` uses too);
4. the background of the *fit band* from its off-pulse phases: flat in phase, its fraction of
   the window's events from the off-pulse rate (:func:`~bayeslag.sources.pulsar.off_pulse_fraction`)
   and its spectrum a power law fitted to the off-pulse energies;
5. the signal spectrum of the fit-band window events (the background mixed in at that
   fraction, :func:`~bayeslag.building.spectra.fit_spectrum`);
6. the card (``class = "pulsar"``, ``distance_kpc``, ``[pulsar]``, a ``phase_gaussians``
   template, the spectra and background, a ``[provenance]`` table) and the fit-band window
   events with ``TIME`` = the pulse time τ = φ/ν [s], so that ``bayeslag limits --events
   EVENTS --source CARD`` runs directly.

astropy's ``light_travel_time`` is the geometric (Roemer) delay, its built-in ERFA ``epv00``
ephemeris consistent with JPL DE405 to 11.2 km, i.e. 4 µs (astropy's documentation): 1.2e-4
Crab turns. The Shapiro delay of the Sun,
(2GM☉/c³) ln(2/(1 − cos θ)) with θ the pulsar's angle from the Sun (6.8 µs at 90°, 27 µs at 30°,
93 µs at 1°), is left out: for the Crab (29.7 Hz) 6.8 µs is 2e-4 turns, 1/60 of its
P2 width, and it changes slowly over a campaign (a constant offset only moves the fitted pulse).

Without barycentring, times at a ground observatory are off by up to ±499 s (the Roemer
delay) over the year, i.e. ±1.5e4 Crab turns: the pulse is washed out. A file that says its
times are local (``TIMEREF = 'LOCAL'``/``'TOPOCENTER'``/``'GEOCENTER'``) is therefore refused
unless ``barycentre`` is asked for (or the caller states the times are barycentric); Fermi-LAT
times (spacecraft) cannot be barycentred here (that needs the spacecraft file: use
``gtbary``).
"""

from __future__ import annotations

import dataclasses
import math
import shlex
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from bayeslag._internal.jsonio import git_revision
from bayeslag.building.selection import (
    MIN_FIT_EVENTS,
    MIN_TEMPLATE_EVENTS,
    BuildError,
    template_band_edges,
)
from bayeslag.building.spectra import SPECTRUM_KINDS, SpectralFit, fit_spectrum
from bayeslag.events import EventList
from bayeslag.sources.card import CARD_NAME
from bayeslag.sources.pulsar import (
    SECONDS_PER_DAY,
    Ephemeris,
    PulsarError,
    fit_pulse_profile,
    fold,
    off_pulse_fraction,
    pulse_times,
)
from bayeslag.sources.spectra import PowerLaw

__all__ = [
    "LTT_STEP_S",
    "TIMEREF_BARYCENTRIC",
    "TIMEREF_LOCAL",
    "PulsarBuildConfig",
    "PulsarBuildResult",
    "build_pulsar_source",
    "header_frame",
    "light_travel_time_s",
    "seconds_since_epoch",
    "site_from_header",
    "write_pulsar_build",
]

#: ``TIMEREF`` values (OGIP) of times already at the solar-system barycentre.
TIMEREF_BARYCENTRIC = ("SOLARSYSTEM", "BARYCENTER", "BARYCENTRE", "BARYCENTRIC")
#: ``TIMEREF`` values of times recorded at the observatory or the geocentre.
TIMEREF_LOCAL = ("LOCAL", "TOPOCENTER", "TOPOCENTRE", "GEOCENTER", "GEOCENTRE")
#: The time systems astropy converts to TDB without a network (IERS-free scales).
_TIME_SCALES = ("tt", "tdb", "tai", "utc", "tcg", "tcb")
#: Node spacing [s] of the interpolated light travel time (:func:`light_travel_time_s`).
LTT_STEP_S = 300.0
#: Earliest ephemeris epoch accepted [MJD]: 1968, before any pulsar was timed.
_MIN_EPOCH_MJD = 40_000.0


def light_travel_time_s(t: Any, coord: Any, step_s: float | None = None) -> np.ndarray:
    """Light travel time to the solar-system barycentre [s] of each time (astropy, fast).

    astropy's ``Time.light_travel_time`` costs ~0.2 ms per time (10 s for 44 000 events), so
    it is evaluated on nodes every ``step_s`` (:data:`LTT_STEP_S`) seconds that bracket the
    times and interpolated with the local cubic through the four nodes around each time. The
    delay is the annual Roemer term (±499 s, period 1 yr) plus the site's diurnal term
    (≤ R_⊕/c = 21 ms, period 1 d); the cubic's error is ≤ (9/16) A (ω h)⁴/24 ≈ 1e-10 s for the
    diurnal term at h = 300 s (checked against the direct evaluation in the tests).

    Parameters
    ----------
    t : astropy Time with a ``location``
    coord : astropy SkyCoord (the source direction)
    """
    from astropy import units as u
    from astropy.time import Time, TimeDelta

    h = float(LTT_STEP_S if step_s is None else step_s)
    t = t.reshape(-1)
    if t.size <= 64:
        return np.asarray(t.light_travel_time(coord, kind="barycentric").to_value(u.s))
    t_ref = t[0]
    rel = np.asarray((t - t_ref).to_value(u.s), dtype=np.float64)
    k = np.floor(rel / h).astype(np.int64)
    nodes = np.unique(np.concatenate([k - 1, k, k + 1, k + 2]))
    node_t = Time(t_ref, location=t.location) + TimeDelta(nodes * h, format="sec")
    node_ltt = np.asarray(node_t.light_travel_time(coord, kind="barycentric").to_value(u.s))
    x = rel / h - k  # in [0, 1): nodes at −1, 0, 1, 2
    idx = np.searchsorted(nodes, k)
    f = [node_ltt[idx + j] for j in (-1, 0, 1, 2)]
    w = (-x * (x - 1) * (x - 2) / 6, (x + 1) * (x - 1) * (x - 2) / 2,
         -(x + 1) * x * (x - 2) / 2, (x + 1) * x * (x - 1) / 6)
    return f[0] * w[0] + f[1] * w[1] + f[2] * w[2] + f[3] * w[3]


def header_frame(path: str | Path) -> tuple[str, tuple[float, float, float] | None]:
    """Where a file's times were taken: its ``TIMEREF`` (upper case, '' if none) and site.

    Reads the ``EVENTS`` header once. The site is the observatory's (longitude [deg],
    latitude [deg], height [m]) from GADF DL3's ``GEOLON``/``GEOLAT``/``ALTITUDE``; ``None``
    when the file has no such keys (CSV files, FT1).
    """
    from astropy.io import fits

    try:
        header = fits.getheader(path, "EVENTS")
    except (OSError, KeyError, IndexError):
        return "", None
    timeref = str(header.get("TIMEREF", "")).strip().upper()
    if not all(k in header for k in ("GEOLON", "GEOLAT")):
        return timeref, None
    try:
        lon, lat = float(header["GEOLON"]), float(header["GEOLAT"])
        height = float(header.get("ALTITUDE", 0.0))
    except (TypeError, ValueError):
        return timeref, None
    if not (math.isfinite(lon) and math.isfinite(lat) and math.isfinite(height)):
        return timeref, None
    return timeref, (lon, lat, height)


def site_from_header(path: str | Path) -> tuple[float, float, float] | None:
    """The observatory's (longitude [deg], latitude [deg], height [m]) from a FITS header.

    The site of :func:`header_frame`; ``None`` when the header has none.
    """
    return header_frame(path)[1]


def _check_site(site: Sequence[float]) -> tuple[float, float, float]:
    try:
        lon, lat, height = (float(v) for v in site)
    except (TypeError, ValueError):
        raise BuildError(f"site: expected (longitude deg, latitude deg, height m), got "
                         f"{site!r}", field="site") from None
    if not (math.isfinite(lon) and -360 <= lon <= 360 and math.isfinite(lat)
            and -90 <= lat <= 90 and math.isfinite(height) and -500 <= height <= 1e5):
        raise BuildError(f"site: longitude {lon!r} deg must lie in [-360, 360], latitude "
                         f"{lat!r} deg in [-90, 90] and height {height!r} m in [-500, 1e5] "
                         "(an orbit is not a site)", field="site")
    return lon, lat, height


def seconds_since_epoch(events: EventList, epoch_mjd: float, *, barycentre: bool,
                        site: Sequence[float] | None = None, ra_deg: float | None = None,
                        dec_deg: float | None = None) -> tuple[np.ndarray, list[str]]:
    """Arrival times as TDB seconds since ``epoch_mjd`` (TDB), barycentred if asked.

    Parameters
    ----------
    events : EventList
        With ``meta.mjdref`` and ``meta.timesys`` (absolute times: MJDREF + timeref_s + TIME).
    epoch_mjd : float [MJD, TDB]
        The ephemeris epoch.
    barycentre : bool
        Add the light travel time to the solar-system barycentre (astropy, built-in ERFA
        ephemeris) for the observatory ``site`` and the direction (``ra_deg``, ``dec_deg``),
        the list's ``RA_OBJ``/``DEC_OBJ`` by default; else the times are taken as barycentric.
    site : (lon deg, lat deg, height m), optional
        Needed with ``barycentre``.

    Returns
    -------
    (array [s], list of str)
        Δ = t_TDB,bary − epoch, and notes saying what was done.
    """
    from astropy import units as u
    from astropy.coordinates import EarthLocation, SkyCoord
    from astropy.time import Time, TimeDelta

    meta = events.meta
    if meta.mjdref is None:
        raise BuildError("folding needs absolute times: the event list has no MJDREF (a CSV "
                         "list? write it as FITS with MJDREFI/MJDREFF and TIMESYS)",
                         field="events")
    scale = (meta.timesys or "").strip().lower()
    if scale not in _TIME_SCALES:
        raise BuildError(f"folding needs a known time system: TIMESYS = {meta.timesys!r}; "
                         f"expected one of {', '.join(s.upper() for s in _TIME_SCALES)}",
                         field="events")
    epoch_mjd = float(epoch_mjd)
    if not (math.isfinite(epoch_mjd) and epoch_mjd >= _MIN_EPOCH_MJD):
        raise BuildError(f"ephemeris: epoch MJD {epoch_mjd!r} is not an MJD after 1968 (give "
                         "the card's [pulsar] epoch_mjd, in TDB)", field="ephemeris")
    mjdref_int = math.floor(meta.mjdref)
    t = Time(float(mjdref_int), meta.mjdref - mjdref_int, format="mjd", scale=scale)
    t = t + TimeDelta(meta.timeref_s + np.asarray(events.time, dtype=np.float64),
                      format="sec")
    notes = [f"times: MJDREF {meta.mjdref!r} {meta.timesys} + TIME, converted to TDB"]
    if barycentre:
        if site is None:
            raise BuildError("barycentring needs the observatory's position: the file has no "
                             "GEOLON/GEOLAT/ALTITUDE; give the site (--site LON,LAT,HEIGHT)",
                             field="site")
        lon, lat, height = _check_site(site)
        ra = meta.ra_obj if ra_deg is None else float(ra_deg)
        dec = meta.dec_obj if dec_deg is None else float(dec_deg)
        if ra is None or dec is None:
            raise BuildError("barycentring needs the pulsar's direction: the file has no "
                             "RA_OBJ/DEC_OBJ; give --ra and --dec", field="ra_deg")
        loc = EarthLocation.from_geodetic(lon * u.deg, lat * u.deg, height * u.m)
        coord = SkyCoord(ra * u.deg, dec * u.deg, frame="icrs")
        t = Time(t, location=loc)
        ltt_s = light_travel_time_s(t, coord)
        tb = t.tdb + TimeDelta(ltt_s, format="sec")
        notes.append(f"barycentred with astropy (built-in ERFA ephemeris, interpolated from "
                     f"nodes every {LTT_STEP_S:g} s) for the site lon "
                     f"{lon:g} deg, lat {lat:g} deg, height {height:g} m and RA {ra:g}, Dec "
                     f"{dec:g} deg: light travel time {float(np.min(ltt_s)):.6g} to "
                     f"{float(np.max(ltt_s)):.6g} s")
    else:
        tb = t.tdb
        notes.append("times taken as barycentric (not barycentred here)")
    epoch_int = math.floor(epoch_mjd)
    t0 = Time(float(epoch_int), epoch_mjd - epoch_int, format="mjd", scale="tdb")
    return np.asarray((tb - t0).to_value(u.s), dtype=np.float64), notes


@dataclass(frozen=True)
class PulsarBuildConfig:
    """What :func:`build_pulsar_source` builds.

    Attributes
    ----------
    name : str
        Card name.
    ephemeris_card : SourceCard
        A pulsar card (``bayeslag.sources.load_source``): its distance, ephemeris (with an
        ``epoch_mjd`` in TDB), phase window, off-pulse interval and pulse (the fit's first
        guess) are used.
    template_band, fit_band : (float, float) [TeV]
        Disjoint energy bands: the pulse is fitted to the template band, the lag to the fit
        band.
    barycentre : bool
        Barycentre the times (else they are taken as barycentric).
    site : (lon deg, lat deg, height m) or None
    ra_deg, dec_deg : float or None
        The pulsar's direction for barycentring (default the list's RA_OBJ/DEC_OBJ).
    spectrum : {'power_law', 'power_law_cutoff'}
    title, note : str
    """

    name: str
    ephemeris_card: Any
    template_band: tuple[float, float]
    fit_band: tuple[float, float]
    barycentre: bool = False
    site: tuple[float, float, float] | None = None
    ra_deg: float | None = None
    dec_deg: float | None = None
    spectrum: str = "power_law"
    title: str = ""
    note: str = ""

    def __post_init__(self) -> None:
        from bayeslag.building.selection import check_bands

        if not isinstance(self.name, str) or not CARD_NAME.match(self.name):
            raise BuildError(f"name: card name {self.name!r} must start with a letter and "
                             "contain only letters, digits, '_', '-' and '.'", field="name")
        if getattr(self.ephemeris_card, "pulsar", None) is None:
            raise BuildError(f"ephemeris: card {getattr(self.ephemeris_card, 'name', '?')!r} "
                             "is not a pulsar card (it has no distance_kpc and [pulsar] table)",
                             field="ephemeris")
        if self.spectrum not in SPECTRUM_KINDS:
            raise BuildError(f"spectrum: unknown kind {self.spectrum!r}; expected one of "
                             f"{', '.join(SPECTRUM_KINDS)}", field="spectrum")
        tb, fb = check_bands(self.template_band, self.fit_band, False)
        object.__setattr__(self, "template_band", tb)
        object.__setattr__(self, "fit_band", fb)
        if self.site is not None:
            object.__setattr__(self, "site", _check_site(self.site))


class PulsarBuildResult(NamedTuple):
    """What :func:`build_pulsar_source` made (nothing written yet).

    Attributes
    ----------
    card : dict
        The pulsar card, for :func:`~bayeslag.building.cardio.card_toml`.
    fit_events : EventList
        The fit-band events in the phase window, ``time`` = pulse time φ/ν [s].
    phases : array
        The phase of every event read (after barycentring).
    pulse : dict
        The pulse fitted to the template band (:func:`fit_pulse_profile`).
    background_fraction, background_fraction_err : float
    spectrum : SpectralFit
    background_spectrum : SpectralFit or None
    e_ref : float [TeV]
    notes : tuple of str
    counts : dict
        Events read, in each band, in the window and the off-pulse interval.
    """

    card: dict[str, Any]
    fit_events: EventList
    phases: np.ndarray
    pulse: dict[str, float]
    background_fraction: float
    background_fraction_err: float
    spectrum: SpectralFit
    background_spectrum: SpectralFit | None
    e_ref: float
    notes: tuple[str, ...]
    counts: dict[str, int]

    def summary(self) -> dict[str, Any]:
        """The numbers a caller prints."""
        return {"name": self.card["name"], "distance_kpc": self.card["distance_kpc"],
                **self.counts, "pulse": dict(self.pulse),
                "background_fraction": self.background_fraction,
                "background_fraction_err": self.background_fraction_err,
                "spectral_index": self.spectrum.index,
                "spectral_index_err": _finite(self.spectrum.index_err),
                "background_index": None if self.background_spectrum is None
                else self.background_spectrum.index,
                "e_ref_tev": self.e_ref, "window": dict(self.card["window"]),
                "phase_window": [self.card["pulsar"]["phase_min"],
                                 self.card["pulsar"]["phase_max"]],
                "notes": list(self.notes)}


def _finite(x: float | None) -> float | None:
    return None if x is None or not math.isfinite(x) else float(x)


def _in(phi: np.ndarray, lo: float, hi: float) -> np.ndarray:
    return (phi >= lo) & (phi < hi)


def build_pulsar_source(events: EventList, config: PulsarBuildConfig, *,
                        command: Sequence[str] | None = None, paths: Sequence[Any] = (),
                        provenance: bool = True) -> PulsarBuildResult:
    """Fold, fit the pulse and the background, and make the pulsar card (module doc).

    Raises
    ------
    BuildError
        Naming the argument at fault (``field``) and the numbers.
    """
    from bayeslag._internal.jsonio import to_plain

    spec = config.ephemeris_card.pulsar
    eph = spec.ephemeris
    epoch_mjd = float(eph.epoch) / SECONDS_PER_DAY
    events = events.selected()  # drop simulator padding (mask), keeping every column
    dt, notes = seconds_since_epoch(events, epoch_mjd, barycentre=config.barycentre,
                                    site=config.site, ra_deg=config.ra_deg,
                                    dec_deg=config.dec_deg)
    try:
        phi = fold(dt, Ephemeris(eph.frequency, eph.frequency_derivative,
                                 eph.frequency_second_derivative, 0.0))
    except PulsarError as exc:
        raise BuildError(str(exc), field="events") from None
    lo, hi = spec.phase_min, spec.phase_max
    energy = np.asarray(events.energy, dtype=np.float64)
    t_lo, t_hi = config.template_band
    e_lo, e_hi = config.fit_band
    # touching bands: a photon on the shared edge goes to the fit band only (as split_bands)
    t_in_lo, t_in_hi = template_band_edges(config.template_band, config.fit_band)
    in_tmpl = (energy >= t_in_lo) & (energy <= t_in_hi)
    in_fit = (energy >= e_lo) & (energy <= e_hi)
    win = _in(phi, lo, hi)
    tmpl_win = in_tmpl & win
    fit_win = in_fit & win
    counts = {"num_read": int(energy.size), "num_template_band": int(in_tmpl.sum()),
              "num_template_window": int(tmpl_win.sum()),
              "num_fit_band": int(in_fit.sum()), "num_fit_window": int(fit_win.sum())}
    if counts["num_template_window"] < max(MIN_TEMPLATE_EVENTS, 10):
        raise BuildError(f"template_band: {counts['num_template_window']} events of "
                         f"{t_lo:g}-{t_hi:g} TeV fall in the phase window [{lo:g}, {hi:g}); "
                         "at least 10 are needed to fit the pulse", field="template_band")
    if counts["num_fit_window"] < MIN_FIT_EVENTS:
        raise BuildError(f"fit_band: {counts['num_fit_window']} events of {e_lo:g}-{e_hi:g} "
                         f"TeV fall in the phase window [{lo:g}, {hi:g}); at least "
                         f"{MIN_FIT_EVENTS} are needed", field="fit_band")

    # 3. the pulse from the low-energy photons; the card's pulse is the first guess
    k = int(np.argmax(spec.amplitudes))
    guess = (float(spec.phases[k]), float(spec.sigmas[k]))
    try:
        pulse = fit_pulse_profile(phi[tmpl_win], (lo, hi), guess)
    except PulsarError as exc:
        raise BuildError(str(exc), field="template_band") from None
    if not pulse["converged"] or not lo <= pulse["phase"] < hi:
        raise BuildError(f"template_band: the pulse fit did not converge inside the window "
                         f"(phase {pulse['phase']:.4g}, σ {pulse['sigma']:.3g}, signal "
                         f"fraction {pulse['signal_fraction']:.3g}); is the ephemeris right "
                         "and are the times barycentred?", field="template_band")
    if not 1e-5 <= pulse["sigma"] <= 0.25:
        raise BuildError(f"template_band: the fitted pulse width σ = {pulse['sigma']:.3g} in "
                         "phase is not a pulse (outside [1e-5, 0.25]): no pulse in the "
                         "template band's phases (times not barycentred, wrong ephemeris?)",
                         field="template_band")
    e_ref = float(np.mean(energy[tmpl_win]))
    if not e_ref < e_hi:
        raise BuildError(f"template_band: the mean template energy {e_ref:g} TeV is not below "
                         f"the fit band's upper end {e_hi:g} TeV", field="template_band")

    # 4. background from the off-pulse phases of the fit band
    bg_frac, bg_err, bg_spec = 0.0, 0.0, None
    backgrounds = []
    if spec.off_pulse:
        a, b = spec.off_pulse
        off = in_fit & _in(phi, a, b)
        counts["num_fit_off_pulse"] = int(off.sum())
        bg_frac, bg_err = off_pulse_fraction(phi[in_fit], (a, b), (lo, hi))
        if bg_frac >= 1.0 - 1e-6:
            raise BuildError(f"background: the off-pulse rate ({int(off.sum())} events in "
                             f"[{a:g}, {b:g})) predicts at least the "
                             f"{counts['num_fit_window']} events of the window: no pulse left "
                             "in the fit band", field="background")
        if bg_frac > 0 and int(off.sum()) >= 2:
            bg_spec = fit_spectrum(energy[off], e_lo, e_hi, "power_law")
            backgrounds.append({"name": "off_pulse", "fraction": float(bg_frac),
                                "spectrum": {"kind": "power_law", "index": bg_spec.index}})
        notes.append(f"background: {int(off.sum())} fit-band events in the off-pulse phases "
                     f"[{a:g}, {b:g}) give a fraction {bg_frac:.4g} ± {bg_err:.2g} of the "
                     "window (flat in phase)")
    else:
        notes.append("background: the ephemeris card has no off_pulse interval; none "
                     "estimated")

    # 5. the signal spectrum
    spectrum = fit_spectrum(energy[fit_win], e_lo, e_hi, config.spectrum,
                            background=None if bg_spec is None
                            else PowerLaw(bg_spec.index, e_lo, e_hi),
                            background_fraction=bg_frac if bg_spec is not None else 0.0)
    spec_table: dict[str, Any] = {"kind": spectrum.kind, "index": spectrum.index}
    if spectrum.e_cut is not None:
        spec_table["e_cut"] = spectrum.e_cut

    # 6. the card and the folded events
    nu = float(eph.frequency)
    pulsar_table = {"frequency": nu, "frequency_derivative": float(eph.frequency_derivative),
                    "frequency_second_derivative": float(eph.frequency_second_derivative),
                    "epoch_mjd": epoch_mjd, "phase_min": lo, "phase_max": hi}
    if spec.off_pulse:
        pulsar_table["off_pulse"] = [float(x) for x in spec.off_pulse]
    meta = events.meta
    note = config.note or (
        f"Built by bayeslag source build-pulsar from {meta.origin or 'an event list'} with "
        f"the ephemeris of {config.ephemeris_card.name}: {counts['num_fit_window']} events of "
        f"{e_lo:g}-{e_hi:g} TeV in the phase window [{lo:g}, {hi:g}); the pulse (one Gaussian, "
        f"phase {pulse['phase']:.5f} ± {pulse['phase_error']:.2g}, σ {pulse['sigma']:.4g} ± "
        f"{pulse['sigma_error']:.2g}) fitted to {counts['num_template_window']} events of "
        f"{t_lo:g}-{t_hi:g} TeV, excluded from the lag fit; e_ref = their mean energy; "
        f"{spectrum.kind} index {spectrum.index:.3f}; off-pulse background fraction "
        f"{bg_frac:.3g} ± {bg_err:.2g}; "
        + ("barycentred with astropy." if config.barycentre else "times taken as "
           "barycentric."))
    card: dict[str, Any] = {"name": config.name, "title": config.title or config.name}
    if meta.instrument:
        card["instrument"] = meta.instrument
    card.update({"class": "pulsar", "distance_kpc": float(spec.distance_kpc),
                 "num_events": counts["num_fit_window"], "e_ref": e_ref,
                 "approximate": False, "note": note,
                 "window": {"e_min": e_lo, "e_max": e_hi}, "pulsar": pulsar_table,
                 "signal": {"template": {"kind": "phase_gaussians",
                                         "phases": [pulse["phase"]],
                                         "sigmas": [pulse["sigma"]], "amplitudes": [1.0]},
                            "spectrum": spec_table},
                 "backgrounds": backgrounds})
    if provenance:
        from bayeslag.building.cardio import package_version, toml_plain

        card["provenance"] = toml_plain({
            "command": shlex.join(["bayeslag", *(command if command is not None
                                                else sys.argv[1:])]),
            "bayeslag_version": package_version(), "git_revision": git_revision(),
            "events": {"origin": meta.origin, "paths": [str(p) for p in paths],
                       "instrument": meta.instrument},
            "ephemeris_card": config.ephemeris_card.name,
            "barycentre": bool(config.barycentre),
            "site": None if config.site is None else list(config.site),
            "counts": counts, "pulse": to_plain(pulse, nonfinite_as_none=True),
            "bands": {"template_band_tev": list(config.template_band),
                      "fit_band_tev": list(config.fit_band)},
            "spectrum": spectrum.to_dict(),
            "background": {"fraction": bg_frac, "fraction_err": bg_err,
                           "spectrum": None if bg_spec is None else bg_spec.to_dict()},
            "e_ref": {"value_tev": e_ref,
                      "rule": "mean energy of the template-band photons in the window"},
            "notes": notes,
        })
    # the events' own metadata, less what made their times absolute (TIME is now φ/ν)
    fit_meta = dataclasses.replace(
        meta, source=config.name, mjdref=None, timesys="", timeref_s=0.0, obs_id=None,
        notes=(*meta.notes, f"TIME = pulse time φ/ν [s] (folded with the ephemeris of "
                            f"{config.ephemeris_card.name}, ν = {nu:.12g} Hz), not an "
                            "absolute time", *notes))
    fit_events = EventList(time=pulse_times(phi[fit_win], nu), energy=energy[fit_win],
                           meta=fit_meta)
    return PulsarBuildResult(card=card, fit_events=fit_events, phases=phi, pulse=pulse,
                             background_fraction=float(bg_frac),
                             background_fraction_err=float(bg_err), spectrum=spectrum,
                             background_spectrum=bg_spec, e_ref=e_ref, notes=tuple(notes),
                             counts=counts)


def write_pulsar_build(result: PulsarBuildResult, card_path: str | Path,
                       events_path: str | Path | None = None, *,
                       overwrite: bool = False) -> list[Path]:
    """Write the card and (optionally) the folded events, each atomically (both checked first).

    The same writer as :func:`bayeslag.building.pipeline.write_build` (it needs only the
    result's ``card`` and ``fit_events``).
    """
    from bayeslag.building.pipeline import write_build

    return write_build(result, card_path, events_path, overwrite=overwrite)  # type: ignore[arg-type]
