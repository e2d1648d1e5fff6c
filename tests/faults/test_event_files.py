"""Fault suite, event files: nothing lost, nothing silently wrong (issue 12).

On main a simulated CSV cut short by a full disk or an interrupted copy was read without a
word: ``bayeslag limits`` analysed the 24 events left of 60. Now every event file bayeslag
writes is written atomically and states what a reader must find (a CSV its row count,
``# num_rows: N``; a FITS file its sizes in its headers; a gzip stream its CRC), and every
damaged, foreign or malformed file is refused with one line naming the file and the problem.

Each case runs ``bayeslag events PATH`` or ``bayeslag limits --events PATH ...`` in this process
on one bad file and asserts exit status 2, one stderr line naming the file and the problem, and
that no file in the folder changed. The issue's own case (a simulated CSV truncated at several
byte offsets, and the same for CSV.gz, FITS and FITS.gz) is refused by both commands; files that
are fine (round trips, a foreign CSV without a final newline, unsorted times, CRLF, a UTF-8
byte-order mark) are read. Hypothesis properties: arbitrary bytes in a .csv give a valid list or
an EventListError, never another exception; random lists round-trip bit for bit through CSV,
CSV.gz and FITS; every truncation of a written CSV is refused. Writes: a failure part-way
through ``write_events`` leaves the old file and no temporary file.
"""

from __future__ import annotations

import contextlib
import gzip
import json
import os
import tempfile
import warnings
from pathlib import Path

import numpy as np
import pytest
from astropy.io import fits
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from bayeslag.events import (
    EnergyUnitWarning,
    EventList,
    EventListError,
    EventMeta,
    read_events,
    write_events,
)
from faults.faultkit import assert_unchanged, snapshot

GROUP = "event files"
pytestmark = pytest.mark.faults

GRB = "grb090510_lat"
COMMANDS = ("events", "limits")
PROPERTY = settings(max_examples=50, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow])


def _argv(command: str, path: Path) -> list[str]:
    if command == "events":
        return ["events", str(path)]
    return ["limits", "--events", str(path), "--source", GRB, "--model", "JP"]


@pytest.fixture(scope="module")
def simulated(tmp_path_factory) -> dict[str, Path]:
    """The issue's file: one simulated GRB 090510 realisation (60 events), as CSV, CSV.gz,
    FITS and FITS.gz, written by ``write_events``."""
    from bayeslag.simulate import simulate

    folder = tmp_path_factory.mktemp("simulated")
    lst = simulate(0, GRB, "JP", 0.0).event_list(0)
    return {ext: write_events(lst, folder / f"sim.{ext}")
            for ext in ("csv", "csv.gz", "fits", "fits.gz")}


def _refused(cli, command: str, path: Path, *words: str) -> None:
    """Run ``command`` on ``path``: exit 2, one line naming the file and ``words``, nothing
    changed in its folder."""
    before = snapshot(path.parent)
    cli(*_argv(command, path)).error(2, path.name, *words)
    assert_unchanged(before, path.parent)
    assert not list(path.parent.glob(".*.tmp")), "temporary file left behind"


# ----------------------------------------------------------------------------------------------
# bad files: (file name, content (bytes, or a function writing the file), word in the error)

_OK_ROWS = "0.7,0.001\n0.8,0.002\n0.9,0.003\n"


def _csv(text: str) -> bytes:
    return text.encode()


def _fits_table(columns: list[fits.Column], header: dict | None = None,
                name: str = "EVENTS"):
    def write(path: Path) -> None:
        hdu = fits.BinTableHDU.from_columns(columns, name=name)
        for key, value in (header or {}).items():
            hdu.header[key] = value
        fits.HDUList([fits.PrimaryHDU(), hdu]).writeto(path)
    return write


def _col(name: str, values, unit: str | None = None, fmt: str = "D") -> fits.Column:
    return fits.Column(name=name, format=fmt, unit=unit, array=np.asarray(values))


_T = [0.7, 0.8, 0.9]
_E = [0.001, 0.002, 0.003]


def _primary_only(path: Path) -> None:
    fits.HDUList([fits.PrimaryHDU()]).writeto(path)


def _image_events(path: Path) -> None:
    fits.HDUList([fits.PrimaryHDU(), fits.ImageHDU(np.zeros((2, 2)), name="EVENTS")]
                 ).writeto(path)


def _simple_then_junk(path: Path) -> None:
    rng = np.random.default_rng(3)
    path.write_bytes(b"SIMPLE  =" + rng.integers(0, 256, 2880 * 2 - 9, dtype=np.uint8).tobytes())


def _directory(path: Path) -> None:
    path.mkdir()
    (path / "inside.csv").write_text("time [s],energy [TeV]\n" + _OK_ROWS)


def _cut_gz_csv(path: Path) -> None:
    data = gzip.compress(("# num_rows: 3\ntime [s],energy [TeV]\n" + _OK_ROWS * 50).encode())
    path.write_bytes(data[: len(data) // 2])


def _junk(n: int, seed: int = 1) -> bytes:
    data = np.random.default_rng(seed).integers(128, 256, n, dtype=np.uint8).tobytes()
    return b"\xff" + data  # not UTF-8 from its first byte


BAD_FILES = [
    # empty and structural
    pytest.param("empty.csv", b"", "empty", id="csv-empty"),
    pytest.param("blank.csv", b"\n\n  \n", "empty", id="csv-blank-lines"),
    pytest.param("header-only.csv", _csv("time [s],energy [TeV]\n"), "empty",
                 id="csv-header-only"),
    pytest.param("comments-only.csv", _csv('# source: "x"\n# mjdref: 51910\n'), "header",
                 id="csv-comments-only"),
    pytest.param("no-time.csv", _csv("energy [TeV],weight\n0.001,1\n"), "missing required",
                 id="csv-missing-time"),
    pytest.param("no-energy.csv", _csv("time [s],weight\n0.7,1\n"), "missing required",
                 id="csv-missing-energy"),
    pytest.param("dup.csv", _csv("time [s],time [s],energy [TeV]\n0.7,0.7,0.001\n"),
                 "two columns", id="csv-duplicate-column"),
    pytest.param("dup-alias.csv", _csv("time [s],energy [TeV],E [GeV]\n0.7,0.001,1\n"),
                 "two columns for energy", id="csv-duplicate-alias"),
    pytest.param("ragged.csv", _csv("time [s],energy [TeV]\n0.7,0.001\n0.8\n0.9,0.003\n"),
                 "line 3 has 1 fields", id="csv-ragged-short"),
    pytest.param("ragged-long.csv", _csv("time [s],energy [TeV]\n0.7,0.001,9\n"),
                 "line 2 has 3 fields", id="csv-ragged-long"),
    pytest.param("word.csv", _csv("time [s],energy [TeV]\n0.7,0.001\n0.8,lots\n"),
                 "cannot read 'lots'", id="csv-word-value"),
    pytest.param("empty-field.csv", _csv("time [s],energy [TeV]\n0.7,\n"), "line 2",
                 id="csv-empty-field"),
    pytest.param("bad-header.csv", _csv("time [s],energy [TeV\n0.7,0.001\n"), "header field",
                 id="csv-unclosed-unit"),
    # values
    pytest.param("nan-energy.csv", _csv("time [s],energy [TeV]\n0.7,nan\n0.8,0.002\n"),
                 "NaN energy", id="csv-nan-energy"),
    pytest.param("inf-energy.csv", _csv("time [s],energy [TeV]\n0.7,inf\n0.8,0.002\n"),
                 "infinite energy", id="csv-inf-energy"),
    pytest.param("neg-energy.csv", _csv("time [s],energy [TeV]\n0.7,-0.001\n0.8,0.002\n"),
                 "negative energy", id="csv-negative-energy"),
    pytest.param("zero-energy.csv", _csv("time [s],energy [TeV]\n0.7,0\n0.8,0.002\n"),
                 "zero or negative energy", id="csv-zero-energy"),
    pytest.param("nan-time.csv", _csv("time [s],energy [TeV]\nnan,0.001\n0.8,0.002\n"),
                 "NaN time", id="csv-nan-time"),
    pytest.param("inf-time.csv", _csv("time [s],energy [TeV]\n-inf,0.001\n0.8,0.002\n"),
                 "infinite time", id="csv-inf-time"),
    pytest.param("overflow.csv", _csv("time [s],energy [PeV]\n0.7,1e308\n0.8,0.002\n"),
                 "infinite energy", id="csv-energy-overflows-in-tev"),
    pytest.param("mask.csv", _csv("time [s],energy [TeV],mask\n0.7,0.001,2\n"), "mask",
                 id="csv-mask-not-boolean"),
    pytest.param("real-neg.csv", _csv("time [s],energy [TeV],realization\n0.7,0.001,-1\n"),
                 "negative", id="csv-realization-negative"),
    pytest.param("real-huge.csv", _csv("time [s],energy [TeV],realization\n0.7,0.001,1e300\n"),
                 "64-bit", id="csv-realization-beyond-int64"),
    pytest.param("ra-only.csv", _csv("time [s],energy [TeV],ra [deg]\n0.7,0.001,10\n"), "dec",
                 id="csv-ra-without-dec"),
    pytest.param("nan-weight.csv", _csv("time [s],energy [TeV],weight\n0.7,0.001,nan\n"),
                 "NaN weight", id="csv-nan-weight"),
    # units
    pytest.param("furlong.csv", _csv("time [s],energy [furlong]\n" + _OK_ROWS), "furlong",
                 id="csv-unit-furlong"),
    pytest.param("metre.csv", _csv("time [s],energy [m]\n" + _OK_ROWS), "not a unit of energy",
                 id="csv-energy-in-metres"),
    pytest.param("time-tev.csv", _csv("time [TeV],energy [TeV]\n" + _OK_ROWS),
                 "not a unit of time", id="csv-time-in-tev"),
    pytest.param("no-unit.csv", _csv("time [s],energy\n" + _OK_ROWS), "no unit",
                 id="csv-energy-without-unit"),
    pytest.param("dex.csv", _csv("time [s],energy [dex(TeV)]\n" + _OK_ROWS), "logarithmic",
                 id="csv-logarithmic-unit"),
    pytest.param("minus.csv", _csv("time [s],energy [-1 TeV]\n" + _OK_ROWS), "scale",
                 id="csv-negative-unit-scale"),
    # metadata and the row count
    pytest.param("mjdref.csv", _csv("# mjdref: yesterday\ntime [s],energy [TeV]\n" + _OK_ROWS),
                 "mjdref", id="csv-metadata-not-a-number"),
    pytest.param("count-neg.csv", _csv("# num_rows: -3\ntime [s],energy [TeV]\n" + _OK_ROWS),
                 "num_rows", id="csv-row-count-negative"),
    pytest.param("count-word.csv", _csv("# num_rows: all\ntime [s],energy [TeV]\n" + _OK_ROWS),
                 "num_rows", id="csv-row-count-word"),
    pytest.param("added.csv", _csv("# num_rows: 3\ntime [s],energy [TeV]\n" + _OK_ROWS
                                   + "1.0,0.004\n"), "header states 3 rows, file has 4",
                 id="csv-row-added"),
    pytest.param("removed.csv", _csv("# num_rows: 3\ntime [s],energy [TeV]\n0.7,0.001\n"),
                 "header states 3 rows, file has 1", id="csv-rows-removed"),
    pytest.param("no-newline.csv", _csv("# num_rows: 3\ntime [s],energy [TeV]\n"
                                        + _OK_ROWS[:-1]), "truncated",
                 id="csv-counted-without-final-newline"),
    # not text, not UTF-8, not a file
    pytest.param("junk.csv", _junk(500), "UTF-8", id="csv-binary-junk"),
    pytest.param("nul.csv", b"\0" * 4096, "NUL", id="csv-zero-filled"),
    pytest.param("nul-inside.csv", _csv("time [s],energy [TeV]\n0.7,0.001\n") + b"\0\0\0\n",
                 "NUL byte at line 3", id="csv-nul-bytes-inside"),
    pytest.param("utf16.csv", ("time [s],energy [TeV]\n" + _OK_ROWS).encode("utf-16"),
                 "UTF-16", id="csv-utf16"),
    pytest.param("latin1.csv", "# source: \"Café\"\ntime [s],energy [TeV]\n0.7,0.001\n"
                 .encode("latin-1"), "UTF-8", id="csv-latin1"),
    pytest.param("folder.csv", _directory, "directory", id="a-directory"),
    pytest.param("events.parquet", _junk(300), "cannot tell the format",
                 id="unknown-extension-binary"),
    pytest.param("events.dat", b"\x1f\x8b" + _junk(40), "gzip",
                 id="unknown-extension-bad-gzip"),
    # gzip
    pytest.param("cut.csv.gz", _cut_gz_csv, "truncated", id="csv-gz-cut"),
    pytest.param("bad.csv.gz", b"\x1f\x8b\x08\x00" + _junk(200), "gzip", id="csv-gz-corrupt"),
    pytest.param("magic.csv.gz", b"\x1f\x8b", "gzip", id="csv-gz-magic-only"),
    # FITS
    pytest.param("empty.fits", b"", "empty", id="fits-empty"),
    pytest.param("junk.fits", _junk(5000), "not a FITS file", id="fits-binary-junk"),
    pytest.param("text.fits", _csv("time [s],energy [TeV]\n" + _OK_ROWS), "not a FITS file",
                 id="fits-csv-content"),
    pytest.param("junk-header.fits", _simple_then_junk, "FITS", id="fits-signature-then-junk"),
    pytest.param("primary.fits", _primary_only, "no HDU 'EVENTS'", id="fits-primary-only"),
    pytest.param("gti.fits", _fits_table([_col("START", [0.0]), _col("STOP", [1.0])],
                                         name="GTI"), "no HDU 'EVENTS'",
                 id="fits-no-events-table"),
    pytest.param("image.fits", _image_events, "not a binary table", id="fits-events-image"),
    pytest.param("no-energy.fits", _fits_table([_col("TIME", _T, "s")]),
                 "missing required column ENERGY", id="fits-missing-energy"),
    pytest.param("no-time.fits", _fits_table([_col("ENERGY", _E, "TeV")]),
                 "missing required column TIME", id="fits-missing-time"),
    pytest.param("furlong.fits", _fits_table([_col("TIME", _T, "s"),
                                              _col("ENERGY", _E, "furlong")]), "furlong",
                 id="fits-unit-furlong"),
    pytest.param("no-unit.fits", _fits_table([_col("TIME", _T, "s"), _col("ENERGY", _E)]),
                 "no unit", id="fits-energy-without-unit"),
    pytest.param("conflict.fits", _fits_table([_col("TIME", _T, "s"), _col("ENERGY", _E, "TeV")],
                                              {"TIMEUNIT": "ms"}), "disagrees",
                 id="fits-tunit-timeunit-conflict"),
    pytest.param("nan.fits", _fits_table([_col("TIME", _T, "s"),
                                          _col("ENERGY", [np.nan, 0.002, 0.003], "TeV")]),
                 "NaN energy", id="fits-nan-energy"),
    pytest.param("neg.fits", _fits_table([_col("TIME", _T, "s"),
                                          _col("ENERGY", [0.001, -0.002, 0.003], "TeV")]),
                 "negative energy", id="fits-negative-energy"),
    pytest.param("rows0.fits", _fits_table([_col("TIME", [], "s"), _col("ENERGY", [], "TeV")]),
                 "empty", id="fits-no-rows"),
    pytest.param("vector.fits", _fits_table([_col("TIME", _T, "s"),
                                             fits.Column(name="ENERGY", format="2D", unit="TeV",
                                                         array=np.ones((3, 2)))]),
                 "one value per event", id="fits-vector-column"),
    pytest.param("mjdref.fits", _fits_table([_col("TIME", _T, "s"), _col("ENERGY", _E, "TeV")],
                                            {"MJDREF": "yesterday"}), "MJDREF",
                 id="fits-mjdref-not-a-number"),
    pytest.param("bad.fits.gz", b"\x1f\x8b\x08\x00" + _junk(200), "gzip",
                 id="fits-gz-corrupt"),
]


@pytest.mark.parametrize("command", COMMANDS)
@pytest.mark.parametrize(("name", "content", "word"), BAD_FILES)
def test_bad_event_file_is_refused(name, content, word, command, tmp_path, cli):
    path = tmp_path / name
    if callable(content):
        content(path)
    else:
        path.write_bytes(content)
    _refused(cli, command, path, word)


# ----------------------------------------------------------------------------------------------
# the case: a simulated file cut short


def _cut_at(data: bytes, where: str) -> int:
    """A byte offset into a written CSV, by name."""
    header = data.index(b"time [s],energy [TeV]")
    rows = header + len(b"time [s],energy [TeV]\n")
    newline_near_half = data.index(b"\n", len(data) // 2) + 1
    return {"inside-title": 20,
            "inside-count": data.index(b"# num_rows") + 12,
            "after-count-line": data.index(b"\n", data.index(b"# num_rows")) + 1,
            "inside-column-header": header + 12,
            "after-column-header": rows,
            "after-first-row": data.index(b"\n", rows) + 1,
            "row-boundary-half": newline_near_half,
            "mid-row-half": len(data) // 2 + 7,
            "final-newline-lost": len(data) - 1,
            "last-value-cut": len(data) - 4}[where]


CSV_CUTS = [("inside-title", "header"), ("inside-count", "truncated"),
            ("after-count-line", "truncated"), ("inside-column-header", "truncated"),
            ("after-column-header", "truncated"), ("after-first-row", "header states 60 rows"),
            ("row-boundary-half", "truncated or edited"), ("mid-row-half", "truncated"),
            ("final-newline-lost", "truncated"), ("last-value-cut", "truncated")]


@pytest.mark.parametrize("command", COMMANDS)
@pytest.mark.parametrize(("where", "word"), CSV_CUTS)
def test_truncated_simulated_csv_is_refused(where, word, command, simulated, tmp_path, cli):
    """The issue: ``limits`` analysed what was left of a cut CSV; now the cut is named."""
    data = simulated["csv"].read_bytes()
    path = tmp_path / "sim.csv"
    path.write_bytes(data[:_cut_at(data, where)])
    _refused(cli, command, path, word)


@pytest.mark.parametrize("command", COMMANDS)
@pytest.mark.parametrize("fraction", [0.1, 0.5, 0.9, -1])
def test_truncated_simulated_csv_gz_is_refused(fraction, command, simulated, tmp_path, cli):
    data = simulated["csv.gz"].read_bytes()
    cut = len(data) - 1 if fraction == -1 else int(len(data) * fraction)
    path = tmp_path / "sim.csv.gz"
    path.write_bytes(data[:cut])
    _refused(cli, command, path, "truncated", "gzip")


FITS_CUTS = [(10, "truncated"), (2880, "no HDU 'EVENTS'"), (2880 + 400, "truncated"),
             (5760, "truncated"), (5760 + 500, "truncated"), (-1, "truncated")]


@pytest.mark.parametrize("command", COMMANDS)
@pytest.mark.parametrize(("cut", "word"), FITS_CUTS)
def test_truncated_simulated_fits_is_refused(cut, word, command, simulated, tmp_path, cli):
    """A FITS file shorter than its headers promise: astropy read it with a warning (and the
    data it could); now it is refused with both sizes."""
    data = simulated["fits"].read_bytes()
    assert len(data) == 4 * 2880  # primary header, EVENTS header (2 blocks: GADF keywords), data
    path = tmp_path / "sim.fits"
    size = len(data) + cut if cut < 0 else cut
    path.write_bytes(data[:size])
    _refused(cli, command, path, word, *([] if size == 2880 else [f"has {size} bytes"]))


@pytest.mark.parametrize("command", COMMANDS)
@pytest.mark.parametrize("fraction", [0.3, 0.7, -1])
def test_truncated_simulated_fits_gz_is_refused(fraction, command, simulated, tmp_path, cli):
    """astropy read a cut .fits.gz as far as it went (a cut stream raised nothing)."""
    data = simulated["fits.gz"].read_bytes()
    cut = len(data) - 1 if fraction == -1 else int(len(data) * fraction)
    path = tmp_path / "sim.fits.gz"
    path.write_bytes(data[:cut])
    _refused(cli, command, path, "truncated", "gzip")


def test_every_truncation_of_the_simulated_csv_is_refused(simulated, tmp_path):
    """Every byte offset short of the full file, for the plain CSV and the CSV.gz (the first
    five events of the simulated list, with its metadata and notes)."""
    lst = read_events(simulated["csv"])
    five = EventList(lst.time[:5], lst.energy[:5], meta=lst.meta)
    for ext in ("csv", "csv.gz"):
        data = write_events(five, tmp_path / f"five.{ext}").read_bytes()
        path = tmp_path / f"cut.{ext}"
        for cut in range(len(data)):
            path.write_bytes(data[:cut])
            with pytest.raises(EventListError, match=r"cut\.csv"):
                read_events(path)


# ----------------------------------------------------------------------------------------------
# files that are fine


@pytest.mark.parametrize("ext", ["csv", "csv.gz", "fits", "fits.gz"])
def test_simulated_file_is_read_whole(ext, simulated, cli):
    out = cli("events", str(simulated[ext]), "--json").ok()
    summary = json.loads(out.stdout)
    assert summary["num_events"] == 60 and summary["num_rows"] == 60


def test_unsorted_file_gives_the_same_limits(simulated, tmp_path, cli):
    """Reference: the sorted file. Times need not be sorted: the same events in reverse order
    give the same λ_min and limits."""
    lst = read_events(simulated["csv"])
    order = np.arange(len(lst))[::-1]
    path = write_events(EventList(lst.time[order], lst.energy[order], meta=lst.meta),
                        tmp_path / "reversed.csv")
    a = json.loads(cli("limits", "--events", str(simulated["csv"]), "--source", GRB,
                       "--model", "JP", "--json").ok().stdout)
    b = json.loads(cli("limits", "--events", str(path), "--source", GRB, "--model", "JP",
                       "--json").ok().stdout)
    for key in ("lambda_min", "lambda_lim_low", "lambda_lim_high"):
        assert a[key] == pytest.approx(b[key], rel=1e-9, abs=1e-12), key


FOREIGN_OK = [
    pytest.param("no-final-newline.csv", b"time [s],energy [TeV]\n0.7,0.001\n0.8,0.002",
                 "does not end in a newline", id="foreign-without-final-newline"),
    pytest.param("crlf.csv", b"time [s],energy [TeV]\r\n0.7,0.001\r\n0.8,0.002\r\n", None,
                 id="crlf-line-ends"),
    pytest.param("bom.csv", "\ufefftime [s],energy [TeV]\n0.7,0.001\n0.8,0.002\n".encode(),
                 None, id="utf8-byte-order-mark"),
    pytest.param("unsorted.tsv", b"time [s]\tenergy [TeV]\n0.9,0.001\n0.7,0.002\n"
                 .replace(b",", b"\t"), None, id="unsorted-tsv"),
    pytest.param("counted.csv", b"# num_rows: 2\ntime [s],energy [TeV]\n0.7,0.001\n\n"
                 b"# a comment\n0.8,0.002\n", None, id="counted-with-blank-and-comment"),
]


@pytest.mark.parametrize(("name", "content", "note"), FOREIGN_OK)
def test_acceptable_file_is_read(name, content, note, tmp_path, cli):
    path = tmp_path / name
    path.write_bytes(content)
    out = cli("events", str(path), "--json").ok()
    summary = json.loads(out.stdout)
    assert summary["num_events"] == 2
    if note:
        assert any(note in n for n in summary["notes"]), summary["notes"]


# ----------------------------------------------------------------------------------------------
# writing: atomic


class _HalfWriter:
    """A file handle whose first write stores half its data, then fails as a full disk."""

    def __init__(self, fh):
        self._fh = fh

    def write(self, data):
        self._fh.write(data[: len(data) // 2])
        raise OSError(28, "No space left on device")

    def __getattr__(self, name):
        return getattr(self._fh, name)


@pytest.mark.parametrize("failure", ["mid-write", "fsync"])
@pytest.mark.parametrize("name", ["old.csv", "old.csv.gz", "old.fits", "old.fits.gz"])
def test_failed_overwrite_keeps_the_old_file(name, failure, tmp_path, monkeypatch):
    """A write that fails part-way (the data rows, after the metadata was written) or at the
    end (``fsync``, where a full disk shows) leaves the old file byte-identical and no
    temporary file; on main the old file was already truncated when the write began."""
    old = write_events(EventList(np.array([1.0, 2.0]), np.array([0.5, 0.6])), tmp_path / name)
    before = snapshot(tmp_path)
    new = EventList(np.arange(1000.0), np.full(1000, 0.5))

    def fail(*args, **kwargs):
        raise OSError(28, "No space left on device")

    if failure == "fsync":
        monkeypatch.setattr(os, "fsync", fail)
    else:
        from bayeslag._internal import jsonio

        @contextlib.contextmanager
        def half_writing(path, mode="w"):
            with jsonio.atomic_open(path, mode) as fh:
                yield _HalfWriter(fh)

        monkeypatch.setattr("bayeslag.events.csvio.atomic_open", half_writing)
        monkeypatch.setattr("bayeslag.events.fits.atomic_open", half_writing)
    with pytest.raises(OSError, match="No space") as info:
        write_events(new, old, overwrite=True)
    assert info.value.errno == 28
    monkeypatch.undo()
    assert_unchanged(before, tmp_path)
    assert sorted(os.listdir(tmp_path)) == [name]
    write_events(new, old, overwrite=True)
    assert len(read_events(old)) == 1000
    assert sorted(os.listdir(tmp_path)) == [name]


@pytest.mark.parametrize("name", ["x.csv", "x.fits"])
def test_existing_file_is_refused_without_overwrite(name, tmp_path):
    old = write_events(EventList(np.array([1.0]), np.array([0.5])), tmp_path / name)
    before = snapshot(tmp_path)
    with pytest.raises(FileExistsError, match=name):
        write_events(EventList(np.array([2.0]), np.array([0.6])), old)
    assert_unchanged(before, tmp_path)


# ----------------------------------------------------------------------------------------------
# properties

_TOKENS = st.sampled_from(["time [s]", "energy [TeV]", "t", "E [GeV]", "energy [furlong]",
                           "mask", "weight", "realization", "ra [deg]", "dec [deg]", "0", "1",
                           "-1", "0.5", "1e308", "1e-320", "nan", "inf", "abc", "", "true",
                           '"1"', "# num_rows: 2", "# mjdref: 1", "# note: \"x\"", "[", "]"])
_LINES = st.lists(st.lists(_TOKENS, max_size=5).map(",".join), max_size=8)
_TEXT_FILES = st.tuples(_LINES, st.sampled_from(["\n", "\r\n", "\r"]), st.booleans()).map(
    lambda t: (t[1].join(t[0]) + (t[1] if t[2] else "")).encode())
_ANY_CONTENT = st.one_of(st.binary(max_size=300), st.text(max_size=300).map(str.encode),
                         _TEXT_FILES, _TEXT_FILES.map(gzip.compress))


def _check_valid(lst: EventList) -> None:
    assert len(lst) >= 1 and lst.num_events >= 1
    assert np.all(np.isfinite(lst.time)) and np.all(np.isfinite(lst.energy))
    assert np.all(lst.energy > 0)


@PROPERTY
@given(content=_ANY_CONTENT)
def test_any_bytes_in_a_csv_give_a_list_or_an_event_list_error(content):
    """Arbitrary bytes, text and CSV-like token soup (any line ends, gzipped or not): the
    reader returns a valid list or raises EventListError naming the file, never another
    exception (the energy-unit warning is allowed)."""
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "fuzz.csv"
        path.write_bytes(content)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", EnergyUnitWarning)
            try:
                lst = read_events(path)
            except EventListError as exc:
                assert str(path) in str(exc) and "\n" not in str(exc)
            else:
                _check_valid(lst)


@PROPERTY
@given(content=st.binary(max_size=6000), cut=st.integers(9, 6000))
def test_any_bytes_in_a_fits_give_a_list_or_an_event_list_error(content, cut):
    """Arbitrary bytes after the FITS signature, or a written FITS file with bytes
    overwritten from an offset: a valid list or EventListError, nothing else."""
    with tempfile.TemporaryDirectory() as tmp:
        src = write_events(EventList(np.array([0.7, 0.8]), np.array([0.001, 0.002])),
                           Path(tmp) / "src.fits")
        data = src.read_bytes()
        path = Path(tmp) / "fuzz.fits"
        for blob in (b"SIMPLE  =" + content, data[:cut] + content[: max(0, len(data) - cut)]):
            path.write_bytes(blob)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", EnergyUnitWarning)
                try:
                    lst = read_events(path)
                except EventListError as exc:
                    assert str(path) in str(exc)
                else:
                    _check_valid(lst)


_FINITE = st.floats(allow_nan=False, allow_infinity=False)
_POSITIVE = st.floats(min_value=5e-324, max_value=1.7e308, allow_nan=False,
                      allow_infinity=False)


@st.composite
def _event_lists(draw) -> EventList:
    n = draw(st.integers(1, 12))
    time = draw(hnp.arrays(np.float64, n, elements=_FINITE))
    energy = draw(hnp.arrays(np.float64, n, elements=_POSITIVE))
    mask = weight = realization = None
    if draw(st.booleans()):
        mask = draw(hnp.arrays(np.bool_, n))
        mask[draw(st.integers(0, n - 1))] = True  # at least one event
    if draw(st.booleans()):
        weight = draw(hnp.arrays(np.float64, n, elements=_FINITE))
    if draw(st.booleans()):
        realization = draw(hnp.arrays(np.int64, n, elements=st.integers(0, 2**31)))
    meta = EventMeta(source=draw(st.sampled_from(["", "GRB 090510", "a'b\"c" * 30])),
                     mjdref=draw(st.none() | st.floats(0, 1e5)),
                     timeref_s=draw(st.floats(-1e15, 1e15)),
                     notes=tuple(draw(st.lists(st.text(max_size=90), max_size=2))))
    return EventList(time=time, energy=energy, mask=mask, weight=weight,
                     realization=realization, meta=meta)


@PROPERTY
@given(events=_event_lists())
def test_random_lists_round_trip_bit_for_bit(events):
    """Reference: the list itself; every float64 column comes back with the same bits (and
    the optional columns and metadata) from CSV, CSV.gz and FITS."""
    with tempfile.TemporaryDirectory() as tmp, warnings.catch_warnings():
        warnings.simplefilter("ignore", EnergyUnitWarning)
        for name in ("a.csv", "a.csv.gz", "a.fits"):
            back = read_events(write_events(events, Path(tmp) / name))
            for col in ("time", "energy", "weight", "mask", "realization"):
                x, y = getattr(events, col), getattr(back, col)
                if x is None:
                    assert y is None, (name, col)
                    continue
                assert x.dtype == y.dtype, (name, col)
                if x.dtype == np.float64:
                    np.testing.assert_array_equal(x.view(np.int64), y.view(np.int64),
                                                  err_msg=f"{name} {col}")
                else:
                    np.testing.assert_array_equal(x, y, err_msg=f"{name} {col}")
            for key in ("source", "mjdref", "timeref_s", "notes"):
                assert getattr(back.meta, key) == getattr(events.meta, key), (name, key)
        assert sorted(os.listdir(tmp)) == ["a.csv", "a.csv.gz", "a.fits"]  # no temporary file


@PROPERTY
@given(events=_event_lists(), data=st.data())
def test_every_truncation_of_a_written_csv_is_refused(events, data):
    """Any byte offset short of the full file, plain or gzipped: EventListError."""
    with tempfile.TemporaryDirectory() as tmp:
        for name in ("a.csv", "a.csv.gz"):
            full = write_events(events, Path(tmp) / name).read_bytes()
            cut = data.draw(st.integers(0, len(full) - 1), label=f"cut of {name}")
            path = Path(tmp) / f"cut-{name}"
            path.write_bytes(full[:cut])
            with pytest.raises(EventListError, match=r"cut-a\.csv"):
                read_events(path)
