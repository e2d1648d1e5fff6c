r"""CSV and TSV event files (optionally gzipped): reading and writing.

:func:`read_csv` reads a header such as ``time [s],energy [MeV]`` (columns matched
case-insensitively; units parsed with astropy, or given as options), leading ``# key: value``
metadata lines and the data rows, reporting the first bad field by line number;
:func:`write_csv` writes the metadata lines, the header and ``%.17g`` values, which read back
bit for bit, atomically (:func:`bayeslag._internal.jsonio.atomic_open`: an existing file is
replaced only by a complete new one).

Truncation and editing. :func:`write_csv` states the number of data rows in a metadata line
``# num_rows: N``, and every file that has that line is checked when read: a file that does not
end in a newline (its last line was cut) or whose number of data rows differs from ``N`` (rows
lost or added) is an :class:`~bayeslag.events.EventListError` that names the file
(``truncated or edited: header states N rows, file has M``). A gzipped file is checked by gzip
itself (its CRC and length): a cut or corrupt stream is an error. A file without the count line
(written by hand or by another program) cannot be checked for lost rows; if it does not end in
a newline its last line is read as it stands, but a note in ``meta.notes`` says so (that line
may have been cut short), and an error on that line says that the file may be cut. Lines end
in ``\n``, ``\r\n`` or ``\r``; a UTF-8 byte-order mark is ignored; NUL bytes or text that is
not UTF-8 are errors.
"""

from __future__ import annotations

import csv
import gzip
import io
import json
import math
import re
import warnings
from pathlib import Path
from typing import Any

import astropy.units as u
import numpy as np

from bayeslag._internal.jsonio import atomic_open
from bayeslag.events.container import EventList, EventListError, EventMeta, build_events
from bayeslag.events.units import convert, parse_unit, resolve_unit

__all__ = ["COUNT_KEY", "read_csv", "write_csv"]


# ----------------------------------------------------------------------------------------------
# reading

# Linear-time patterns only (no nested or adjacent lazy quantifiers over the same characters):
# a header field or metadata line of any length is matched in one pass.
_META_LINE = re.compile(r"^#\s*([A-Za-z_]\w*)\s*:(.*)$", re.DOTALL)
_NEWLINE = re.compile(r"\r\n|\r|\n")
#: The metadata key of the row count written by :func:`write_csv` and checked on reading.
COUNT_KEY = "num_rows"
_FIELD_SHOWN = 80  # characters of a header or line shown in a message
_ROLES = {"time": "time", "t": "time", "energy": "energy", "e": "energy", "mask": "mask",
          "weight": "weight", "realization": "realization", "realisation": "realization",
          "ra": "ra", "dec": "dec"}
_META_STR = ("source", "instrument", "timesys")
_META_FLOAT = ("mjdref", "timeref_s", "ra_obj", "dec_obj")


def _short(text: str, width: int = _FIELD_SHOWN) -> str:
    return text if len(text) <= width else text[: width - 1] + "…"


def _read_text(path: Path) -> str:
    """The text of a (possibly gzipped) file; a cut gzip stream or non-UTF-8 text is an error."""
    import zlib  # only for its error type (gzip raises it for corrupt deflate data)

    with open(path, "rb") as fh:
        raw = fh.read()
    if raw[:2] == b"\x1f\x8b":
        try:
            raw = gzip.decompress(raw)
        except (EOFError, gzip.BadGzipFile, zlib.error) as exc:
            raise EventListError(f"truncated or corrupt gzip file ({exc})", path=path) from None
    if raw[:2] in (b"\xff\xfe", b"\xfe\xff"):
        raise EventListError("UTF-16 text (it begins with a UTF-16 byte-order mark); save it "
                             "as UTF-8", path=path)
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = raw[:exc.start].count(b"\n") + 1
        raise EventListError(f"not a UTF-8 text file: byte {raw[exc.start]:#04x} at line {line} "
                             f"cannot be decoded ({exc.reason}); binary data, or text in "
                             "another encoding?", path=path) from None
    if "\x00" in text:
        line = text[:text.index("\x00")].count("\n") + 1
        raise EventListError(f"not a text event file: a NUL byte at line {line} (binary data, "
                             "or a file zero-filled by a crash)", path=path)
    return text


def _parse_meta(path: Path, key: str, raw: str) -> Any:
    try:
        value = json.loads(raw)
    except (ValueError, RecursionError):  # JSONDecodeError, too many digits, too deep
        value = raw
    if key in _META_STR or key == "note":
        return value if isinstance(value, str) else raw
    if key in ("obs_id", COUNT_KEY):
        lowest = 0 if key == COUNT_KEY else -(2**63)
        if isinstance(value, int) and not isinstance(value, bool) and lowest <= value < 2**63:
            return value
        what = "a non-negative integer" if key == COUNT_KEY else "a 64-bit integer"
        raise EventListError(f"metadata line '# {key}: {_short(raw)}': expected {what}",
                             path=path)
    number = None
    if isinstance(value, int | float) and not isinstance(value, bool):
        try:
            number = float(value)
        except OverflowError:  # an integer beyond float64
            number = None
    if number is None or not math.isfinite(number):
        raise EventListError(f"metadata line '# {key}: {_short(raw)}': expected a finite "
                             "number", path=path)
    return number


def _header_field(path: Path, text: str) -> tuple[str, str | None]:
    """``name`` or ``name [unit]`` of one header field (no brackets in either part)."""
    field = text.strip().strip('"').strip()
    name, unit = field, None
    if "[" in field:
        name, rest = field.split("[", 1)
        if not rest.endswith("]"):
            name = ""  # an unclosed or trailing-text unit: not a header field
        else:
            unit = rest[:-1].strip() or None
            if "[" in rest[:-1] or "]" in rest[:-1]:
                name = ""
    name = name.strip()
    if not name or "]" in name:
        raise EventListError(f"cannot parse header field {_short(text)!r} (expected 'name' or "
                             "'name [unit]')", path=path)
    return name, unit


def read_csv(path: Path, *, time_unit: Any = None, energy_unit: Any = None,
             direction_unit: Any = None) -> EventList:
    """An event list from a CSV/TSV file, optionally gzipped (not yet validated).

    A file with a ``# num_rows: N`` line is checked for truncation and lost or added rows
    (module doc). ``time_unit``, ``energy_unit`` and ``direction_unit`` (of the ``ra``/``dec``
    columns, e.g. ``'deg'``) give the units of columns whose header has none; one that
    contradicts the header is an error, and each unit taken from an option is noted.
    """
    text = _read_text(path)
    if not text.strip():
        raise EventListError("the file is empty (no header line, no events)", path=path)
    complete = text.endswith(("\n", "\r"))
    lines = _NEWLINE.split(text)
    if complete:
        lines.pop()  # the empty string after the final newline
    last = len(lines)  # line number of the last line (cut short when not complete)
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
                key, raw = m.group(1).lower(), m.group(2).strip()
                if key == "note":
                    notes.append(_parse_meta(path, key, raw))
                elif key in _META_STR or key in _META_FLOAT or key in ("obs_id", COUNT_KEY):
                    meta_values[key] = _parse_meta(path, key, raw)
            continue
        header_line, header_index = stripped, i
        break
    stated = meta_values.pop(COUNT_KEY, None)
    if stated is not None and not complete:
        raise EventListError(f"truncated: the file does not end in a newline, its last line "
                             f"(line {last}) is cut short; header states {stated} rows",
                             path=path)
    if header_line is None:
        if stated is not None:
            raise EventListError(f"truncated: header states {stated} rows, but the file ends "
                                 "before its column header line", path=path)
        raise EventListError("no header line (expected e.g. 'time [s],energy [TeV]')", path=path)
    delimiter = "," if "," in header_line else ("\t" if "\t" in header_line else ",")
    try:
        fields = next(csv.reader([header_line], delimiter=delimiter))
    except csv.Error as exc:
        raise EventListError(f"line {header_index + 1}: cannot parse the header line ({exc})",
                             path=path) from None

    roles: dict[str, tuple[int, str, str | None]] = {}
    ignored = []
    for j, field_text in enumerate(fields):
        name, unit = _header_field(path, field_text)
        role = _ROLES.get(name.lower())
        if role is None:
            ignored.append(_short(field_text.strip()))
            continue
        if role in roles:
            raise EventListError(f"two columns for {role}: {roles[role][1]!r} and {name!r}",
                                 path=path, column=name)
        roles[role] = (j, field_text.strip(), unit)
    for role in ("time", "energy"):
        if role not in roles:
            raise EventListError(f"missing required column '{role}' (header: "
                                 f"{_short(header_line)!r}; names are matched "
                                 "case-insensitively: time/t, energy/e)", path=path,
                                 column=role)
    if ignored:
        notes.append(f"ignored column(s) {', '.join(repr(x) for x in ignored)}")

    data = [(k + 1, ln) for k, ln in enumerate(lines) if k > header_index
            and ln.strip() and not ln.lstrip().startswith("#")]
    if stated is not None and len(data) != stated:
        raise EventListError(f"truncated or edited: header states {stated} rows, file has "
                             f"{len(data)}", path=path)
    cut_line = None if complete or stated is not None else last
    if cut_line is not None:
        notes.append(f"the file does not end in a newline: its last line (line {last}) was "
                     "read as it stands and may have been cut short (files written by bayeslag "
                     f"state their row count, '# {COUNT_KEY}: N', and are checked)")
    table = _parse_rows(path, data, delimiter, fields, roles, cut_line)

    t_idx, t_label, t_found = roles["time"]
    e_idx, e_label, e_found = roles["energy"]
    t_unit, t_src = resolve_unit(t_found, time_unit, path=path, column=t_label, kind="time",
                                 option_name="time_unit",
                                 hint="write the unit in the header, e.g. 'time [s]',")
    e_unit, e_src = resolve_unit(e_found, energy_unit, path=path, column=e_label,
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
            unit, src = resolve_unit(unit_s, direction_unit, path=path, column=label,
                                     kind="angle", option_name="direction_unit",
                                     hint=f"write it as '{role} [deg]'")
            if src != "file":
                notes.append(f"unit of column {label!r} taken from the {src} option: "
                             f"{unit.to_string()}")
            units_found.append((label, unit.to_string()))
            values = convert(values, unit, u.deg)
        elif unit_s is not None:
            parse_unit(unit_s, path=path, column=label, kind="dimensionless")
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
    return build_events(path, time=convert(table[:, t_idx], t_unit, u.s),
                        energy=convert(table[:, e_idx], e_unit, u.TeV), meta=meta, **extra)


def _parse_rows(path: Path, data: list[tuple[int, str]], delimiter: str, fields: list[str],
                roles: dict[str, tuple[int, str, str | None]],
                cut_line: int | None = None) -> np.ndarray:
    """The data rows as a float array (columns without a role are NaN); errors give line numbers.

    ``cut_line``: the number of a last line without a newline in a file that states no row
    count; an error on it says that the file may be cut short.
    """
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
    except (ValueError, TypeError, Warning):
        pass
    # Slow path: find and report the first bad field, and accept true/false in the mask.
    full = np.full((len(rows), ncol), np.nan)
    mask_j = roles["mask"][0] if "mask" in roles else -1

    def where(lineno: int) -> str:
        return (" (the file does not end in a newline: is it cut short?)"
                if lineno == cut_line else "")

    reader = csv.reader(rows, delimiter=delimiter)
    for i in range(len(rows)):
        lineno = data[i][0]
        try:
            row = next(reader)
        except csv.Error as exc:
            raise EventListError(f"line {lineno}: cannot parse it ({exc})", path=path) from None
        if len(row) != ncol:
            raise EventListError(f"line {lineno} has {len(row)} fields, the header has "
                                 f"{ncol}: {_short(rows[i])!r}{where(lineno)}", path=path)
        for j in used:
            text = row[j].strip()
            if j == mask_j and text.lower() in ("true", "false"):
                full[i, j] = 1.0 if text.lower() == "true" else 0.0
                continue
            try:
                full[i, j] = float(text)
            except ValueError:
                raise EventListError(f"line {lineno}: cannot read {_short(text)!r} as a "
                                     f"number{where(lineno)}", path=path,
                                     column=fields[j].strip()) from None
    return full


# ----------------------------------------------------------------------------------------------
# writing


def _write_body(fh: Any, lines: list[str], table: np.ndarray | None, fmts: list[str],
                delimiter: str) -> None:
    fh.write("\n".join(lines) + "\n")
    if table is not None:
        np.savetxt(fh, table, fmt=fmts, delimiter=delimiter)


def write_csv(events: EventList, path: Path, delimiter: str) -> None:
    """Write a CSV/TSV file, gzipped for a .gz name (see :func:`bayeslag.events.write_events`).

    The file states its row count (``# num_rows: N``, checked on reading) and is written
    atomically: a temporary file beside ``path``, renamed onto it only when complete.
    """
    m = events.meta
    lines = ["# bayeslag event list, written by bayeslag.events.write_events",
             f"# {COUNT_KEY}: {len(events)}"]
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
    table = None
    if len(events):
        table = np.column_stack([np.asarray(c, dtype=np.float64) if f != "%d"
                                 else np.asarray(c, dtype=np.int64)
                                 for c, f in zip(columns, fmts, strict=True)])
    if path.name.lower().endswith(".gz"):
        with (atomic_open(path, "wb") as raw,
              gzip.GzipFile(filename=path.name, fileobj=raw, mode="wb") as gz,
              io.TextIOWrapper(gz, encoding="utf-8", newline="\n") as fh):
            _write_body(fh, lines, table, fmts, delimiter)
    else:
        with atomic_open(path, "w") as fh:
            _write_body(fh, lines, table, fmts, delimiter)
