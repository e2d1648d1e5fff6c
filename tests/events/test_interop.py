"""Tests of the gammapy and astropy interoperability of bayeslag.events (issue 16).

* Files written by :func:`write_events` open with ``gammapy.data.EventList.read`` and astropy's
  ``Table.read`` (the GADF columns and keywords), and read back bit for bit with bayeslag's own
  reader, placeholders included; files of the old writer (no GADF keywords) still read.
* :meth:`EventList.to_table` / :meth:`~EventList.from_table` and :meth:`EventList.to_gammapy` /
  :meth:`~EventList.from_gammapy` round trips, unit conversions and errors.
* A real H.E.S.S. DL3 DR1 run of PKS 2155-304 read with gammapy and converted equals bayeslag's
  own DL3 reader on the same file (skipped when the data folder is absent). This work made use
  of data from the H.E.S.S. DL3 public test data release 1 (HESS DL3 DR1, H.E.S.S.
  collaboration, 2018).

Expected values are fixed by construction (the lists written), by the GADF specification
(keywords and column units) or by the independent reader (gammapy, astropy, bayeslag's own).
"""

from __future__ import annotations

import warnings

import astropy.units as u
import numpy as np
import pytest
from astropy.io import fits
from astropy.table import Column, MaskedColumn, QTable, Table
from astropy.time import Time
from gammapy.data import EventList as GammapyEventList

from bayeslag.events import (
    EnergyUnitWarning,
    EventList,
    EventListError,
    EventMeta,
    read_events,
    write_events,
)
from bayeslag.events.gadf import PLACEHOLDER_KEY

# Fermi MET reference, as written in FT1 headers and H.E.S.S. DL3 DR1 files.
MJDREFI, MJDREFF = 51910, 7.428703703703703e-4

#: The mandatory header keywords the issue lists (GADF EVENTS + time + sky conventions).
REQUIRED_KEYWORDS = ("HDUCLASS", "HDUDOC", "HDUVERS", "HDUCLAS1", "OBS_ID", "TSTART", "TSTOP",
                     "ONTIME", "LIVETIME", "DEADC", "MJDREFI", "MJDREFF", "TIMEUNIT", "TIMESYS",
                     "TIMEREF", "EQUINOX", "RADECSYS", "RA_PNT", "DEC_PNT", "RA_OBJ", "DEC_OBJ",
                     "ORIGIN", "TELESCOP", "INSTRUME", "CREATOR")
#: astropy Time keeps a day fraction in one float64 (2^-53 day = 1e-11 s): the resolution of
#: times that pass through a gammapy EventList
TIME_ATOL_S = 2e-11


def _simulated_like(num: int = 40, seed: int = 0) -> EventList:
    """A list as `bayeslag simulate` makes it: times from the window's zero, no directions,
    no epoch, no time system, no source position."""
    rng = np.random.default_rng(seed)
    return EventList(time=np.sort(rng.uniform(0.0, 4500.0, num)),
                     energy=rng.uniform(0.25, 4.0, num),
                     meta=EventMeta(source="pks2155_hess2006", instrument="H.E.S.S.",
                                    origin="simulated",
                                    notes=("simulated 40 events", "realisation 0 of 1")))


def _full_list(num: int = 30, seed: int = 1) -> EventList:
    rng = np.random.default_rng(seed)
    return EventList(
        time=rng.uniform(-100.0, 1000.0, num),
        energy=rng.lognormal(0.0, 1.0, num),
        mask=rng.random(num) > 0.2,
        weight=rng.random(num),
        realization=rng.integers(0, 4, num),
        ra=rng.uniform(0.0, 360.0, num),
        dec=rng.uniform(-90.0, 90.0, num),
        meta=EventMeta(source="PKS 2155-304", instrument="sim", mjdref=MJDREFI + MJDREFF,
                       timesys="TT", timeref_s=0.0, ra_obj=329.71666666667,
                       dec_obj=-30.225555555556, origin="simulated", obs_id=7,
                       notes=("dropped 3 events with NaN energy", "x" * 150 + " 'q'  ")),
    )


def _assert_same(a: EventList, b: EventList, *, time_atol: float = 0.0) -> None:
    """Columns bit-equal (times within ``time_atol`` where given) and the metadata equal but
    origin and units_found."""
    for name in ("time", "energy", "mask", "weight", "realization", "ra", "dec"):
        x, y = getattr(a, name), getattr(b, name)
        if x is None:
            assert y is None, name
            continue
        assert y is not None and x.dtype == y.dtype, name
        if name == "time" and time_atol:
            np.testing.assert_allclose(y, x, rtol=0.0, atol=time_atol, err_msg=name)
        elif x.dtype == np.float64:
            np.testing.assert_array_equal(y.view(np.int64), x.view(np.int64), err_msg=name)
        else:
            np.testing.assert_array_equal(y, x, err_msg=name)
    for name in ("source", "instrument", "mjdref", "timesys", "timeref_s", "ra_obj", "dec_obj",
                 "obs_id", "notes"):
        assert getattr(b.meta, name) == getattr(a.meta, name), name


# ----------------------------------------------------------------------------------------------
# files written by bayeslag, read by gammapy, astropy and bayeslag


def test_written_file_opens_in_gammapy(tmp_path):
    """Reference: the list written. gammapy reads the events; its energies (a Quantity) in TeV
    equal ours bit for bit; its times are MJDREF + TIME of the file (placeholder J2000.0 TT,
    as the list has no epoch); RA/DEC are the source position given to the writer."""
    events = _simulated_like()
    path = write_events(events, tmp_path / "sim.fits", source_ra=329.71666666667,
                        source_dec=-30.225555555556, time_range=(0.0, 4500.0))
    ev = GammapyEventList.read(path)
    assert len(ev) == len(events)
    assert ev.energy.unit == u.TeV
    np.testing.assert_array_equal(ev.energy.to_value(u.TeV), events.energy)
    assert isinstance(ev.time, Time) and ev.time.scale == "tt"
    assert ev.time_ref == Time(51544, 0.5, format="mjd", scale="tt")
    seconds = (ev.time - ev.time_ref).to_value(u.s)
    np.testing.assert_allclose(seconds, events.time, rtol=0.0, atol=TIME_ATOL_S)
    np.testing.assert_array_equal(ev.radec.ra.deg, np.full(len(events), 329.71666666667))
    np.testing.assert_array_equal(ev.radec.dec.deg, np.full(len(events), -30.225555555556))
    assert ev.table.meta["TSTART"] == 0.0 and ev.table.meta["TSTOP"] == 4500.0
    assert (ev.observation_time_stop - ev.observation_time_start).to_value(u.s) == \
        pytest.approx(4500.0, abs=1e-6)
    assert ev.observation_live_time_duration.to_value(u.s) == 4500.0
    # and back: gammapy's list converts to the list written (times to astropy Time resolution)
    back = EventList.from_gammapy(ev)
    _assert_same(read_events(path), back, time_atol=TIME_ATOL_S)


def test_written_file_with_epoch_gives_gammapy_the_true_times(tmp_path):
    """Reference: astropy Time(meta.mjdref) + t for a list with an epoch and TIMESYS (the
    epoch the list holds: one float64 MJD); with TIMEZERO 0 (the GADF case) gammapy's times are
    the true ones."""
    events = _full_list()
    path = write_events(events, tmp_path / "full.fits.gz")
    ev = GammapyEventList.read(path)
    expected = Time(events.meta.mjdref, format="mjd", scale="tt") + events.time * u.s
    np.testing.assert_allclose((ev.time - expected).to_value(u.s), 0.0, atol=TIME_ATOL_S)
    np.testing.assert_array_equal(ev.radec.ra.deg, events.ra)  # real directions, as written
    np.testing.assert_array_equal(ev.table["MASK"], events.mask)
    np.testing.assert_array_equal(ev.table["REALIZATION"], events.realization)
    assert ev.table.meta["OBS_ID"] == 7 and ev.table.meta["OBJECT"] == "PKS 2155-304"


def test_written_file_opens_with_astropy_table(tmp_path):
    """Reference: the GADF spec (EVENT_ID, TIME [s], RA/DEC [deg], ENERGY [TeV]; the mandatory
    keywords) and the list written (values bit for bit)."""
    events = _simulated_like()
    path = write_events(events, tmp_path / "sim.fits")
    table = Table.read(path, hdu="EVENTS")
    assert table.colnames[:5] == ["EVENT_ID", "TIME", "RA", "DEC", "ENERGY"]
    assert table["TIME"].unit == u.s and table["ENERGY"].unit == u.TeV
    assert table["RA"].unit == u.deg and table["DEC"].unit == u.deg
    for name in ("TIME", "RA", "DEC", "ENERGY"):  # float64 ('D', big-endian in the file)
        assert (table[name].dtype.kind, table[name].dtype.itemsize) == ("f", 8), name
    np.testing.assert_array_equal(table["EVENT_ID"], np.arange(1, len(events) + 1))
    np.testing.assert_array_equal(np.asarray(table["TIME"], dtype=np.float64).view(np.int64),
                                  events.time.view(np.int64))
    np.testing.assert_array_equal(table["ENERGY"], events.energy)
    missing = [k for k in REQUIRED_KEYWORDS if k not in table.meta]
    assert not missing
    meta = table.meta
    assert (meta["HDUCLASS"], meta["HDUCLAS1"], meta["HDUVERS"]) == ("GADF", "EVENTS", "0.3")
    assert (meta["TIMEUNIT"], meta["TIMESYS"], meta["TIMEREF"]) == ("s", "TT", "LOCAL")
    assert (meta["EQUINOX"], meta["RADECSYS"]) == (2000.0, "ICRS")
    assert meta["TELESCOP"] == "H.E.S.S." and meta["OBJECT"] == "pks2155_hess2006"
    # the list had no event directions, position, epoch, time system or run number
    assert set(meta[PLACEHOLDER_KEY].split()) == {"RA", "DEC", "RA_OBJ", "DEC_OBJ", "MJDREF",
                                                  "TIMESYS", "OBS_ID"}
    assert (meta["RA_OBJ"], meta["DEC_OBJ"], meta["RA_PNT"], meta["DEC_PNT"]) == (0, 0, 0, 0)
    assert (meta["MJDREFI"], meta["MJDREFF"], meta["OBS_ID"]) == (51544, 0.5, 0)
    comments = " ".join(meta["comments"])
    assert "placed at the source position" in comments and "J2000.0" in comments
    # first and last event time, no dead time
    assert meta["TSTART"] == events.time.min() and meta["TSTOP"] == events.time.max()
    assert meta["ONTIME"] == meta["LIVETIME"] == events.time.max() - events.time.min()
    assert meta["DEADC"] == 1.0
    # astropy's table converts like the file reads
    _assert_same(read_events(path), EventList.from_table(table))


@pytest.mark.parametrize("name", ["sim.fits", "sim.fits.gz"])
def test_read_back_bit_identical_with_placeholders(tmp_path, name):
    """Reference: the list itself. Placeholders (directions, position, epoch, TIMESYS,
    OBS_ID, instrument) read back as absent; times and energies bit for bit."""
    for events in (_simulated_like(),
                   EventList(time=np.array([-0.0, 5e-324, 1e300, -3.5]),
                             energy=np.array([1e-3, 2.0, 3.0, 40.0]),
                             mask=np.array([True, False, True, True]),
                             realization=np.array([0, 0, 1, 1]))):
        back = read_events(write_events(events, tmp_path / name, overwrite=True))
        _assert_same(events, back)
        assert back.ra is None and back.meta.ra_obj is None and back.meta.mjdref is None
        assert back.meta.instrument == events.meta.instrument
        assert dict(back.meta.units_found) == {"TIME": "s", "ENERGY": "TeV"}


def test_huge_times_leave_out_overflowing_keywords(tmp_path):
    """Reference: float64 overflow. ±1e308 event times make TSTOP - TSTART infinite: ONTIME,
    TELAPSE and LIVETIME are left out (a COMMENT says so); the times read back bit for bit."""
    events = EventList(time=np.array([-1.5e308, 1.7e308]), energy=np.array([1.0, 2.0]))
    path = write_events(events, tmp_path / "huge.fits")
    header = fits.getheader(path, "EVENTS")
    assert header["TSTART"] == -1.5e308 and header["TSTOP"] == 1.7e308
    assert "ONTIME" not in header and "LIVETIME" not in header
    assert "ONTIME left out: its value overflows float64." in str(header["COMMENT"])
    _assert_same(events, read_events(path))


def test_cuts_of_a_written_file_inside_its_longer_header_are_refused(tmp_path):
    """Reference: the FITS block structure. The GADF header takes two 2880-byte blocks; a copy
    cut anywhere, at a block boundary inside that header too, is refused as truncated."""
    path = write_events(_simulated_like(), tmp_path / "sim.fits")
    data = path.read_bytes()
    assert len(data) % 2880 == 0 and len(data) >= 4 * 2880
    cut_path = tmp_path / "cut.fits"
    for cut in (10, 3280, 5760, 6260, 8640, len(data) - 1):
        cut_path.write_bytes(data[:cut])
        with pytest.raises(EventListError, match=rf"truncated.* has {cut} bytes"):
            read_events(cut_path)


def test_real_directions_and_metadata_are_not_placeholders(tmp_path):
    """Reference: the list itself; a list with directions, position, epoch, TIMESYS and OBS_ID
    has no BLFILLED keyword and comes back with all of them."""
    events = _full_list()
    path = write_events(events, tmp_path / "full.fits")
    header = fits.getheader(path, "EVENTS")
    assert PLACEHOLDER_KEY not in header
    assert header["RA_PNT"] == events.meta.ra_obj and header["MJDREFI"] == MJDREFI
    _assert_same(events, read_events(path))


def test_old_files_without_gadf_keywords_still_read(tmp_path):
    """Reference: a file as the writer made it before issue 16 (TIME, ENERGY, MASK, WEIGHT,
    REALIZATION; HDUCLASS ... CREATOR, MJDREFI/MJDREFF, TIMESYS, TIMEUNIT, TIMEZERO, OBJECT,
    notes in HISTORY; no RA/DEC, EVENT_ID or OBS_ID), built here with astropy."""
    t = np.array([0.5, 0.75, 1.25])
    e = np.array([0.001, 0.03, 0.2])
    cols = [fits.Column(name="TIME", format="D", unit="s", array=t),
            fits.Column(name="ENERGY", format="D", unit="TeV", array=e),
            fits.Column(name="MASK", format="L", array=np.array([True, True, False])),
            fits.Column(name="REALIZATION", format="K", array=np.array([0, 1, 1]))]
    hdu = fits.BinTableHDU.from_columns(cols, name="EVENTS")
    for key, value in (("HDUCLASS", "GADF"), ("HDUDOC", "https://github.com/open-gamma-ray-"
                                                        "astro/gamma-astro-data-formats"),
                       ("HDUVERS", "0.3"), ("HDUCLAS1", "EVENTS"),
                       ("CREATOR", "bayeslag.events.write_events"), ("OBJECT", "GRB 090510"),
                       ("INSTRUME", "Fermi-LAT"), ("MJDREFI", MJDREFI), ("MJDREFF", MJDREFF),
                       ("TIMESYS", "TT"), ("TIMEUNIT", "s"), ("TIMEZERO", 263607781.971)):
        hdu.header[key] = value
    hdu.header.add_history('bayeslag-note: "an old note"|')
    path = tmp_path / "old.fits"
    fits.HDUList([fits.PrimaryHDU(), hdu]).writeto(path)
    events = read_events(path)
    np.testing.assert_array_equal(events.time, t)
    np.testing.assert_array_equal(events.energy, e)
    np.testing.assert_array_equal(events.mask, [True, True, False])
    assert events.ra is None and events.weight is None
    assert events.meta.mjdref == MJDREFI + MJDREFF and events.meta.timesys == "TT"
    assert events.meta.timeref_s == 263607781.971 and events.meta.obs_id is None
    assert events.meta.instrument == "Fermi-LAT" and events.meta.notes == ("an old note",)
    # rewritten by the new writer, it keeps all of that
    _assert_same(events, read_events(write_events(events, tmp_path / "new.fits")))


def test_timezero_is_kept_and_commented(tmp_path):
    """Reference: OGIP TIMEZERO = meta.timeref_s. bayeslag's reader and from_gammapy of
    gammapy's read give the list back (gammapy itself does not apply TIMEZERO: a COMMENT
    warns)."""
    events = EventList(time=np.array([0.25, 1.5, 2.0]), energy=np.array([0.5, 1.0, 2.0]),
                       meta=EventMeta(mjdref=54000.0, timesys="TT", timeref_s=1.0e8))
    path = write_events(events, tmp_path / "tz.fits")
    header = fits.getheader(path, "EVENTS")
    assert header["TIMEZERO"] == 1.0e8
    assert "readers that ignore it (gammapy) see times earlier" in str(header["COMMENT"])
    _assert_same(events, read_events(path))
    ev = GammapyEventList.read(path)
    np.testing.assert_allclose((ev.time - ev.time_ref).to_value(u.s), events.time, atol=1e-11)
    _assert_same(events, EventList.from_gammapy(ev), time_atol=TIME_ATOL_S)


def test_time_range_and_source_position_keywords(tmp_path):
    """Reference: the arguments. time_range sets TSTART/TSTOP/ONTIME; source_ra/source_dec set
    RA_OBJ/DEC_OBJ (read back, with a note) and every event's placeholder RA/DEC."""
    events = _simulated_like()
    path = write_events(events, tmp_path / "sim.fits", source_ra=329.5, source_dec=-30.25,
                        time_range=(-10.0, 4500.0))
    header = fits.getheader(path, "EVENTS")
    assert (header["TSTART"], header["TSTOP"], header["ONTIME"]) == (-10.0, 4500.0, 4510.0)
    assert (header["RA_OBJ"], header["DEC_OBJ"]) == (329.5, -30.25)
    assert set(header[PLACEHOLDER_KEY].split()) == {"RA", "DEC", "MJDREF", "TIMESYS", "OBS_ID"}
    data = fits.getdata(path, "EVENTS")
    assert np.all(data["RA"] == 329.5) and np.all(data["DEC"] == -30.25)
    back = read_events(path)
    assert (back.meta.ra_obj, back.meta.dec_obj) == (329.5, -30.25) and back.ra is None
    assert back.meta.notes[-1] == ("source position RA 329.5, Dec -30.25 deg set from "
                                   "source_ra/source_dec of write_events (the list has none)")
    with pytest.raises(EventListError, match=r"time_range \(0.0, 100.0\) s leaves out \d+ of "
                                             r"the 40 events"):
        write_events(events, tmp_path / "a.fits", time_range=(0.0, 100.0))
    with pytest.raises(EventListError, match="start <= stop"):
        write_events(events, tmp_path / "b.fits", time_range=(5000.0, 0.0))
    with pytest.raises(EventListError, match="FITS files only"):
        write_events(events, tmp_path / "c.csv", time_range=(0.0, 4500.0))
    with pytest.raises(EventListError, match="give both the right ascension and the decl"):
        write_events(events, tmp_path / "d.fits", source_ra=10.0)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["sim.fits"]  # nothing else written


def test_glast_instrument_written_by_bayeslag_is_not_an_ft1_file(tmp_path):
    """Reference: the list itself. TELESCOP = instrument; 'GLAST' in a bayeslag file (CREATOR)
    does not switch on the FT1 definitions or their note."""
    events = EventList(time=np.array([1.0, 2.0]), energy=np.array([1e-3, 2e-3]),
                       meta=EventMeta(instrument="GLAST", notes=("from an FT1 file",)))
    back = read_events(write_events(events, tmp_path / "lat.fits"))
    _assert_same(events, back)


def test_bayeslag_simulate_file_opens_in_gammapy(tmp_path, capsys):
    """Reference: the simulate command's own summary (60 events of GRB 090510) and bayeslag's
    reader of its file: `bayeslag simulate --out X.fits` opens with gammapy and astropy."""
    from bayeslag.cli import main

    out = tmp_path / "grb.fits"
    assert main(["simulate", "--source", "grb090510_lat", "--model", "JP", "--lag", "0",
                 "--seed", "5", "--out", str(out)]) == 0
    capsys.readouterr()
    ours = read_events(out)
    ev = GammapyEventList.read(out)
    assert len(ev) == len(ours) == 60
    np.testing.assert_array_equal(ev.energy.to_value(u.TeV), ours.energy)
    np.testing.assert_allclose((ev.time - ev.time_ref).to_value(u.s), ours.time, rtol=0.0,
                               atol=TIME_ATOL_S)
    assert len(Table.read(out)) == 60


# ----------------------------------------------------------------------------------------------
# astropy Table


def test_table_round_trip_bit_for_bit():
    """Reference: the list itself: every column and the metadata (notes included) come back;
    the table holds copies with units."""
    events = _full_list()
    table = events.to_table()
    assert isinstance(table, Table)
    assert table.colnames == ["TIME", "ENERGY", "MASK", "WEIGHT", "REALIZATION", "RA", "DEC"]
    assert table["TIME"].unit == u.s and table["ENERGY"].unit == u.TeV
    assert table["RA"].unit == u.deg and table["MASK"].unit is None
    assert table.meta["OBJECT"] == "PKS 2155-304" and table.meta["TIMEZERO"] == 0.0
    assert table.meta["EXTNAME"] == "EVENTS"  # the HDU name of Table.write
    table["TIME"][0] = -1.0  # a copy: the frozen list is not touched
    assert events.time[0] != -1.0
    table["TIME"][0] = events.time[0]
    back = EventList.from_table(table, origin="mem")
    _assert_same(events, back)
    assert back.meta.origin == "mem"
    assert dict(back.meta.units_found)["ENERGY"] == "TeV"


def test_table_write_then_read_events(tmp_path):
    """Reference: the list itself; astropy's own FITS writer of to_table() makes a file that
    bayeslag's reader reads back bit for bit (the notes through HISTORY)."""
    events = _full_list()
    path = tmp_path / "astropy.fits"
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no astropy warning about the meta
        events.to_table().write(path, format="fits")
    _assert_same(events, read_events(path))


@pytest.mark.parametrize(("unit", "divisor"), [("GeV", 1e3), ("MeV", 1e6), ("TeV", 1.0)])
def test_from_table_converts_energy_units(unit, divisor):
    """Reference: 1 TeV = 1e3 GeV = 1e6 MeV, applied as an exact division (correct rounding);
    QTable and Table alike; names matched case-insensitively; time in ms / 1000."""
    e = np.array([250.0, 1000.0, 31000.0, 0.7])
    t = np.array([1500.0, -20.0, 0.0, 3.0])
    for cls in (Table, QTable):
        table = cls({"time": t * u.ms, "Energy": e * u.Unit(unit)})
        events = EventList.from_table(table)
        np.testing.assert_array_equal(events.energy, e / divisor)
        np.testing.assert_array_equal(events.time, t / 1000.0)
        assert dict(events.meta.units_found) == {"time": "ms", "Energy": unit}


def test_from_table_without_time_unit_reads_seconds_with_a_note():
    """Reference: the FITS/OGIP default (s) for a TIME without unit, stated in a note, as for
    a file; energy_unit= gives a missing energy unit."""
    events = EventList.from_table(Table({"TIME": [1.0, 2.0], "ENERGY": [3.0, 4.0]}),
                                  energy_unit="GeV")
    np.testing.assert_array_equal(events.energy, [3e-3, 4e-3])
    assert "TIME has no TUNIT/TIMEUNIT; read in s (the FITS/OGIP default)" in events.meta.notes


@pytest.mark.parametrize(("table", "message"), [
    (Table({"ENERGY": [1.0] * u.TeV}), "missing required column TIME"),
    (Table({"TIME": [1.0] * u.s}), "missing required column ENERGY"),
    (Table({"TIME": [1.0] * u.s, "ENERGY": [1.0] * u.s}), r"unit 's' is not a unit of energy"),
    (Table({"TIME": [1.0] * u.TeV, "ENERGY": [1.0] * u.TeV}), r"'TeV' is not a unit of time"),
    (Table({"TIME": [1.0] * u.s, "ENERGY": [1.0]}), "no unit for this column: the table gives"),
    (Table({"TIME": [1.0] * u.s, "ENERGY": [1.0] * u.TeV, "RA": [1.0] * u.m,
            "DEC": [1.0] * u.deg}), "is not a unit of angle"),
    (Table({"TIME": [1.0] * u.s,
            "ENERGY": Column([1.0], unit=u.Unit("bananas", parse_strict="silent"))}),
     "unknown unit 'bananas'"),
    (Table({"TIME": Time([51544.0], format="mjd"), "ENERGY": [1.0] * u.TeV}),
     "is an astropy Time column"),
    (Table({"TIME": MaskedColumn([1.0, 2.0], mask=[False, True], unit="s"),
            "ENERGY": [1.0, 2.0] * u.TeV}), "1 masked"),
    (Table({"TIME": [1.0] * u.s, "ENERGY": [1.0] * u.TeV, "energy": [2.0] * u.TeV}),
     "two columns named ENERGY"),
    (Table({"TIME": [[1.0, 2.0]] * u.s, "ENERGY": [1.0] * u.TeV}), "one value per event"),
    (Table({"TIME": ["a"], "ENERGY": [1.0] * u.TeV}), "expected numbers"),
    (Table({"TIME": [1.0, 2.0] * u.s, "ENERGY": [1.0, np.nan] * u.TeV}), "1 event with NaN energy"),
    (Table({"TIME": [1.0] * u.s, "ENERGY": [-1.0] * u.TeV}), "zero or negative energy"),
    ({"TIME": [1.0], "ENERGY": [1.0]}, "expected an astropy Table"),
])
def test_from_table_errors(table, message):
    """Each bad table is an EventListError naming what is wrong."""
    with pytest.raises(EventListError, match=message):
        EventList.from_table(table)


def test_from_table_drop_and_energy_warning():
    """Reference: on_bad='drop' counts what it drops; the energy sanity warning fires for TeV
    labels on MeV-sized values, as for files."""
    table = Table({"TIME": [1.0, 2.0, 3.0] * u.s, "ENERGY": [1.0, np.nan, 2.0] * u.TeV})
    events = EventList.from_table(table, on_bad="drop")
    np.testing.assert_array_equal(events.time, [1.0, 3.0])
    assert events.meta.notes == ("dropped 1 event with NaN energy",)
    with pytest.warns(EnergyUnitWarning, match="median energy"):
        EventList.from_table(Table({"TIME": [1.0] * u.s, "ENERGY": [5e4] * u.TeV}))


# ----------------------------------------------------------------------------------------------
# gammapy


def test_gammapy_round_trip():
    """Reference: the list itself and astropy Time(meta.mjdref) + t: to_gammapy holds the true
    times, ENERGY in TeV and the directions; from_gammapy gives the list back (energies and
    directions bit for bit, times to astropy Time resolution)."""
    events = _full_list()
    ev = events.to_gammapy()
    assert isinstance(ev, GammapyEventList) and len(ev) == len(events)
    np.testing.assert_array_equal(ev.energy.to_value(u.TeV), events.energy)
    expected = Time(events.meta.mjdref, format="mjd", scale="tt") + events.time * u.s
    np.testing.assert_allclose((ev.time - expected).to_value(u.s), 0.0, atol=TIME_ATOL_S)
    np.testing.assert_array_equal(ev.radec.ra.deg, events.ra)
    assert ev.table.meta["OBS_ID"] == 7 and "TIMEZERO" not in ev.table.meta
    back = EventList.from_gammapy(ev)
    _assert_same(events, back, time_atol=TIME_ATOL_S)


def test_gammapy_round_trip_of_a_simulated_list_keeps_its_placeholders_out():
    """Reference: the list itself: gammapy needs RA/DEC and an epoch, so the list's lack of
    them goes as placeholders (named in BLFILLED) and comes back as absence."""
    events = _simulated_like()
    ev = events.to_gammapy()
    assert set(ev.table.meta[PLACEHOLDER_KEY].split()) >= {"RA", "DEC", "MJDREF"}
    assert np.all(ev.radec.ra.deg == 0.0) and ev.time_ref.mjd == 51544.5
    back = EventList.from_gammapy(ev)
    _assert_same(events, back, time_atol=TIME_ATOL_S)
    assert back.ra is None and back.meta.mjdref is None and back.meta.timesys == ""


def test_to_gammapy_applies_timeref_and_gammapy_writer_file_reads(tmp_path):
    """Reference: MJDREF + timeref_s + t (the true times; gammapy has no TIMEZERO). gammapy's
    own writer then makes a file that bayeslag reads with times since MJDREF."""
    events = EventList(time=np.array([-100.0, 0.0, 250.5]), energy=np.array([0.3, 1.0, 2.0]),
                       meta=EventMeta(source="PKS 2155-304", mjdref=MJDREFI + MJDREFF,
                                      timesys="TT", timeref_s=175897474.25))
    ev = events.to_gammapy()
    t0 = Time(MJDREFI + MJDREFF, format="mjd", scale="tt")
    np.testing.assert_allclose((ev.time - t0).to_value(u.s), events.time + 175897474.25,
                               rtol=0.0, atol=1e-7)
    assert ev.table.meta["TSTART"] == 175897474.25 - 100.0
    back = EventList.from_gammapy(ev)
    assert back.meta.timeref_s == 0.0
    np.testing.assert_array_equal(back.time, events.time + 175897474.25)  # exact: 1e8 s
    path = tmp_path / "by-gammapy.fits"
    fits.HDUList([fits.PrimaryHDU(), ev.to_table_hdu()]).writeto(path)
    read = read_events(path)
    np.testing.assert_array_equal(read.time, events.time + 175897474.25)
    np.testing.assert_array_equal(read.energy, events.energy)
    assert read.meta.source == "PKS 2155-304" and read.meta.mjdref == events.meta.mjdref


def test_gammapy_round_trip_is_exact_for_mission_times():
    """Reference: the list itself. Fermi mission times (~2.6e8 s, spacing 6e-8 s) come back
    bit for bit: the day number and the day fraction of astropy's Time are converted to
    seconds separately (their sum in days first would round away up to one spacing)."""
    rng = np.random.default_rng(3)
    events = EventList(time=2.6e8 + rng.uniform(0.0, 5000.0, 2000),
                       energy=rng.uniform(1e-4, 1e-2, 2000),
                       meta=EventMeta(mjdref=MJDREFI + MJDREFF, timesys="TT"))
    back = EventList.from_gammapy(events.to_gammapy())
    _assert_same(events, back)


def test_from_gammapy_errors():
    """Each unusable input is an EventListError naming what is wrong."""
    with pytest.raises(EventListError, match=r"expected a gammapy\.data\.EventList"):
        EventList.from_gammapy(Table({"TIME": [1.0]}))
    ev = _full_list().to_gammapy()
    for key in ("MJDREFI", "MJDREFF"):
        del ev.table.meta[key]
    with pytest.raises(EventListError, match="no MJDREFI/MJDREFF"):
        EventList.from_gammapy(ev)
    ev = _full_list().to_gammapy()
    ev.table.meta["TIMESYS"] = "GPS"
    with pytest.raises(EventListError, match="TIMESYS 'GPS' is not a time scale"):
        EventList.from_gammapy(ev)
    with pytest.raises(EventListError, match="TIMESYS 'GPS' is not a time scale"):
        EventList(time=[1.0], energy=[1.0], meta=EventMeta(timesys="GPS")).to_gammapy()


# ----------------------------------------------------------------------------------------------
# a real H.E.S.S. DL3 DR1 run


@pytest.mark.data
def test_hess_run_read_with_gammapy_equals_bayeslag_reader(hess_dir):
    """Reference: bayeslag's own DL3 reader on the same file (an independent path: astropy's
    FITS columns directly). gammapy's EventList.read + from_gammapy gives the same columns
    bit for bit (float32 energies and directions widened alike; TIME float64 at ~1.76e8 s,
    whose 3e-8 s spacing astropy Time resolves exactly) and the same metadata."""
    path = hess_dir / "hess_dl3_dr1_obs_id_033787.fits.gz"
    if not path.is_file():
        pytest.skip(f"{path} not found")
    ours = read_events(path)
    converted = EventList.from_gammapy(GammapyEventList.read(path), origin=str(path))
    _assert_same(ours, converted)
    assert converted.meta.obs_id == 33787 and converted.meta.source == "PKS 2155-304"
    assert converted.meta.units_found == ours.meta.units_found
    assert len(converted) == 7176
    # and back to gammapy: energies equal the file's, times the file's within 1 µs (EventMeta
    # keeps MJDREF as one float64 MJD, whose spacing is 0.6 µs)
    ev = ours.to_gammapy()
    original = GammapyEventList.read(path)
    np.testing.assert_array_equal(ev.energy.to_value(u.TeV), original.energy.to_value(u.TeV))
    assert np.max(np.abs((ev.time - original.time).to_value(u.s))) < 1e-6

