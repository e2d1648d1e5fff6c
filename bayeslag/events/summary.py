"""Summaries of an event list: a JSON-ready :func:`summarize` and a binned :func:`light_curve`.

:func:`summarize` gives counts, time and energy ranges (in the list's frame and as MJD), the
units the reader found and the metadata as plain Python values (NaN/inf as None, through
:func:`bayeslag._internal.jsonio.to_plain`); :func:`light_curve` counts the events in bins of
a fixed width.
"""

from __future__ import annotations

import math
from typing import Any

import astropy.units as u
import numpy as np

from bayeslag._internal.jsonio import to_plain
from bayeslag.events.container import SECONDS_PER_DAY, EventList, EventListError, origin_path
from bayeslag.events.validation import scalar_value

__all__ = ["light_curve", "summarize"]


def summarize(events: EventList) -> dict[str, Any]:
    """A JSON-serialisable summary of an event list (plain floats, ints, strings, lists).

    Time and energy ranges are over the events (mask-True rows); ``time_*_mjd`` need
    ``meta.mjdref``. ``units_found`` maps each column to the unit the reader found (several
    units of one column, from concatenated files, are joined with ', ').
    """
    m = events.meta
    sel = events.mask if events.mask is not None else slice(None)
    t, e = events.time[sel], events.energy[sel]
    has = t.size > 0
    t_min = to_plain(t.min(), nonfinite_as_none=True) if has else None
    t_max = to_plain(t.max(), nonfinite_as_none=True) if has else None
    units: dict[str, str] = {}
    for column, unit in m.units_found:
        units[column] = unit if column not in units else f"{units[column]}, {unit}"

    def mjd(x: float | None) -> float | None:
        if x is None or m.mjdref is None:
            return None
        return m.mjdref + (m.timeref_s + x) / SECONDS_PER_DAY

    return {
        "num_events": int(events.num_events),
        "num_rows": len(events),
        "num_realizations": int(events.num_realizations),
        "time_min_s": t_min,
        "time_max_s": t_max,
        "time_min_mjd": mjd(t_min),
        "time_max_mjd": mjd(t_max),
        "energy_min_tev": to_plain(e.min(), nonfinite_as_none=True) if has else None,
        "energy_max_tev": to_plain(e.max(), nonfinite_as_none=True) if has else None,
        "units_found": units,
        "source": m.source,
        "instrument": m.instrument,
        "origin": m.origin,
        "obs_id": m.obs_id,
        "mjdref": m.mjdref,
        "timesys": m.timesys,
        "timeref_s": m.timeref_s,
        "ra_obj": m.ra_obj,
        "dec_obj": m.dec_obj,
        "has_mask": events.mask is not None,
        "has_weight": events.weight is not None,
        "has_radec": events.ra is not None,
        "notes": list(m.notes),
    }


def light_curve(events: EventList, bin_width_s: float, *, t_start: float | None = None,
                t_stop: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Counts of events (mask-True rows) in bins of ``bin_width_s`` seconds.

    Parameters
    ----------
    events : EventList
    bin_width_s : float [s]
    t_start, t_stop : float [s], optional
        Range in the list's frame; default the first and last event. The bins start at
        ``t_start`` and the last one ends at or after ``t_stop`` (the smallest whole number of
        bins covering the range). Events outside the bins are not counted.

    Returns
    -------
    edges : array [s], shape (num_bins + 1,)
    counts : int64 array, shape (num_bins,)
    """
    width = scalar_value(bin_width_s, u.s, "bin_width_s")
    assert width is not None
    if not (math.isfinite(width) and width > 0):
        raise EventListError(f"bin_width_s must be a positive finite number, got {width!r}")
    t = events.time if events.mask is None else events.time[events.mask]
    if t.size == 0 and (t_start is None or t_stop is None):
        raise EventListError("event list is empty; give t_start and t_stop for empty bins",
                             path=origin_path(events.meta))
    lo = float(t.min()) if t_start is None else scalar_value(t_start, u.s, "t_start")
    hi = float(t.max()) if t_stop is None else scalar_value(t_stop, u.s, "t_stop")
    assert lo is not None and hi is not None
    if not (math.isfinite(lo) and math.isfinite(hi) and hi >= lo):
        raise EventListError(f"need finite t_start <= t_stop, got {lo!r}, {hi!r}")
    num_bins = max(1, math.ceil((hi - lo) / width))
    if lo + num_bins * width < hi:  # round-off in the division
        num_bins += 1
    edges = lo + width * np.arange(num_bins + 1, dtype=np.float64)
    counts, _ = np.histogram(t, bins=edges)
    return edges, counts.astype(np.int64)
