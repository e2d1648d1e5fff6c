"""GADF event-list conventions shared by FITS files, astropy Tables and gammapy EventLists.

One place for what a header or a table means, so that :mod:`bayeslag.events.fits` (files),
:meth:`EventList.to_table` / :meth:`~EventList.from_table` (astropy) and
:meth:`EventList.to_gammapy` / :meth:`~EventList.from_gammapy` (gammapy) agree:

* :func:`read_fields`: the columns and metadata of an event list from named columns and a
  header (a :class:`astropy.io.fits.Header` or a table's ``meta`` dict): units from ``TUNIT``
  (or the column's unit) and ``TIMEUNIT``/``EUNIT``, the time reference (``MJDREFI``/``MJDREFF``
  or ``MJDREF``, ``TIMESYS``, ``TIMEZERO``), ``OBJECT``, ``INSTRUME``/``TELESCOP``,
  ``RA_OBJ``/``DEC_OBJ``, ``OBS_ID``, the notes stored as ``HISTORY`` cards, and the Fermi-LAT
  FT1 definitions where an FT1 file lacks a keyword;
* :func:`gadf_layout`: the header of a GADF ``EVENTS`` table (HDUCLASS ... CREATOR, the time and
  sky keywords) and its ``EVENT_ID``/``RA``/``DEC`` columns for a list;
* :func:`meta_cards`: only the keywords that carry :class:`~bayeslag.events.EventMeta`.

Placeholders (``BLFILLED``). GADF requires keywords and columns that an event list may not
have: a simulated list has no sky directions, often no source position, reference epoch, time
system, instrument or run number. :func:`gadf_layout` then writes documented placeholders and
names them, space-separated, in the header keyword ``BLFILLED``; :func:`read_fields` treats
every name listed there as absent, so a list comes back exactly as it was written:

* ``RA``, ``DEC`` (columns): every event at the source position (``RA_OBJ``/``DEC_OBJ``);
* ``RA_OBJ``, ``DEC_OBJ``: :data:`PLACEHOLDER_POSITION` (0, 0) deg;
* ``MJDREF`` (``MJDREFI``/``MJDREFF``): :data:`PLACEHOLDER_MJDREF`, J2000.0 = MJD 51544.5 (TT):
  TIME stays seconds since the list's own zero (a simulated window's t = 0, e.g. a trigger);
* ``TIMESYS``: ``TT``; ``OBS_ID``: 0; ``TELESCOP``, ``INSTRUME``: ``UNKNOWN``.

Stated assumptions, not listed there (nothing reads them back): ``TIMEREF = 'LOCAL'``;
``RA_PNT``/``DEC_PNT`` = the source position (no pointing is recorded); ``LIVETIME = ONTIME``
and ``DEADC = 1`` (no dead time is recorded); ``TSTART``/``TSTOP`` the first and last event
time unless an observation window is given. ``COMMENT`` cards in the header say the same.

Times: ``TIME`` [s] counts from ``MJDREF`` plus the OGIP ``TIMEZERO`` (= ``meta.timeref_s``,
also applied to ``TSTART``/``TSTOP``). GADF has no ``TIMEZERO``, and gammapy ignores it: a file
of a list with ``timeref_s != 0`` reads in gammapy with times earlier by ``timeref_s`` (a
``COMMENT`` says so); :meth:`EventList.to_gammapy` adds it, giving gammapy the true times.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import astropy.units as u
import numpy as np

from bayeslag.events.errors import EventListError
from bayeslag.events.units import convert, parse_unit, resolve_unit

__all__ = [
    "CREATOR",
    "FERMI_MJDREF",
    "PLACEHOLDER_KEY",
    "PLACEHOLDER_MJDREF",
    "PLACEHOLDER_NAME",
    "PLACEHOLDER_POSITION",
    "PLACEHOLDER_TIMESYS",
    "Card",
    "ColumnGetter",
    "GadfLayout",
    "decode_notes",
    "encode_notes",
    "gadf_layout",
    "header_float",
    "header_str",
    "meta_cards",
    "placeholders",
    "read_fields",
]

#: Fermi mission elapsed time reference: 2001-01-01T00:00:00 UTC = MJD 51910 + 64.184 s, in TT
#: (Fermi Science Support Center, "Cicerone: Time in Fermi data analysis").
FERMI_MJDREF = 51910.0 + 7.428703703703703e-4
#: ``CREATOR`` of the files bayeslag writes (a file with it is never taken for an FT1 file).
CREATOR = "bayeslag.events.write_events"
#: Header keyword naming the keywords and columns that hold placeholders (module doc).
PLACEHOLDER_KEY = "BLFILLED"
#: Placeholder reference epoch (MJDREFI, MJDREFF): J2000.0, MJD 51544.5 in TT.
PLACEHOLDER_MJDREF = (51544, 0.5)
#: Placeholder time system.
PLACEHOLDER_TIMESYS = "TT"
#: Placeholder source position (RA, Dec) [deg].
PLACEHOLDER_POSITION = (0.0, 0.0)
#: Placeholder TELESCOP / INSTRUME.
PLACEHOLDER_NAME = "UNKNOWN"

_NOTE_PREFIX = "bayeslag-note: "
_NOTE_CONT = "bayeslag-note+ "
_NOTE_CHUNK = 50  # characters of the JSON-encoded note per HISTORY card (72 allowed per card)

#: (keyword, value, comment) of one header card
Card = tuple[str, Any, str]
#: ``get(key, required) -> (values or None, unit or None, name as found)``: a column by its
#: upper-case GADF name (the readers match names case-insensitively)
ColumnGetter = Callable[[str, bool], tuple[np.ndarray | None, Any, str]]


# ----------------------------------------------------------------------------------------------
# header values


def header_float(header: Mapping[str, Any], key: str, path: Any) -> float | None:
    """A numeric header keyword (None when absent; not a number is an error)."""
    if key not in header:
        return None
    value = header[key]
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise EventListError(f"header keyword {key} = {value!r} is not a number", path=path)
    return float(value)


def header_str(header: Mapping[str, Any], key: str) -> str:
    """A string header keyword, stripped ("" when absent)."""
    value = header.get(key, "")
    return str(value).strip() if value is not None else ""


def placeholders(header: Mapping[str, Any]) -> frozenset[str]:
    """The names listed in the header's ``BLFILLED`` keyword (module doc)."""
    value = header.get(PLACEHOLDER_KEY, "")
    if not isinstance(value, str):
        return frozenset()
    return frozenset(value.replace(",", " ").upper().split())


def encode_notes(notes: Iterable[str]) -> list[str]:
    """``HISTORY`` card texts holding ``notes`` (JSON, chunked, each chunk '|'-terminated)."""
    texts: list[str] = []
    for note in notes:
        encoded = json.dumps(note)
        chunks = [encoded[i:i + _NOTE_CHUNK] for i in range(0, len(encoded), _NOTE_CHUNK)]
        texts.extend((_NOTE_PREFIX if k == 0 else _NOTE_CONT) + chunk + "|"
                     for k, chunk in enumerate(chunks))
    return texts


def decode_notes(history: Iterable[Any]) -> list[str]:
    """The notes stored by :func:`encode_notes` among ``HISTORY`` card texts (others ignored)."""
    notes: list[str] = []
    parts: list[str] | None = None
    if isinstance(history, str):
        history = [history]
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
# reading


def read_fields(get: ColumnGetter, header: Mapping[str, Any],
                primary: Mapping[str, Any] | None, *, path: Any, time_unit: Any = None,
                energy_unit: Any = None, no_unit: str = "the file gives no TUNIT for it"
                ) -> tuple[dict[str, Any], dict[str, Any]]:
    """The columns and metadata of an event list from its columns and header (module doc).

    Parameters
    ----------
    get : callable
        ``get(key, required)`` returns ``(values, unit, name)`` of the column named ``key``
        (upper case; values None when absent and not required; unit a string, an astropy unit
        or None).
    header, primary : mapping
        The table's header (or ``meta``) and the file's primary header (or None).
    path : str or None
        The file, for messages.
    time_unit, energy_unit : str or astropy unit, optional
        Units of TIME/ENERGY when the input gives none (a contradicting one is an error).
    no_unit : str
        How the message for an ENERGY column without a unit says so.

    Returns
    -------
    columns : dict
        ``time`` [s], ``energy`` [TeV], ``ra``/``dec`` [deg] (float64 or None), ``mask``,
        ``weight``, ``realization`` (as found or None): the arguments of ``EventList``.
    meta : dict
        The arguments of ``EventMeta`` but ``origin``.
    """
    primary = primary if primary is not None else {}
    filled = placeholders(header)
    telescope = "" if "TELESCOP" in filled else (header_str(header, "TELESCOP")
                                                 or header_str(primary, "TELESCOP"))
    written_by_bayeslag = header_str(header, "CREATOR").startswith("bayeslag")
    is_ft1 = telescope.upper() == "GLAST" and not written_by_bayeslag
    notes: list[str] = []

    time_raw, time_tunit, time_name = get("TIME", True)
    timeunit_kw = header_str(header, "TIMEUNIT") or None
    if time_tunit and timeunit_kw:
        a = parse_unit(time_tunit, path=path, column=time_name, kind="time")
        b = parse_unit(timeunit_kw, path=path, column=time_name, kind="time")
        if a != b:
            raise EventListError(f"TUNIT {_unit_text(time_tunit)!r} disagrees with header "
                                 f"TIMEUNIT {timeunit_kw!r}", path=path, column=time_name)
    found_t = time_tunit or timeunit_kw
    if found_t is None and time_unit is None:
        found_t = "s"
        notes.append("TIME has no TUNIT/TIMEUNIT; read in s (the FITS/OGIP default)")
    t_unit, _ = resolve_unit(found_t, time_unit, path=path, column=time_name, kind="time",
                             option_name="time_unit", hint="")

    energy_raw, e_tunit, energy_name = get("ENERGY", True)
    eunit_kw = header_str(header, "EUNIT") or None
    if e_tunit and eunit_kw:
        a = parse_unit(e_tunit, path=path, column=energy_name, kind="energy")
        b = parse_unit(eunit_kw, path=path, column=energy_name, kind="energy")
        if a != b:
            raise EventListError(f"TUNIT {_unit_text(e_tunit)!r} disagrees with header EUNIT "
                                 f"{eunit_kw!r}", path=path, column=energy_name)
    found_e = e_tunit or eunit_kw
    if found_e is None and energy_unit is None and is_ft1:
        found_e = "MeV"
        notes.append("ENERGY has no TUNIT; read in MeV (the Fermi-LAT FT1 definition)")
    e_unit, _ = resolve_unit(found_e, energy_unit, path=path, column=energy_name,
                             kind="energy", option_name="energy_unit",
                             hint=no_unit)
    units_found = [(time_name, t_unit.to_string()), (energy_name, e_unit.to_string())]

    ra = dec = None
    if not {"RA", "DEC"} <= filled:  # placeholder directions are not read
        ra_raw, ra_unit, ra_name = get("RA", False)
        dec_raw, dec_unit, dec_name = get("DEC", False)
        if ra_raw is not None and dec_raw is not None:
            converted = []
            for raw, unit_s, name in ((ra_raw, ra_unit, ra_name),
                                      (dec_raw, dec_unit, dec_name)):
                if unit_s is None:
                    unit_s = "deg"
                    notes.append(f"{name} has no TUNIT; read in deg (GADF and FT1 define it so)")
                unit = parse_unit(unit_s, path=path, column=name, kind="angle")
                units_found.append((name, unit.to_string()))
                converted.append(convert(np.asarray(raw, dtype=np.float64), unit, u.deg))
            ra, dec = converted

    mask_raw, _, _ = get("MASK", False)
    weight_raw, _, _ = get("WEIGHT", False)
    real_raw, _, _ = get("REALIZATION", False)

    mjdref: float | None
    if "MJDREF" in filled or "MJDREFI" in filled:
        mjdref = None
    elif "MJDREFI" in header or "MJDREFF" in header:
        mjdref = (header_float(header, "MJDREFI", path) or 0.0) + \
                 (header_float(header, "MJDREFF", path) or 0.0)
    elif "MJDREF" in header:
        mjdref = header_float(header, "MJDREF", path)
    elif is_ft1:
        mjdref = FERMI_MJDREF
        notes.append("no MJDREF in the header; used the Fermi MET reference "
                     f"MJD {FERMI_MJDREF!r} TT (FT1 definition)")
    else:
        mjdref = None
    timesys = "" if "TIMESYS" in filled else header_str(header, "TIMESYS")
    if not timesys and is_ft1:
        timesys = "TT"
        notes.append("no TIMESYS in the header; used TT (FT1 definition)")
    timezero = header_float(header, "TIMEZERO", path) or 0.0
    obs_id_value = None if "OBS_ID" in filled else header.get("OBS_ID")
    obs_id = int(obs_id_value) if isinstance(obs_id_value, int | np.integer) and not isinstance(
        obs_id_value, bool) else None
    if is_ft1:
        notes.insert(0, "Fermi-LAT FT1 file (TELESCOP = 'GLAST')")
    notes.extend(decode_notes(header.get("HISTORY", [])))
    instrument = "" if "INSTRUME" in filled else header_str(header, "INSTRUME")

    meta = dict(
        source=header_str(header, "OBJECT") or header_str(primary, "OBJECT"),
        instrument=instrument or telescope,
        mjdref=mjdref,
        timesys=timesys,
        timeref_s=convert(np.array([timezero]), t_unit, u.s).item(),
        ra_obj=None if "RA_OBJ" in filled else header_float(header, "RA_OBJ", path),
        dec_obj=None if "DEC_OBJ" in filled else header_float(header, "DEC_OBJ", path),
        units_found=tuple(units_found),
        notes=tuple(notes),
        obs_id=obs_id,
    )
    columns = dict(
        time=convert(np.asarray(time_raw, dtype=np.float64), t_unit, u.s),
        energy=convert(np.asarray(energy_raw, dtype=np.float64), e_unit, u.TeV),
        mask=mask_raw, weight=weight_raw, realization=real_raw, ra=ra, dec=dec,
    )
    return columns, meta


def _unit_text(unit: Any) -> str:
    return unit.to_string() if isinstance(unit, u.UnitBase) else str(unit)


# ----------------------------------------------------------------------------------------------
# writing


def meta_cards(events: Any) -> list[Card]:
    """The header cards that carry an event list's :class:`~bayeslag.events.EventMeta`.

    ``OBJECT``, ``INSTRUME``, ``OBS_ID``, ``RA_OBJ``/``DEC_OBJ`` and ``MJDREFI``/``MJDREFF``,
    ``TIMESYS`` where the list has them; ``TIMEUNIT = 's'`` and ``TIMEZERO`` always (no
    placeholders; the notes go to ``HISTORY`` with :func:`encode_notes`).
    """
    m = events.meta
    cards: list[Card] = []
    if m.source:
        cards.append(("OBJECT", m.source, "observed object"))
    if m.instrument:
        cards.append(("INSTRUME", m.instrument, "instrument"))
    if m.obs_id is not None:
        cards.append(("OBS_ID", m.obs_id, "observation number"))
    if m.ra_obj is not None:
        cards.append(("RA_OBJ", m.ra_obj, "[deg] RA of the target"))
    if m.dec_obj is not None:
        cards.append(("DEC_OBJ", m.dec_obj, "[deg] Dec of the target"))
    cards.extend(_time_reference_cards(m.mjdref))
    if m.timesys:
        cards.append(("TIMESYS", m.timesys, "time system"))
    cards.append(("TIMEUNIT", "s", "unit of TIME and TIMEZERO"))
    cards.append(("TIMEZERO", m.timeref_s, "[s] offset already subtracted from TIME"))
    return cards


def _time_reference_cards(mjdref: float | None) -> list[Card]:
    if mjdref is None:
        return []
    mjdrefi = math.floor(mjdref)  # mjdref - floor(mjdref) is exact: the sum reads back exactly
    return [("MJDREFI", mjdrefi, "integer part of the reference MJD"),
            ("MJDREFF", mjdref - mjdrefi, "fractional part of the reference MJD")]


@dataclass(frozen=True)
class GadfLayout:
    """What a GADF ``EVENTS`` table of a list holds besides TIME, ENERGY and the optional columns.

    Attributes
    ----------
    cards : list of (keyword, value, comment)
        The header keywords, in order (values are Python/NumPy scalars, floats finite).
    comments : list of str
        ``COMMENT`` card texts (at most 72 characters each).
    history : list of str
        ``HISTORY`` card texts: the notes (:func:`encode_notes`).
    event_id : int64 array
        ``EVENT_ID``: 1 ... N in row order.
    ra, dec : float64 arrays [deg]
        The event directions, or the source position for every row (placeholders).
    filled : tuple of str
        The names listed in ``BLFILLED`` (empty: no placeholder).
    """

    cards: list[Card]
    comments: list[str]
    history: list[str]
    event_id: np.ndarray
    ra: np.ndarray
    dec: np.ndarray
    filled: tuple[str, ...]

    def as_meta(self) -> dict[str, Any]:
        """The layout as an astropy table ``meta`` dict (``comments``/``HISTORY`` as lists)."""
        out: dict[str, Any] = {key: value for key, value, _ in self.cards}
        if self.comments:
            out["comments"] = list(self.comments)
        if self.history:
            out["HISTORY"] = list(self.history)
        return out


def _check_time_range(events: Any, time_range: Sequence[float], path: Any) -> tuple[float, float]:
    try:
        lo, hi = (float(x) for x in time_range)
    except (TypeError, ValueError):
        raise EventListError(f"time_range must be a pair (start, stop) [s], got "
                             f"{time_range!r}", path=path) from None
    if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
        raise EventListError(f"time_range ({lo!r}, {hi!r}) s must be finite with start <= stop",
                             path=path)
    times = events.time if events.mask is None else events.time[events.mask]
    outside = int(np.count_nonzero((times < lo) | (times > hi)))
    if outside:
        raise EventListError(f"time_range ({lo!r}, {hi!r}) s leaves out {outside} of the "
                             f"{times.size} events (TSTART/TSTOP must enclose every event)",
                             path=path, column="time")
    return lo, hi


def gadf_layout(events: Any, *, time_range: Sequence[float] | None = None,
                absolute: bool = False, path: Any = None) -> GadfLayout:
    """The GADF ``EVENTS`` header and the EVENT_ID/RA/DEC columns for a list (module doc).

    Parameters
    ----------
    events : EventList
    time_range : (float, float) [s], optional
        Observation start and stop (``TSTART``/``TSTOP``, in the list's time frame) and with
        them ``ONTIME = TELAPSE = TSTOP - TSTART``; they must enclose every (mask-True) event.
        Default: the first and last event time.
    absolute : bool
        True for gammapy's in-memory lists: no ``TIMEZERO``, and ``TSTART``/``TSTOP`` count
        from ``MJDREF`` (``timeref_s`` added), as the times gammapy holds do.
    path : str, optional
        The file, for messages.

    Returns
    -------
    GadfLayout
    """
    m = events.meta
    n = len(events)
    filled: list[str] = []
    comments: list[str] = []
    cards: list[Card] = [
        ("HDUCLASS", "GADF", "Gamma-astro-data-formats"),
        ("HDUDOC", "https://github.com/open-gamma-ray-astro/gamma-astro-data-formats", ""),
        ("HDUVERS", "0.3", "GADF version"),
        ("HDUCLAS1", "EVENTS", "extension class"),
        ("HDUCLAS2", "ACCEPTED", "extension subclass"),
        ("ORIGIN", "bayeslag", "program that made the file"),
        ("CREATOR", CREATOR, "program that created the file"),
    ]
    if m.instrument:
        cards += [("TELESCOP", m.instrument, "telescope (the list's instrument)"),
                  ("INSTRUME", m.instrument, "instrument")]
    else:
        cards += [("TELESCOP", PLACEHOLDER_NAME, "placeholder: no instrument recorded"),
                  ("INSTRUME", PLACEHOLDER_NAME, "placeholder: no instrument recorded")]
        filled += ["TELESCOP", "INSTRUME"]
    if m.source:
        cards.append(("OBJECT", m.source, "observed object"))
    if m.obs_id is not None:
        cards.append(("OBS_ID", m.obs_id, "observation number"))
    else:
        cards.append(("OBS_ID", 0, "placeholder: no observation number"))
        filled.append("OBS_ID")

    # observation times, in the TIME frame (s since MJDREF + TIMEZERO; absolute: + timeref_s)
    if time_range is not None:
        tstart, tstop = _check_time_range(events, time_range, path)
        start_text, stop_text = "[s] start of the observation", "[s] end of the observation"
    else:
        times = events.time if events.mask is None else events.time[events.mask]
        tstart, tstop = (float(times.min()), float(times.max())) if times.size else (0.0, 0.0)
        start_text, stop_text = "[s] first event (no window given)", "[s] last event"
    shift = m.timeref_s if absolute else 0.0
    with np.errstate(over="ignore"):
        tstart_w, tstop_w = tstart + shift, tstop + shift
        span = tstop - tstart
    _float_card(cards, comments, "TSTART", tstart_w, start_text)
    _float_card(cards, comments, "TSTOP", tstop_w, stop_text)
    _float_card(cards, comments, "TELAPSE", span, "[s] TSTOP - TSTART")
    _float_card(cards, comments, "ONTIME", span, "[s] good time (no gaps recorded)")
    _float_card(cards, comments, "LIVETIME", span, "[s] = ONTIME (no dead time recorded)")
    cards.append(("DEADC", 1.0 if span > 0 else 0.0, "LIVETIME / ONTIME (assumed)"))
    if time_range is None:
        comments.append("TSTART/TSTOP: the first and last event time (no observation")
        comments.append("window given).")

    if m.mjdref is not None:
        cards.extend(_time_reference_cards(m.mjdref))
    else:
        cards += [("MJDREFI", PLACEHOLDER_MJDREF[0], "placeholder: J2000.0 (no epoch)"),
                  ("MJDREFF", PLACEHOLDER_MJDREF[1], "placeholder: J2000.0 (no epoch)")]
        filled.append("MJDREF")
        comments.append("MJDREFI/MJDREFF: the list has no reference epoch; placeholder")
        comments.append("J2000.0 (MJD 51544.5 TT). TIME counts from the list's own zero.")
    cards.append(("TIMEUNIT", "s", "unit of TIME, TSTART, TSTOP and TIMEZERO"))
    if m.timesys:
        cards.append(("TIMESYS", m.timesys, "time system"))
    else:
        cards.append(("TIMESYS", PLACEHOLDER_TIMESYS, "placeholder: no time system recorded"))
        filled.append("TIMESYS")
    cards.append(("TIMEREF", "LOCAL", "time reference frame (assumed)"))
    if not absolute:
        cards.append(("TIMEZERO", m.timeref_s, "[s] offset already subtracted from TIME"))
        if m.timeref_s != 0.0:
            comments.append("TIMEZERO (OGIP) is added to TIME, TSTART and TSTOP; GADF has no")
            comments.append("TIMEZERO and readers that ignore it (gammapy) see times earlier")
            comments.append("by TIMEZERO.")

    cards += [("EQUINOX", 2000.0, "equinox of the coordinates"),
              ("RADECSYS", "ICRS", "celestial reference frame")]
    if m.ra_obj is not None and m.dec_obj is not None:
        ra_obj, dec_obj = m.ra_obj, m.dec_obj
        cards += [("RA_OBJ", ra_obj, "[deg] RA of the target"),
                  ("DEC_OBJ", dec_obj, "[deg] Dec of the target")]
    else:
        ra_obj, dec_obj = (m.ra_obj if m.ra_obj is not None else PLACEHOLDER_POSITION[0],
                           m.dec_obj if m.dec_obj is not None else PLACEHOLDER_POSITION[1])
        for key, value, known in (("RA_OBJ", ra_obj, m.ra_obj is not None),
                                  ("DEC_OBJ", dec_obj, m.dec_obj is not None)):
            cards.append((key, value, "[deg] of the target" if known else
                          "[deg] placeholder: no source position"))
            if not known:
                filled.append(key)
        comments.append("RA_OBJ/DEC_OBJ: the list has no source position; placeholder")
        comments.append(f"({PLACEHOLDER_POSITION[0]!r}, {PLACEHOLDER_POSITION[1]!r}) deg.")
    cards += [("RA_PNT", ra_obj, "[deg] = RA_OBJ (no pointing recorded)"),
              ("DEC_PNT", dec_obj, "[deg] = DEC_OBJ (no pointing recorded)")]

    if events.ra is not None and events.dec is not None:
        ra, dec = events.ra, events.dec
    else:
        ra, dec = np.full(n, ra_obj, dtype=np.float64), np.full(n, dec_obj, dtype=np.float64)
        filled[:0] = ["RA", "DEC"]
        comments.insert(0, "RA/DEC: the list has no event directions (simulated events): every")
        comments.insert(1, "event is placed at the source position RA_OBJ/DEC_OBJ.")
    if filled:
        cards.append((PLACEHOLDER_KEY, " ".join(filled), ""))
        comments.append(f"{PLACEHOLDER_KEY} names the keywords and columns that hold")
        comments.append("placeholders, not data; bayeslag's readers take them as absent.")
    return GadfLayout(cards=cards, comments=comments, history=encode_notes(m.notes),
                      event_id=np.arange(1, n + 1, dtype=np.int64), ra=ra, dec=dec,
                      filled=tuple(filled))


def _float_card(cards: list[Card], comments: list[str], key: str, value: float,
                comment: str) -> None:
    """Append a float card; one that is not finite (float64 overflow) is left out, said so."""
    if math.isfinite(value):
        cards.append((key, float(value), comment))
    else:
        comments.append(f"{key} left out: its value overflows float64.")
