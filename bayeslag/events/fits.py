"""FITS event files: reading GADF DL3 and Fermi-LAT FT1 ``EVENTS`` tables, and writing them.

:func:`read_fits` reads one binary-table HDU (TIME, ENERGY, optional RA/DEC, MASK, WEIGHT,
REALIZATION) with its time reference (MJDREFI/MJDREFF or MJDREF, TIMESYS, TIMEZERO), the FT1
definitions where an FT1 file lacks a keyword, and the notes :func:`write_fits` stored as
HISTORY cards; astropy's reader warnings become notes. :func:`write_fits` writes a GADF-style
EVENTS table that reads back bit for bit, atomically (a temporary file beside the target,
renamed onto it only when complete).

Damaged files are errors naming the file (:class:`~bayeslag.events.EventListError`): a file
shorter than its headers promise (a cut copy or download: ``truncated: the file has N bytes,
its headers promise M``), one whose last HDU header is cut short, a cut or corrupt gzip stream
(``.fits.gz``: the whole stream is decompressed and checked before astropy sees it), bytes that
are not FITS, and any failure of astropy to read the headers or the table.
"""

from __future__ import annotations

import gzip
import io
import json
import math
import re
import warnings
from dataclasses import replace
from pathlib import Path
from typing import Any

import astropy.units as u
import numpy as np
from astropy.io import fits
from astropy.io.fits.verify import VerifyError
from astropy.utils.exceptions import AstropyWarning

from bayeslag._internal.jsonio import atomic_open
from bayeslag.events.container import EventList, EventListError, EventMeta, build_events
from bayeslag.events.units import convert, parse_unit, resolve_unit

__all__ = ["FERMI_MJDREF", "header_float", "read_fits", "write_fits"]

#: Fermi mission elapsed time reference: 2001-01-01T00:00:00 UTC = MJD 51910 + 64.184 s, in TT
#: (Fermi Science Support Center, "Cicerone: Time in Fermi data analysis").
FERMI_MJDREF = 51910.0 + 7.428703703703703e-4
#: The attribution the H.E.S.S. DL3 DR1 terms of use ask for, printed with results of its runs.
HESS_DR1_ATTRIBUTION = ("This work made use of data from the H.E.S.S. DL3 public test data "
                        "release 1 (HESS DL3 DR1, H.E.S.S. collaboration, 2018).")

_NOTE_PREFIX = "bayeslag-note: "
_NOTE_CONT = "bayeslag-note+ "
_NOTE_CHUNK = 50  # characters of the JSON-encoded note per HISTORY card (72 allowed per card)


# ----------------------------------------------------------------------------------------------
# reading


def header_float(header: fits.Header, key: str, path: Any) -> float | None:
    """A numeric header keyword (None when absent; not a number is an error)."""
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


_BLOCK = 2880  # bytes of a FITS block
_SIGNATURE = b"SIMPLE  ="
_TRUNCATED_WARNING = re.compile(r"actual file length \((\d+)\) is smaller than the expected "
                                r"size \((\d+)\)")
# What astropy and NumPy raise on a damaged file (besides OSError): a header that cannot be
# parsed (VerifyError; an AssertionError for some column keywords), a table whose data do not
# fit its header, a cut memory map, ...
_READ_ERRORS = (ValueError, TypeError, KeyError, IndexError, AttributeError, EOFError,
                ArithmeticError, UnicodeDecodeError, RecursionError, VerifyError, AssertionError)


def _fits_bytes(path: Path) -> tuple[bytes | None, int]:
    """The decompressed bytes of a gzipped file (None for a plain file) and the FITS size."""
    import zlib  # only for its error type (gzip raises it for corrupt deflate data)

    with open(path, "rb") as fh:
        magic = fh.read(2)
    if magic != b"\x1f\x8b":
        return None, path.stat().st_size
    try:
        with open(path, "rb") as fh:
            data = gzip.decompress(fh.read())
    except (EOFError, gzip.BadGzipFile, zlib.error) as exc:
        raise EventListError(f"truncated or corrupt gzip file ({exc})", path=path) from None
    return data, len(data)


def _head(path: Path, data: bytes | None, offset: int, size: int) -> bytes:
    if data is not None:
        return data[offset:offset + size]
    with open(path, "rb") as fh:
        fh.seek(offset)
        return fh.read(size)


def _check_complete(path: Path, hdul: fits.HDUList, data: bytes | None, size: int) -> None:
    """Raise when the file is shorter than its headers promise or ends in a cut header."""
    last = len(hdul) - 1  # reads every header astropy can
    info = hdul.fileinfo(last)
    if info is None:  # pragma: no cover - only for HDU lists not read from a file
        return
    expected = int(info["datLoc"]) + int(info["datSpan"])
    if size < expected:
        raise EventListError(f"truncated: the file has {size} bytes, its headers promise "
                             f"{expected} (HDU {last} '{hdul[last].name}' is cut short)",
                             path=path)
    if size > expected and _head(path, data, expected, 8) == b"XTENSION":
        raise EventListError(f"truncated or corrupt: the file has {size} bytes; after its "
                             f"{last + 1} complete HDU(s) ({expected} bytes) the header of "
                             "the next one is cut short or cannot be read", path=path)


def _unreadable(exc: BaseException, size: int) -> str:
    """The message for a file astropy cannot open, with what its size says."""
    what = str(exc) if isinstance(exc, OSError) else f"{type(exc).__name__}: {exc}"
    if size < _BLOCK:
        return (f"truncated: the file has {size} bytes, less than the one {_BLOCK}-byte block "
                f"of a FITS header ({what})")
    if size % _BLOCK:
        return (f"truncated or corrupt: the file has {size} bytes, not a whole number of "
                f"{_BLOCK}-byte FITS blocks, and its primary header cannot be read ({what})")
    return f"not a readable FITS file ({what})"


def read_fits(path: Path, *, hdu: str | int = "EVENTS", time_unit: Any = None,
              energy_unit: Any = None) -> tuple[EventList, fits.Header]:
    """An event list and its table header from one FITS HDU (not yet validated).

    A truncated, corrupt or non-FITS file is an :class:`EventListError` (module doc).
    """
    data, size = _fits_bytes(path)
    if size == 0:
        raise EventListError("the file is empty (0 bytes)", path=path)
    head = _head(path, data, 0, len(_SIGNATURE))
    if head != _SIGNATURE:
        raise EventListError(f"not a FITS file: it does not begin with the keyword SIMPLE "
                             f"(it begins {head!r})", path=path)
    # astropy is given an open file (closed here whatever happens: astropy leaves its own
    # handle open when it fails to parse a header)
    with (warnings.catch_warnings(record=True) as caught,
          io.BytesIO(data) if data is not None else open(path, "rb") as fh):
        warnings.simplefilter("always")
        try:
            hdul = fits.open(fh)
        except OSError as exc:
            if exc.errno is not None:  # a system error (permission, I/O): not the content
                raise
            raise EventListError(_unreadable(exc, size), path=path) from None
        except _READ_ERRORS as exc:
            raise EventListError(_unreadable(exc, size), path=path) from None
        with hdul:
            try:
                _check_complete(path, hdul, data, size)
                events, header = _read_fits_hdul(path, hdul, hdu, time_unit, energy_unit)
            except EventListError:
                raise
            except OSError as exc:
                if exc.errno is not None:
                    raise
                raise EventListError(f"cannot read the FITS file ({exc})", path=path) from None
            except _READ_ERRORS as exc:
                raise EventListError(f"cannot read the FITS file ({type(exc).__name__}: "
                                     f"{exc})", path=path) from None
    astropy_notes = []
    for w in caught:
        if issubclass(w.category, AstropyWarning):
            m = _TRUNCATED_WARNING.search(str(w.message))
            if m:  # checked above already; astropy's own check, in case it sees more
                raise EventListError(f"truncated: the file has {m.group(1)} bytes, its "
                                     f"headers promise {m.group(2)}", path=path)
            astropy_notes.append(f"FITS reader warning: {w.message}")
        else:
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    if astropy_notes:
        events = replace(events, meta=events.meta.with_notes(*dict.fromkeys(astropy_notes)))
    return events, header


def _read_fits_hdul(path: Path, hdul: fits.HDUList, hdu: str | int, time_unit: Any,
                    energy_unit: Any) -> tuple[EventList, fits.Header]:
    names_found = [h.name for h in hdul]
    try:
        table = hdul[hdu.upper() if isinstance(hdu, str) else hdu]
    except (KeyError, IndexError):
        only = (" only (is it cut short, or not an event file?)" if len(names_found) == 1
                else "")
        raise EventListError(f"no HDU {hdu!r}; the file has {', '.join(names_found)}{only}",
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
        a = parse_unit(time_tunit, path=path, column=time_name, kind="time")
        b = parse_unit(timeunit_kw, path=path, column=time_name, kind="time")
        if a != b:
            raise EventListError(f"TUNIT {time_tunit!r} disagrees with header TIMEUNIT "
                                 f"{timeunit_kw!r}", path=path, column=time_name)
    found_t = time_tunit or timeunit_kw
    if found_t is None and time_unit is None:
        found_t = "s"
        notes.append("TIME has no TUNIT/TIMEUNIT; read in s (the FITS/OGIP default)")
    t_unit, _ = resolve_unit(found_t, time_unit, path=path, column=time_name, kind="time",
                             option_name="time_unit", hint="")

    energy_raw, e_tunit, energy_name = _fits_column(table, names, "ENERGY", path, True)
    eunit_kw = _header_str(header, "EUNIT") or None
    if e_tunit and eunit_kw:
        a = parse_unit(e_tunit, path=path, column=energy_name, kind="energy")
        b = parse_unit(eunit_kw, path=path, column=energy_name, kind="energy")
        if a != b:
            raise EventListError(f"TUNIT {e_tunit!r} disagrees with header EUNIT "
                                 f"{eunit_kw!r}", path=path, column=energy_name)
    found_e = e_tunit or eunit_kw
    if found_e is None and energy_unit is None and is_ft1:
        found_e = "MeV"
        notes.append("ENERGY has no TUNIT; read in MeV (the Fermi-LAT FT1 definition)")
    e_unit, _ = resolve_unit(found_e, energy_unit, path=path, column=energy_name,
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
            unit = parse_unit(unit_s, path=path, column=name, kind="angle")
            units_found.append((name, unit.to_string()))
            converted.append(convert(np.asarray(raw, dtype=np.float64), unit, u.deg))
        ra, dec = converted

    mask_raw, _, _ = _fits_column(table, names, "MASK", path, False)
    weight_raw, _, _ = _fits_column(table, names, "WEIGHT", path, False)
    real_raw, _, _ = _fits_column(table, names, "REALIZATION", path, False)

    mjdref: float | None
    if "MJDREFI" in header or "MJDREFF" in header:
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
    timesys = _header_str(header, "TIMESYS")
    if not timesys and is_ft1:
        timesys = "TT"
        notes.append("no TIMESYS in the header; used TT (FT1 definition)")
    timezero = header_float(header, "TIMEZERO", path) or 0.0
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
        timeref_s=convert(np.array([timezero]), t_unit, u.s).item(),
        ra_obj=header_float(header, "RA_OBJ", path),
        dec_obj=header_float(header, "DEC_OBJ", path),
        origin=str(path),
        units_found=tuple(units_found),
        notes=tuple(notes),
        obs_id=obs_id,
    )
    events = build_events(path,
                          time=convert(np.asarray(time_raw, dtype=np.float64), t_unit, u.s),
                          energy=convert(np.asarray(energy_raw, dtype=np.float64), e_unit, u.TeV),
                          mask=mask_raw, weight=weight_raw, realization=real_raw, meta=meta,
                          ra=ra, dec=dec)
    return events, header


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
# writing


def write_fits(events: EventList, path: Path) -> None:
    """Write a GADF-style EVENTS table (see :func:`bayeslag.events.write_events`).

    Gzipped for a ``.gz`` name; written atomically (an existing file is replaced only by a
    complete new one, and a failure leaves no partial file).
    """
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
    m = events.meta
    for key, value in (("source", m.source), ("instrument", m.instrument),
                       ("timesys", m.timesys)):
        if not (value.isascii() and value.isprintable()):
            raise EventListError(f"meta.{key} {value!r} cannot be written to a FITS header "
                                 "(printable ASCII only); write a CSV file, which keeps it, or "
                                 "change it", path=path)
    table = fits.BinTableHDU.from_columns(cols, name="EVENTS")
    h = table.header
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
        _set_float(h, "RA_OBJ", m.ra_obj, "[deg] RA of the target")
    if m.dec_obj is not None:
        _set_float(h, "DEC_OBJ", m.dec_obj, "[deg] Dec of the target")
    if m.mjdref is not None:
        mjdrefi = math.floor(m.mjdref)
        h["MJDREFI"] = (mjdrefi, "integer part of the reference MJD")
        _set_float(h, "MJDREFF", m.mjdref - mjdrefi, "fractional part of the reference MJD")
    if m.timesys:
        h["TIMESYS"] = (m.timesys, "time system")
    h["TIMEUNIT"] = ("s", "unit of TIME and TIMEZERO")
    _set_float(h, "TIMEZERO", m.timeref_s, "[s] offset already subtracted from TIME")
    for note in m.notes:
        encoded = json.dumps(note)
        chunks = [encoded[i:i + _NOTE_CHUNK] for i in range(0, len(encoded), _NOTE_CHUNK)]
        for k, chunk in enumerate(chunks):
            h.add_history((_NOTE_PREFIX if k == 0 else _NOTE_CONT) + chunk + "|")
    # Serialised in memory first: astropy's writer turns an OSError of a file object into an
    # AttributeError or an OSError without errno (a full disk would read as a bug), and the
    # bytes are then written, gzipped for a .gz name, through atomic_open like every output.
    buffer = io.BytesIO()
    fits.HDUList([fits.PrimaryHDU(), table]).writeto(buffer)
    data = buffer.getvalue()
    if path.name.lower().endswith(".gz"):
        with (atomic_open(path, "wb") as raw,
              gzip.GzipFile(filename=path.name, fileobj=raw, mode="wb") as gz):
            gz.write(data)
    else:
        with atomic_open(path, "wb") as raw:
            raw.write(data)


def _set_float(header: fits.Header, key: str, value: float, comment: str) -> None:
    """Set a float keyword so that it reads back bit for bit.

    astropy writes at most 20 characters (16 significant digits where ``repr`` is longer, e.g.
    ``1.0003484987508998e-32``); such a value is written in FITS free format with all 17.
    """
    card = fits.Card(key, float(value), comment)
    if fits.Card.fromstring(card.image).value != value:
        card = fits.Card.fromstring(f"{key:<8}= {repr(float(value)).upper():>20} / "
                                    f"{comment}"[:80])
    if key in header:
        del header[key]
    header.append(card)
