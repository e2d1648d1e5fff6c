"""The event-list container: :class:`EventMeta` and :class:`EventList` (errors re-exported).

An :class:`EventList` holds float64 arrival times [s, relative to the list's time reference]
and energies [TeV], with optional mask, weight, realization and direction columns, all checked
and made read-only on construction; :class:`EventMeta` holds the frozen metadata and the log of
counted notes; :class:`SelectionReport` records what a selection kept. NumPy only; the readers,
writers, validation and selections of the sibling modules build on these. The errors and
warnings (:class:`EventListError`, :class:`EnergyUnitWarning`) live in
:mod:`bayeslag.events.errors` and are re-exported here. The astropy Table and gammapy
conversions (:meth:`EventList.to_table`, ...) import :mod:`bayeslag.events.interop` and
:mod:`bayeslag.events.validation`, which sit below this module (they do not import it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any, Literal

import numpy as np

from bayeslag.events.errors import EnergyUnitWarning, EventListError, origin_path

__all__ = [
    "SECONDS_PER_DAY",
    "EnergyUnitWarning",
    "EventList",
    "EventListError",
    "EventMeta",
    "SelectionReport",
    "build_events",
    "origin_path",
]

SECONDS_PER_DAY = 86400.0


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
        if arr.size and float(np.max(np.abs(arr))) >= 2.0**63:  # would not fit int64
            raise EventListError("realisation indices beyond the 64-bit integer range",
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

    # ------------------------------------------------------------------------------------------
    # astropy and gammapy (bayeslag.events.interop; column and keyword meanings as in the FITS
    # files, bayeslag.events.gadf)

    def to_table(self) -> Any:
        """The list as an astropy :class:`~astropy.table.Table` (copies of the columns).

        Columns ``TIME`` [s] and ``ENERGY`` [TeV] (float64 with units), then ``MASK``,
        ``WEIGHT``, ``REALIZATION`` and ``RA``/``DEC`` [deg] where the list has them; ``meta``
        holds ``EXTNAME = 'EVENTS'`` and the metadata as GADF/OGIP keywords (``OBJECT``,
        ``INSTRUME``, ``OBS_ID``, ``RA_OBJ``, ``DEC_OBJ``, ``MJDREFI``/``MJDREFF``,
        ``TIMESYS``, ``TIMEUNIT``, ``TIMEZERO`` = ``meta.timeref_s``) and the notes as
        ``HISTORY`` texts, so that :meth:`from_table` gives the list back bit for bit (but
        ``origin`` and ``units_found``) and ``Table.write(..., format='fits')`` writes a file
        that :func:`~bayeslag.events.read_events` reads.
        """
        from bayeslag.events.interop import events_to_table

        return events_to_table(self)

    @classmethod
    def from_table(cls, table: Any, *, time_unit: Any = None, energy_unit: Any = None,
                   on_bad: Literal["raise", "drop"] = "raise", origin: str = "") -> EventList:
        """An event list from an astropy Table or QTable, validated.

        Parameters
        ----------
        table : astropy.table.Table
            Columns ``TIME`` and ``ENERGY`` (names matched case-insensitively) with astropy
            units of time and energy (converted to s and TeV: a table in GeV or MeV converts,
            exactly for these integer ratios); optional ``MASK``, ``WEIGHT``, ``REALIZATION``,
            ``RA``/``DEC`` [an angle unit]. ``meta`` as :meth:`to_table` writes it, or as
            ``Table.read`` gives it for a DL3, FT1 or bayeslag FITS file (``TIMEUNIT`` /
            ``EUNIT``, placeholders named in ``BLFILLED`` taken as absent). A TIME column
            without a unit or ``TIMEUNIT`` is read in s, with a note (the FITS/OGIP default).
        time_unit, energy_unit : str or astropy unit, optional
            Units of columns that have none; one that contradicts the table is an error.
        on_bad : {'raise', 'drop'}
            What :func:`~bayeslag.events.validate` does with NaN/inf/non-positive values.
        origin : str
            ``meta.origin`` of the list (e.g. the file the table came from).

        Raises
        ------
        EventListError
            Not a Table; a missing TIME or ENERGY column; a unit that is not one of time (or
            energy, angle) or is missing for ENERGY; an astropy ``Time`` column (use
            :meth:`from_gammapy` or convert it to seconds); masked, non-numeric or
            multi-dimensional columns; bad values (``on_bad='raise'``).
        """
        from bayeslag.events.interop import fields_from_table
        from bayeslag.events.validation import validate

        columns, meta = fields_from_table(table, time_unit=time_unit, energy_unit=energy_unit)
        events = build_events(None, meta=EventMeta(origin=origin, **meta), **columns)
        return validate(events, on_bad=on_bad)

    def to_gammapy(self) -> Any:
        """The list as a ``gammapy.data.EventList`` (gammapy imported here).

        ``TIME`` is an astropy ``Time``: the true times ``MJDREF + timeref_s + time`` in
        ``TIMESYS`` (astropy keeps them as two float64 day numbers, to ~5e-12 s); ``ENERGY``
        [TeV], ``RA``/``DEC`` [deg] (the event directions or, for a list without them, the
        source position for every event), ``EVENT_ID`` and the optional columns; ``table.meta``
        the GADF header of :func:`~bayeslag.events.write_events` (placeholders for what the list
        lacks, named in ``BLFILLED``; no ``TIMEZERO``, as the times include it). gammapy's own
        writer (``to_table_hdu``) then makes a file :func:`~bayeslag.events.read_events` reads.
        :meth:`from_gammapy` gives the list back, with times since MJDREF: a list with
        ``timeref_s != 0`` comes back with ``timeref_s = 0`` and ``time + timeref_s``.

        Raises
        ------
        EventListError
            A ``meta.timesys`` astropy does not know as a time scale.
        """
        from bayeslag.events.interop import events_to_gammapy

        return events_to_gammapy(self)

    @classmethod
    def from_gammapy(cls, ev: Any, *, on_bad: Literal["raise", "drop"] = "raise",
                     origin: str = "") -> EventList:
        """An event list from a ``gammapy.data.EventList`` (e.g. ``EventList.read(path)``).

        Times are seconds since the ``MJDREFI``/``MJDREFF`` of ``ev.table.meta`` in its
        ``TIMESYS`` (``Time − MJDREF``: within ~1e-11 s, the resolution of astropy's ``Time``;
        exactly the file's float64 TIME for mission times such as a DL3 run's ~1e8 s); a
        ``TIMEZERO`` there (which gammapy does not apply to a file's times) becomes
        ``meta.timeref_s``, as :func:`~bayeslag.events.read_events` takes it. Energies are
        converted to TeV, RA/DEC to deg (dropped when ``BLFILLED`` names them as placeholders);
        ``OBJECT``, ``INSTRUME``/``TELESCOP``, ``RA_OBJ``/``DEC_OBJ``, ``OBS_ID`` and the notes
        in ``HISTORY`` fill the metadata, as from a file. The list is validated (``on_bad``).

        Raises
        ------
        EventListError
            Not a gammapy EventList; no ``MJDREFI``/``MJDREFF`` (or ``MJDREF``) in its meta; a
            TIMESYS astropy does not know; bad units or values.
        """
        from bayeslag.events.interop import fields_from_gammapy
        from bayeslag.events.validation import validate

        columns, meta = fields_from_gammapy(ev)
        events = build_events(None, meta=EventMeta(origin=origin, **meta), **columns)
        return validate(events, on_bad=on_bad)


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


def build_events(path: Any, **kwargs: Any) -> EventList:
    """An :class:`EventList` from a reader's columns; a construction error names the file."""
    try:
        return EventList(**kwargs)
    except EventListError as exc:
        raise EventListError(exc.detail, path=path, column=exc.column) from None
