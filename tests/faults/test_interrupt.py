"""Fault suite, interruption: Ctrl-C is one line and exit 130; a kill leaves nothing partial.

Each case starts ``python -m bayeslag.cli`` in a subprocess, waits until it is busy (its
imports done, its work started), then sends SIGINT (what Ctrl-C sends) or SIGKILL. On main
Ctrl-C printed a 35-63-line traceback. Now: exit 130, one stderr line starting
``bayeslag COMMAND: interrupted``, and no partial output — no file at the output path, no
temporary file, no staging folder or lock left by an interrupted run; after a SIGKILL the rerun
of the same command completes.
"""

from __future__ import annotations

import signal
import subprocess
import sys

import pytest

from faults.faultkit import Outcome, process_env

GROUP = "interruption"
pytestmark = pytest.mark.faults

GRB = "grb090510_lat"
MKN = "mkn501_magic2005"


@pytest.fixture(scope="module")
def big_csv(tmp_path_factory):
    """A boosted Mkn 501 list (×20: about 34 000 events): long enough work to interrupt."""
    from bayeslag.events import write_events
    from bayeslag.simulate import simulate

    folder = tmp_path_factory.mktemp("int-inputs")
    return write_events(simulate(41, MKN, "JP", 0.0, boost=20).event_list(0),
                        folder / "mkn.csv")


@pytest.fixture(scope="module")
def huge_csv(tmp_path_factory):
    """Mkn 501 ×80 (about 136 000 events): ``limits`` on it takes well over 5 s."""
    from bayeslag.events import write_events
    from bayeslag.simulate import simulate

    folder = tmp_path_factory.mktemp("int-huge")
    return write_events(simulate(42, MKN, "JP", 0.0, boost=80).event_list(0),
                        folder / "mkn80.csv")


def _start(argv, tmp):
    # a shell's background job ignores SIGINT and its children inherit that: start the command
    # with SIGINT handled, as from an interactive terminal
    ignored = signal.getsignal(signal.SIGINT) == signal.SIG_IGN
    if ignored:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        return subprocess.Popen([sys.executable, "-m", "bayeslag.cli", *argv], cwd=tmp,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                env=process_env())
    finally:
        if ignored:
            signal.signal(signal.SIGINT, signal.SIG_IGN)


def _interrupt(argv, tmp, request, *, after=6.0, sig=signal.SIGINT, timeout=120):
    """Run ``argv``, send ``sig`` ``after`` seconds in (if still running); the Outcome."""
    p = _start(argv, tmp)
    try:
        p.wait(timeout=after)
        finished_early = True
    except subprocess.TimeoutExpired:
        finished_early = False
        p.send_signal(sig)
    out, err = p.communicate(timeout=timeout)
    if finished_early:
        pytest.fail(f"the command finished in under {after} s; make its work longer")
    return Outcome([str(a) for a in argv], p.returncode, out, err, request)


def _no_partial(tmp, *names):
    left = sorted(p.name for p in tmp.iterdir()
                  if p.name.startswith(".") or any(p.name == n for n in names))
    assert left == [], f"left behind: {left}"


def _fit(events, source, out, *extra, draws="3000"):
    # the exact likelihood: on the μ interpolant (the default since issue 15) the fit takes
    # less time than the interruption waits
    return ["fit", "--model", "JP", "--events", str(events), "--source", source, "--out",
            str(out), "--num-warmup", draws, "--num-samples", draws, "--num-chains", "2",
            "--chain-method", "sequential", "--no-progress", "--likelihood", "exact", *extra]


def test_ctrl_c_during_fit(big_csv, tmp_path, request):
    out = _interrupt(_fit(big_csv, MKN, tmp_path / "fit"), tmp_path, request, after=12)
    out.error(130, "interrupted")
    _no_partial(tmp_path, "fit")


def test_ctrl_c_during_limits(huge_csv, tmp_path, request):
    argv = ["limits", "--events", str(huge_csv), "--source", MKN, "--model", "JP"]
    out = _interrupt(argv, tmp_path, request, after=4)
    out.error(130, "interrupted")
    assert out.stdout == ""


def test_ctrl_c_during_simulate(tmp_path, request):
    argv = ["simulate", "--source", MKN, "--model", "JP", "--lag", "0", "--boost", "20",
            "--realizations", "400", "--out", str(tmp_path / "sim.csv")]
    out = _interrupt(argv, tmp_path, request, after=6)
    out.error(130, "interrupted")
    _no_partial(tmp_path, "sim.csv")


def test_ctrl_c_during_compare(big_csv, tmp_path, request):
    argv = ["compare", "--models", "JP,DSR2", "--evidence", "nested", "--num-live", "4000",
            "--events", str(big_csv), "--source", MKN, "--out", str(tmp_path / "cmp")]
    out = _interrupt(argv, tmp_path, request, after=10)
    out.error(130, "interrupted")
    _no_partial(tmp_path, "cmp")


def test_kill_during_fit_then_rerun(big_csv, tmp_path, request):
    """SIGKILL (no handler runs): no result folder appears; the rerun completes and cleans up
    the staging folder and the dead process's lock."""
    out_dir = tmp_path / "fit"
    out = _interrupt(_fit(big_csv, MKN, out_dir), tmp_path, request, after=12,
                     sig=signal.SIGKILL)
    out.killed()
    assert not out_dir.exists()
    argv = _fit(big_csv, MKN, out_dir, "--accept-failed-diagnostics", "--no-dashboard",
                draws="20")
    rerun = subprocess.run([sys.executable, "-m", "bayeslag.cli", *argv], capture_output=True,
                           text=True, env=process_env(), cwd=tmp_path, timeout=300)
    Outcome(argv, rerun.returncode, rerun.stdout, rerun.stderr, request).ok("resume")
    assert (out_dir / "summary.json").exists()
    _no_partial(tmp_path)


def test_kill_during_simulate_leaves_no_file(tmp_path, request):
    argv = ["simulate", "--source", MKN, "--model", "JP", "--lag", "0", "--boost", "20",
            "--realizations", "400", "--out", str(tmp_path / "sim.fits")]
    out = _interrupt(argv, tmp_path, request, after=6, sig=signal.SIGKILL)
    out.killed()
    # only a hidden temporary file may remain (never read as an event list)
    assert [p.name for p in tmp_path.iterdir() if not p.name.startswith(".sim.")] == []
