"""Tests of bayeslag.events: EventList, validation, readers/writers, selections, summaries.

Synthetic files are written in the tests with astropy (FITS) or as text (CSV), so each expected
value is fixed by construction. The real-data tests use the H.E.S.S. DL3 DR1 runs 33787-33801
of PKS 2155-304 (night 2006-07-29/30) found under $BAYESLAG_DATA_DIR (default: the
``shared/data`` folder beside the repository) and are skipped when the files are absent.
This work made use of data from the H.E.S.S. DL3 public test data release 1 (HESS DL3 DR1,
H.E.S.S. collaboration, 2018).
"""

from __future__ import annotations

import ast
import gzip
import json
import tempfile
import warnings
from pathlib import Path

import astropy.units as u
import numpy as np
import pytest
from astropy.coordinates import SkyCoord
from astropy.io import fits
from astropy.time import Time
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from scipy import stats

from bayeslag import events as ev
from bayeslag.events import (
    EnergyUnitWarning,
    EventList,
    EventListError,
    EventMeta,
    light_curve,
    read_dl3_runs,
    read_events,
    select_energy,
    select_on_region,
    select_time,
    summarize,
    validate,
    write_events,
)

from conftest import PACKAGE_DIR

HESS_OBS_IDS = range(33787, 33802)

# Fermi MET reference, as written in FT1 headers (MJDREFI, MJDREFF) and H.E.S.S. DL3 DR1 files.
MJDREFI, MJDREFF = 51910, 7.428703703703703e-4


def _full_list(num: int = 50, seed: int = 0) -> EventList:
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
                       timesys="TT", timeref_s=175897474.25, ra_obj=329.71666666667,
                       dec_obj=-30.225555555556, origin="simulated", obs_id=7,
                       notes=("dropped 3 events with NaN energy", "x" * 150 + " é \"q\"  ")),
    )


def _assert_same_events(a: EventList, b: EventList) -> None:
    for name in ("time", "energy", "mask", "weight", "realization", "ra", "dec"):
        x, y = getattr(a, name), getattr(b, name)
        if x is None:
            assert y is None, name
        else:
            assert x.dtype == y.dtype, name
            np.testing.assert_array_equal(x, y, err_msg=name)  # lossless: bit-equal floats
    for name in ("source", "instrument", "mjdref", "timesys", "timeref_s", "ra_obj", "dec_obj",
                 "obs_id", "notes"):
        assert getattr(a.meta, name) == getattr(b.meta, name), name


def _write_table(path: Path, columns: list[fits.Column], header: dict | None = None) -> Path:
    hdu = fits.BinTableHDU.from_columns(columns, name="EVENTS")
    for key, value in (header or {}).items():
        hdu.header[key] = value
    fits.HDUList([fits.PrimaryHDU(), hdu]).writeto(path)
    return path


# ----------------------------------------------------------------------------------------------
# layering


def test_events_module_imports_only_numpy_and_astropy():
    """Reference: the layer rule of DESIGN.md (events sits below physics: NumPy + astropy).

    The top-level imports of the package's modules are read with ``ast`` (importing bayeslag
    itself pulls in JAX through the package __init__, so sys.modules cannot tell); of bayeslag
    they may import only their siblings and ``bayeslag._internal``."""
    roots = set()
    for path in sorted((PACKAGE_DIR / "events").glob("*.py")):
        for node in ast.parse(path.read_text()).body:
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module]
            else:
                continue
            for name in names:
                if name.split(".")[0] == "bayeslag":
                    assert name.startswith(("bayeslag.events.", "bayeslag._internal.")), (
                        f"{path.name} imports {name}")
                else:
                    roots.add(name.split(".")[0])
    third_party = roots - {"__future__", "csv", "gzip", "io", "json", "math", "os", "re",
                           "warnings", "collections", "dataclasses", "pathlib", "typing"}
    assert third_party == {"numpy", "astropy"}


# ----------------------------------------------------------------------------------------------
# the container


def test_eventlist_converts_ints_and_keeps_caller_arrays_writable():
    """Reference: the interface contract (float64 inside, frozen container, no side effects)."""
    t = np.arange(5)
    e = np.array([1, 2, 3, 4, 5], dtype=np.int32)
    events = EventList(t, e, mask=np.array([1, 1, 0, 1, 0]), realization=[0, 0, 1, 1, 1])
    assert events.time.dtype == np.float64 and events.energy.dtype == np.float64
    assert events.mask.dtype == np.bool_ and events.realization.dtype == np.int64
    assert len(events) == 5 and events.num_events == 3 and events.num_realizations == 2
    with pytest.raises(ValueError):
        events.time[0] = 1.0
    f = np.linspace(1.0, 2.0, 5)
    EventList(f, f)
    f[0] = 7.0  # the caller's array stays writable
    with pytest.raises(AttributeError):
        events.time = f  # type: ignore[misc]


@pytest.mark.parametrize(("kwargs", "column", "text"), [
    ({"time": np.zeros(3), "energy": np.ones(4)}, "energy", "has 4 entries but 'time' has 3"),
    ({"time": np.zeros((2, 2)), "energy": np.ones(4)}, "time", "1-D"),
    ({"time": np.array(["a"]), "energy": np.ones(1)}, "time", "real numbers"),
    ({"time": np.zeros(2), "energy": np.ones(2), "mask": [0, 2]}, "mask", "booleans"),
    ({"time": np.zeros(2), "energy": np.ones(2), "weight": [1.0]}, "weight", "has 1 entries"),
    ({"time": np.zeros(2), "energy": np.ones(2), "realization": [0, -1]}, "realization",
     "negative"),
    ({"time": np.zeros(2), "energy": np.ones(2), "realization": [0.5, 1]}, "realization",
     "non-integer"),
    ({"time": np.zeros(2), "energy": np.ones(2), "ra": [1.0, 2.0]}, "dec", "both"),
])
def test_eventlist_structural_errors(kwargs, column, text):
    """Reference: the constructor's contract (1-D, equal lengths, dtypes); one case per kind."""
    with pytest.raises(EventListError, match=text) as info:
        EventList(**kwargs)
    assert info.value.column == column
    assert f"column '{column}'" in str(info.value)


def test_eventmeta_rejects_bad_fields():
    """Reference: EventMeta field types (numbers finite, notes a sequence of strings)."""
    with pytest.raises(EventListError, match="meta field 'mjdref'"):
        EventMeta(mjdref=float("nan"))
    with pytest.raises(EventListError, match="meta field 'notes'"):
        EventMeta(notes="one string")  # type: ignore[arg-type]
    with pytest.raises(EventListError, match="meta field 'obs_id'"):
        EventMeta(obs_id=1.5)  # type: ignore[arg-type]
    assert hash(EventMeta(notes=["a"])) == hash(EventMeta(notes=("a",)))


def test_selected_and_split_realizations():
    """Reference: counting by hand on a 6-row list with a mask and three realisations."""
    events = EventList(time=np.arange(6.0), energy=np.arange(1.0, 7.0),
                       mask=[True, False, True, True, False, True],
                       realization=[2, 0, 2, 1, 0, 0])
    sel = events.selected()
    np.testing.assert_array_equal(sel.time, [0.0, 2.0, 3.0, 5.0])
    assert sel.mask is None and sel.num_events == 4
    assert sel.meta.notes[-1] == "selected 4 mask-True rows of 6 (dropped 2 padding rows)"
    parts = events.split_realizations()
    assert [int(p.realization[0]) for p in parts] == [0, 1, 2]
    np.testing.assert_array_equal(parts[0].time, [1.0, 4.0, 5.0])
    np.testing.assert_array_equal(parts[0].mask, [False, False, True])
    assert [p.num_events for p in parts] == [1, 1, 2]
    assert "realization 0 (3 rows) split from 3 realizations" in parts[0].meta.notes
    single = EventList(np.zeros(2), np.ones(2))
    assert single.split_realizations() == [single] and single.selected() is single


# ----------------------------------------------------------------------------------------------
# round trips


@pytest.mark.parametrize("name", ["events.fits", "events.fits.gz", "events.csv", "events.tsv",
                                  "events.csv.gz"])
def test_round_trip_lossless(tmp_path, name):
    """Reference: the list itself; float64 must come back bit-identical (FITS 'D' columns,
    CSV '%.17g', which round-trips every float64), with mask, weight, realization, RA/DEC,
    the metadata and the notes (non-ASCII, quotes, trailing spaces, >72 characters)."""
    events = _full_list()
    path = write_events(events, tmp_path / name)
    back = read_events(path)
    _assert_same_events(events, back)
    assert back.meta.origin == str(path)
    assert dict(back.meta.units_found)[("TIME" if "fits" in name else "time [s]")] == "s"
    with pytest.raises(FileExistsError, match="overwrite=True"):
        write_events(events, path)
    write_events(events, path, overwrite=True)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    time=hnp.arrays(np.float64, st.integers(1, 20),
                    elements=st.floats(allow_nan=False, allow_infinity=False)),
    data=st.data(),
)
def test_round_trip_property(time, data):
    """Reference: the input; any finite float64 time (subnormals, ±1e308, -0.0) and energies
    inside the no-warning band survive FITS and CSV bit-for-bit."""
    energy = data.draw(hnp.arrays(np.float64, time.shape,
                                  elements=st.floats(min_value=1e-4, max_value=1e2)))
    events = EventList(time=time, energy=energy, meta=EventMeta(mjdref=53945.123456789012))
    with tempfile.TemporaryDirectory() as tmp:
        for name in ("a.fits", "a.csv"):
            back = read_events(write_events(events, Path(tmp) / name))
            np.testing.assert_array_equal(back.time.view(np.int64), time.view(np.int64))
            np.testing.assert_array_equal(back.energy, energy)
            assert back.meta.mjdref == events.meta.mjdref


# ----------------------------------------------------------------------------------------------
# CSV units


def test_csv_header_units_mev(tmp_path):
    """Reference: 1 TeV = 1e6 MeV; energies are divided by the exact integer 1e6 (correctly
    rounded), times in s kept as written; '# key: value' lines fill the metadata."""
    path = tmp_path / "fermi.csv"
    path.write_text("# source: GRB 090510\n# mjdref: 51910.00074287037\n# timesys: TT\n"
                    "time [s],energy [MeV]\n0.5,100\n0.83,31000\n1.25,350.5\n")
    events = read_events(path)
    np.testing.assert_array_equal(events.time, [0.5, 0.83, 1.25])
    np.testing.assert_array_equal(events.energy, np.array([100.0, 31000.0, 350.5]) / 1e6)
    assert events.meta.source == "GRB 090510" and events.meta.timesys == "TT"
    assert events.meta.mjdref == 51910.00074287037
    assert dict(events.meta.units_found) == {"time [s]": "s", "energy [MeV]": "MeV"}


def test_csv_header_units_ms_gev_case_insensitive(tmp_path):
    """Reference: 1 s = 1000 ms, 1 TeV = 1000 GeV; names matched case-insensitively (T, E)."""
    path = tmp_path / "x.csv"
    path.write_text("T [ms],E [GeV],Weight\n1500,250,0.5\n-20,1000,1\n")
    events = read_events(path)
    np.testing.assert_array_equal(events.time, np.array([1500.0, -20.0]) / 1000)
    np.testing.assert_array_equal(events.energy, np.array([250.0, 1000.0]) / 1000)
    np.testing.assert_array_equal(events.weight, [0.5, 1.0])


def test_csv_units_from_options(tmp_path):
    """Reference: the options stand in for missing header units (1 min = 60 s, GeV → /1000);
    a note records that the unit came from an option."""
    path = tmp_path / "x.csv"
    path.write_text("time,energy\n1,500\n2,2000\n")
    events = read_events(path, time_unit="min", energy_unit=u.GeV)
    np.testing.assert_array_equal(events.time, [60.0, 120.0])
    np.testing.assert_array_equal(events.energy, [0.5, 2.0])
    assert any("time_unit option" in n for n in events.meta.notes)


def test_csv_missing_unit_is_an_error(tmp_path):
    """Reference: house rule 'do not assume a unit'; the message names the column/option."""
    path = tmp_path / "x.csv"
    path.write_text("time [s],energy\n1,500\n")
    with pytest.raises(EventListError, match=r"no unit for this column.*energy_unit") as info:
        read_events(path)
    assert str(path) in str(info.value) and "column 'energy'" in str(info.value)


def test_csv_conflicting_unit_and_option(tmp_path):
    """Reference: a header unit that contradicts the option is an error, an equal one is not."""
    path = tmp_path / "x.csv"
    path.write_text("time [s],energy [GeV]\n1,500\n")
    with pytest.raises(EventListError, match="'GeV' but energy_unit='MeV'"):
        read_events(path, energy_unit="MeV")
    assert read_events(path, energy_unit="GeV").energy[0] == 0.5


@pytest.mark.parametrize(("header", "column", "text"), [
    ("time [s],energy [bananas]", "energy [bananas]", "unknown unit 'bananas'"),
    ("time [s],energy [m]", "energy [m]", "not a unit of energy"),
    ("time [TeV],energy [TeV]", "time [TeV]", "not a unit of time"),
])
def test_csv_unknown_or_wrong_unit(tmp_path, header, column, text):
    """Reference: astropy.units cannot parse 'bananas'; m and TeV are not energy/time."""
    path = tmp_path / "x.csv"
    path.write_text(f"{header}\n1,2\n")
    with pytest.raises(EventListError, match=text) as info:
        read_events(path)
    assert info.value.column == column and info.value.path == str(path)


def test_csv_missing_column_and_bad_values(tmp_path):
    """Reference: the files as written; errors name the file, the column and the line."""
    path = tmp_path / "x.csv"
    path.write_text("time [s],weight\n1,1\n")
    with pytest.raises(EventListError, match="missing required column 'energy'"):
        read_events(path)
    path.write_text("time [s],energy [TeV]\n1,2\n3,abc\n")
    with pytest.raises(EventListError, match="line 3: cannot read 'abc'") as info:
        read_events(path)
    assert info.value.column == "energy [TeV]"
    path.write_text("time [s],energy [TeV]\n1,2\n3\n")
    with pytest.raises(EventListError, match="line 3 has 1 fields"):
        read_events(path)
    path.write_text("# mjdref: yesterday\ntime [s],energy [TeV]\n1,2\n")
    with pytest.raises(EventListError, match=r"mjdref: yesterday.*expected a finite number"):
        read_events(path)


def test_csv_realization_mask_columns(tmp_path):
    """Reference: the file as written (mask as 0/1 and true/false; realisation indices)."""
    path = tmp_path / "sim.csv"
    path.write_text("time [s],energy [TeV],mask,realization,extra\n"
                    "1,1,1,0,9\n2,2,false,0,9\n3,3,true,1,9\n")
    events = read_events(path)
    np.testing.assert_array_equal(events.mask, [True, False, True])
    np.testing.assert_array_equal(events.realization, [0, 0, 1])
    assert events.num_events == 2 and len(events.split_realizations()) == 2
    assert "ignored column(s) 'extra'" in events.meta.notes


# ----------------------------------------------------------------------------------------------
# FITS: FT1 and DL3-like files written here


def test_ft1_like_file(tmp_path):
    """Reference: the Fermi-LAT FT1 definition (ENERGY in MeV, TIME in MET s since MJDREFI=51910,
    MJDREFF=7.428703703703703e-4, TT): 100 MeV = 1e-4 TeV, 31 GeV = 0.031 TeV."""
    met = np.array([263607781.97, 263607782.5, 263607790.0])
    mev = np.array([100.0, 31000.0, 3500.0])
    path = _write_table(tmp_path / "ft1.fits", [
        fits.Column(name="ENERGY", format="E", unit="MeV", array=mev),
        fits.Column(name="RA", format="E", unit="deg", array=[333.55, 333.5, 333.6]),
        fits.Column(name="DEC", format="E", unit="deg", array=[-26.58, -26.6, -26.5]),
        fits.Column(name="TIME", format="D", unit="s", array=met),
    ], {"TELESCOP": "GLAST", "INSTRUME": "LAT", "MJDREFI": MJDREFI, "MJDREFF": MJDREFF,
        "TIMESYS": "TT", "TIMEUNIT": "s", "OBJECT": "GRB 090510"})
    events = read_events(path)
    np.testing.assert_array_equal(events.time, met)
    np.testing.assert_array_equal(events.energy, mev.astype(np.float32).astype(np.float64) / 1e6)
    assert events.meta.mjdref == MJDREFI + MJDREFF and events.meta.timesys == "TT"
    assert events.meta.instrument == "LAT" and events.meta.source == "GRB 090510"
    assert events.meta.units_found[1] == ("ENERGY", "MeV")
    assert events.meta.notes[0] == "Fermi-LAT FT1 file (TELESCOP = 'GLAST')"
    np.testing.assert_allclose(events.ra, [333.55, 333.5, 333.6], rtol=1e-7)  # float32 column


def test_ft1_defaults_without_keywords(tmp_path):
    """Reference: the FT1 definition fixes ENERGY [MeV] and the MET reference (51910 +
    7.428703703703703e-4 TT); the reader uses them only for TELESCOP='GLAST', with notes."""
    path = _write_table(tmp_path / "ft1.fit", [
        fits.Column(name="TIME", format="D", array=[1.0, 2.0]),
        fits.Column(name="ENERGY", format="D", array=[1000.0, 2000.0]),
    ], {"TELESCOP": "GLAST"})
    events = read_events(path)
    np.testing.assert_array_equal(events.energy, [1e-3, 2e-3])
    assert events.meta.mjdref == ev.FERMI_MJDREF and events.meta.timesys == "TT"
    assert any("MeV (the Fermi-LAT FT1 definition)" in n for n in events.meta.notes)
    assert any("TIMEUNIT" in n for n in events.meta.notes)


def test_dl3_like_file_energy_in_gev(tmp_path):
    """Reference: 1 TeV = 1000 GeV; GADF header keywords (MJDREF as one keyword, RA_OBJ,
    DEC_OBJ, OBS_ID, TIMEZERO) land in meta; TIME [ms] is converted to s."""
    path = _write_table(tmp_path / "dl3.fits", [
        fits.Column(name="EVENT_ID", format="K", array=[1, 2, 3]),
        fits.Column(name="TIME", format="D", unit="ms", array=[1000.0, 2500.0, 4000.0]),
        fits.Column(name="RA", format="D", unit="deg", array=[329.7, 329.8, 330.0]),
        fits.Column(name="DEC", format="D", unit="deg", array=[-30.2, -30.3, -30.0]),
        fits.Column(name="ENERGY", format="D", unit="GeV", array=[300.0, 1000.0, 12500.0]),
    ], {"HDUCLAS1": "EVENTS", "MJDREF": 53945.5, "TIMESYS": "TT", "OBJECT": "PKS 2155-304",
        "TELESCOP": "HESS", "RA_OBJ": 329.71666666667, "DEC_OBJ": -30.225555555556,
        "OBS_ID": 12345, "TIMEZERO": 2000.0})
    events = read_events(path)
    np.testing.assert_array_equal(events.energy, [0.3, 1.0, 12.5])
    np.testing.assert_array_equal(events.time, [1.0, 2.5, 4.0])
    m = events.meta
    assert (m.mjdref, m.obs_id, m.ra_obj, m.dec_obj) == (53945.5, 12345, 329.71666666667,
                                                          -30.225555555556)
    assert m.timeref_s == 2.0 and m.instrument == "HESS"  # TIMEZERO is in TIMEUNIT (ms)
    assert dict(m.units_found) == {"TIME": "ms", "ENERGY": "GeV", "RA": "deg", "DEC": "deg"}
    with pytest.raises(EventListError, match="'GeV' but energy_unit='TeV'"):
        read_events(path, energy_unit="TeV")


def test_fits_tunit_timeunit_conflict(tmp_path):
    """Reference: the file as written: TIME's TUNIT (s) contradicts the header TIMEUNIT (d)."""
    path = _write_table(tmp_path / "conflict.fits", [
        fits.Column(name="TIME", format="D", unit="s", array=[1.0]),
        fits.Column(name="ENERGY", format="D", unit="TeV", array=[1.0]),
    ], {"TIMEUNIT": "d"})
    with pytest.raises(EventListError, match="TUNIT 's' disagrees with header TIMEUNIT 'd'"):
        read_events(path)


def _dl3_run(path: Path, obs_id: int, tstart: float, source: str = "PKS 2155-304") -> Path:
    return _write_table(path, [
        fits.Column(name="TIME", format="D", unit="s", array=tstart + np.array([1.0, 2.0])),
        fits.Column(name="ENERGY", format="E", unit="TeV", array=[0.5, 1.5]),
        fits.Column(name="RA", format="E", unit="deg", array=[329.7, 329.8]),
        fits.Column(name="DEC", format="E", unit="deg", array=[-30.2, -30.3]),
    ], {"MJDREFI": MJDREFI, "MJDREFF": MJDREFF, "TIMESYS": "TT", "OBJECT": source,
        "RA_OBJ": 329.71666666667, "DEC_OBJ": -30.225555555556, "OBS_ID": obs_id,
        "TSTART": tstart})


def test_read_dl3_runs_synthetic(tmp_path):
    """Reference: two runs written here (TSTART 100 s and 50 s): concatenated in TSTART order;
    'first' subtracts 50 s exactly; a run of another source or a repeated OBS_ID is refused."""
    a = _dl3_run(tmp_path / "a.fits", 2, 100.0)
    b = _dl3_run(tmp_path / "b.fits", 1, 50.0)
    both = read_dl3_runs([a, b])
    np.testing.assert_array_equal(both.time, [51.0, 52.0, 101.0, 102.0])
    assert both.meta.obs_id is None and "OBS_ID 1, 2 (2, 2 events)" in both.meta.notes[0]
    first = read_dl3_runs([a, b], time_origin="first")
    np.testing.assert_array_equal(first.time, [1.0, 2.0, 51.0, 52.0])
    assert first.meta.timeref_s == 50.0
    other = _dl3_run(tmp_path / "c.fits", 3, 200.0, source="Mkn 501")
    with pytest.raises(EventListError, match=r"c\.fits: source 'Mkn 501' differs"):
        read_dl3_runs([a, other])
    with pytest.raises(EventListError, match="OBS_ID 2 also in"):
        read_dl3_runs([a, _dl3_run(tmp_path / "d.fits", 2, 300.0)])
    with pytest.raises(EventListError, match="no DL3 runs given"):
        read_dl3_runs([])


def test_fits_unknown_unit_and_missing_column(tmp_path):
    """Reference: the files as written; astropy cannot parse 'bananas', and there is no ENERGY
    column; no astropy warning leaks (filterwarnings=error would fail the test)."""
    bad = _write_table(tmp_path / "bad.fits", [
        fits.Column(name="TIME", format="D", unit="s", array=[1.0]),
        fits.Column(name="ENERGY", format="D", unit="bananas", array=[1.0]),
    ])
    with pytest.raises(EventListError, match="unknown unit 'bananas'") as info:
        read_events(bad)
    assert info.value.column == "ENERGY" and info.value.path == str(bad)
    missing = _write_table(tmp_path / "missing.fits", [
        fits.Column(name="TIME", format="D", unit="s", array=[1.0])])
    with pytest.raises(EventListError, match="missing required column ENERGY"):
        read_events(missing)
    with pytest.raises(EventListError, match="no HDU 'EVTS'; the file has PRIMARY, EVENTS"):
        read_events(missing, hdu="EVTS")
    no_unit = _write_table(tmp_path / "nounit.fits", [
        fits.Column(name="TIME", format="D", unit="s", array=[1.0]),
        fits.Column(name="ENERGY", format="D", array=[1.0])])
    with pytest.raises(EventListError, match="no unit for this column"):
        read_events(no_unit)
    assert read_events(no_unit, energy_unit="TeV").energy[0] == 1.0


def test_format_detection(tmp_path):
    """Reference: a FITS file is recognised by its 'SIMPLE  =' signature whatever its name;
    an unknown format name is an error listing the known ones."""
    src = write_events(_full_list(), tmp_path / "a.fits")
    odd = tmp_path / "a.events"
    odd.write_bytes(src.read_bytes())
    assert len(read_events(odd)) == 50
    gz_csv = tmp_path / "events.dat"
    with gzip.open(gz_csv, "wt") as fh:
        fh.write("time [s],energy [GeV]\n1,2\n")
    np.testing.assert_array_equal(read_events(gz_csv).energy, [0.002])
    with pytest.raises(EventListError, match="unknown format 'parquet'"):
        read_events(odd, format="parquet")
    with pytest.raises(FileNotFoundError, match="event file not found"):
        read_events(tmp_path / "nope.fits")


# ----------------------------------------------------------------------------------------------
# validation: one test per kind of bad input


def _list(time, energy, **kw) -> EventList:
    return EventList(np.asarray(time, float), np.asarray(energy, float), **kw)


def test_nan_energy_raise_and_drop():
    """Reference: 3 NaN energies put in by hand."""
    events = _list(np.arange(6), [1, np.nan, 2, np.nan, np.nan, 3])
    with pytest.raises(EventListError, match=r"3 events with NaN energy \(column 'energy'\)"):
        validate(events)
    kept = validate(events, on_bad="drop")
    np.testing.assert_array_equal(kept.energy, [1.0, 2.0, 3.0])
    assert kept.meta.notes == ("dropped 3 events with NaN energy",)
    assert len(events) == 6  # the input is unchanged


def test_infinite_time():
    """Reference: one +inf and one -inf time put in by hand."""
    events = _list([0, np.inf, 1, -np.inf], [1, 1, 1, 1])
    with pytest.raises(EventListError, match="2 events with infinite time") as info:
        validate(events)
    assert info.value.column == "time"
    assert validate(events, on_bad="drop").meta.notes == ("dropped 2 events with infinite time",)


def test_zero_and_negative_energy():
    """Reference: one zero and one negative energy put in by hand."""
    events = _list([0, 1, 2], [0.0, -1.0, 1.0])
    with pytest.raises(EventListError, match="2 events with zero or negative energy"):
        validate(events)
    kept = validate(events, on_bad="drop")
    assert len(kept) == 1 and kept.meta.notes == ("dropped 2 events with zero or negative "
                                                  "energy",)


def test_several_problems_are_all_reported_and_counted_once():
    """Reference: by hand: one event NaN in time *and* negative in energy counts once when
    dropping (under its first reason), but both problems are named when raising."""
    events = _list([np.nan, 1, 2], [-1.0, 1.0, 2.0])
    with pytest.raises(EventListError, match=r"1 event with NaN time.*1 event with zero"):
        validate(events)
    assert validate(events, on_bad="drop").meta.notes == ("dropped 1 event with NaN time",)


def test_empty_lists_are_always_errors(tmp_path):
    """Reference: the house rule 'event list is empty' (no rows, all rows padding, or nothing
    left after dropping), with the file named when there is one."""
    with pytest.raises(EventListError, match=r"^event list is empty$"):
        validate(_list([], []))
    with pytest.raises(EventListError, match="none of its 2 rows has mask True"):
        validate(_list([1, 2], [1, 1], mask=[False, False]))
    with pytest.raises(EventListError, match="empty after dropped 1 event with NaN energy"):
        validate(_list([1], [np.nan]), on_bad="drop")
    path = tmp_path / "empty.csv"
    path.write_text("time [s],energy [TeV]\n")
    with pytest.raises(EventListError, match=f"^{path}: event list is empty$"):
        read_events(path)


def test_events_outside_window_raise_and_counted_drop():
    """Reference: by hand, with inclusive bounds: times 0..9 s in [2, 6] keep 5; energies 1..10
    TeV in [2 TeV, 5000 GeV] keep 4 of those not already dropped."""
    events = _list(np.arange(10.0), np.arange(1.0, 11.0))
    with pytest.raises(EventListError, match=r"5 events with time outside \[2.0, 6.0\] s"):
        validate(events, t_window=(2.0, 6.0))
    kept = validate(events, t_window=(2.0, 6.0), e_window=(2 * u.TeV, 5000 * u.GeV),
                    on_bad="drop")
    np.testing.assert_array_equal(kept.time, [2.0, 3.0, 4.0])
    assert kept.meta.notes == ("dropped 5 events with time outside [2.0, 6.0] s",
                               "dropped 2 events with energy outside [2.0, 5.0] TeV")
    with pytest.raises(EventListError, match=r"low 6\.0 > high 2\.0"):
        validate(events, t_window=(6, 2))


def test_wrong_unit_warning(tmp_path):
    """Reference: the documented thresholds (median > 1e3 TeV or < 1e-5 TeV). H.E.S.S.-like
    energies in GeV labelled TeV have a median ~1e3-1e4; TeV values labelled MeV ~1e-6."""
    path = tmp_path / "gev.csv"
    path.write_text("time [s],energy [TeV]\n1,500\n2,2000\n3,8000\n")
    with pytest.warns(EnergyUnitWarning, match="median energy 2e\\+03 TeV is above 1000 TeV"):
        read_events(path)
    with pytest.warns(EnergyUnitWarning, match="below 1e-05 TeV"):
        validate(_list([1, 2], [1e-6, 2e-6]))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        validate(_list([1, 2, 3], [2e-5, 0.3, 900.0]))  # inside the band: silent


# ----------------------------------------------------------------------------------------------
# selections


def test_select_time_frames():
    """Reference: times built as TSTART + offsets, TSTART = 175897474 s being run 33787's start;
    its header DATE-OBS/TIME-OBS (TIMESYS TT) say 2006-07-29T20:25:38.184 TT, which is
    2006-07-29T20:24:33 UTC (TT - UTC = 65.184 s in 2006: 32.184 s + 33 leap seconds, IERS)."""
    tstart = 175897474.0
    events = _list(tstart + np.array([-1.0, 0.5, 10.0, 59.5, 60.5, 61.0]), np.ones(6),
                   meta=EventMeta(mjdref=MJDREFI + MJDREFF, timesys="TT"))
    refs = [Time("2006-07-29T20:25:38.184", scale="tt"), Time("2006-07-29T20:24:33", scale="utc"),
            MJDREFI + MJDREFF + tstart / 86400.0, tstart * u.s]
    for ref in refs:
        kept, report = select_time(events, 0.0, 60.0, reference=ref)
        np.testing.assert_array_equal(kept.time - tstart, [0.5, 10.0, 59.5])
        assert (report.num_before, report.num_kept, report.num_dropped) == (6, 3, 3)
        assert kept.meta.notes[-1] == str(report)
    kept, report = select_time(events, tstart, tstart * u.s + 1 * u.min)
    assert report.num_kept == 3
    shifted = EventList(events.time - tstart, events.energy,
                        meta=replace_meta(events.meta, timeref_s=tstart))
    assert select_time(shifted, 0, 60, reference=refs[0])[1].num_kept == 3
    with pytest.raises(EventListError, match="does not look like an MJD"):
        select_time(events, 0, 1, reference=1234.0)
    with pytest.raises(EventListError, match="no MJDREF"):
        select_time(_list([1], [1]), 0, 1, reference=refs[0])


def replace_meta(meta: EventMeta, **changes) -> EventMeta:
    from dataclasses import replace

    return replace(meta, **changes)


def test_select_energy_counts():
    """Reference: by hand: energies 0.1..1.0 TeV in [300 GeV, 0.7 TeV] keep 0.3..0.7 (5)."""
    events = _list(np.arange(10.0), np.round(np.arange(1, 11) * 0.1, 12))
    kept, report = select_energy(events, 300 * u.GeV, 0.7)
    assert (report.num_kept, report.num_dropped) == (5, 5)
    np.testing.assert_allclose(kept.energy, [0.3, 0.4, 0.5, 0.6, 0.7])
    assert select_energy(events, None, 0.25)[1].num_kept == 2
    with pytest.raises(EventListError, match="not convertible"):
        select_energy(events, 1 * u.s, 2)


def test_angular_separation_matches_astropy():
    """Reference: astropy.coordinates.SkyCoord.separation (Vincenty) on random points, the
    poles and antipodes; tolerance 1e-9 deg (~4e-6 arcsec, round-off of two implementations)."""
    rng = np.random.default_rng(42)
    ra1, ra2 = rng.uniform(0, 360, 500), rng.uniform(0, 360, 500)
    dec1, dec2 = np.rad2deg(np.arcsin(rng.uniform(-1, 1, (2, 500))))
    ra1[:3], dec1[:3], ra2[:3], dec2[:3] = [0, 10, 5], [90, -30, 0], [180, 190, 5], [-90, 30, 1e-7]
    expected = SkyCoord(ra1, dec1, unit="deg").separation(SkyCoord(ra2, dec2, unit="deg")).deg
    np.testing.assert_allclose(ev.angular_separation_deg(ra1, dec1, ra2, dec2), expected,
                               rtol=0, atol=1e-9)


def test_select_on_region_counts():
    """Reference: events placed by hand at 0, 0.05, 0.1, 0.15 and 1 deg north of the source
    (separation = Dec difference along a meridian); radius 0.1 deg inclusive keeps three."""
    ra0, dec0 = 329.71666666667, -30.225555555556
    offsets = np.array([0.0, 0.05, 0.1 - 1e-9, 0.15, 1.0])
    events = _list(np.arange(5.0), np.ones(5), ra=np.full(5, ra0), dec=dec0 + offsets,
                   meta=EventMeta(ra_obj=ra0, dec_obj=dec0))
    kept, report = select_on_region(events, 0.1)
    assert (report.num_kept, report.num_dropped) == (3, 2)
    np.testing.assert_array_equal(kept.time, [0.0, 1.0, 2.0])
    off, report = select_on_region(events, 6 * u.arcmin, ra=ra0, dec=dec0 + 1.0)
    assert report.num_kept == 1 and off.time[0] == 4.0
    with pytest.raises(EventListError, match="no RA/DEC columns"):
        select_on_region(_list([1], [1]), 0.1)
    with pytest.raises(EventListError, match="no RA_OBJ/DEC_OBJ"):
        select_on_region(_list([1], [1], ra=[1.0], dec=[1.0]), 0.1)


# ----------------------------------------------------------------------------------------------
# summaries


def test_summarize_json(tmp_path):
    """Reference: the list's own values (mask-True rows only) and json.dumps(allow_nan=False)."""
    events = _full_list()
    summary = summarize(read_events(write_events(events, tmp_path / "s.csv")))
    text = json.dumps(summary, allow_nan=False)
    back = json.loads(text)
    required = {"num_events", "time_min_s", "time_max_s", "energy_min_tev", "energy_max_tev",
                "units_found", "source", "instrument", "mjdref", "num_realizations", "notes"}
    assert required <= set(back)
    sel = events.selected()
    assert back["num_events"] == events.num_events and back["num_rows"] == 50
    assert back["time_min_s"] == sel.time.min() and back["energy_max_tev"] == sel.energy.max()
    assert back["units_found"] == {"time [s]": "s", "energy [TeV]": "TeV", "ra [deg]": "deg",
                                   "dec [deg]": "deg"}
    assert back["num_realizations"] == 4 and back["source"] == "PKS 2155-304"
    assert back["time_min_mjd"] == pytest.approx(
        MJDREFI + MJDREFF + (175897474.25 + sel.time.min()) / 86400, abs=1e-11)
    assert all(type(v) in (int, float, str, bool, list, dict, type(None))
               for v in summary.values())


def test_light_curve_counts():
    """Reference: by hand: times 0, 1, 2.5, 9.99, 10 with 5 s bins → edges 0, 5, 10 and counts
    3, 2 (the last edge is inclusive, as in numpy.histogram); padding rows are not counted."""
    events = _list([0, 1, 2.5, 9.99, 10, 3], np.ones(6),
                   mask=[True, True, True, True, True, False])
    edges, counts = light_curve(events, 5.0)
    np.testing.assert_array_equal(edges, [0.0, 5.0, 10.0])
    np.testing.assert_array_equal(counts, [3, 2])
    edges, counts = light_curve(events, 4.0, t_start=-4.0, t_stop=8.0)
    np.testing.assert_array_equal(counts, [0, 3, 0])
    with pytest.raises(EventListError, match="bin_width_s must be a positive"):
        light_curve(events, 0.0)


# ----------------------------------------------------------------------------------------------
# real data: H.E.S.S. DL3 DR1, PKS 2155-304, 2006-07-29/30


@pytest.fixture(scope="module")
def hess_paths(hess_dir) -> list[Path]:
    paths = [hess_dir / f"hess_dl3_dr1_obs_id_{obs:06d}.fits.gz" for obs in HESS_OBS_IDS]
    missing = [p for p in paths if not p.is_file()]
    if missing:
        pytest.skip(f"H.E.S.S. DL3 DR1 run file {missing[0].name} not found at {missing[0]}; "
                    "set BAYESLAG_DATA_DIR")
    return paths


@pytest.fixture(scope="module")
def hess_runs(hess_paths) -> EventList:
    return read_dl3_runs(hess_paths)


@pytest.fixture(scope="module")
def hess_headers(hess_paths) -> list[fits.Header]:
    return [fits.getheader(p, "EVENTS") for p in hess_paths]


@pytest.mark.data
def test_hess_runs_load(hess_paths, hess_runs, hess_headers):
    """Reference: the files' own headers (NAXIS2 rows, MJDREF = 51910 + 7.4287037037e-4 TT,
    OBJECT, RA_OBJ/DEC_OBJ) and SUBSET.md (15 runs of PKS 2155-304, ENERGY in TeV)."""
    single = [read_events(p) for p in hess_paths]
    assert [r.meta.obs_id for r in single] == list(HESS_OBS_IDS)
    assert [len(r) for r in single] == [h["NAXIS2"] for h in hess_headers]
    assert len(hess_runs) == sum(h["NAXIS2"] for h in hess_headers)
    m = hess_runs.meta
    assert m.source == "PKS 2155-304" and m.timesys == "TT" and m.timeref_s == 0.0
    assert m.mjdref == pytest.approx(MJDREFI + MJDREFF, abs=1e-11)
    assert (m.ra_obj, m.dec_obj) == (hess_headers[0]["RA_OBJ"], hess_headers[0]["DEC_OBJ"])
    assert dict(m.units_found)["ENERGY"] == "TeV"
    assert np.all(np.diff([h["TSTART"] for h in hess_headers]) > 0)
    assert hess_runs.time.min() >= hess_headers[0]["TSTART"] - 1.0
    assert hess_runs.time.max() <= hess_headers[-1]["TSTOP"] + 1.0
    first = read_dl3_runs(hess_paths[::-1], time_origin="first")  # order of paths is irrelevant
    assert first.meta.timeref_s == hess_headers[0]["TSTART"]
    np.testing.assert_array_equal(first.time + first.meta.timeref_s, hess_runs.time)
    s = summarize(hess_runs)
    assert s["time_min_mjd"] == pytest.approx(53945.85, abs=0.01)  # 2006-07-29 ~20:25 TT
    json.dumps(s, allow_nan=False)


# ON radius 0.11 deg: θ² < 0.0125 deg², the H.E.S.S. standard cut for point-like sources.
ON_RADIUS_DEG = 0.11


@pytest.mark.data
def test_hess_on_region_counts(hess_paths, hess_runs, hess_headers):
    """ON events within 0.11 deg of RA_OBJ/DEC_OBJ, compared with an order-of-magnitude
    expectation, and against reflected OFF regions.

    Expectation: H.E.S.S. saw the Crab at ~5.5 γ/min at zenith 45-65° (7500 excess events in
    22.9 h, Aharonian et al. 2006, A&A 457, 899) and more at smaller zenith; take 5-15 γ/min
    per Crab for these runs (zenith 7-50°). Live time ≈ 15 × 1646 s ≈ 411 min. On this night
    PKS 2155-304 flared up to 11 Crab above 400 GeV with 22-fold variations (Aharonian et al.
    2009, A&A 502, 749), so the night-mean flux is between ~1 and 11 Crab: 411 min × (5-15)
    γ/min × (1-11) ≈ 2,000 to 70,000 ON events; this is the asserted range (seen: 15,445,
    i.e. a few Crab on average). The background is the cosmic-ray flux spread over a ~2.5 deg
    field, so the 0.04 deg² ON circle holds a small fraction of all events (seen 0.109;
    asserted 0.02-0.3). Reflected OFF regions (same radius, mirrored through each run's
    wobble pointing, 0.5 deg away) measure the background in ON: it must be below 10 % of
    ON for a source this bright (seen: 359 OFF vs 15,445 ON).
    """
    _, report = select_on_region(hess_runs, ON_RADIUS_DEG)
    fraction = report.num_kept / report.num_before
    print(f"ON events: {report.num_kept} of {report.num_before} (fraction {fraction:.4f})")
    assert 2_000 <= report.num_kept <= 70_000
    assert 0.02 <= fraction <= 0.3
    assert report.num_kept + report.num_dropped == len(hess_runs)
    num_off = 0
    for path, header in zip(hess_paths, hess_headers, strict=True):
        run = read_events(path)
        ra_off = 2 * header["RA_PNT"] - run.meta.ra_obj
        dec_off = 2 * header["DEC_PNT"] - run.meta.dec_obj
        num_off += select_on_region(run, ON_RADIUS_DEG, ra=ra_off, dec=dec_off)[1].num_kept
    print(f"OFF events (reflected regions): {num_off}")
    assert num_off < 0.1 * report.num_kept


@pytest.mark.data
def test_hess_light_curve_shows_the_flare(hess_runs, hess_headers):
    """Counts of ON events in 5-min bins are not consistent with a constant rate.

    Bins lie wholly inside each run (five 300-s bins from each TSTART; runs last 1689 s and
    have one GTI, TSTART-TSTOP), so gaps between runs do not fake variability. To keep the
    changing zenith angle (and with it the acceptance) from faking it either, only the runs
    with ALT_PNT ≥ 65° (zenith ≤ 25°, where the acceptance changes slowly) are used:
    7 runs, 35 bins, each with ≥ 100 counts, so the Pearson χ² is close to its χ²(34)
    distribution under a constant rate. The threshold p < 1e-3 (~3.1σ) is the usual level
    for claiming variability; the data are fixed, so it is not a false-failure rate: it
    says a constant source would give such a χ² less than once in a thousand nights. The
    published light curve of this night varies 22-fold (Aharonian et al. 2009, A&A 502, 749),
    and we see p ~ 1e-70 (χ² ≈ 430 for 34 dof), far beyond the threshold; the whole night
    (75 bins) gives p ≈ 0.
    """
    on, _ = select_on_region(hess_runs, ON_RADIUS_DEG)
    counts_high, counts_all = [], []
    for header in hess_headers:
        t0 = header["TSTART"]
        assert header["TSTOP"] - t0 >= 1500.0
        run_on, _ = select_time(on, 0.0, 1500.0, reference=t0 * u.s)
        edges, counts = light_curve(run_on, 300.0, t_start=t0, t_stop=t0 + 1500.0)
        assert len(counts) == 5 and edges[-1] == t0 + 1500.0
        counts_all.extend(counts)
        if header["ALT_PNT"] >= 65.0:
            counts_high.extend(counts)

    def p_constant(counts: list[int]) -> tuple[float, float]:
        c = np.asarray(counts, dtype=float)
        chi2 = float(np.sum((c - c.mean()) ** 2 / c.mean()))
        return chi2, float(stats.chi2.sf(chi2, c.size - 1))

    assert len(counts_high) == 35 and min(counts_high) >= 100
    chi2_high, p_high = p_constant(counts_high)
    chi2_all, p_all = p_constant(counts_all)
    print(f"zenith <= 25 deg: chi2 = {chi2_high:.1f} / 34, p = {p_high:.2e}; "
          f"all runs: chi2 = {chi2_all:.1f} / 74, p = {p_all:.2e}")
    assert p_high < 1e-3
    assert p_all < 1e-3
