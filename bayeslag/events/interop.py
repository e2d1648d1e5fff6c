"""astropy Tables and gammapy EventLists from event lists, and the other way round.

The work behind :meth:`EventList.to_table`, :meth:`EventList.from_table`,
:meth:`EventList.to_gammapy` and :meth:`EventList.from_gammapy` (call those; the functions here
return plain columns and metadata, from which the container builds and validates the list).
What the columns and keywords mean is in :mod:`bayeslag.events.gadf`, shared with the FITS
files, so a table or a gammapy list made here and written to FITS reads back with
:func:`bayeslag.events.read_events`, and one read from a file converts as the file reads.

* Table: columns TIME [s], ENERGY [TeV] (float64), then MASK, WEIGHT, REALIZATION and RA, DEC
  [deg] where the list has them; ``meta`` holds ``EXTNAME = 'EVENTS'`` and the keywords of
  :func:`~bayeslag.events.gadf.meta_cards` (OBJECT, INSTRUME, OBS_ID, RA_OBJ, DEC_OBJ,
  MJDREFI/MJDREFF, TIMESYS, TIMEUNIT, TIMEZERO) and the notes as ``HISTORY`` texts. Reading
  takes any astropy time and energy unit (converted to s and TeV; GeV is divided by exactly
  1000), names case-insensitively, and a table read from a bayeslag, DL3 or FT1 FITS file.
* gammapy: ``gammapy.data.EventList`` holds TIME as an astropy ``Time`` (two float64 day
  numbers, resolving ~5e-12 s of a day's fraction) with the GADF header in ``table.meta``.
  :func:`events_to_gammapy` gives the true times, ``MJDREF + timeref_s + time`` (no TIMEZERO:
  gammapy does not apply it), the full GADF header of :func:`~bayeslag.events.gadf.gadf_layout`
  with its placeholders, and the event directions or, without them, the source position.
  :func:`fields_from_gammapy` returns seconds since the list's MJDREF (``Time − MJDREF``, within
  ~1e-11 s; exact for the float64 times of DL3 runs, whose spacing at ~1e8 s is 3e-8 s), plus
  a TIMEZERO of its meta as ``timeref_s``, as gammapy leaves it out of a file's times.

gammapy is imported only inside the gammapy functions.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import astropy.units as u
import numpy as np
from astropy.table import Table
from astropy.time import Time, TimeDelta

from bayeslag.events.errors import EventListError
from bayeslag.events.gadf import (
    ColumnGetter,
    encode_notes,
    gadf_layout,
    header_float,
    header_str,
    meta_cards,
    read_fields,
)

__all__ = ["events_to_gammapy", "events_to_table", "fields_from_gammapy", "fields_from_table"]

_SECONDS_PER_DAY = 86400.0


# ----------------------------------------------------------------------------------------------
# astropy Table


def events_to_table(events: Any) -> Table:
    """An astropy Table of an event list (module doc): copies, with units."""
    columns: dict[str, Any] = {
        "TIME": u.Quantity(events.time, u.s, dtype=np.float64, copy=True),
        "ENERGY": u.Quantity(events.energy, u.TeV, dtype=np.float64, copy=True),
    }
    for name, arr in (("MASK", events.mask), ("WEIGHT", events.weight),
                      ("REALIZATION", events.realization)):
        if arr is not None:
            columns[name] = np.array(arr, copy=True)
    if events.ra is not None and events.dec is not None:
        columns["RA"] = u.Quantity(events.ra, u.deg, dtype=np.float64, copy=True)
        columns["DEC"] = u.Quantity(events.dec, u.deg, dtype=np.float64, copy=True)
    meta: dict[str, Any] = {"EXTNAME": "EVENTS"}  # the HDU name when written with Table.write
    meta.update((key, value) for key, value, _ in meta_cards(events))
    history = encode_notes(events.meta.notes)
    if history:
        meta["HISTORY"] = history
    return Table(columns, meta=meta)


def _table_getter(table: Table, what: str, path: Any) -> ColumnGetter:
    names: dict[str, str] = {}
    for name in table.colnames:
        key = str(name).upper()
        if key in names:
            raise EventListError(f"{what} has two columns named {key} (as {names[key]!r} and "
                                 f"{name!r}); rename one", path=path, column=key)
        names[key] = name

    def get(key: str, required: bool) -> tuple[np.ndarray | None, Any, str]:
        name = names.get(key)
        if name is None:
            if required:
                raise EventListError(f"missing required column {key} ({what} has "
                                     f"{', '.join(map(str, table.colnames)) or 'no columns'})",
                                     path=path, column=key)
            return None, None, key
        col = table[name]
        if isinstance(col, Time):
            raise EventListError(f"is an astropy Time column; {what} needs {key} as numbers "
                                 "with a time unit (seconds since MJDREF): convert it, or use "
                                 "EventList.from_gammapy for a gammapy EventList",
                                 path=path, column=name)
        mask = getattr(col, "mask", None)
        if mask is not None and np.any(mask):
            raise EventListError(f"{int(np.count_nonzero(mask))} masked (missing) values",
                                 path=path, column=name)
        if isinstance(col, u.Quantity):
            unit: Any = col.unit
            values = np.array(col.value, copy=True)
        else:
            unit = getattr(col, "unit", None)
            try:
                values = np.array(col, copy=True)
            except (TypeError, ValueError):
                raise EventListError(f"expected numbers, got a {type(col).__name__} column",
                                     path=path, column=name) from None
        if values.ndim != 1:
            raise EventListError(f"expected one value per event, got a column of shape "
                                 f"{values.shape}", path=path, column=name)
        if values.dtype.kind not in "biuf":
            raise EventListError(f"expected numbers, got values of dtype {values.dtype}",
                                 path=path, column=name)
        if isinstance(unit, u.UnrecognizedUnit):  # e.g. Table.read of a TUNIT astropy lacks
            unit = unit.name  # parsed (and refused as unknown) like a file's TUNIT
        elif unit is not None and unit == u.dimensionless_unscaled and key in ("TIME", "ENERGY"):
            unit = None  # a Quantity without a unit: the same as a plain column
        return values, unit, name

    return get


def fields_from_table(table: Any, *, time_unit: Any = None, energy_unit: Any = None,
                      what: str = "the table") -> tuple[dict[str, Any], dict[str, Any]]:
    """The columns and metadata (EventList and EventMeta arguments) of an astropy Table."""
    if not isinstance(table, Table):
        raise EventListError(f"expected an astropy Table (or QTable), got "
                             f"{type(table).__name__}")
    get = _table_getter(table, what, None)
    return read_fields(get, table.meta, None, path=None, time_unit=time_unit,
                       energy_unit=energy_unit, no_unit=f"{what} gives no unit for it")


# ----------------------------------------------------------------------------------------------
# gammapy


def _scale(timesys: str, what: str) -> str:
    scale = (timesys or "TT").strip().lower()
    if scale not in Time.SCALES:
        raise EventListError(f"{what} TIMESYS {timesys!r} is not a time scale astropy knows "
                             f"({', '.join(s.upper() for s in Time.SCALES)})")
    return scale


def events_to_gammapy(events: Any) -> Any:
    """A ``gammapy.data.EventList`` of an event list (module doc)."""
    from gammapy.data import EventList as GammapyEventList
    from gammapy.data import EventListMetaData

    layout = gadf_layout(events, absolute=True)
    meta = layout.as_meta()
    scale = _scale(meta["TIMESYS"], "the list's")
    reference = Time(meta["MJDREFI"], meta["MJDREFF"], format="mjd", scale=scale)
    if events.meta.timeref_s != 0.0:
        reference = reference + TimeDelta(events.meta.timeref_s, format="sec")
    time = reference + TimeDelta(np.array(events.time, dtype=np.float64), format="sec")
    columns: dict[str, Any] = {
        "TIME": time,
        "ENERGY": u.Quantity(events.energy, u.TeV, dtype=np.float64, copy=True),
        "RA": u.Quantity(layout.ra, u.deg, dtype=np.float64, copy=True),
        "DEC": u.Quantity(layout.dec, u.deg, dtype=np.float64, copy=True),
        "EVENT_ID": layout.event_id,
    }
    for name, arr in (("MASK", events.mask), ("WEIGHT", events.weight),
                      ("REALIZATION", events.realization)):
        if arr is not None:
            columns[name] = np.array(arr, copy=True)
    table = Table(columns, meta=meta)
    return GammapyEventList(table, meta=EventListMetaData.from_header(table.meta))


def fields_from_gammapy(ev: Any) -> tuple[dict[str, Any], dict[str, Any]]:
    """The columns and metadata (EventList and EventMeta arguments) of a gammapy EventList."""
    table = getattr(ev, "table", None)
    if not isinstance(table, Table) or not hasattr(ev, "energy"):
        raise EventListError(f"expected a gammapy.data.EventList, got {type(ev).__name__}")
    what = "the gammapy EventList"
    header: Mapping[str, Any] = table.meta
    if "TIME" not in table.colnames:
        raise EventListError(f"missing required column TIME ({what} has "
                             f"{', '.join(table.colnames) or 'no columns'})", column="TIME")
    time = table["TIME"]
    if not isinstance(time, Time):
        raise EventListError(f"expected an astropy Time column in {what}, got "
                             f"{type(time).__name__}", column="TIME")
    if "MJDREFI" in header or "MJDREFF" in header:
        mjdrefi = header_float(header, "MJDREFI", None) or 0.0
        mjdreff = header_float(header, "MJDREFF", None) or 0.0
    elif "MJDREF" in header:
        mjdrefi, mjdreff = header_float(header, "MJDREF", None) or 0.0, 0.0
    else:
        raise EventListError(f"{what} has no MJDREFI/MJDREFF (or MJDREF) in its table meta: "
                             "the times cannot be counted in seconds from a reference; set "
                             "ev.table.meta['MJDREFI'], ['MJDREFF'] and ['TIMESYS']")
    scale = _scale(header_str(header, "TIMESYS"), what)
    reference = Time(mjdrefi, mjdreff, format="mjd", scale=scale)
    try:
        delta = getattr(time, scale) - reference
    except (ValueError, TypeError) as exc:  # e.g. a 'local' time against a 'tt' reference
        raise EventListError(f"the times ({time.scale}) cannot be expressed in TIMESYS "
                             f"{scale.upper()}: {exc}", column="TIME") from None
    # TimeDelta: an integer day number jd1 and a fraction jd2; jd1 * 86400 is exact
    seconds = (np.asarray(delta.jd1, dtype=np.float64) * _SECONDS_PER_DAY
               + np.asarray(delta.jd2, dtype=np.float64) * _SECONDS_PER_DAY)
    seconds = np.atleast_1d(seconds)
    inner = _table_getter(table, what, None)

    def get(key: str, required: bool) -> tuple[np.ndarray | None, Any, str]:
        if key == "TIME":
            return seconds, u.s, "TIME"
        return inner(key, required)

    return read_fields(get, header, None, path=None, no_unit=f"{what} gives no unit for it")
