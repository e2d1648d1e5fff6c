"""FITS event files: reading GADF DL3 and Fermi-LAT FT1 ``EVENTS`` tables, and writing them.

:func:`read_fits` reads one binary-table HDU (TIME, ENERGY, optional RA/DEC, MASK, WEIGHT,
REALIZATION) with its time reference (MJDREFI/MJDREFF or MJDREF, TIMESYS, TIMEZERO), the FT1
definitions where an FT1 file lacks a keyword, and the notes :func:`write_fits` stored as
HISTORY cards; astropy's reader warnings become notes. What the columns and keywords mean is
in :mod:`bayeslag.events.gadf` (shared with the astropy Table and gammapy conversions).

:func:`write_fits` writes a GADF ``EVENTS`` table that gammapy's ``EventList.read`` and astropy's
``Table.read`` open (EVENT_ID, TIME, RA, DEC, ENERGY with their units; HDUCLASS ... CREATOR,
OBS_ID, TSTART/TSTOP, ONTIME, LIVETIME, DEADC, MJDREFI/MJDREFF, TIMEUNIT, TIMESYS, TIMEREF,
EQUINOX, RADECSYS, RA_PNT/DEC_PNT, RA_OBJ/DEC_OBJ, ORIGIN, TELESCOP, INSTRUME) and that reads
back bit for bit: what a list lacks is written as a placeholder named in ``BLFILLED`` and read
back as absent (simulated events without directions are placed at the source position). Files
written before these keywords existed (TIME, ENERGY and the optional columns only) still read.
It writes atomically (a temporary file beside the target, renamed onto it only when complete).

Damaged files are errors naming the file (:class:`~bayeslag.events.EventListError`): a file
shorter than its headers promise (a cut copy or download: ``truncated: the file has N bytes,
its headers promise M``), one whose last HDU header is cut short, a cut or corrupt gzip stream
(``.fits.gz``: the whole stream is decompressed and checked before astropy sees it), bytes that
are not FITS, and any failure of astropy to read the headers or the table.
"""

from __future__ import annotations

import gzip
import io
import re
import warnings
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from astropy.io import fits
from astropy.io.fits.verify import VerifyError
from astropy.utils.exceptions import AstropyWarning

from bayeslag._internal.jsonio import atomic_open
from bayeslag.events.container import EventList, EventListError, EventMeta, build_events
from bayeslag.events.gadf import FERMI_MJDREF, gadf_layout, header_float, read_fields

__all__ = ["FERMI_MJDREF", "HESS_DR1_ATTRIBUTION", "header_float", "read_fits", "write_fits"]

#: The attribution the H.E.S.S. DL3 DR1 terms of use ask for, printed with results of its runs.
HESS_DR1_ATTRIBUTION = ("This work made use of data from the H.E.S.S. DL3 public test data "
                        "release 1 (HESS DL3 DR1, H.E.S.S. collaboration, 2018).")


# ----------------------------------------------------------------------------------------------
# reading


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
                if "END card" in str(exc):  # cut at a block boundary inside a long header
                    raise EventListError(f"truncated or corrupt: the file has {size} bytes and "
                                         f"ends inside a header ({exc})", path=path) from None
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
    names = {c.name.upper(): c.name for c in table.columns}

    def get(key: str, required: bool) -> tuple[np.ndarray | None, str | None, str]:
        return _fits_column(table, names, key, path, required)

    columns, meta = read_fields(get, header, hdul[0].header, path=path, time_unit=time_unit,
                                energy_unit=energy_unit)
    events = build_events(path, meta=EventMeta(origin=str(path), **meta), **columns)
    return events, header


# ----------------------------------------------------------------------------------------------
# writing


def write_fits(events: EventList, path: Path, *,
               time_range: tuple[float, float] | None = None) -> None:
    """Write a GADF EVENTS table (see :func:`bayeslag.events.write_events`).

    The columns EVENT_ID, TIME [s], RA, DEC [deg], ENERGY [TeV] (float64 ``D``, EVENT_ID
    ``K``), then MASK, WEIGHT, REALIZATION where the list has them; the header of
    :func:`bayeslag.events.gadf.gadf_layout` (placeholders named in ``BLFILLED``) and the notes
    as HISTORY cards. Gzipped for a ``.gz`` name; written atomically (an existing file is
    replaced only by a complete new one, and a failure leaves no partial file).
    """
    m = events.meta
    for key, value in (("source", m.source), ("instrument", m.instrument),
                       ("timesys", m.timesys)):
        if not (value.isascii() and value.isprintable()):
            raise EventListError(f"meta.{key} {value!r} cannot be written to a FITS header "
                                 "(printable ASCII only); write a CSV file, which keeps it, or "
                                 "change it", path=path)
    layout = gadf_layout(events, time_range=time_range, path=path)
    cols = [fits.Column(name="EVENT_ID", format="K", array=layout.event_id),
            fits.Column(name="TIME", format="D", unit="s", array=events.time),
            fits.Column(name="RA", format="D", unit="deg", array=layout.ra),
            fits.Column(name="DEC", format="D", unit="deg", array=layout.dec),
            fits.Column(name="ENERGY", format="D", unit="TeV", array=events.energy)]
    if events.mask is not None:
        cols.append(fits.Column(name="MASK", format="L", array=events.mask))
    if events.weight is not None:
        cols.append(fits.Column(name="WEIGHT", format="D", array=events.weight))
    if events.realization is not None:
        cols.append(fits.Column(name="REALIZATION", format="K", array=events.realization))
    table = fits.BinTableHDU.from_columns(cols, name="EVENTS")
    h = table.header
    for key, value, comment in layout.cards:
        if isinstance(value, float):
            _set_float(h, key, value, comment)
        else:
            h[key] = (value, comment)
    for text in layout.comments:
        h.add_comment(text)
    for text in layout.history:
        h.add_history(text)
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
