"""CSV and TSV event files (optionally gzipped): reading and writing.

:func:`read_csv` reads a header such as ``time [s],energy [MeV]`` (columns matched
case-insensitively; units parsed with astropy, or given as options), leading ``# key: value``
metadata lines and the data rows, reporting the first bad field by line number;
:func:`write_csv` writes the metadata lines, the header and ``%.17g`` values, which read back
bit for bit.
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

from bayeslag.events.container import EventList, EventListError, EventMeta, build_events
from bayeslag.events.units import convert, parse_unit, resolve_unit

__all__ = ["read_csv", "write_csv"]


# ----------------------------------------------------------------------------------------------
# reading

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


def read_csv(path: Path, *, time_unit: Any = None, energy_unit: Any = None) -> EventList:
    """An event list from a CSV/TSV file, optionally gzipped (not yet validated)."""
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
            if unit_s is None:
                raise EventListError(f"no unit for this column: write it as '{role} [deg]'",
                                     path=path, column=label)
            unit = parse_unit(unit_s, path=path, column=label, kind="angle")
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
# writing


def write_csv(events: EventList, path: Path, delimiter: str) -> None:
    """Write a CSV/TSV file, gzipped for a .gz name (see :func:`bayeslag.events.write_events`)."""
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
