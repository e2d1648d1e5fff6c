"""Fault suite, full and read-only filesystems: a write either completes or changes nothing.

Each case points one command at a small tmpfs (``disk`` fixture: a real filesystem where the
machine allows mounting one, else an injected ENOSPC/EROFS at ``os.fsync``), fills it or makes
it read-only, and asserts: exit status 1, one stderr line that says what the system refused and
where, no traceback, no partial or temporary file left, and every file that was there before
byte-identical — in particular an old result that ``--overwrite`` was about to replace.
"""

from __future__ import annotations

import json

import pytest

from faults.faultkit import compare_argv, fit_argv

GROUP = "full and read-only filesystems"
pytestmark = pytest.mark.faults

GRB = "grb090510_lat"
NOSPACE = "No space left"
READONLY = "Read-only"


@pytest.fixture(scope="module")
def events_csv(tmp_path_factory):
    """Simulated GRB 090510 events (60 photons) in a CSV file outside the small disks."""
    from bayeslag.events import write_events
    from bayeslag.simulate import simulate

    folder = tmp_path_factory.mktemp("fs-inputs")
    return write_events(simulate(21, GRB, "JP", 0.0).event_list(0), folder / "grb.csv")


def _sim(out, *extra):
    return ["simulate", "--source", GRB, "--model", "JP", "--lag", "0", "--out", str(out),
            *extra]


_fit, _compare = fit_argv, compare_argv


def _refused(outcome, disk, before, words):
    """The common assertions: exit 1 naming the refusal, nothing changed, nothing left."""
    outcome.error(1, *words)
    after = disk.files()
    assert after == before, f"files changed: {set(after) ^ set(before)}"


EVENT_NAMES = ["y.csv", "y.tsv", "y.csv.gz", "y.fits"]


@pytest.mark.parametrize("name", EVENT_NAMES)
def test_simulate_full_disk(name, disk, cli):
    """The issue's case: ``simulate --out`` on a full disk left a truncated CSV; now nothing."""
    d = disk(512).fill(leave_kib=8)
    before = d.files()
    _refused(cli(*_sim(d.path / name, "--boost", "10")), d, before, [NOSPACE])


@pytest.mark.parametrize("name", EVENT_NAMES)
def test_simulate_overwrite_full_disk_keeps_old(name, disk, cli):
    """``--overwrite`` onto a full disk: the old file is byte-identical afterwards."""
    d = disk(1024)
    cli(*_sim(d.path / name, "--seed", "1")).ok()
    d.fill(leave_kib=8)
    before = d.files()
    _refused(cli(*_sim(d.path / name, "--boost", "10", "--seed", "2", "--overwrite")), d, before,
             [NOSPACE])


@pytest.mark.parametrize("name", EVENT_NAMES)
def test_simulate_read_only(name, disk, cli):
    d = disk(512).readonly()
    before = d.files()
    _refused(cli(*_sim(d.path / name)), d, before, [READONLY])


@pytest.mark.parametrize("name", ["y.csv", "y.fits"])
def test_simulate_overwrite_read_only_keeps_old(name, disk, cli):
    d = disk(1024)
    cli(*_sim(d.path / name)).ok()
    d.readonly()
    before = d.files()
    _refused(cli(*_sim(d.path / name, "--overwrite", "--seed", "3")), d, before, [READONLY])


def test_simulate_split_full_disk_leaves_only_complete_files(disk, cli):
    """``--split`` on a disk that fills part-way: the files that are there are complete."""
    from bayeslag.events import read_events

    d = disk(600)
    if d.mode == "injected":  # no real disk to fill part-way: the first write fails
        d.fill()
    out = cli(*_sim(d.path / "s.csv", "--realizations", "20", "--split", "--boost", "100"))
    out.error(1, NOSPACE)
    for p in d.path.glob("s_*.csv"):
        assert len(read_events(p)) == 6000, p
    assert not list(d.path.glob(".*tmp*")), "temporary files left behind"


def test_fit_full_disk(events_csv, disk, cli):
    """``fit`` on a full disk segfaulted (exit 139) and left an unreadable posterior.nc."""
    d = disk(256).fill(leave_kib=24)
    before = d.files()
    _refused(cli(*_fit(events_csv, d.path / "fit")), d, before, [NOSPACE])


def test_fit_overwrite_full_disk_keeps_old(events_csv, disk, cli):
    d = disk(8192)
    cli(*_fit(events_csv, d.path / "fit", "--no-dashboard")).ok()
    d.fill(leave_kib=24)
    before = d.files()
    _refused(cli(*_fit(events_csv, d.path / "fit", "--seed", "5", "--overwrite")), d, before,
             [NOSPACE])


def test_fit_read_only(events_csv, disk, cli):
    d = disk(256).readonly()
    before = d.files()
    _refused(cli(*_fit(events_csv, d.path / "fit")), d, before, [READONLY])


def test_compare_full_disk(events_csv, disk, cli):
    d = disk(256).fill(leave_kib=16)
    before = d.files()
    _refused(cli(*_compare(events_csv, d.path / "cmp")), d, before, [NOSPACE])


def test_compare_read_only(events_csv, disk, cli):
    d = disk(256).readonly()
    before = d.files()
    _refused(cli(*_compare(events_csv, d.path / "cmp")), d, before, [READONLY])


def test_kappa_plot_full_disk_keeps_old(disk, cli):
    d = disk(4096)
    cli("kappa", "--plot", str(d.path / "fig1.png")).ok()
    d.fill(leave_kib=8)
    before = d.files()
    _refused(cli("kappa", "--plot", str(d.path / "fig1.png"), "--H0", "70", "--overwrite"),
             d, before,
             [NOSPACE])


def test_light_curve_read_only(events_csv, disk, cli):
    d = disk(256).readonly()
    before = d.files()
    _refused(cli("events", str(events_csv), "--light-curve", str(d.path / "lc.png")), d, before,
             [READONLY])


def test_coverage_out_full_disk(disk, cli):
    d = disk(64).fill(leave_kib=0)
    before = d.files()
    _refused(cli("coverage", "--source", GRB, "--realizations", "2", "--out",
                 str(d.path / "cov.json")), d, before, [NOSPACE])


def test_reproduce_read_only(disk, cli):
    """``reproduce`` into a read-only folder is refused before the study starts."""
    d = disk(64).readonly()
    before = d.files()
    _refused(cli("reproduce", "--out", str(d.path / "paper"), "--realizations", "2",
                 "--chunk-size", "1", "--sources", GRB, "--models", "JP",
                 "--injected-statistics", "", "--statistics", "standard", "--no-progress"),
             d, before, [READONLY])


def test_events_read_from_read_only_folder(events_csv, disk, cli):
    """Reading needs no write access: an event file on a read-only disk is summarised."""
    import shutil

    d = disk(1024)
    shutil.copy2(events_csv, d.path / "grb.csv")
    d.readonly()
    out = cli("events", str(d.path / "grb.csv"), "--json").ok()
    assert json.loads(out.stdout)["num_events"] == 60
