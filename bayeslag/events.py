"""Event lists: the :class:`EventList` container, its validation, readers, writers and selections.

This layer sits above ``cards`` and below ``physics``/``simulate``: NumPy and astropy only.
Units exist only at the edges (file columns, CSV headers, Quantity arguments). Inside an
:class:`EventList` times are float64 seconds relative to the list's time reference and energies
are float64 TeV::

    absolute time [MJD, meta.timesys] = meta.mjdref + (meta.timeref_s + time) / 86400

``timeref_s`` is the offset already subtracted from the times (written as the OGIP keyword
``TIMEZERO``, which has exactly that meaning: true time = TIME + TIMEZERO).

Formats read by :func:`read_events`:

* GADF DL3 ``EVENTS`` HDUs (H.E.S.S., CTA, ...): ``TIME`` with ``MJDREFI``/``MJDREFF`` (or
  ``MJDREF``), ``TIMESYS``, ``TIMEUNIT`` (default s, the FITS/OGIP default); ``ENERGY`` with its
  ``TUNIT`` (any astropy energy unit, converted to TeV); ``RA``/``DEC`` [deg]; header
  ``OBJECT``, ``INSTRUME``, ``RA_OBJ``, ``DEC_OBJ``, ``OBS_ID``.
* Fermi-LAT FT1 files (``TELESCOP = 'GLAST'``): the same code path; ENERGY is in MeV per its
  ``TUNIT``. Where an FT1 file lacks a keyword the FT1 definition fixes (ENERGY unit MeV,
  MJDREF = 51910 + 7.428703703703703e-4 TT) that definition is used and a note says so.
* CSV (``,``) or TSV (tab) with a header such as ``time [s],energy [MeV]``; units parsed with
  astropy.units, or given as ``time_unit=``/``energy_unit=`` when the header has none. Leading
  ``# key: value`` comment lines carry metadata (source, instrument, mjdref, timesys, ...).
* What :func:`write_events` writes (FITS or CSV), including MASK, WEIGHT and REALIZATION.

Bad input raises :class:`EventListError` naming the file, the column and what is wrong; nothing
is dropped unless asked (``on_bad='drop'``), and every drop or selection is counted in
``meta.notes``.

Energy-unit sanity check (:class:`EnergyUnitWarning`): the median energy of a list is expected
between ``1e-5`` TeV (10 MeV, below the 20 MeV lower end of the Fermi-LAT band) and ``1e3`` TeV
(1 PeV, above the median of any gamma-ray instrument's events, LHAASO included). A median
outside that band almost always means a unit error, e.g. GeV or MeV values labelled TeV
(median ~1e3–1e6 "TeV") or TeV values labelled MeV (median ~1e-6 TeV). A mix-up of GeV and
TeV for GeV–TeV data stays inside the band and cannot be detected this way.
"""

from __future__ import annotations

import csv
import gzip
import io
import json
import math
import os
import re
import warnings
from collections.abc import Iterable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Literal

import astropy.units as u
import numpy as np
from astropy.io import fits
from astropy.time import Time
from astropy.utils.exceptions import AstropyWarning

__all__ = [
    "ENERGY_WARN_HIGH_TEV",
    "ENERGY_WARN_LOW_TEV",
    "FERMI_MJDREF",
    "EnergyUnitWarning",
    "EventList",
    "EventListError",
    "EventMeta",
    "SelectionReport",
    "angular_separation_deg",
    "light_curve",
    "read_dl3_runs",
    "read_events",
    "select_energy",
    "select_on_region",
    "select_time",
    "summarize",
    "validate",
    "write_events",
]

#: Median energy [TeV] above which a list is suspected to be in GeV/MeV (1 PeV).
ENERGY_WARN_HIGH_TEV = 1e3
#: Median energy [TeV] below which a list is suspected to be mislabelled (10 MeV).
ENERGY_WARN_LOW_TEV = 1e-5
#: Fermi mission elapsed time reference: 2001-01-01T00:00:00 UTC = MJD 51910 + 64.184 s, in TT
#: (Fermi Science Support Center, "Cicerone: Time in Fermi data analysis").
FERMI_MJDREF = 51910.0 + 7.428703703703703e-4

_SECONDS_PER_DAY = 86400.0
_OnBad = Literal["raise", "drop"]
_FITS_EXTENSIONS = (".fits", ".fit", ".fts", ".fits.gz", ".fit.gz", ".fts.gz")
_CSV_EXTENSIONS = (".csv", ".csv.gz", ".tsv", ".tsv.gz", ".txt", ".txt.gz")
_NOTE_PREFIX = "bayeslag-note: "
_NOTE_CONT = "bayeslag-note+ "
_NOTE_CHUNK = 50  # characters of the JSON-encoded note per HISTORY card (72 allowed per card)


# ----------------------------------------------------------------------------------------------
# errors and warnings


class EventListError(ValueError):
    """Bad event-list input: the message names the file (if any), the column and the problem."""

    def __init__(self, message: str, *, path: str | os.PathLike[str] | None = None,
                 column: str | None = None) -> None:
        self.path = str(path) if path else None
        self.column = column
        self.detail = message
        prefix = ""
        if self.path:
            prefix += f"{self.path}: "
        if column:
            prefix += f"column '{column}': "
        super().__init__(prefix + message)

    def __reduce__(self) -> tuple[Any, ...]:
        return (EventListError, (str(self),))


class EnergyUnitWarning(UserWarning):
    """The energies of a list have a magnitude that suggests a wrong unit (see module doc)."""


# ----------------------------------------------------------------------------------------------
# containers


def _opt_float(name: str, value: Any) -> float | None:
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise EventListError(f"meta field '{name}': expected a number or None, got "
                             f"{type(value).__name__} {value!r}")
    out = float(value)
    if not math.isfinite(out):
        raise EventListError(f"meta field '{name}': expected a finite number, got {value!r}")
    return out


@dataclass(frozen=True)
class EventMeta:
    """Metadata of an event list (frozen, hashable).

    Attributes
    ----------
    source, instrument : str
        Object name (FITS ``OBJECT``) and instrument (``INSTRUME``, else ``TELESCOP``).
    mjdref : float or None [MJD]
        Reference epoch of the times, in the time system ``timesys``.
    timesys : str
        Time system of ``mjdref`` and the times (``TT``, ``UTC``, ...), empty if unknown.
    timeref_s : float [s]
        Offset already subtracted from the times (e.g. the T0 of a flare in mission time).
    ra_obj, dec_obj : float or None [deg]
        Source position (DL3 header ``RA_OBJ``/``DEC_OBJ``).
    origin : str
        File path the list was read from, or ``'simulated'``.
    units_found : tuple of (column, unit)
        The units the reader found (or was given) for each column, before conversion.
    notes : tuple of str
        Human-readable log of the counted filters and defaults applied.
    obs_id : int or None
        Observation (run) number (``OBS_ID``); None for concatenated runs.
    """

    source: str = ""
    instrument: str = ""
    mjdref: float | None = None
    timesys: str = ""
    timeref_s: float = 0.0
    ra_obj: float | None = None
    dec_obj: float | None = None
    origin: str = ""
    units_found: tuple[tuple[str, str], ...] = ()
    notes: tuple[str, ...] = ()
    obs_id: int | None = None

    def __post_init__(self) -> None:
        for name in ("source", "instrument", "timesys", "origin"):
            if not isinstance(getattr(self, name), str):
                raise EventListError(f"meta field '{name}': expected a string, got "
                                     f"{type(getattr(self, name)).__name__}")
        for name in ("mjdref", "ra_obj", "dec_obj"):
            object.__setattr__(self, name, _opt_float(name, getattr(self, name)))
        timeref = _opt_float("timeref_s", self.timeref_s)
        object.__setattr__(self, "timeref_s", 0.0 if timeref is None else timeref)
        try:
            units = tuple((str(c), str(v)) for c, v in self.units_found)
        except (TypeError, ValueError):
            raise EventListError("meta field 'units_found': expected (column, unit) pairs, "
                                 f"got {self.units_found!r}") from None
        object.__setattr__(self, "units_found", units)
        if isinstance(self.notes, str) or not all(isinstance(n, str) for n in self.notes):
            raise EventListError("meta field 'notes': expected a sequence of strings")
        object.__setattr__(self, "notes", tuple(self.notes))
        if self.obs_id is not None:
            if isinstance(self.obs_id, bool) or not isinstance(self.obs_id, int | np.integer):
                raise EventListError(f"meta field 'obs_id': expected an integer, got "
                                     f"{self.obs_id!r}")
            object.__setattr__(self, "obs_id", int(self.obs_id))

    def with_notes(self, *notes: str) -> EventMeta:
        """A copy with ``notes`` appended to the log."""
        return replace(self, notes=self.notes + tuple(notes))


def _where(meta: EventMeta) -> str | None:
    return meta.origin if meta.origin not in ("", "simulated") else None


def _readonly(value: np.ndarray, source: Any) -> np.ndarray:
    # Never flip the flags of the caller's array: a frozen list holds a read-only view.
    if value is source:
        value = value.view()
    value.setflags(write=False)
    return value


def _float_column(name: str, value: Any, length: int | None) -> np.ndarray:
    arr = np.asarray(value)
    if arr.dtype.kind not in "iuf":
        raise EventListError(f"expected real numbers, got an array of dtype {arr.dtype}",
                             column=name)
    if arr.ndim != 1:
        raise EventListError(f"expected a 1-D array, got shape {arr.shape}", column=name)
    if length is not None and arr.shape[0] != length:
        raise EventListError(f"has {arr.shape[0]} entries but 'time' has {length}", column=name)
    return _readonly(arr.astype(np.float64, copy=False), value)


def _mask_column(value: Any, length: int) -> np.ndarray:
    arr = np.asarray(value)
    if arr.ndim != 1 or arr.shape[0] != length:
        raise EventListError(f"expected a 1-D array of {length} entries, got shape {arr.shape}",
                             column="mask")
    if arr.dtype != np.bool_:
        if arr.dtype.kind not in "iuf" or not np.all((arr == 0) | (arr == 1)):
            raise EventListError("expected booleans (or 0/1)", column="mask")
        arr = arr.astype(np.bool_)
    return _readonly(arr, value)


def _realization_column(value: Any, length: int) -> np.ndarray:
    arr = np.asarray(value)
    if arr.ndim != 1 or arr.shape[0] != length:
        raise EventListError(f"expected a 1-D array of {length} entries, got shape {arr.shape}",
                             column="realization")
    if arr.dtype.kind == "f":
        if not np.all(np.isfinite(arr)) or not np.all(arr == np.round(arr)):
            raise EventListError("expected integer realisation indices, got non-integer values",
                                 column="realization")
    elif arr.dtype.kind not in "iu":
        raise EventListError(f"expected integers, got dtype {arr.dtype}", column="realization")
    out = arr.astype(np.int64, copy=False)
    if out.size and out.min() < 0:
        raise EventListError(f"{int(np.sum(out < 0))} negative realisation indices",
                             column="realization")
    return _readonly(out, value)


@dataclass(frozen=True, eq=False)
class EventList:
    """Photon events: arrival times [s] and energies [TeV], float64, plus optional columns.

    Attributes
    ----------
    time : array [s]
        Arrival times relative to the list's reference (see module doc).
    energy : array [TeV]
    mask : bool array or None
        True for real events, False for padding (simulated lists padded to bucketed lengths).
        Padding rows must still hold finite, positive values: :func:`validate` checks all rows.
    weight : array or None
        Per-event weight.
    realization : int64 array or None
        Realisation index of each event (simulator files holding several realisations).
    meta : EventMeta
    ra, dec : array [deg] or None
        Reconstructed direction of each event (both or neither).
    """

    time: np.ndarray
    energy: np.ndarray
    mask: np.ndarray | None = None
    weight: np.ndarray | None = None
    realization: np.ndarray | None = None
    meta: EventMeta = field(default_factory=EventMeta)
    ra: np.ndarray | None = None
    dec: np.ndarray | None = None

    def __post_init__(self) -> None:
        time = _float_column("time", self.time, None)
        n = time.shape[0]
        object.__setattr__(self, "time", time)
        object.__setattr__(self, "energy", _float_column("energy", self.energy, n))
        if self.mask is not None:
            object.__setattr__(self, "mask", _mask_column(self.mask, n))
        if self.weight is not None:
            object.__setattr__(self, "weight", _float_column("weight", self.weight, n))
        if self.realization is not None:
            object.__setattr__(self, "realization", _realization_column(self.realization, n))
        if (self.ra is None) != (self.dec is None):
            raise EventListError("give both 'ra' and 'dec' or neither",
                                 column="ra" if self.ra is None else "dec")
        if self.ra is not None:
            object.__setattr__(self, "ra", _float_column("ra", self.ra, n))
            object.__setattr__(self, "dec", _float_column("dec", self.dec, n))
        if self.meta is None:
            object.__setattr__(self, "meta", EventMeta())
        elif not isinstance(self.meta, EventMeta):
            raise EventListError(f"meta must be an EventMeta, got {type(self.meta).__name__}")

    def __len__(self) -> int:
        """Number of rows (mask-False padding included)."""
        return int(self.time.shape[0])

    def __repr__(self) -> str:
        return (f"EventList(num_rows={len(self)}, num_events={self.num_events}, "
                f"num_realizations={self.num_realizations}, source={self.meta.source!r}, "
                f"origin={self.meta.origin!r})")

    @property
    def num_events(self) -> int:
        """Number of events: rows with mask True (all rows without a mask)."""
        return len(self) if self.mask is None else int(np.count_nonzero(self.mask))

    @property
    def num_realizations(self) -> int:
        """Number of distinct realisation indices (1 without a realization column)."""
        if self.realization is None:
            return 1
        return int(np.unique(self.realization).size)

    def _take(self, index: np.ndarray, *notes: str) -> EventList:
        def pick(a: np.ndarray | None) -> np.ndarray | None:
            return None if a is None else a[index]

        return EventList(time=self.time[index], energy=self.energy[index],
                         mask=pick(self.mask), weight=pick(self.weight),
                         realization=pick(self.realization), meta=self.meta.with_notes(*notes),
                         ra=pick(self.ra), dec=pick(self.dec))

    def selected(self) -> EventList:
        """The mask-True events only, without a mask (a counted note is added)."""
        if self.mask is None:
            return self
        kept = self.num_events
        return replace(self._take(self.mask, f"selected {kept} mask-True rows of {len(self)} "
                                             f"(dropped {len(self) - kept} padding rows)"),
                       mask=None)

    def split_realizations(self) -> list[EventList]:
        """One list per realisation index, in increasing index order.

        Each keeps its rows' mask, weight and direction columns and a constant realization
        column. A list without a realization column is returned alone, unchanged.
        """
        if self.realization is None:
            return [self]
        # One stable sort instead of a comparison per realisation: O(N log N), not O(R·N).
        order = np.argsort(self.realization, kind="stable")
        indices, starts = np.unique(self.realization[order], return_index=True)
        bounds = [*starts.tolist(), len(self)]
        return [self._take(order[bounds[i]:bounds[i + 1]],
                           f"realization {int(k)} ({bounds[i + 1] - bounds[i]} rows) "
                           f"split from {indices.size} realizations")
                for i, k in enumerate(indices)]


@dataclass(frozen=True)
class SelectionReport:
    """What a selection kept: counts of rows before, kept and dropped, and the criterion."""

    selection: str
    criterion: str
    num_before: int
    num_kept: int
    num_dropped: int

    def __str__(self) -> str:
        return (f"{self.selection}: kept {self.num_kept} of {self.num_before} rows with "
                f"{self.criterion}; dropped {self.num_dropped}")


# ----------------------------------------------------------------------------------------------
# validation


def _plural(n: int, word: str = "event") -> str:
    return f"{n} {word}" + ("" if n == 1 else "s")


def _fmt(x: float) -> str:
    return repr(float(x))


def _window(value: Any, unit: u.UnitBase, what: str) -> tuple[float, float] | None:
    if value is None:
        return None
    try:
        lo, hi = value
    except (TypeError, ValueError):
        raise EventListError(f"{what} must be a pair (low, high), got {value!r}") from None
    lo_f = _scalar(lo, unit, f"{what}[0]", allow_none=True)
    hi_f = _scalar(hi, unit, f"{what}[1]", allow_none=True)
    lo_f = -math.inf if lo_f is None else lo_f
    hi_f = math.inf if hi_f is None else hi_f
    if not lo_f <= hi_f:
        raise EventListError(f"{what} has low {lo_f!r} > high {hi_f!r}")
    return lo_f, hi_f


def _scalar(value: Any, unit: u.UnitBase, what: str, *, allow_none: bool = False
            ) -> float | None:
    if value is None:
        if allow_none:
            return None
        raise EventListError(f"{what}: a value is required")
    if isinstance(value, u.Quantity):
        try:
            out = float(value.to_value(unit))
        except u.UnitConversionError:
            raise EventListError(f"{what}: unit {value.unit} is not convertible to "
                                 f"{unit}") from None
    elif isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise EventListError(f"{what}: expected a number [{unit}] or a Quantity, got "
                             f"{type(value).__name__} {value!r}")
    else:
        out = float(value)
    if math.isnan(out):
        raise EventListError(f"{what}: got NaN")
    return out


def validate(events: EventList, *, t_window: tuple[Any, Any] | None = None,
             e_window: tuple[Any, Any] | None = None, on_bad: _OnBad = "raise") -> EventList:
    """Check an event list for values the likelihood cannot use; raise or drop them, counted.

    Checks all rows (mask-False padding included): NaN or infinite times, energies, weights
    and directions; zero or negative energies; events outside ``t_window`` [s, the list's frame]
    or ``e_window`` [TeV] (inclusive bounds; floats or Quantities; None for an open side).
    An empty list (no rows, or no mask-True rows) is always an error. Finally warns with
    :class:`EnergyUnitWarning` when the median energy is outside
    [``ENERGY_WARN_LOW_TEV``, ``ENERGY_WARN_HIGH_TEV``] (module doc).

    Parameters
    ----------
    events : EventList
    t_window : (float, float) [s] or None
    e_window : (float, float) [TeV] or None
    on_bad : {'raise', 'drop'}
        ``'raise'``: an :class:`EventListError` that says how many events and which column;
        ``'drop'``: the bad events are removed and each reason is counted in ``meta.notes``.

    Returns
    -------
    EventList
        ``events`` itself when nothing is wrong, else the filtered copy (``on_bad='drop'``).
    """
    if on_bad not in ("raise", "drop"):
        raise ValueError(f"on_bad must be 'raise' or 'drop', got {on_bad!r}")
    where = _where(events.meta)
    if len(events) == 0 or events.num_events == 0:
        extra = "" if len(events) == 0 else f" (none of its {len(events)} rows has mask True)"
        raise EventListError(f"event list is empty{extra}", path=where)
    tw = _window(t_window, u.s, "t_window")
    ew = _window(e_window, u.TeV, "e_window")

    checks: list[tuple[str, str, np.ndarray]] = []
    columns = [("time", events.time), ("energy", events.energy), ("weight", events.weight),
               ("ra", events.ra), ("dec", events.dec)]
    for name, arr in columns:
        if arr is None:
            continue
        checks.append((f"NaN {name}", name, np.isnan(arr)))
        checks.append((f"infinite {name}", name, np.isinf(arr)))
    checks.append(("zero or negative energy", "energy", events.energy <= 0))
    if tw is not None:
        checks.append((f"time outside [{_fmt(tw[0])}, {_fmt(tw[1])}] s", "time",
                       (events.time < tw[0]) | (events.time > tw[1])))
    if ew is not None:
        checks.append((f"energy outside [{_fmt(ew[0])}, {_fmt(ew[1])}] TeV", "energy",
                       (events.energy < ew[0]) | (events.energy > ew[1])))

    out = events
    if on_bad == "raise":
        problems = [(label, col, int(np.count_nonzero(bad))) for label, col, bad in checks]
        problems = [p for p in problems if p[2]]
        if problems:
            text = "; ".join(f"{_plural(n)} with {label} (column '{col}')"
                             for label, col, n in problems)
            cols = {p[1] for p in problems}
            raise EventListError(f"{text}; fix the input or pass on_bad='drop' to drop them "
                                 "with a counted note", path=where,
                                 column=cols.pop() if len(cols) == 1 else None)
    else:
        dropped = np.zeros(len(events), dtype=bool)
        notes = []
        for label, _col, bad in checks:
            new = int(np.count_nonzero(bad & ~dropped))
            if new:
                notes.append(f"dropped {_plural(new)} with {label}")
                dropped |= bad
        if notes:
            out = events._take(~dropped, *notes)
            if len(out) == 0 or out.num_events == 0:
                raise EventListError("event list is empty after " + "; ".join(notes),
                                     path=where)

    energies = out.energy if out.mask is None else out.energy[out.mask]
    median = float(np.median(energies))
    if median > ENERGY_WARN_HIGH_TEV:
        warnings.warn(
            f"{where or 'event list'}: median energy {median:.3g} TeV is above "
            f"{ENERGY_WARN_HIGH_TEV:g} TeV (1 PeV); the energies look like GeV or MeV values "
            "labelled TeV: check the unit of the energy column", EnergyUnitWarning,
            stacklevel=2)
    elif median < ENERGY_WARN_LOW_TEV:
        warnings.warn(
            f"{where or 'event list'}: median energy {median:.3g} TeV is below "
            f"{ENERGY_WARN_LOW_TEV:g} TeV (10 MeV); the energies look like TeV or GeV values "
            "labelled MeV or eV: check the unit of the energy column", EnergyUnitWarning,
            stacklevel=2)
    return out


# ----------------------------------------------------------------------------------------------
# units


def _parse_unit(text: str | u.UnitBase, *, path: Any, column: str, kind: str) -> u.UnitBase:
    if isinstance(text, u.UnitBase):
        unit = text
    else:
        s = str(text).strip()
        unit = None
        # FITS units first (TUNIT strings), then astropy's generic format; deprecation
        # warnings of either parser say nothing about the data and are not passed on.
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", AstropyWarning)
            for fmt in ("fits", None):
                try:
                    unit = u.Unit(s, format=fmt, parse_strict="raise")
                    break
                except (ValueError, TypeError):
                    continue
        if unit is None:
            raise EventListError(f"unknown unit {s!r}", path=path, column=column)
    targets = {"time": u.s, "energy": u.TeV, "angle": u.deg,
               "dimensionless": u.dimensionless_unscaled}
    if not unit.is_equivalent(targets[kind]):
        what = "dimensionless" if kind == "dimensionless" else f"a unit of {kind}"
        raise EventListError(f"unit {unit.to_string()!r} is not {what}", path=path,
                             column=column)
    return unit


def _resolve_unit(found: str | None, option: str | u.UnitBase | None, *, path: Any,
                  column: str, kind: str, option_name: str, hint: str
                  ) -> tuple[u.UnitBase, str]:
    """The unit of a column from the file and from an option; conflicting or missing → error."""
    f = _parse_unit(found, path=path, column=column, kind=kind) if found else None
    o = _parse_unit(option, path=path, column=column, kind=kind) if option is not None else None
    if f is not None and o is not None and f != o:
        raise EventListError(f"the file gives unit {f.to_string()!r} but {option_name}="
                             f"{o.to_string()!r}; remove the option or fix the file",
                             path=path, column=column)
    unit = f if f is not None else o
    if unit is None:
        raise EventListError(f"no unit for this column: {hint} or pass {option_name}=...",
                             path=path, column=column)
    return unit, "file" if f is not None else option_name


def _convert(values: np.ndarray, unit: u.UnitBase, target: u.UnitBase) -> np.ndarray:
    """values [unit] → [target]; an exact integer ratio is applied as such (correct rounding)."""
    if unit == target:
        return values
    inverse = float(target.to(unit))
    if inverse > 1 and inverse.is_integer():
        return values / inverse
    return values * float(unit.to(target))


# ----------------------------------------------------------------------------------------------
# format detection


def _detect_format(path: Path, fmt: str | None) -> str:
    if fmt is not None:
        key = fmt.lower()
        aliases = {"fits": "fits", "dl3": "fits", "gadf": "fits", "ft1": "fits", "csv": "csv",
                   "tsv": "csv", "txt": "csv"}
        if key not in aliases:
            raise EventListError(f"unknown format {fmt!r}; use one of fits, dl3, ft1, csv, tsv",
                                 path=path)
        return aliases[key]
    name = path.name.lower()
    if name.endswith(_FITS_EXTENSIONS):
        return "fits"
    if name.endswith(_CSV_EXTENSIONS):
        return "csv"
    with open(path, "rb") as fh:
        head = fh.read(80)
    if head[:2] == b"\x1f\x8b":
        with gzip.open(path, "rb") as fh:
            head = fh.read(80)
    if head.startswith(b"SIMPLE  ="):
        return "fits"
    try:
        head.decode("utf-8")
    except UnicodeDecodeError:
        raise EventListError("cannot tell the format (not FITS, not text); pass format=",
                             path=path) from None
    return "csv"


# ----------------------------------------------------------------------------------------------
# FITS reading


def _header_float(header: fits.Header, key: str, path: Any) -> float | None:
    if key not in header:
        return None
    value = header[key]
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise EventListError(f"header keyword {key} = {value!r} is not a number", path=path)
    return float(value)


def _header_str(header: fits.Header, key: str) -> str:
    value = header.get(key, "")
    return str(value).strip() if value is not None else ""


def _fits_column(hdu: fits.BinTableHDU, names: dict[str, str], key: str, path: Any,
                 required: bool) -> tuple[np.ndarray | None, str | None, str]:
    name = names.get(key)
    if name is None:
        if required:
            raise EventListError(f"missing required column {key} (columns found: "
                                 f"{', '.join(names.values()) or 'none'})", path=path,
                                 column=key)
        return None, None, key
    col = hdu.columns[name]
    data = hdu.data[name] if hdu.data is not None else np.zeros(0)
    arr = np.array(data)
    if arr.ndim != 1:
        raise EventListError(f"expected one value per event, got a column of shape {arr.shape}",
                             path=path, column=name)
    unit = (col.unit or "").strip() or None
    return arr, unit, name


def _read_fits(path: Path, *, hdu: str | int = "EVENTS", time_unit: Any = None,
               energy_unit: Any = None) -> tuple[EventList, fits.Header]:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            hdul = fits.open(path)
        except (OSError, ValueError) as exc:
            raise EventListError(f"not a readable FITS file ({exc})", path=path) from None
        with hdul:
            events, header = _read_fits_hdul(path, hdul, hdu, time_unit, energy_unit)
    astropy_notes = []
    for w in caught:
        if issubclass(w.category, AstropyWarning):
            astropy_notes.append(f"FITS reader warning: {w.message}")
        else:
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    if astropy_notes:
        events = replace(events, meta=events.meta.with_notes(*astropy_notes))
    return events, header


def _read_fits_hdul(path: Path, hdul: fits.HDUList, hdu: str | int, time_unit: Any,
                    energy_unit: Any) -> tuple[EventList, fits.Header]:
    names_found = [h.name for h in hdul]
    try:
        table = hdul[hdu.upper() if isinstance(hdu, str) else hdu]
    except (KeyError, IndexError):
        raise EventListError(f"no HDU {hdu!r}; the file has {', '.join(names_found)}",
                             path=path) from None
    if not isinstance(table, fits.BinTableHDU):
        raise EventListError(f"HDU {hdu!r} is not a binary table", path=path)
    header = table.header
    primary = hdul[0].header
    telescope = _header_str(header, "TELESCOP") or _header_str(primary, "TELESCOP")
    is_ft1 = telescope.upper() == "GLAST"
    notes: list[str] = []
    names = {c.name.upper(): c.name for c in table.columns}

    time_raw, time_tunit, time_name = _fits_column(table, names, "TIME", path, True)
    timeunit_kw = _header_str(header, "TIMEUNIT") or None
    if time_tunit and timeunit_kw:
        a = _parse_unit(time_tunit, path=path, column=time_name, kind="time")
        b = _parse_unit(timeunit_kw, path=path, column=time_name, kind="time")
        if a != b:
            raise EventListError(f"TUNIT {time_tunit!r} disagrees with header TIMEUNIT "
                                 f"{timeunit_kw!r}", path=path, column=time_name)
    found_t = time_tunit or timeunit_kw
    if found_t is None and time_unit is None:
        found_t = "s"
        notes.append("TIME has no TUNIT/TIMEUNIT; read in s (the FITS/OGIP default)")
    t_unit, _ = _resolve_unit(found_t, time_unit, path=path, column=time_name, kind="time",
                              option_name="time_unit", hint="")

    energy_raw, e_tunit, energy_name = _fits_column(table, names, "ENERGY", path, True)
    eunit_kw = _header_str(header, "EUNIT") or None
    if e_tunit and eunit_kw:
        a = _parse_unit(e_tunit, path=path, column=energy_name, kind="energy")
        b = _parse_unit(eunit_kw, path=path, column=energy_name, kind="energy")
        if a != b:
            raise EventListError(f"TUNIT {e_tunit!r} disagrees with header EUNIT "
                                 f"{eunit_kw!r}", path=path, column=energy_name)
    found_e = e_tunit or eunit_kw
    if found_e is None and energy_unit is None and is_ft1:
        found_e = "MeV"
        notes.append("ENERGY has no TUNIT; read in MeV (the Fermi-LAT FT1 definition)")
    e_unit, _ = _resolve_unit(found_e, energy_unit, path=path, column=energy_name,
                              kind="energy", option_name="energy_unit",
                              hint="the file gives no TUNIT for it")
    units_found = [(time_name, t_unit.to_string()), (energy_name, e_unit.to_string())]

    ra_raw, ra_unit, ra_name = _fits_column(table, names, "RA", path, False)
    dec_raw, dec_unit, dec_name = _fits_column(table, names, "DEC", path, False)
    ra = dec = None
    if ra_raw is not None and dec_raw is not None:
        converted = []
        for raw, unit_s, name in ((ra_raw, ra_unit, ra_name), (dec_raw, dec_unit, dec_name)):
            if unit_s is None:
                unit_s = "deg"
                notes.append(f"{name} has no TUNIT; read in deg (GADF and FT1 define it so)")
            unit = _parse_unit(unit_s, path=path, column=name, kind="angle")
            units_found.append((name, unit.to_string()))
            converted.append(_convert(np.asarray(raw, dtype=np.float64), unit, u.deg))
        ra, dec = converted

    mask_raw, _, _ = _fits_column(table, names, "MASK", path, False)
    weight_raw, _, _ = _fits_column(table, names, "WEIGHT", path, False)
    real_raw, _, _ = _fits_column(table, names, "REALIZATION", path, False)

    mjdref: float | None
    if "MJDREFI" in header or "MJDREFF" in header:
        mjdref = (_header_float(header, "MJDREFI", path) or 0.0) + \
                 (_header_float(header, "MJDREFF", path) or 0.0)
    elif "MJDREF" in header:
        mjdref = _header_float(header, "MJDREF", path)
    elif is_ft1:
        mjdref = FERMI_MJDREF
        notes.append("no MJDREF in the header; used the Fermi MET reference "
                     f"MJD {FERMI_MJDREF!r} TT (FT1 definition)")
    else:
        mjdref = None
    timesys = _header_str(header, "TIMESYS")
    if not timesys and is_ft1:
        timesys = "TT"
        notes.append("no TIMESYS in the header; used TT (FT1 definition)")
    timezero = _header_float(header, "TIMEZERO", path) or 0.0
    obs_id_value = header.get("OBS_ID")
    obs_id = int(obs_id_value) if isinstance(obs_id_value, int) and not isinstance(
        obs_id_value, bool) else None
    if is_ft1:
        notes.insert(0, "Fermi-LAT FT1 file (TELESCOP = 'GLAST')")
    notes.extend(_history_notes(header))

    meta = EventMeta(
        source=_header_str(header, "OBJECT") or _header_str(primary, "OBJECT"),
        instrument=_header_str(header, "INSTRUME") or telescope,
        mjdref=mjdref,
        timesys=timesys,
        timeref_s=_convert(np.array([timezero]), t_unit, u.s).item(),
        ra_obj=_header_float(header, "RA_OBJ", path),
        dec_obj=_header_float(header, "DEC_OBJ", path),
        origin=str(path),
        units_found=tuple(units_found),
        notes=tuple(notes),
        obs_id=obs_id,
    )
    events = _build(path, time=_convert(np.asarray(time_raw, dtype=np.float64), t_unit, u.s),
                    energy=_convert(np.asarray(energy_raw, dtype=np.float64), e_unit, u.TeV),
                    mask=mask_raw, weight=weight_raw, realization=real_raw, meta=meta,
                    ra=ra, dec=dec)
    return events, header


def _build(path: Any, **kwargs: Any) -> EventList:
    try:
        return EventList(**kwargs)
    except EventListError as exc:
        raise EventListError(exc.detail, path=path, column=exc.column) from None


def _history_notes(header: fits.Header) -> list[str]:
    """Notes written by :func:`write_events` as HISTORY cards (JSON, chunked, '|'-terminated)."""
    notes: list[str] = []
    parts: list[str] | None = None
    history = header.get("HISTORY", [])
    for card in history:
        text = str(card)
        if text.startswith(_NOTE_PREFIX) and text.endswith("|"):
            if parts is not None:
                notes.append(_decode_note(parts))
            parts = [text[len(_NOTE_PREFIX):-1]]
        elif text.startswith(_NOTE_CONT) and text.endswith("|") and parts is not None:
            parts.append(text[len(_NOTE_CONT):-1])
    if parts is not None:
        notes.append(_decode_note(parts))
    return notes


def _decode_note(parts: list[str]) -> str:
    joined = "".join(parts)
    try:
        value = json.loads(joined)
    except json.JSONDecodeError:
        return joined
    return value if isinstance(value, str) else joined


# ----------------------------------------------------------------------------------------------
# CSV reading

_HEADER_FIELD = re.compile(r"^\s*([^\[\]]*?)\s*(?:\[\s*([^\[\]]*?)\s*\])?\s*$")
_META_LINE = re.compile(r"^#\s*([A-Za-z_]\w*)\s*:\s*(.*?)\s*$")
_ROLES = {"time": "time", "t": "time", "energy": "energy", "e": "energy", "mask": "mask",
          "weight": "weight", "realization": "realization", "realisation": "realization",
          "ra": "ra", "dec": "dec"}
_META_STR = ("source", "instrument", "timesys")
_META_FLOAT = ("mjdref", "timeref_s", "ra_obj", "dec_obj")


def _open_text(path: Path) -> io.TextIOBase:
    with open(path, "rb") as fh:
        gzipped = fh.read(2) == b"\x1f\x8b"
    if gzipped:
        return gzip.open(path, "rt", encoding="utf-8", newline="")  # type: ignore[return-value]
    return open(path, encoding="utf-8", newline="")


def _parse_meta(path: Path, key: str, raw: str) -> Any:
    try:
        value = json.loads(raw)
    except json.JSONDecodeError:
        value = raw
    if key in _META_STR or key == "note":
        return value if isinstance(value, str) else raw
    if key == "obs_id":
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        raise EventListError(f"metadata line '# {key}: {raw}': expected an integer", path=path)
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise EventListError(f"metadata line '# {key}: {raw}': expected a finite number",
                             path=path)
    return float(value)


def _read_csv(path: Path, *, time_unit: Any = None, energy_unit: Any = None) -> EventList:
    try:
        with _open_text(path) as fh:
            lines = fh.read().splitlines()
    except UnicodeDecodeError as exc:
        raise EventListError(f"not a UTF-8 text file ({exc})", path=path) from None
    meta_values: dict[str, Any] = {}
    notes: list[str] = []
    header_line = None
    header_index = -1
    for i, line in enumerate(lines):
        stripped = line.strip()
        if not stripped:
            continue
        if stripped.startswith("#"):
            m = _META_LINE.match(stripped)
            if m:
                key = m.group(1).lower()
                if key == "note":
                    notes.append(_parse_meta(path, key, m.group(2)))
                elif key in _META_STR or key in _META_FLOAT or key == "obs_id":
                    meta_values[key] = _parse_meta(path, key, m.group(2))
            continue
        header_line, header_index = stripped, i
        break
    if header_line is None:
        raise EventListError("no header line (expected e.g. 'time [s],energy [TeV]')", path=path)
    delimiter = "," if "," in header_line else ("\t" if "\t" in header_line else ",")
    fields = next(csv.reader([header_line], delimiter=delimiter))

    roles: dict[str, tuple[int, str, str | None]] = {}
    ignored = []
    for j, text in enumerate(fields):
        m = _HEADER_FIELD.match(text.strip().strip('"'))
        if not m or not m.group(1):
            raise EventListError(f"cannot parse header field {text!r} (expected 'name' or "
                                 "'name [unit]')", path=path)
        name, unit = m.group(1), (m.group(2) or None)
        role = _ROLES.get(name.lower())
        if role is None:
            ignored.append(text.strip())
            continue
        if role in roles:
            raise EventListError(f"two columns for {role}: {roles[role][1]!r} and {name!r}",
                                 path=path, column=name)
        roles[role] = (j, text.strip(), unit)
    for role in ("time", "energy"):
        if role not in roles:
            raise EventListError(f"missing required column '{role}' (header: {header_line!r}; "
                                 "names are matched case-insensitively: time/t, energy/e)",
                                 path=path, column=role)
    if ignored:
        notes.append(f"ignored column(s) {', '.join(repr(x) for x in ignored)}")

    data = [(k + 1, ln) for k, ln in enumerate(lines) if k > header_index
            and ln.strip() and not ln.lstrip().startswith("#")]
    table = _parse_rows(path, data, delimiter, fields, roles)

    t_idx, t_label, t_found = roles["time"]
    e_idx, e_label, e_found = roles["energy"]
    t_unit, t_src = _resolve_unit(t_found, time_unit, path=path, column=t_label, kind="time",
                                  option_name="time_unit",
                                  hint="write the unit in the header, e.g. 'time [s]',")
    e_unit, e_src = _resolve_unit(e_found, energy_unit, path=path, column=e_label,
                                  kind="energy", option_name="energy_unit",
                                  hint="write the unit in the header, e.g. 'energy [TeV]',")
    units_found = [(t_label, t_unit.to_string()), (e_label, e_unit.to_string())]
    for label, unit, src in ((t_label, t_unit, t_src), (e_label, e_unit, e_src)):
        if src != "file":
            notes.append(f"unit of column {label!r} taken from the {src} option: "
                         f"{unit.to_string()}")

    extra: dict[str, np.ndarray | None] = {"mask": None, "weight": None, "realization": None,
                                           "ra": None, "dec": None}
    for role in extra:
        if role not in roles:
            continue
        j, label, unit_s = roles[role]
        values = table[:, j]
        if role in ("ra", "dec"):
            if unit_s is None:
                raise EventListError(f"no unit for this column: write it as '{role} [deg]'",
                                     path=path, column=label)
            unit = _parse_unit(unit_s, path=path, column=label, kind="angle")
            units_found.append((label, unit.to_string()))
            values = _convert(values, unit, u.deg)
        elif unit_s is not None:
            _parse_unit(unit_s, path=path, column=label, kind="dimensionless")
        extra[role] = values
    if (extra["ra"] is None) != (extra["dec"] is None):
        raise EventListError("give both 'ra' and 'dec' columns or neither", path=path)

    meta = EventMeta(
        source=meta_values.get("source", ""),
        instrument=meta_values.get("instrument", ""),
        mjdref=meta_values.get("mjdref"),
        timesys=meta_values.get("timesys", ""),
        timeref_s=meta_values.get("timeref_s", 0.0),
        ra_obj=meta_values.get("ra_obj"),
        dec_obj=meta_values.get("dec_obj"),
        origin=str(path),
        units_found=tuple(units_found),
        notes=tuple(notes),
        obs_id=meta_values.get("obs_id"),
    )
    return _build(path, time=_convert(table[:, t_idx], t_unit, u.s),
                  energy=_convert(table[:, e_idx], e_unit, u.TeV), meta=meta, **extra)


def _parse_rows(path: Path, data: list[tuple[int, str]], delimiter: str, fields: list[str],
                roles: dict[str, tuple[int, str, str | None]]) -> np.ndarray:
    """The data rows as a float array (columns without a role are NaN); errors give line numbers."""
    ncol = len(fields)
    rows = [text for _, text in data]
    if not rows:
        return np.zeros((0, ncol))
    used = sorted(j for j, _, _ in roles.values())
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            table = np.loadtxt(rows, delimiter=delimiter, dtype=np.float64, ndmin=2,
                               usecols=used, comments=None)
        full = np.full((table.shape[0], ncol), np.nan)
        full[:, used] = table
        if table.shape[0] == len(rows):
            # loadtxt does not check that unused columns exist; the slow path does
            if all(row.count(delimiter) == ncol - 1 for row in rows):
                return full
    except (ValueError, UserWarning):
        pass
    # Slow path: find and report the first bad field, and accept true/false in the mask.
    full = np.full((len(rows), ncol), np.nan)
    mask_j = roles["mask"][0] if "mask" in roles else -1
    for i, row in enumerate(csv.reader(rows, delimiter=delimiter)):
        lineno = data[i][0]
        if len(row) != ncol:
            raise EventListError(f"line {lineno} has {len(row)} fields, the header has "
                                 f"{ncol}: {rows[i]!r}", path=path)
        for j in used:
            text = row[j].strip()
            if j == mask_j and text.lower() in ("true", "false"):
                full[i, j] = 1.0 if text.lower() == "true" else 0.0
                continue
            try:
                full[i, j] = float(text)
            except ValueError:
                raise EventListError(f"line {lineno}: cannot read {text!r} as a number",
                                     path=path, column=fields[j].strip()) from None
    return full


# ----------------------------------------------------------------------------------------------
# front doors


def read_events(path: str | os.PathLike[str], *, format: str | None = None,
                time_unit: str | u.UnitBase | None = None,
                energy_unit: str | u.UnitBase | None = None, hdu: str | int = "EVENTS",
                on_bad: _OnBad = "raise") -> EventList:
    """Read an event list from a FITS (DL3, FT1, bayeslag) or CSV/TSV file.

    Parameters
    ----------
    path : str or Path
    format : {'fits', 'dl3', 'ft1', 'csv', 'tsv'} or None
        None: from the extension (.fits, .fit, .fts, .fits.gz, ...; .csv, .tsv, .txt, .csv.gz),
        else from the content (FITS signature or text).
    time_unit, energy_unit : str or astropy unit, optional
        Units of the time and energy columns when the file gives none; one that contradicts
        the file is an error. Times are converted to s, energies to TeV.
    hdu : str or int
        FITS table holding the events (``EVENTS``); ignored for CSV.
    on_bad : {'raise', 'drop'}
        What :func:`validate` does with NaN/inf/non-positive values (an empty file is always
        an error).

    Returns
    -------
    EventList
        ``time`` in s relative to the file's reference (``TIME`` as stored: for DL3/FT1, s
        since MJDREF), ``energy`` in TeV; ``meta.origin`` is the path.
    """
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"event file not found: {p}")
    if _detect_format(p, format) == "fits":
        events, _ = _read_fits(p, hdu=hdu, time_unit=time_unit, energy_unit=energy_unit)
    else:
        events = _read_csv(p, time_unit=time_unit, energy_unit=energy_unit)
    return validate(events, on_bad=on_bad)


def read_dl3_runs(paths: Iterable[str | os.PathLike[str]], *,
                  time_origin: Literal["mjdref", "first"] = "mjdref",
                  on_bad: _OnBad = "raise") -> EventList:
    """Concatenate several DL3 runs of one source into one EventList on a common time reference.

    The runs must share MJDREF (within 1 µs), TIMESYS, TIMEZERO, OBJECT and RA_OBJ/DEC_OBJ
    (within 1e-6 deg); anything else is an error naming the file. Runs are ordered by their
    header TSTART (events keep their order within a run) and their OBS_IDs must differ.

    Parameters
    ----------
    paths : iterable of str or Path
    time_origin : {'mjdref', 'first'}
        ``'mjdref'`` (default): TIME as in the files, s since MJDREF, ``timeref_s = 0``;
        lossless, and consistent with the files' GTIs and headers (float64 resolves 3e-8 s at
        the ~2e8 s of H.E.S.S./Fermi mission times, far below any lag of interest).
        ``'first'``: the first run's TSTART is subtracted (exactly, by Sterbenz's lemma for
        times within a factor 2 of it) and recorded as ``meta.timeref_s``.
    on_bad : {'raise', 'drop'}
        Passed to :func:`validate` for each run.

    Returns
    -------
    EventList
        ``meta.obs_id`` is None (the run numbers are in ``meta.notes``).
    """
    if time_origin not in ("mjdref", "first"):
        raise ValueError(f"time_origin must be 'mjdref' or 'first', got {time_origin!r}")
    path_list = [Path(p) for p in paths]
    if not path_list:
        raise EventListError("no DL3 runs given")
    runs = []
    for p in path_list:
        if not p.is_file():
            raise FileNotFoundError(f"event file not found: {p}")
        events, header = _read_fits(p)
        events = validate(events, on_bad=on_bad)
        tstart = _header_float(header, "TSTART", p)
        runs.append((float(events.time.min()) if tstart is None else tstart, p, events))
    runs.sort(key=lambda r: r[0])
    first = runs[0][2].meta
    seen: dict[int, Path] = {}
    for _, p, ev in runs:
        m = ev.meta
        if (m.mjdref is None) != (first.mjdref is None) or (
                m.mjdref is not None and first.mjdref is not None
                and abs(m.mjdref - first.mjdref) * _SECONDS_PER_DAY > 1e-6):
            raise EventListError(f"MJDREF {m.mjdref!r} differs from {first.mjdref!r} of "
                                 f"{runs[0][1]}; runs must share a time reference", path=p)
        for name in ("timesys", "timeref_s", "source"):
            if getattr(m, name) != getattr(first, name):
                raise EventListError(f"{name} {getattr(m, name)!r} differs from "
                                     f"{getattr(first, name)!r} of {runs[0][1]}", path=p)
        for name in ("ra_obj", "dec_obj"):
            a, b = getattr(m, name), getattr(first, name)
            if (a is None) != (b is None) or (a is not None and abs(a - b) > 1e-6):
                raise EventListError(f"{name.upper()} {a!r} differs from {b!r} of "
                                     f"{runs[0][1]}; concatenate runs of one source only",
                                     path=p)
        if m.obs_id is not None:
            if m.obs_id in seen:
                raise EventListError(f"OBS_ID {m.obs_id} also in {seen[m.obs_id]}", path=p)
            seen[m.obs_id] = p

    lists = [r[2] for r in runs]

    def concat(attr: str) -> np.ndarray | None:
        values = [getattr(ev, attr) for ev in lists]
        if all(v is None for v in values):
            return None
        if any(v is None for v in values):
            missing = [str(r[1]) for r in runs if getattr(r[2], attr) is None]
            raise EventListError(f"some runs have a {attr} column and {', '.join(missing)} "
                                 "do not", column=attr)
        return np.concatenate(values)

    time = np.concatenate([ev.time for ev in lists])
    timeref = first.timeref_s
    notes = [f"concatenated {len(runs)} DL3 runs ordered by TSTART: OBS_ID "
             f"{', '.join(str(ev.meta.obs_id) for ev in lists)} "
             f"({', '.join(str(len(ev)) for ev in lists)} events)"]
    if time_origin == "first":
        t0 = runs[0][0]
        time = time - t0
        timeref = timeref + t0
        notes.append(f"subtracted the first run's TSTART {t0!r} s from the times "
                     "(meta.timeref_s)")
    else:
        notes.append("times in s since MJDREF, as in the files")
    for _, _p, ev in runs:
        notes.extend(f"run {ev.meta.obs_id}: {n}" for n in ev.meta.notes)
    units: list[tuple[str, str]] = []
    for ev in lists:
        units.extend(pair for pair in ev.meta.units_found if pair not in units)
    instruments = list(dict.fromkeys(ev.meta.instrument for ev in lists if ev.meta.instrument))
    common = os.path.commonpath([str(p.resolve()) for p in path_list])
    origin = (str(runs[0][1]) if len(runs) == 1 else
              f"{common} ({len(runs)} DL3 runs: {runs[0][1].name} ... {runs[-1][1].name})")
    meta = replace(first, instrument=", ".join(instruments), timeref_s=timeref, origin=origin,
                   units_found=tuple(units), notes=tuple(notes),
                   obs_id=first.obs_id if len(runs) == 1 else None)
    return EventList(time=time, energy=np.concatenate([ev.energy for ev in lists]),
                     mask=concat("mask"), weight=concat("weight"),
                     realization=concat("realization"), meta=meta, ra=concat("ra"),
                     dec=concat("dec"))


# ----------------------------------------------------------------------------------------------
# writing


def write_events(events: EventList, path: str | os.PathLike[str], overwrite: bool = False, *,
                 format: str | None = None) -> Path:
    """Write an event list to FITS (GADF-style EVENTS table) or CSV/TSV, chosen by extension.

    FITS: TIME [s] and ENERGY [TeV] as float64 (``D``), optional MASK (``L``), WEIGHT (``D``),
    REALIZATION (``K``), RA/DEC [deg] (``D``); header MJDREFI/MJDREFF, TIMESYS, TIMEUNIT,
    TIMEZERO (= ``meta.timeref_s``), OBJECT, INSTRUME, RA_OBJ, DEC_OBJ, OBS_ID,
    HDUCLAS1 = 'EVENTS'; the notes as HISTORY cards. CSV: ``# key: value`` metadata lines,
    a header ``time [s],energy [TeV],...`` and ``%.17g`` values. Both round-trip float64
    exactly through :func:`read_events`. The data are written as given (no validation).

    Returns
    -------
    Path
        The path written.
    """
    p = Path(path)
    if p.exists() and not overwrite:
        raise FileExistsError(f"{p} exists; pass overwrite=True to replace it")
    name = p.name.lower()
    fmt = format.lower() if format else (
        "fits" if name.endswith(_FITS_EXTENSIONS) else
        "csv" if name.endswith(_CSV_EXTENSIONS) else None)
    if fmt in ("fits", "dl3", "gadf"):
        _write_fits(events, p)
    elif fmt in ("csv", "tsv", "txt"):
        _write_csv(events, p, "\t" if (fmt == "tsv" or ".tsv" in name) else ",")
    else:
        raise EventListError("cannot tell the output format from the extension (use .fits, "
                             ".fits.gz, .csv or .tsv) or pass format=", path=p)
    return p


def _write_fits(events: EventList, path: Path) -> None:
    cols = [fits.Column(name="TIME", format="D", unit="s", array=events.time),
            fits.Column(name="ENERGY", format="D", unit="TeV", array=events.energy)]
    if events.mask is not None:
        cols.append(fits.Column(name="MASK", format="L", array=events.mask))
    if events.weight is not None:
        cols.append(fits.Column(name="WEIGHT", format="D", array=events.weight))
    if events.realization is not None:
        cols.append(fits.Column(name="REALIZATION", format="K", array=events.realization))
    if events.ra is not None and events.dec is not None:
        cols.append(fits.Column(name="RA", format="D", unit="deg", array=events.ra))
        cols.append(fits.Column(name="DEC", format="D", unit="deg", array=events.dec))
    table = fits.BinTableHDU.from_columns(cols, name="EVENTS")
    h = table.header
    m = events.meta
    h["HDUCLASS"] = ("GADF", "Gamma-astro-data-formats")
    h["HDUDOC"] = "https://github.com/open-gamma-ray-astro/gamma-astro-data-formats"
    h["HDUVERS"] = "0.3"
    h["HDUCLAS1"] = ("EVENTS", "extension class")
    h["CREATOR"] = "bayeslag.events.write_events"
    if m.source:
        h["OBJECT"] = (m.source, "observed object")
    if m.instrument:
        h["INSTRUME"] = (m.instrument, "instrument")
    if m.obs_id is not None:
        h["OBS_ID"] = (m.obs_id, "observation number")
    if m.ra_obj is not None:
        h["RA_OBJ"] = (m.ra_obj, "[deg] RA of the target")
    if m.dec_obj is not None:
        h["DEC_OBJ"] = (m.dec_obj, "[deg] Dec of the target")
    if m.mjdref is not None:
        mjdrefi = math.floor(m.mjdref)
        h["MJDREFI"] = (mjdrefi, "integer part of the reference MJD")
        h["MJDREFF"] = (m.mjdref - mjdrefi, "fractional part of the reference MJD")
    if m.timesys:
        h["TIMESYS"] = (m.timesys, "time system")
    h["TIMEUNIT"] = ("s", "unit of TIME and TIMEZERO")
    h["TIMEZERO"] = (m.timeref_s, "[s] offset already subtracted from TIME")
    for note in m.notes:
        encoded = json.dumps(note)
        chunks = [encoded[i:i + _NOTE_CHUNK] for i in range(0, len(encoded), _NOTE_CHUNK)]
        for k, chunk in enumerate(chunks):
            h.add_history((_NOTE_PREFIX if k == 0 else _NOTE_CONT) + chunk + "|")
    fits.HDUList([fits.PrimaryHDU(), table]).writeto(path, overwrite=True)


def _write_csv(events: EventList, path: Path, delimiter: str) -> None:
    m = events.meta
    lines = ["# bayeslag event list, written by bayeslag.events.write_events"]
    for key in ("source", "instrument", "timesys"):
        if getattr(m, key):
            lines.append(f"# {key}: {json.dumps(getattr(m, key))}")
    for key in ("mjdref", "ra_obj", "dec_obj", "obs_id"):
        if getattr(m, key) is not None:
            lines.append(f"# {key}: {getattr(m, key)!r}")
    lines.append(f"# timeref_s: {m.timeref_s!r}")
    lines.extend(f"# note: {json.dumps(n)}" for n in m.notes)
    names = ["time [s]", "energy [TeV]"]
    columns: list[np.ndarray] = [events.time, events.energy]
    fmts = ["%.17g", "%.17g"]
    for name, arr, fmt in (("mask", events.mask, "%d"), ("weight", events.weight, "%.17g"),
                           ("realization", events.realization, "%d"),
                           ("ra [deg]", events.ra, "%.17g"), ("dec [deg]", events.dec, "%.17g")):
        if arr is not None:
            names.append(name)
            columns.append(arr)
            fmts.append(fmt)
    lines.append(delimiter.join(names))
    opener = gzip.open if path.name.lower().endswith(".gz") else open
    with opener(path, "wt", encoding="utf-8", newline="\n") as fh:
        fh.write("\n".join(lines) + "\n")
        if len(events):
            np.savetxt(fh, np.column_stack([np.asarray(c, dtype=np.float64) if f != "%d"
                                            else np.asarray(c, dtype=np.int64)
                                            for c, f in zip(columns, fmts, strict=True)]),
                       fmt=fmts, delimiter=delimiter)


# ----------------------------------------------------------------------------------------------
# selections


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
        value = _scalar(reference, u.s, "reference")
        assert value is not None
        return value, f" (reference {value!r} s in the list's frame)"
    if isinstance(reference, Time):
        if m.mjdref is None or not m.timesys:
            raise EventListError("reference is an astropy Time, but the list has no "
                                 f"{'MJDREF' if m.mjdref is None else 'TIMESYS'}; give the "
                                 "reference in seconds (a Quantity) instead",
                                 path=_where(m))
        scale = m.timesys.strip().lower()
        if scale not in Time.SCALES:
            raise EventListError(f"TIMESYS {m.timesys!r} is not a time scale astropy knows "
                                 f"({', '.join(Time.SCALES)})", path=_where(m))
        epoch = Time(m.mjdref, format="mjd", scale=scale)
        seconds = float((reference - epoch).to_value(u.s)) - m.timeref_s
        return seconds, f" (reference {reference.isot} {reference.scale.upper()})"
    mjd = _scalar(reference, u.day, "reference")
    assert mjd is not None
    if not 1e4 < mjd < 1e5:
        raise EventListError(f"reference={reference!r} does not look like an MJD; give a time "
                             "in the list's frame as a Quantity (e.g. 100 * u.s)")
    if m.mjdref is None:
        raise EventListError("reference is an MJD, but the list has no MJDREF; give the "
                             "reference in seconds (a Quantity) instead", path=_where(m))
    # An MJD float is taken in the list's own time system (meta.timesys).
    return ((mjd - m.mjdref) * _SECONDS_PER_DAY - m.timeref_s,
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
    lo = _scalar(t_start, u.s, "t_start", allow_none=True)
    hi = _scalar(t_stop, u.s, "t_stop", allow_none=True)
    lo = -math.inf if lo is None else lo
    hi = math.inf if hi is None else hi
    if not lo <= hi:
        raise EventListError(f"t_start {lo!r} s is after t_stop {hi!r} s")
    offset, ref_text = _reference_offset(events, reference)
    keep = (events.time >= offset + lo) & (events.time <= offset + hi)
    return _select(events, keep, "select_time",
                   f"{_fmt(lo)} <= t - reference <= {_fmt(hi)} s{ref_text}")


def select_energy(events: EventList, e_min: Any, e_max: Any
                  ) -> tuple[EventList, SelectionReport]:
    """Keep events with ``e_min <= E <= e_max`` (floats [TeV] or Quantities; None: open side).

    Returns
    -------
    (EventList, SelectionReport)
        The kept rows (the report is also appended to ``meta.notes``).
    """
    lo = _scalar(e_min, u.TeV, "e_min", allow_none=True)
    hi = _scalar(e_max, u.TeV, "e_max", allow_none=True)
    lo = -math.inf if lo is None else lo
    hi = math.inf if hi is None else hi
    if not lo <= hi:
        raise EventListError(f"e_min {lo!r} TeV is above e_max {hi!r} TeV")
    keep = (events.energy >= lo) & (events.energy <= hi)
    return _select(events, keep, "select_energy", f"{_fmt(lo)} <= E <= {_fmt(hi)} TeV")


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
    where = _where(events.meta)
    if events.ra is None or events.dec is None:
        raise EventListError("the list has no RA/DEC columns; a region selection needs them",
                             path=where, column="ra")
    radius = _scalar(radius_deg, u.deg, "radius_deg")
    assert radius is not None
    if not 0 < radius <= 180:
        raise EventListError(f"radius_deg must be in (0, 180] deg, got {radius!r}")
    ra0 = _scalar(ra, u.deg, "ra", allow_none=True)
    dec0 = _scalar(dec, u.deg, "dec", allow_none=True)
    ra0 = events.meta.ra_obj if ra0 is None else ra0
    dec0 = events.meta.dec_obj if dec0 is None else dec0
    if ra0 is None or dec0 is None:
        raise EventListError("no region centre: the list has no RA_OBJ/DEC_OBJ; pass ra= and "
                             "dec=", path=where)
    sep = angular_separation_deg(events.ra, events.dec, ra0, dec0)
    return _select(events, sep <= radius, "select_on_region",
                   f"separation <= {_fmt(radius)} deg from (RA, Dec) = ({_fmt(ra0)}, "
                   f"{_fmt(dec0)}) deg")


# ----------------------------------------------------------------------------------------------
# summaries


def _json_float(x: Any) -> float | None:
    if x is None:
        return None
    value = float(x)
    return value if math.isfinite(value) else None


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
    t_min = _json_float(t.min()) if has else None
    t_max = _json_float(t.max()) if has else None
    units: dict[str, str] = {}
    for column, unit in m.units_found:
        units[column] = unit if column not in units else f"{units[column]}, {unit}"

    def mjd(x: float | None) -> float | None:
        if x is None or m.mjdref is None:
            return None
        return m.mjdref + (m.timeref_s + x) / _SECONDS_PER_DAY

    return {
        "num_events": int(events.num_events),
        "num_rows": len(events),
        "num_realizations": int(events.num_realizations),
        "time_min_s": t_min,
        "time_max_s": t_max,
        "time_min_mjd": mjd(t_min),
        "time_max_mjd": mjd(t_max),
        "energy_min_tev": _json_float(e.min()) if has else None,
        "energy_max_tev": _json_float(e.max()) if has else None,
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
    width = _scalar(bin_width_s, u.s, "bin_width_s")
    assert width is not None
    if not (math.isfinite(width) and width > 0):
        raise EventListError(f"bin_width_s must be a positive finite number, got {width!r}")
    t = events.time if events.mask is None else events.time[events.mask]
    if t.size == 0 and (t_start is None or t_stop is None):
        raise EventListError("event list is empty; give t_start and t_stop for empty bins",
                             path=_where(events.meta))
    lo = float(t.min()) if t_start is None else _scalar(t_start, u.s, "t_start")
    hi = float(t.max()) if t_stop is None else _scalar(t_stop, u.s, "t_stop")
    assert lo is not None and hi is not None
    if not (math.isfinite(lo) and math.isfinite(hi) and hi >= lo):
        raise EventListError(f"need finite t_start <= t_stop, got {lo!r}, {hi!r}")
    num_bins = max(1, math.ceil((hi - lo) / width))
    if lo + num_bins * width < hi:  # round-off in the division
        num_bins += 1
    edges = lo + width * np.arange(num_bins + 1, dtype=np.float64)
    counts, _ = np.histogram(t, bins=edges)
    return edges, counts.astype(np.int64)
