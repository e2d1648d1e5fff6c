"""The front doors to event files: :func:`read_events`, :func:`read_dl3_runs`, :func:`write_events`.

The format is told from the extension (else from the content: FITS signature or text) and the
work handed to the FITS or CSV module; every list read is validated. :func:`read_dl3_runs`
concatenates several DL3 runs of one source on a common time reference, checking that they
share it. Both take the source position (``source_ra``/``source_dec`` [deg]) for files that lack
it (:func:`set_source_position`), and so does :func:`write_events` for lists that lack it (with
the observation window ``time_range`` of a FITS file).
"""

from __future__ import annotations

import gzip
import os
from collections.abc import Iterable
from dataclasses import replace
from pathlib import Path
from typing import Literal

import astropy.units as u
import numpy as np

from bayeslag.events.container import SECONDS_PER_DAY, EventList, EventListError
from bayeslag.events.csvio import read_csv, write_csv
from bayeslag.events.fits import header_float, read_fits, write_fits
from bayeslag.events.validation import OnBad, validate

__all__ = ["read_dl3_runs", "read_events", "set_source_position", "write_events"]

_FITS_EXTENSIONS = (".fits", ".fit", ".fts", ".fits.gz", ".fit.gz", ".fts.gz")
_CSV_EXTENSIONS = (".csv", ".csv.gz", ".tsv", ".tsv.gz", ".txt", ".txt.gz")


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
    import zlib  # only for its error type (gzip raises it for corrupt deflate data)

    with open(path, "rb") as fh:
        head = fh.read(80)
    if head[:2] == b"\x1f\x8b":
        try:
            with gzip.open(path, "rb") as fh:
                head = fh.read(80)
        except (EOFError, gzip.BadGzipFile, zlib.error) as exc:
            raise EventListError(f"truncated or corrupt gzip file ({exc})", path=path) from None
    if head.startswith(b"SIMPLE  ="):
        return "fits"
    try:
        head.decode("utf-8")
    except UnicodeDecodeError as exc:
        # a character cut by the 80-byte window is still text
        if not (exc.reason == "unexpected end of data" and exc.end == len(head)):
            raise EventListError(
                "cannot tell the format: the name has no known extension (.fits, .fits.gz, "
                ".csv, .tsv, .txt, .csv.gz) and the content is neither FITS nor UTF-8 text; "
                "rename it, or pass format= to read_events", path=path) from None
    return "csv"


def _check_file(p: Path) -> None:
    """A missing path is FileNotFoundError; a directory or other non-file an EventListError."""
    if p.is_file():
        return
    if p.is_dir():
        raise EventListError("is a directory, not an event file", path=p)
    if p.exists():
        raise EventListError("not a regular file (a device, pipe or socket?); give an event "
                             "file", path=p)
    raise FileNotFoundError(f"event file not found: {p}")


# ----------------------------------------------------------------------------------------------
# front doors


def read_events(path: str | os.PathLike[str], *, format: str | None = None,
                time_unit: str | u.UnitBase | None = None,
                energy_unit: str | u.UnitBase | None = None, hdu: str | int = "EVENTS",
                on_bad: OnBad = "raise", source_ra: float | None = None,
                source_dec: float | None = None,
                direction_unit: str | u.UnitBase | None = None) -> EventList:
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
    direction_unit : str or astropy unit, optional
        Unit of the ``ra``/``dec`` columns of a CSV whose header gives none (e.g. ``'deg'``);
        ignored for FITS (its RA/DEC carry TUNIT).
    hdu : str or int
        FITS table holding the events (``EVENTS``); ignored for CSV.
    on_bad : {'raise', 'drop'}
        What :func:`validate` does with NaN/inf/non-positive values (an empty file is always
        an error).
    source_ra, source_dec : float, optional
        Source position [deg] (ICRS) for a file that gives none (a CSV without
        ``# ra_obj:``/``# dec_obj:`` lines): sets ``meta.ra_obj``/``meta.dec_obj``, with a note;
        one that differs from the file's replaces it, with a note naming both
        (:func:`set_source_position`). Both or neither.

    Returns
    -------
    EventList
        ``time`` in s relative to the file's reference (``TIME`` as stored: for DL3/FT1, s
        since MJDREF), ``energy`` in TeV; ``meta.origin`` is the path.

    Raises
    ------
    FileNotFoundError
        No such file.
    EventListError
        Anything wrong with the file, in one message naming it: a directory or other non-file,
        an empty, truncated or corrupt file (a CSV whose ``# num_rows`` differs from its rows
        or whose last line is cut, a cut gzip stream, a FITS file shorter than its headers),
        an unknown format, bad units, columns or values (see :mod:`bayeslag.events.csvio`
        and :mod:`bayeslag.events.fits`).
    """
    p = Path(path)
    _check_file(p)
    if _detect_format(p, format) == "fits":
        events, _ = read_fits(p, hdu=hdu, time_unit=time_unit, energy_unit=energy_unit)
    else:
        events = read_csv(p, time_unit=time_unit, energy_unit=energy_unit,
                          direction_unit=direction_unit)
    events = validate(events, on_bad=on_bad)
    if source_ra is not None or source_dec is not None:
        events = set_source_position(events, source_ra, source_dec)
    return events


def set_source_position(events: EventList, ra: float | None, dec: float | None, *,
                        what: str = "source_ra/source_dec") -> EventList:
    """A copy of ``events`` whose source position (``meta.ra_obj``/``dec_obj``) is (ra, dec).

    Parameters
    ----------
    events : EventList
    ra, dec : float [deg]
        Right ascension in [0, 360) and declination in [-90, 90]; both must be given.
    what : str
        How the position was given, for the note and the errors (``--ra/--dec`` in the CLI).

    Returns
    -------
    EventList
        ``meta.notes`` records that the position was set, or that the file's position was
        replaced (naming both); an unchanged position (within 1e-9 deg) adds no note.

    Raises
    ------
    EventListError
        Only one of ``ra``/``dec`` given, or a value that is not finite or out of range.
    """
    import math

    origin = events.meta.origin if events.meta.origin not in ("", "simulated") else None
    if ra is None or dec is None:
        raise EventListError(f"{what}: give both the right ascension and the declination of "
                             f"the source (got ra={ra!r}, dec={dec!r})", path=origin)
    ra, dec = float(ra), float(dec)
    if not (math.isfinite(ra) and 0.0 <= ra < 360.0):
        raise EventListError(f"{what}: right ascension {ra!r} deg outside [0, 360)",
                             path=origin)
    if not (math.isfinite(dec) and -90.0 <= dec <= 90.0):
        raise EventListError(f"{what}: declination {dec!r} deg outside [-90, 90]", path=origin)
    m = events.meta
    if m.ra_obj is None or m.dec_obj is None:
        note = f"source position RA {ra!r}, Dec {dec!r} deg set from {what} (the list has none)"
    elif abs(m.ra_obj - ra) <= 1e-9 and abs(m.dec_obj - dec) <= 1e-9:
        return events
    else:
        note = (f"source position RA {ra!r}, Dec {dec!r} deg from {what} replaces the list's "
                f"RA {m.ra_obj!r}, Dec {m.dec_obj!r} deg")
    return replace(events, meta=replace(m, ra_obj=ra, dec_obj=dec).with_notes(note))


def read_dl3_runs(paths: Iterable[str | os.PathLike[str]], *,
                  time_origin: Literal["mjdref", "first"] = "mjdref",
                  on_bad: OnBad = "raise", source_ra: float | None = None,
                  source_dec: float | None = None) -> EventList:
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
    source_ra, source_dec : float, optional
        Source position [deg] set on the concatenated list, as in :func:`read_events`.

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
        _check_file(p)
        events, header = read_fits(p)
        events = validate(events, on_bad=on_bad)
        tstart = header_float(header, "TSTART", p)
        runs.append((float(events.time.min()) if tstart is None else tstart, p, events))
    runs.sort(key=lambda r: r[0])
    first = runs[0][2].meta
    seen: dict[int, Path] = {}
    for _, p, ev in runs:
        m = ev.meta
        if (m.mjdref is None) != (first.mjdref is None) or (
                m.mjdref is not None and first.mjdref is not None
                and abs(m.mjdref - first.mjdref) * SECONDS_PER_DAY > 1e-6):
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
    out = EventList(time=time, energy=np.concatenate([ev.energy for ev in lists]),
                    mask=concat("mask"), weight=concat("weight"),
                    realization=concat("realization"), meta=meta, ra=concat("ra"),
                    dec=concat("dec"))
    if source_ra is not None or source_dec is not None:
        out = set_source_position(out, source_ra, source_dec)
    return out


# ----------------------------------------------------------------------------------------------
# writing


def write_events(events: EventList, path: str | os.PathLike[str], overwrite: bool = False, *,
                 format: str | None = None, source_ra: float | None = None,
                 source_dec: float | None = None,
                 time_range: tuple[float, float] | None = None) -> Path:
    """Write an event list to FITS (GADF EVENTS table) or CSV/TSV, chosen by extension.

    FITS: a GADF DL3 ``EVENTS`` table that gammapy (``gammapy.data.EventList.read``) and astropy
    (``Table.read``) open: EVENT_ID (``K``), TIME [s], RA, DEC [deg], ENERGY [TeV] (float64
    ``D``), then MASK (``L``), WEIGHT (``D``), REALIZATION (``K``) where the list has them;
    header HDUCLASS/HDUDOC/HDUVERS/HDUCLAS1 = 'EVENTS', ORIGIN, CREATOR, TELESCOP, INSTRUME,
    OBJECT, OBS_ID, TSTART/TSTOP, TELAPSE, ONTIME, LIVETIME, DEADC, MJDREFI/MJDREFF, TIMEUNIT,
    TIMESYS, TIMEREF, TIMEZERO (= ``meta.timeref_s``), EQUINOX, RADECSYS, RA_OBJ/DEC_OBJ,
    RA_PNT/DEC_PNT; the notes as HISTORY cards. What the list lacks is a placeholder named in
    the keyword ``BLFILLED`` (and in COMMENT cards), which :func:`read_events` reads as absent:
    a list without directions (simulated events) has every event at the source position; no
    source position: (0, 0) deg; no reference epoch: MJD 51544.5 (J2000.0); no TIMESYS: TT; no
    instrument: UNKNOWN; no OBS_ID: 0 (:mod:`bayeslag.events.gadf`). CSV: ``# key: value``
    metadata lines, a header ``time [s],energy [TeV],...`` and ``%.17g`` values; the
    ``# num_rows: N`` line lets :func:`read_events` refuse a truncated or edited copy. Both
    round-trip float64 exactly through :func:`read_events`. The data are written as given (no
    validation).

    The file is written atomically: into a temporary file beside ``path``, flushed and
    renamed onto ``path`` only when complete, so an existing file is never touched until its
    replacement is whole, and a failure (a full disk, an error) leaves no partial file.

    Parameters
    ----------
    events : EventList
    path : str or Path
    overwrite : bool
        Replace an existing file.
    format : {'fits', 'dl3', 'gadf', 'csv', 'tsv', 'txt'}, optional
        Default: from the extension.
    source_ra, source_dec : float [deg], optional
        The source position (ICRS) to record, for a list that has none or to replace its own
        (:func:`set_source_position`: a note says so): FITS ``RA_OBJ``/``DEC_OBJ`` and, for a
        list without directions, every event's RA/DEC; CSV ``# ra_obj:``/``# dec_obj:``. Both
        or neither.
    time_range : (float, float) [s], optional
        FITS only: the observation start and stop in the list's time frame (e.g. the source
        card's window ``(t_min, t_max)`` of a simulation), written as ``TSTART``/``TSTOP`` with
        ``ONTIME = TSTOP - TSTART``; it must enclose every (mask-True) event. Default: the
        first and last event time (a COMMENT says so).

    Raises
    ------
    FileExistsError
        ``path`` exists and ``overwrite`` is False.
    EventListError
        The format cannot be told from the extension (and ``format`` is not given); a bad
        ``source_ra``/``source_dec`` or ``time_range``; ``time_range`` for a CSV file.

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
    if fmt not in ("fits", "dl3", "gadf", "csv", "tsv", "txt"):
        raise EventListError("cannot tell the output format from the extension (use .fits, "
                             ".fits.gz, .csv or .tsv) or pass format=", path=p)
    if source_ra is not None or source_dec is not None:
        events = set_source_position(events, source_ra, source_dec,
                                     what="source_ra/source_dec of write_events")
    if fmt in ("fits", "dl3", "gadf"):
        write_fits(events, p, time_range=time_range)
    else:
        if time_range is not None:
            raise EventListError("time_range is written to FITS files only (TSTART/TSTOP); a "
                                 "CSV file has no place for it", path=p)
        write_csv(events, p, "\t" if (fmt == "tsv" or ".tsv" in name) else ",")
    return p
