"""Selections of an event list by time, energy and sky region, each counted in a report.

Each selection returns the kept rows and a :class:`SelectionReport` (also appended to
``meta.notes``). Time windows may be relative to a reference given as an astropy Time, an MJD
in the list's time system or a Quantity in the list's frame; regions are circles around the
source position (or a given centre), with great-circle distances by Vincenty's formula.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import astropy.units as u
import numpy as np
from astropy.time import Time

from bayeslag.events.container import (
    SECONDS_PER_DAY,
    EventList,
    EventListError,
    SelectionReport,
    origin_path,
)
from bayeslag.events.validation import fmt_float, scalar_value

__all__ = [
    "LAT_PSF_A_DEG",
    "LAT_PSF_BETA",
    "LAT_PSF_FLOOR_DEG",
    "LAT_PSF_K",
    "LAT_PSF_R_MAX_DEG",
    "Selection",
    "SelectionError",
    "angular_separation_deg",
    "apply_selection",
    "lat_psf_radius_deg",
    "select_energy",
    "select_on_region",
    "select_psf_region",
    "select_time",
]


def _select(events: EventList, keep: np.ndarray, selection: str, criterion: str
            ) -> tuple[EventList, SelectionReport]:
    kept = int(np.count_nonzero(keep))
    report = SelectionReport(selection=selection, criterion=criterion, num_before=len(events),
                             num_kept=kept, num_dropped=len(events) - kept)
    return events._take(keep, str(report)), report


def _reference_offset(events: EventList, reference: Any) -> tuple[float, str]:
    """Seconds, in the list's frame, of a reference given as Time, MJD float or Quantity [s]."""
    m = events.meta
    if reference is None:
        return 0.0, ""
    if isinstance(reference, u.Quantity):
        value = scalar_value(reference, u.s, "reference")
        assert value is not None
        return value, f" (reference {value!r} s in the list's frame)"
    if isinstance(reference, Time):
        if m.mjdref is None or not m.timesys:
            raise EventListError("reference is an astropy Time, but the list has no "
                                 f"{'MJDREF' if m.mjdref is None else 'TIMESYS'}; give the "
                                 "reference in seconds (a Quantity) instead",
                                 path=origin_path(m))
        scale = m.timesys.strip().lower()
        if scale not in Time.SCALES:
            raise EventListError(f"TIMESYS {m.timesys!r} is not a time scale astropy knows "
                                 f"({', '.join(Time.SCALES)})", path=origin_path(m))
        epoch = Time(m.mjdref, format="mjd", scale=scale)
        seconds = float((reference - epoch).to_value(u.s)) - m.timeref_s
        return seconds, f" (reference {reference.isot} {reference.scale.upper()})"
    mjd = scalar_value(reference, u.day, "reference")
    assert mjd is not None
    if not 1e4 < mjd < 1e5:
        raise EventListError(f"reference={reference!r} does not look like an MJD; give a time "
                             "in the list's frame as a Quantity (e.g. 100 * u.s)")
    if m.mjdref is None:
        raise EventListError("reference is an MJD, but the list has no MJDREF; give the "
                             "reference in seconds (a Quantity) instead", path=origin_path(m))
    # An MJD float is taken in the list's own time system (meta.timesys).
    return ((mjd - m.mjdref) * SECONDS_PER_DAY - m.timeref_s,
            f" (reference MJD {mjd!r} {m.timesys})")


def select_time(events: EventList, t_start: Any, t_stop: Any, *, reference: Any = None
                ) -> tuple[EventList, SelectionReport]:
    """Keep events with ``t_start <= t - reference <= t_stop``.

    Parameters
    ----------
    events : EventList
    t_start, t_stop : float [s] or Quantity or None
        Window relative to ``reference``; None leaves that side open.
    reference : astropy Time, float [MJD], Quantity [s] or None
        A Time is converted to the list's time system through ``meta.mjdref``/``timesys``;
        a float is an MJD in the list's own time system; a Quantity is a time in the list's
        frame; None: the window is in the list's frame directly.

    Returns
    -------
    (EventList, SelectionReport)
        The kept rows (the report is also appended to ``meta.notes``).
    """
    lo = scalar_value(t_start, u.s, "t_start", allow_none=True)
    hi = scalar_value(t_stop, u.s, "t_stop", allow_none=True)
    lo = -math.inf if lo is None else lo
    hi = math.inf if hi is None else hi
    if not lo <= hi:
        raise EventListError(f"t_start {lo!r} s is after t_stop {hi!r} s")
    offset, ref_text = _reference_offset(events, reference)
    keep = (events.time >= offset + lo) & (events.time <= offset + hi)
    return _select(events, keep, "select_time",
                   f"{fmt_float(lo)} <= t - reference <= {fmt_float(hi)} s{ref_text}")


def select_energy(events: EventList, e_min: Any, e_max: Any
                  ) -> tuple[EventList, SelectionReport]:
    """Keep events with ``e_min <= E <= e_max`` (floats [TeV] or Quantities; None: open side).

    Returns
    -------
    (EventList, SelectionReport)
        The kept rows (the report is also appended to ``meta.notes``).
    """
    lo = scalar_value(e_min, u.TeV, "e_min", allow_none=True)
    hi = scalar_value(e_max, u.TeV, "e_max", allow_none=True)
    lo = -math.inf if lo is None else lo
    hi = math.inf if hi is None else hi
    if not lo <= hi:
        raise EventListError(f"e_min {lo!r} TeV is above e_max {hi!r} TeV")
    keep = (events.energy >= lo) & (events.energy <= hi)
    return _select(events, keep, "select_energy", f"{fmt_float(lo)} <= E <= {fmt_float(hi)} TeV")


def angular_separation_deg(ra1: Any, dec1: Any, ra2: Any, dec2: Any) -> np.ndarray:
    """Great-circle distance [deg] between points given in degrees (Vincenty's formula).

    The same formula as ``astropy.coordinates.angular_separation``: accurate at all angles,
    unlike the cosine rule near 0 and the haversine near 180 deg.
    """
    lon1, lat1, lon2, lat2 = (np.deg2rad(np.asarray(x, dtype=np.float64))
                              for x in (ra1, dec1, ra2, dec2))
    sdlon, cdlon = np.sin(lon2 - lon1), np.cos(lon2 - lon1)
    slat1, clat1, slat2, clat2 = np.sin(lat1), np.cos(lat1), np.sin(lat2), np.cos(lat2)
    num1 = clat2 * sdlon
    num2 = clat1 * slat2 - slat1 * clat2 * cdlon
    denominator = slat1 * slat2 + clat1 * clat2 * cdlon
    return np.rad2deg(np.arctan2(np.hypot(num1, num2), denominator))


def select_on_region(events: EventList, radius_deg: Any, *, ra: Any = None, dec: Any = None
                     ) -> tuple[EventList, SelectionReport]:
    """Keep events within ``radius_deg`` of (``ra``, ``dec``), by default the source position.

    Parameters
    ----------
    events : EventList
        Must have ``ra``/``dec`` columns.
    radius_deg : float [deg] or Quantity
        Inclusive radius of the circle, in (0, 180].
    ra, dec : float [deg] or Quantity, optional
        Centre; default ``meta.ra_obj``/``meta.dec_obj``.

    Returns
    -------
    (EventList, SelectionReport)
        The kept rows (the report is also appended to ``meta.notes``).
    """
    where = origin_path(events.meta)
    if events.ra is None or events.dec is None:
        raise EventListError("the list has no RA/DEC columns; a region selection needs them",
                             path=where, column="ra")
    radius = scalar_value(radius_deg, u.deg, "radius_deg")
    assert radius is not None
    if not 0 < radius <= 180:
        raise EventListError(f"radius_deg must be in (0, 180] deg, got {radius!r}")
    ra0 = scalar_value(ra, u.deg, "ra", allow_none=True)
    dec0 = scalar_value(dec, u.deg, "dec", allow_none=True)
    ra0 = events.meta.ra_obj if ra0 is None else ra0
    dec0 = events.meta.dec_obj if dec0 is None else dec0
    if ra0 is None or dec0 is None:
        raise EventListError("no region centre: the list has no RA_OBJ/DEC_OBJ; pass ra= and "
                             "dec=", path=where)
    sep = angular_separation_deg(events.ra, events.dec, ra0, dec0)
    return _select(events, sep <= radius, "select_on_region",
                   f"separation <= {fmt_float(radius)} deg from (RA, Dec) = ({fmt_float(ra0)}, "
                   f"{fmt_float(dec0)}) deg")


# ----------------------------------------------------------------------------------------------
# a whole selection: centre, ON region, reference time, time window and energy range

#: Parameters of the approximate Fermi-LAT Pass 8 68 % containment radius (see
#: :func:`lat_psf_radius_deg`): θ68(E) ≈ sqrt((A (E / 100 MeV)^−β)² + θ_floor²).
LAT_PSF_A_DEG = 5.0
LAT_PSF_BETA = 0.8
LAT_PSF_FLOOR_DEG = 0.1
#: Default scale K of the 68 % radius: K = 1.6 approximates 95 % containment.
LAT_PSF_K = 1.6
#: Default largest ON radius [deg] of an energy-dependent region.
LAT_PSF_R_MAX_DEG = 5.0
_E100MEV_TEV = 1e-4


class SelectionError(EventListError):
    """A selection that cannot be made; ``field`` names the :class:`Selection` field at fault."""

    def __init__(self, message: str, *, field: str, path: str | None = None) -> None:
        self.field = field
        super().__init__(message, path=path)

    def __reduce__(self) -> tuple[Any, ...]:
        return (EventListError, (str(self),))


def lat_psf_radius_deg(energy_tev: Any, k: float = LAT_PSF_K,
                       r_max_deg: float = LAT_PSF_R_MAX_DEG) -> np.ndarray:
    """Energy-dependent ON radius [deg] of the Fermi-LAT: ``min(r_max, K · θ68(E))``.

    ``θ68(E) = sqrt((5.0° · (E / 100 MeV)^−0.8)² + (0.1°)²)`` approximates the 68 %
    containment radius of the LAT Pass 8 point-spread function (front+back, averaged over the
    field of view): about 5° at 100 MeV, 0.8° at 1 GeV and 0.1° above 10 GeV, the values the
    Fermi LAT performance pages ("Pass 8 performance", FSSC, ``lat_Performance.htm``) show
    and the README of the bundled LAT photon lists quotes. It is an approximation (the real
    PSF depends on the event class, conversion type and incidence angle, to a factor ~2), good
    enough to choose photons, not to model the PSF. ``K = 1.6`` scales 68 % to roughly 95 %
    containment (a 2-D Gaussian has r95/r68 = 1.62; the LAT PSF has broader tails).

    Parameters
    ----------
    energy_tev : array_like [TeV]
    k : float
        Scale of the 68 % radius (> 0).
    r_max_deg : float [deg]
        Largest radius, in (0, 180].

    Returns
    -------
    ndarray [deg]
    """
    if not (math.isfinite(k) and k > 0):
        raise SelectionError(f"PSF scale K must be a positive number, got {k!r}",
                             field="on_psf_k")
    if not (math.isfinite(r_max_deg) and 0 < r_max_deg <= 180):
        raise SelectionError(f"largest ON radius must be in (0, 180] deg, got {r_max_deg!r}",
                             field="on_radius_max_deg")
    e = np.asarray(energy_tev, dtype=np.float64)
    theta68 = np.hypot(LAT_PSF_A_DEG * (e / _E100MEV_TEV) ** -LAT_PSF_BETA, LAT_PSF_FLOOR_DEG)
    return np.minimum(r_max_deg, k * theta68)


def _pair(value: Any, field: str, unit: str, *, positive: bool = False
          ) -> tuple[float, float] | None:
    if value is None:
        return None
    try:
        lo, hi = (float(v) for v in value)
    except (TypeError, ValueError):
        raise SelectionError(f"{field}: expected two numbers (low, high) [{unit}], got "
                             f"{value!r}", field=field) from None
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise SelectionError(f"{field}: expected finite numbers, got ({lo!r}, {hi!r}) {unit}",
                             field=field)
    if not lo < hi:
        raise SelectionError(f"{field}: low {lo!r} must be below high {hi!r} {unit}",
                             field=field)
    if positive and not lo > 0:
        raise SelectionError(f"{field}: energies must be positive, got low {lo!r} {unit}",
                             field=field)
    return lo, hi


@dataclass(frozen=True)
class Selection:
    """What to keep of an event list: centre, ON region, reference time, time and energy cuts.

    Attributes
    ----------
    ra_deg, dec_deg : float or None [deg]
        Centre of the ON region; None: the list's source position (``RA_OBJ``/``DEC_OBJ``).
    on_radius_deg : float or None [deg]
        Fixed ON radius in (0, 180]. Exclusive with ``on_psf_k``.
    on_psf_k : float or None
        Energy-dependent LAT ON region ``min(on_radius_max_deg, K θ68(E))``
        (:func:`lat_psf_radius_deg`) with this K. None and ``on_radius_deg`` None: no region
        cut.
    on_radius_max_deg : float [deg]
        Largest radius of the energy-dependent region.
    reference_s : float or None [s]
        Reference time in the list's own time frame (e.g. a GBM trigger in Fermi MET).
    reference_mjd : float or None [MJD]
        Reference time as an MJD in the list's time system (exclusive with ``reference_s``).
    t_window : (float, float) or None [s]
        Time window relative to the reference (both ends inclusive).
    e_range_tev : (float, float) or None [TeV]
        Energy range (both ends inclusive).
    """

    ra_deg: float | None = None
    dec_deg: float | None = None
    on_radius_deg: float | None = None
    on_psf_k: float | None = None
    on_radius_max_deg: float = LAT_PSF_R_MAX_DEG
    reference_s: float | None = None
    reference_mjd: float | None = None
    t_window: tuple[float, float] | None = None
    e_range_tev: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        for name in ("ra_deg", "dec_deg", "on_radius_deg", "on_psf_k", "reference_s",
                     "reference_mjd"):
            value = getattr(self, name)
            if value is not None:
                if isinstance(value, bool) or not isinstance(value, int | float | np.number):
                    raise SelectionError(f"{name}: expected a number, got {value!r}",
                                         field=name)
                if not math.isfinite(float(value)):
                    raise SelectionError(f"{name}: expected a finite number, got {value!r}",
                                         field=name)
                object.__setattr__(self, name, float(value))
        object.__setattr__(self, "on_radius_max_deg", float(self.on_radius_max_deg))
        if (self.ra_deg is None) != (self.dec_deg is None):
            raise SelectionError("give both ra_deg and dec_deg or neither",
                                 field="ra_deg" if self.ra_deg is None else "dec_deg")
        if self.dec_deg is not None and not -90 <= self.dec_deg <= 90:
            raise SelectionError(f"dec_deg must be in [-90, 90] deg, got {self.dec_deg!r}",
                                 field="dec_deg")
        if self.on_radius_deg is not None and self.on_psf_k is not None:
            raise SelectionError("give a fixed ON radius or a PSF scale K, not both",
                                 field="on_radius_deg")
        if self.on_radius_deg is not None and not 0 < self.on_radius_deg <= 180:
            raise SelectionError(f"on_radius_deg must be in (0, 180] deg, got "
                                 f"{self.on_radius_deg!r}", field="on_radius_deg")
        if self.on_psf_k is not None and not self.on_psf_k > 0:
            raise SelectionError(f"on_psf_k must be positive, got {self.on_psf_k!r}",
                                 field="on_psf_k")
        if not (math.isfinite(self.on_radius_max_deg) and 0 < self.on_radius_max_deg <= 180):
            raise SelectionError(f"on_radius_max_deg must be in (0, 180] deg, got "
                                 f"{self.on_radius_max_deg!r}", field="on_radius_max_deg")
        if self.reference_s is not None and self.reference_mjd is not None:
            raise SelectionError("give the reference time in seconds or as an MJD, not both",
                                 field="reference_s")
        object.__setattr__(self, "t_window", _pair(self.t_window, "t_window", "s"))
        object.__setattr__(self, "e_range_tev",
                           _pair(self.e_range_tev, "e_range_tev", "TeV", positive=True))

    @property
    def has_region(self) -> bool:
        """Whether an ON region is asked (fixed or energy-dependent)."""
        return self.on_radius_deg is not None or self.on_psf_k is not None

    def on_radius(self, energy_tev: Any) -> np.ndarray:
        """ON radius [deg] at each energy (fixed, or :func:`lat_psf_radius_deg`)."""
        e = np.asarray(energy_tev, dtype=np.float64)
        if self.on_psf_k is not None:
            return lat_psf_radius_deg(e, self.on_psf_k, self.on_radius_max_deg)
        if self.on_radius_deg is None:
            return np.full(e.shape, 180.0)
        return np.full(e.shape, self.on_radius_deg)

    def centre(self, events: EventList) -> tuple[float, float]:
        """The ON centre (ra, dec) [deg]: the given one, else the list's source position."""
        if self.ra_deg is not None and self.dec_deg is not None:
            return self.ra_deg, self.dec_deg
        m = events.meta
        if m.ra_obj is None or m.dec_obj is None:
            raise SelectionError("no ON-region centre: the list has no source position "
                                 "(RA_OBJ/DEC_OBJ); give ra_deg and dec_deg", field="ra_deg",
                                 path=origin_path(m))
        return m.ra_obj, m.dec_obj

    def reference_offset(self, events: EventList) -> float:
        """The reference time [s] in the list's frame (0 when no reference is given)."""
        if self.reference_mjd is not None:
            try:
                return _reference_offset(events, self.reference_mjd)[0]
            except EventListError as exc:
                raise SelectionError(exc.detail, field="reference_mjd",
                                     path=exc.path) from None
        return 0.0 if self.reference_s is None else self.reference_s

    def to_dict(self) -> dict[str, Any]:
        """The fields as a plain dict (for provenance records)."""
        return {name: (list(v) if isinstance(v, tuple) else v)
                for name, v in self.__dict__.items()}


def select_psf_region(events: EventList, selection: Selection
                      ) -> tuple[EventList, SelectionReport]:
    """Keep events within the (fixed or energy-dependent) ON radius of ``selection``.

    Returns
    -------
    (EventList, SelectionReport)
    """
    where = origin_path(events.meta)
    if events.ra is None or events.dec is None:
        raise SelectionError("the list has no RA/DEC columns; an ON region needs event "
                             "directions", field="on_radius_deg" if selection.on_psf_k is None
                             else "on_psf_k", path=where)
    ra0, dec0 = selection.centre(events)
    if selection.on_psf_k is None:
        assert selection.on_radius_deg is not None
        return select_on_region(events, selection.on_radius_deg, ra=ra0, dec=dec0)
    sep = angular_separation_deg(events.ra, events.dec, ra0, dec0)
    keep = sep <= selection.on_radius(events.energy)
    return _select(events, keep, "select_psf_region",
                   f"separation <= min({fmt_float(selection.on_radius_max_deg)}, "
                   f"{fmt_float(selection.on_psf_k)} · θ68(E)) deg (approximate LAT Pass 8 "
                   f"PSF) from (RA, Dec) = ({fmt_float(ra0)}, {fmt_float(dec0)}) deg")


def apply_selection(events: EventList, selection: Selection
                    ) -> tuple[EventList, list[SelectionReport]]:
    """Apply a :class:`Selection`: time window, energy range, ON region, then shift the times.

    The kept times are made relative to the reference (``time − reference``) and the
    reference is added to ``meta.timeref_s``, so absolute times are unchanged. The source
    position of the result is the ON centre (when one is known).

    Parameters
    ----------
    events : EventList
    selection : Selection

    Returns
    -------
    (EventList, list of SelectionReport)
        The kept events and one report per step (time, energy, region), in order.

    Raises
    ------
    SelectionError
        The reference time lies outside the list's time range (when a window is given), a step
        leaves no events, or an ON region is asked of a list without directions. The message
        names the selection field and the numbers.
    """
    offset = selection.reference_offset(events)
    reports: list[SelectionReport] = []
    where = origin_path(events.meta)
    if len(events) == 0:
        raise SelectionError("the list has no events", field="t_window", path=where)
    if selection.has_region and (events.ra is None or events.dec is None):
        raise SelectionError("the list has no RA/DEC columns; an ON region needs event "
                             "directions", field="on_radius_deg" if selection.on_psf_k is None
                             else "on_psf_k", path=where)
    t_lo, t_hi = float(events.time.min()), float(events.time.max())
    ref_field = "reference_mjd" if selection.reference_mjd is not None else "reference_s"
    if (selection.reference_s is not None or selection.reference_mjd is not None) and not (
            t_lo <= offset <= t_hi):
        raise SelectionError(f"reference time {offset!r} s (in the list's frame) is outside "
                             f"the data's time range [{t_lo!r}, {t_hi!r}] s", field=ref_field,
                             path=where)
    out = events
    if selection.t_window is not None:
        lo, hi = selection.t_window
        out, rep = select_time(out, lo, hi, reference=offset * u.s)
        reports.append(rep)
        if rep.num_kept == 0:
            raise SelectionError(f"no events in the time window [{lo!r}, {hi!r}] s relative "
                                 f"to the reference {offset!r} s (the data span "
                                 f"[{t_lo - offset!r}, {t_hi - offset!r}] s relative to it)",
                                 field="t_window", path=where)
    if selection.e_range_tev is not None:
        e_lo, e_hi = selection.e_range_tev
        before = out
        out, rep = select_energy(out, e_lo, e_hi)
        reports.append(rep)
        if rep.num_kept == 0:
            raise SelectionError(f"no events in the energy range [{e_lo!r}, {e_hi!r}] TeV "
                                 f"(the {len(before)} events left span "
                                 f"[{float(before.energy.min())!r}, "
                                 f"{float(before.energy.max())!r}] TeV)",
                                 field="e_range_tev", path=where)
    if selection.has_region:
        out, rep = select_psf_region(out, selection)
        reports.append(rep)
        if rep.num_kept == 0:
            what = (f"{selection.on_radius_deg!r} deg" if selection.on_psf_k is None else
                    f"the PSF region (K = {selection.on_psf_k!r}, at most "
                    f"{selection.on_radius_max_deg!r} deg)")
            raise SelectionError(f"no events within {what} of (RA, Dec) = "
                                 f"{selection.centre(events)!r} deg ({rep.num_before} before "
                                 "the region cut)", field="on_radius_deg"
                                 if selection.on_psf_k is None else "on_psf_k", path=where)
    meta = out.meta
    ra0, dec0 = (selection.centre(events) if selection.ra_deg is not None
                 else (meta.ra_obj, meta.dec_obj))
    if offset != 0.0:
        meta = meta.with_notes(f"times shifted by −{offset!r} s: relative to the reference "
                               "time (meta.timeref_s includes it)")
    meta = replace(meta, timeref_s=meta.timeref_s + offset, ra_obj=ra0, dec_obj=dec0)
    out = replace(out, time=out.time - offset, meta=meta)
    return out, reports
