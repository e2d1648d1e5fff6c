"""Selections of an event list by time, energy and sky region, each counted in a report.

Each selection returns the kept rows and a :class:`SelectionReport` (also appended to
``meta.notes``). Time windows may be relative to a reference given as an astropy Time, an MJD
in the list's time system or a Quantity in the list's frame; regions are circles around the
source position (or a given centre), with great-circle distances by Vincenty's formula.
"""

from __future__ import annotations

import math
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

__all__ = ["angular_separation_deg", "select_energy", "select_on_region", "select_time"]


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
