"""Fault suite, output folders: a result folder is never mixed, never lost, never shared.

``fit`` and ``compare`` write a folder. On main, rerunning ``fit`` into a folder that held
another card's fit left the old dashboard PNGs beside the new summary (exit 0). Now a folder
holding another run's results is refused unless ``--overwrite``, which replaces it as a whole
once the new run is complete; a folder bayeslag did not write is refused even then; a folder in
use by a live run is refused with the holder named, and a lock left by a dead process is taken
over.
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys

import pytest

from faults.faultkit import assert_unchanged, compare_argv, fit_argv, snapshot

GROUP = "output folders"
pytestmark = pytest.mark.faults

GRB = "grb090510_lat"


@pytest.fixture(scope="module")
def events_csv(tmp_path_factory):
    from bayeslag.events import write_events
    from bayeslag.simulate import simulate

    folder = tmp_path_factory.mktemp("out-inputs")
    return write_events(simulate(31, GRB, "JP", 0.0).event_list(0), folder / "grb.csv")


_fit, _compare = fit_argv, compare_argv


def _leftovers(folder):
    """Staging folders, old copies and locks beside ``folder``."""
    return sorted(p.name for p in folder.parent.iterdir()
                  if p.name.startswith(f".{folder.name}."))


def test_fit_into_another_cards_fit_is_refused(events_csv, tmp_path, cli):
    """The issue's case: another card's fit in the folder → refused, nothing changed."""
    out = tmp_path / "fit"
    cli(*_fit(events_csv, out)).ok()
    before = snapshot(out)
    cli(*_fit(events_csv, out, model="DSR2")).error(2, str(out), "another fit run",
                                                    "--overwrite")
    assert_unchanged(before, out)
    assert snapshot(out).keys() == before.keys()
    assert _leftovers(out) == []


def test_fit_overwrite_replaces_the_folder_as_a_whole(events_csv, tmp_path, cli):
    """``--overwrite``: the old dashboard and PNGs are gone, only the new run's files remain."""
    out = tmp_path / "fit"
    cli(*_fit(events_csv, out)).ok()
    assert (out / "trace.png").exists()
    cli(*_fit(events_csv, out, "--no-dashboard", "--overwrite", model="DSR2")).ok()
    names = {p.name for p in out.iterdir()}
    assert "trace.png" not in names and "dashboard.html" not in names
    assert json.loads((out / "summary.json").read_text())["model"] == "DSR2"
    assert _leftovers(out) == []


def test_fit_same_command_again_replaces_its_own_results(events_csv, tmp_path, cli):
    out = tmp_path / "fit"
    cli(*_fit(events_csv, out, "--no-dashboard")).ok()
    first = json.loads((out / "summary.json").read_text())
    cli(*_fit(events_csv, out, "--no-dashboard")).ok()
    again = json.loads((out / "summary.json").read_text())
    assert again["lambda_mean"] == first["lambda_mean"]  # same seed, same numbers


def test_fit_other_data_same_card_is_another_run(events_csv, tmp_path, cli):
    from bayeslag.events import write_events
    from bayeslag.simulate import simulate

    other = write_events(simulate(32, GRB, "JP", 0.0).event_list(0), tmp_path / "other.csv")
    out = tmp_path / "fit"
    cli(*_fit(events_csv, out, "--no-dashboard")).ok()
    before = snapshot(out)
    cli(*_fit(other, out, "--no-dashboard")).error(2, "another fit run")
    assert_unchanged(before, out)


@pytest.mark.parametrize("overwrite", [False, True])
def test_fit_into_a_foreign_folder_is_refused(events_csv, tmp_path, cli, overwrite):
    """A non-empty folder bayeslag did not write is never replaced, even with --overwrite."""
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("my thesis\n")
    before = snapshot(tmp_path)
    cli(*_fit(events_csv, out, *(["--overwrite"] if overwrite else []))).error(
        2, "not written by bayeslag")
    assert_unchanged(before, tmp_path)


def test_fit_into_an_empty_folder(events_csv, tmp_path, cli):
    out = tmp_path / "empty"
    out.mkdir()
    cli(*_fit(events_csv, out, "--no-dashboard")).ok()
    assert (out / "summary.json").exists() and (out / "posterior.nc").exists()


def test_fit_out_is_a_file(events_csv, tmp_path, cli):
    out = tmp_path / "afile"
    out.write_text("x\n")
    before = snapshot(tmp_path)
    cli(*_fit(events_csv, out)).error(2, "not a folder")
    assert_unchanged(before, tmp_path)


def test_fit_clears_a_killed_runs_staging_folder(events_csv, tmp_path, cli):
    """A staging folder left by a killed run is incomplete by construction: replaced."""
    out = tmp_path / "fit"
    staging = tmp_path / ".fit.partial"
    staging.mkdir()
    (staging / "posterior.nc").write_bytes(b"\x89HDF half")
    cli(*_fit(events_csv, out, "--no-dashboard")).ok()
    assert not staging.exists()
    assert (out / "posterior.nc").read_bytes()[:4] == b"\x89HDF"


def _write_lock(folder, pid, host):
    lock = folder.parent / f".{folder.name}.lock"
    lock.write_text(json.dumps({"pid": pid, "host": host, "started": 0}) + "\n")
    return lock


def test_fit_folder_in_use_is_refused(events_csv, tmp_path, cli):
    """A live run holds the lock (here: this very process): refused, the holder named."""
    out = tmp_path / "fit"
    lock = _write_lock(out, os.getpid(), socket.gethostname())
    cli(*_fit(events_csv, out)).error(2, "in use by pid", str(os.getpid()), lock.name)
    assert not out.exists() and lock.exists()


def test_stale_lock_of_a_dead_process_is_taken_over(events_csv, tmp_path, cli):
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True)
    out = tmp_path / "fit"
    lock = _write_lock(out, int(dead.stdout), socket.gethostname())
    cli(*_fit(events_csv, out, "--no-dashboard")).ok()
    assert (out / "summary.json").exists() and not lock.exists()


def test_lock_from_another_host_is_not_judged_stale(events_csv, tmp_path, cli):
    out = tmp_path / "fit"
    _write_lock(out, 1, "some-other-host.example")
    cli(*_fit(events_csv, out)).error(2, "in use", "some-other-host.example", "another host")
    assert not out.exists()


def test_unreadable_lock_is_refused(events_csv, tmp_path, cli):
    out = tmp_path / "fit"
    (tmp_path / ".fit.lock").write_text("{garbage")
    cli(*_fit(events_csv, out)).error(2, "cannot be read", ".fit.lock")
    assert not out.exists()


def test_compare_into_a_fit_folder_is_refused(events_csv, tmp_path, cli):
    out = tmp_path / "res"
    cli(*_fit(events_csv, out, "--no-dashboard")).ok()
    before = snapshot(out)
    cli(*_compare(events_csv, out)).error(2, "another fit run")
    assert_unchanged(before, out)


def test_compare_overwrite_replaces_a_fit_folder(events_csv, tmp_path, cli):
    out = tmp_path / "res"
    cli(*_fit(events_csv, out, "--no-dashboard")).ok()
    cli(*_compare(events_csv, out, "--overwrite")).ok()
    names = {p.name for p in out.iterdir()}
    assert "evidence.json" in names and "posterior.nc" not in names
    assert _leftovers(out) == []


def test_compare_other_models_is_another_run(events_csv, tmp_path, cli):
    out = tmp_path / "cmp"
    cli(*_compare(events_csv, out)).ok()
    before = snapshot(out)
    args = _compare(events_csv, out)
    args[2] = "JP,SpaM"
    cli(*args).error(2, "another compare run")
    assert_unchanged(before, out)


def test_compare_prints_the_final_paths(events_csv, tmp_path, cli):
    """The paths printed are those of the result folder, not of its staging folder."""
    out = tmp_path / "cmp"
    text = cli(*_compare(events_csv, out)).ok().stdout
    assert str(out / "report.md") in text and ".partial" not in text


def test_reproduce_into_a_fit_folder_is_refused(events_csv, tmp_path, cli):
    out = tmp_path / "res"
    cli(*_fit(events_csv, out, "--no-dashboard")).ok()
    before = snapshot(out)
    cli("reproduce", "--out", str(out), "--realizations", "2", "--chunk-size", "1",
        "--sources", GRB, "--models", "JP", "--statistics", "standard",
        "--injected-statistics", "", "--no-progress").error(2, "another fit run")
    assert_unchanged(before, out)
