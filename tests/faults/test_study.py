"""Fault cases of the study (``bayeslag reproduce``): killed and interrupted runs, damaged
chunks and study files, two runs on one folder, stale and foreign locks, bad options.

What a careful user is owed: a run killed at any point (``kill -9``) or stopped with Ctrl-C
resumes when the same command is run again and ends with the tables of an uninterrupted run,
byte for byte; a damaged chunk is named, moved aside (never deleted) and computed again; a
damaged ``config.json`` is refused, not guessed; of two runs on one folder exactly one works
and the other says who holds it; a lock left by a dead process is taken over, one from another
host is not; an invalid option fails at once in one line that names it, before any folder is
made. The tables of one command are the same in every folder, every process and every run.

The study is the cheapest that makes tables: GRB 090510 (60 events), JP, standard statistics
only, 4 realisations in chunks of 2 (2 grid and 2 analysis chunks; a run ≈ 10 s in a fresh
process, ≈ 1 s in this one once compiled). Subprocesses (``kill -9``, SIGINT, concurrency) run
where a process boundary is the point; everything else runs in this process (``cli``).

A different ``--chunk-size`` does not give the same tables, by design: the chunk seeds depend
on the block (``bayeslag.study``: "The results depend on chunk_size"), so that case is the
refusal of a finished folder of the other chunk size.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from faults.faultkit import Outcome, assert_unchanged, process_env, snapshot

GROUP = "study: interruption, resume, concurrency"
pytestmark = pytest.mark.faults

REPO_ROOT = Path(__file__).resolve().parents[2]
BASE = ["reproduce", "--realizations", "4", "--chunk-size", "2", "--sources", "grb090510_lat",
        "--models", "JP", "--statistics", "standard", "--injected-statistics", "",
        "--no-progress"]
ARGS = [*BASE, "--seed", "7"]
OTHER = [*BASE, "--seed", "8"]  # another configuration (seed)
GRID, ANALYSIS = "grid", "analysis"
NUM_CHUNKS = {GRID: 2, ANALYSIS: 2}
GRID_CHUNK = "chunks/grid/standard-none-grb090510_lat-b00001.npz"
ANALYSIS_CHUNK = "chunks/analysis/standard-none-b00000.npz"


def _run_in_process(args: list[str], out: Path) -> None:
    from bayeslag.cli import main

    assert main([*args, "--out", str(out)]) == 0


def _tables(out: Path) -> dict[str, bytes]:
    """The result tables, byte for byte (timings.json, the run's wall times, is no result)."""
    return {p.name: p.read_bytes() for p in sorted((out / "tables").iterdir())
            if p.name != "timings.json"}


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> Path:
    """An uninterrupted run of ARGS (in this process: it also compiles for the other cases)."""
    out = tmp_path_factory.mktemp("reference") / "out"
    _run_in_process(ARGS, out)
    return out


@pytest.fixture(scope="module")
def reference_other(tmp_path_factory, reference) -> Path:
    out = tmp_path_factory.mktemp("reference-other") / "out"
    _run_in_process(OTHER, out)
    return out


@pytest.fixture
def finished(reference, tmp_path) -> Path:
    """A copy of the reference run's finished output folder (resumed in place)."""
    out = tmp_path / "run" / "out"
    shutil.copytree(reference, out)
    return out


def _chunks(root: Path, stage: str | None = None) -> dict[str, Path]:
    """The finished chunk files anywhere under ``root`` (a run's staging or final folder),
    by ``<stage>/<name>``."""
    out = {}
    for p in root.rglob("*.npz"):
        if p.parent.parent.name == "chunks" and p.parent.name in (GRID, ANALYSIS) \
                and (stage is None or p.parent.name == stage):
            out[f"{p.parent.name}/{p.name}"] = p
    return out


def _leftovers(root: Path) -> list[str]:
    """Locks, temporary files and staging folders left under ``root``."""
    return sorted(str(p.relative_to(root)) for p in root.rglob("*")
                  if p.name.endswith((".lock", ".tmp", ".break")) or ".tmp." in p.name
                  or ".partial" in p.name or ".lock.stale" in p.name)


def _assert_same_tables(out: Path, ref: Path) -> None:
    assert _tables(out) == _tables(ref), "the tables differ from an uninterrupted run's"


# ----------------------------------------------------------------------------------------------
# subprocess runs


#: The environment of this module's subprocess runs beyond process_env() (set below).
_CACHE: dict[str, str] = {}


@pytest.fixture(scope="module", autouse=True)
def _jax_cache(tmp_path_factory):
    """A persistent JAX compilation cache shared by this module's subprocess runs: a run
    compiles in ≈ 7 s and loads the same executables in < 1 s, so the numbers are the same
    (test_a_fresh_process_gives_the_same_tables compiles without it, and compares)."""
    _CACHE.update({"JAX_COMPILATION_CACHE_DIR": str(tmp_path_factory.mktemp("jax-cache")),
                   "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "0",
                   "JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES": "0"})
    yield
    _CACHE.clear()


def _start(args: list[str], out: Path) -> subprocess.Popen:
    # a shell's background job ignores SIGINT, its children inherit that, and Python then
    # installs no KeyboardInterrupt handler: start the run with SIGINT handled, as from a
    # terminal (a handled signal is reset to its default at exec)
    ignored = signal.getsignal(signal.SIGINT) == signal.SIG_IGN
    if ignored:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        return subprocess.Popen([sys.executable, "-m", "bayeslag.cli", *args, "--out", str(out)],
                                cwd=REPO_ROOT, env=process_env(**_CACHE),
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    finally:
        if ignored:
            signal.signal(signal.SIGINT, signal.SIG_IGN)


def _wait_for(proc: subprocess.Popen, ready, what: str, timeout: float = 240) -> None:
    deadline = time.monotonic() + timeout
    while not ready():
        if proc.poll() is not None:
            _, err = proc.communicate()
            pytest.fail(f"the run ended (exit {proc.returncode}) before {what}:\n{err[-3000:]}")
        if time.monotonic() > deadline:
            proc.kill()
            proc.communicate()
            pytest.fail(f"no {what} after {timeout} s")
        time.sleep(0.005)


def _outcome(proc: subprocess.Popen, request, timeout: float = 240) -> Outcome:
    out, err = proc.communicate(timeout=timeout)
    return Outcome(list(proc.args[3:]), proc.returncode, out, err, request)


def _study_started(root: Path):
    return lambda: any(root.rglob("study/config.json"))


def _grid_chunks(root: Path, n: int):
    return lambda: len(_chunks(root, GRID)) >= n


def _analysis_chunks(root: Path, n: int):
    return lambda: len(_chunks(root, ANALYSIS)) >= n


KILL_POINTS = {
    "while-compiling": (_study_started, "the study's config.json"),
    "after-the-first-chunk": (lambda root: _grid_chunks(root, 1), "a grid chunk"),
    "between-the-stages": (lambda root: _grid_chunks(root, 2), "every grid chunk"),
    "during-the-figures": (lambda root: _analysis_chunks(root, 2), "every analysis chunk"),
}


@pytest.mark.parametrize("point", list(KILL_POINTS))
def test_kill_9_then_rerun_resumes(point, reference, tmp_path, cli):
    """``kill -9`` at a point of the run; the same command again takes over the dead run's
    locks, keeps its finished chunks (same files: not recomputed) and ends with the tables of
    an uninterrupted run, byte for byte; nothing is left behind."""
    root = tmp_path / "run"
    root.mkdir()
    out = root / "out"
    ready, what = KILL_POINTS[point]
    proc = _start(ARGS, out)
    try:
        _wait_for(proc, ready(root), what)
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.communicate()
    assert proc.returncode == -signal.SIGKILL
    assert not (out / "report.md").exists(), "the kill came too late: the run had finished"
    done = {k: (p.stat().st_ino, p.stat().st_mtime_ns) for k, p in _chunks(root).items()}
    assert _leftovers(root), "a killed run leaves its lock behind (the case of a stale lock)"
    cli(*ARGS, "--out", out).ok("resume")
    after = _chunks(out)
    assert len(after) == sum(NUM_CHUNKS.values())
    for k, stat in done.items():
        assert (after[k].stat().st_ino, after[k].stat().st_mtime_ns) == stat, \
            f"{k} was computed again"
    _assert_same_tables(out, reference)
    assert _leftovers(root) == []


def test_killed_twice_then_resumed(reference, tmp_path, cli):
    """Killed during the first stage, rerun and killed again between the stages: the third
    run still ends with the uninterrupted tables."""
    root = tmp_path / "run"
    root.mkdir()
    out = root / "out"
    for ready, what in ((_grid_chunks(root, 1), "a grid chunk"),
                        (_grid_chunks(root, 2), "every grid chunk")):
        proc = _start(ARGS, out)
        try:
            _wait_for(proc, ready, what)
            proc.kill()
            proc.wait(timeout=60)
        finally:
            if proc.poll() is None:
                proc.kill()
            proc.communicate()
    assert not (out / "report.md").exists()
    cli(*ARGS, "--out", out).ok("resume")
    _assert_same_tables(out, reference)
    assert _leftovers(root) == []


@pytest.mark.parametrize("point", ["while-compiling", "between-the-stages"])
def test_ctrl_c_exits_130_and_rerun_resumes(point, reference, tmp_path, cli, request):
    """SIGINT: exit 130, one line on stderr ("interrupted"), the locks released; the same
    command again resumes and ends with the uninterrupted tables."""
    root = tmp_path / "run"
    root.mkdir()
    out = root / "out"
    ready, what = KILL_POINTS[point]
    proc = _start(ARGS, out)
    try:
        _wait_for(proc, ready(root), what)
        proc.send_signal(signal.SIGINT)
        outcome = _outcome(proc, request, timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    outcome.error(130, "interrupted")
    assert not [p for p in _leftovers(root) if p.endswith("lock")], "Ctrl-C must release locks"
    cli(*ARGS, "--out", out).ok("resume")
    _assert_same_tables(out, reference)
    assert _leftovers(root) == []


@pytest.mark.parametrize("second", ["another configuration", "the same configuration"])
def test_two_runs_on_one_folder(second, reference, reference_other, tmp_path, request):
    """Two runs started together on one folder: exactly one runs; the other exits 2 with one
    line naming the holder (its pid) and the lock; the winner's results are intact."""
    out = tmp_path / "run" / "out"
    out.parent.mkdir()
    args_b = OTHER if second == "another configuration" else ARGS
    procs = [_start(ARGS, out), _start(args_b, out)]
    try:
        outcomes = [_outcome(p, request) for p in procs]
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.communicate()
    statuses = sorted(o.status for o in outcomes)
    assert statuses == [0, 2], [o._show() for o in outcomes]
    win = 0 if outcomes[0].status == 0 else 1
    outcomes[win].ok()
    outcomes[1 - win].error(2, "is in use by", f"pid {procs[win].pid}", "lock")
    _assert_same_tables(out, reference if win == 0 or args_b is ARGS else reference_other)
    assert _leftovers(out.parent) == []


def test_a_fresh_process_gives_the_same_tables(reference, tmp_path, proc):
    """The same command in a fresh process (compiling anew) gives byte-identical tables."""
    out = tmp_path / "fresh"
    proc(*ARGS, "--out", out).ok()
    _assert_same_tables(out, reference)


# ----------------------------------------------------------------------------------------------
# damaged chunks and study files (in this process)


def _rewrite(path: Path, drop: str | None = None, cut: str | None = None) -> None:
    with open(path, "rb") as fh, np.load(fh) as z:
        data = {k: z[k] for k in z.files if k != drop}
    if cut is not None:
        data[cut] = data[cut][:1]
    with open(path, "wb") as fh:
        np.savez(fh, **data)


def _npy(path: Path) -> None:
    with open(path, "wb") as fh:
        np.save(fh, np.zeros(3))


def _folder(path: Path) -> None:
    path.unlink()
    path.mkdir()
    (path / "x").write_text("?")


DAMAGE = {
    "truncated-half": (GRID_CHUNK, lambda p: p.write_bytes(p.read_bytes()[: p.stat().st_size
                                                                          // 2])),
    "truncated-to-nothing": (GRID_CHUNK, lambda p: p.write_bytes(b"")),
    "last-bytes-cut": (GRID_CHUNK, lambda p: p.write_bytes(p.read_bytes()[:-7])),
    "one-bit-flipped": (GRID_CHUNK, lambda p: p.write_bytes(
        (b := p.read_bytes())[: len(b) // 2] + bytes([b[len(b) // 2] ^ 0x04])
        + b[len(b) // 2 + 1:])),
    "text-instead": (GRID_CHUNK, lambda p: p.write_text("not a chunk\n")),
    "npy-instead-of-npz": (GRID_CHUNK, _npy),
    "array-missing": (GRID_CHUNK, lambda p: _rewrite(p, drop="derivatives")),
    "wrong-shape": (GRID_CHUNK, lambda p: _rewrite(p, cut="values")),
    "hash-missing": (GRID_CHUNK, lambda p: _rewrite(p, drop="config_hash")),
    "a-folder-instead": (GRID_CHUNK, _folder),
    "analysis-truncated": (ANALYSIS_CHUNK, lambda p: p.write_bytes(p.read_bytes()[:300])),
}


@pytest.mark.parametrize("how", list(DAMAGE))
def test_a_damaged_chunk_is_moved_aside_and_recomputed(how, finished, reference, cli):
    """A finished chunk damaged in one way or another: the rerun names it in one line, moves
    it (untouched) into chunks/<stage>/corrupt/, records it in timings.json, computes it again
    and writes the uninterrupted tables, byte for byte."""
    rel, damage = DAMAGE[how]
    victim = finished / "study" / rel
    damage(victim)
    damaged = snapshot(victim) if victim.is_dir() else {"": victim.read_bytes()}
    res = cli(*ARGS, "--out", finished).ok("resume")
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and str(victim) in lines[0] and "moved it to" in lines[0], res._show()
    (aside,) = (victim.parent / "corrupt").iterdir()
    assert aside.name.startswith(victim.name + ".") and str(aside) in lines[0]
    assert (snapshot(aside) if aside.is_dir() else {"": aside.read_bytes()}) == damaged
    run = json.loads((finished / "study" / "timings.json").read_text())["runs"][-1]
    assert [m["chunk"] for m in run["moved_aside"]] == [rel]
    assert victim.is_file()
    _assert_same_tables(finished, reference)


def test_every_chunk_damaged(finished, reference, cli):
    """All four chunks damaged: one line for each, all moved aside and computed again."""
    victims = sorted((finished / "study" / "chunks").glob("*/*.npz"))
    assert len(victims) == 4
    for p in victims:
        p.write_bytes(p.read_bytes()[:-1])
    res = cli(*ARGS, "--out", finished).ok("resume")
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 4 and all(any(str(p) in ln for ln in lines) for p in victims)
    assert len(list((finished / "study" / "chunks").glob("*/corrupt/*"))) == 4
    _assert_same_tables(finished, reference)


@pytest.mark.parametrize("how", ["truncated", "edited"])
def test_a_damaged_config_json_is_refused(how, finished, cli):
    """config.json says which configuration made the chunks: truncated, or a field edited
    under its old hash, it is refused in one line naming it, and nothing changes."""
    path = finished / "study" / "config.json"
    doc = json.loads(path.read_text())
    path.write_text(path.read_text()[:50] if how == "truncated"
                    else json.dumps({**doc, "realizations": 6}))
    before = snapshot(finished)
    cli(*ARGS, "--out", finished).error(2, str(path), "cannot be read", "does not guess")
    assert_unchanged(before, finished)
    assert _leftovers(finished.parent) == []


def test_a_damaged_timings_json_is_moved_aside(finished, reference, cli):
    path = finished / "study" / "timings.json"
    path.write_text('{"runs": [{"exec')
    res = cli(*ARGS, "--out", finished).ok("resume")
    (aside,) = path.parent.glob("timings.json.*")
    assert aside.read_text() == '{"runs": [{"exec' and str(aside) in res.stderr
    assert len(json.loads(path.read_text())["runs"]) == 1
    _assert_same_tables(finished, reference)


# ----------------------------------------------------------------------------------------------
# locks (in this process, on a finished folder: the study's lock, DIR/study/.lock)


def _plant_lock(folder: Path, **fields) -> Path:
    record = {"format": 1, "pid": os.getpid(), "host": socket.gethostname(),
              "started": "2026-07-01T12:00:00Z", "process_start": None,
              "config_hash": "0123456789abcdef", "token": "planted", **fields}
    path = folder / ".lock"
    path.write_text(json.dumps(record) + "\n")
    return path


def test_a_stale_lock_is_taken_over(finished, reference, cli):
    """A lock whose process is gone (same host, dead pid) is taken over and recorded."""
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    _plant_lock(finished / "study", pid=p.pid)
    cli(*ARGS, "--out", finished).ok()
    run = json.loads((finished / "study" / "timings.json").read_text())["runs"][-1]
    assert run["lock_taken_over"]["pid"] == p.pid
    _assert_same_tables(finished, reference)
    assert _leftovers(finished.parent) == []


def test_a_live_lock_is_refused(finished, cli):
    """A lock held by a running process: refused in one line naming the folder, the pid and
    the lock file; nothing changes, the lock stays."""
    holder = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(120)"])
    try:
        lock = _plant_lock(finished / "study", pid=holder.pid)
        before = snapshot(finished)
        cli(*ARGS, "--out", finished).error(
            2, f"{finished / 'study'} is in use by pid {holder.pid} on host "
            f"{socket.gethostname()}", "wait for it to finish", f"remove {lock}")
        assert_unchanged(before, finished)
    finally:
        holder.kill()
        holder.wait()


def test_a_lock_from_another_host_is_refused(finished, cli):
    lock = _plant_lock(finished / "study", pid=1, host="elsewhere.invalid")
    before = snapshot(finished)
    cli(*ARGS, "--out", finished).error(2, "pid 1 on host elsewhere.invalid",
                                        "another host is not judged stale", str(lock))
    assert_unchanged(before, finished)


def test_an_unreadable_lock_is_refused(finished, cli):
    lock = finished / "study" / ".lock"
    lock.write_text("{garbage")
    before = snapshot(finished)
    cli(*ARGS, "--out", finished).error(2, str(lock), "cannot be read", "remove it")
    assert_unchanged(before, finished)


# ----------------------------------------------------------------------------------------------
# invalid options: one line naming the option, before any folder is made

INVALID = {
    "injected-lambda-nan": (["--injected-lambda", "nan"], "--injected-lambda"),
    "injected-lambda-inf": (["--injected-lambda", "inf"], "--injected-lambda"),
    "injected-lambda-minus-inf": (["--injected-lambda=-inf"], "--injected-lambda"),
    "realizations-0": (["--realizations", "0"], "realizations"),
    "realizations-negative": (["--realizations", "-1"], "realizations"),
    "realizations-huge": (["--realizations", "1000000000"], "realizations"),
    "realizations-not-a-number": (["--realizations", "1e9"], "--realizations"),
    "chunk-size-0": (["--chunk-size", "0"], "chunk-size"),
    "chunk-size-negative": (["--chunk-size", "-2"], "chunk-size"),
    "too-many-chunks": (["--realizations", "100000", "--chunk-size", "1"], "chunk"),
    "seed-negative": (["--seed", "-1"], "--seed"),
    "seed-2-to-the-70": (["--seed", str(2**70)], "--seed"),
    "unknown-model": (["--models", "JP,NoSuchCard"], "NoSuchCard"),
    "duplicate-models": (["--models", "JP,JP"], "duplicates"),
    "unknown-source": (["--sources", "nowhere"], "nowhere"),
    "unknown-injected-model": (["--injected-model", "NoSuchCard"], "NoSuchCard"),
    "reference-not-among-models": (["--reference-model", "DSR2"], "DSR2"),
    "unknown-statistics": (["--statistics", "huge"], "huge"),
    "nothing-to-do": (["--statistics", "", "--injected-statistics", ""], "nothing to do"),
    "H0-negative": (["--H0", "-5"], "H0"),
    "H0-nan": (["--H0", "nan"], "H0"),
    "Om0-above-1": (["--Om0", "2"], "Om0"),
}


@pytest.mark.parametrize("case", list(INVALID))
def test_invalid_options_fail_before_any_folder(case, tmp_path, cli):
    """Exit 2, one line naming the option (or the value at fault), and no folder, lock or
    staging folder made."""
    extra, word = INVALID[case]
    parent = tmp_path / "empty"
    parent.mkdir()
    cli(*ARGS, *extra, "--out", parent / "out").error(2, word)
    assert sorted(parent.iterdir()) == []


@pytest.mark.parametrize("case", ["injected-lambda-nan", "seed-2-to-the-70", "unknown-model"])
def test_invalid_options_leave_a_finished_folder_unchanged(case, finished, cli):
    extra, word = INVALID[case]
    before = snapshot(finished.parent)
    cli(*ARGS, *extra, "--out", finished).error(2, word)
    assert_unchanged(before, finished.parent)
    assert sorted(snapshot(finished.parent)) == sorted(before)


# ----------------------------------------------------------------------------------------------
# determinism


def test_the_same_command_twice_gives_the_same_tables(reference, tmp_path, cli):
    """The same command into a second folder: byte-identical tables; rerun on the finished
    folder: nothing computed again, the same tables."""
    out = tmp_path / "second"
    cli(*ARGS, "--out", out).ok()
    _assert_same_tables(out, reference)
    chunks = {k: p.stat().st_mtime_ns for k, p in _chunks(out).items()}
    cli(*ARGS, "--out", out).ok()
    assert {k: p.stat().st_mtime_ns for k, p in _chunks(out).items()} == chunks
    _assert_same_tables(out, reference)


def test_another_chunk_size_on_a_finished_folder_is_refused(finished, cli):
    """A different --chunk-size is another configuration (other chunk seeds, other tables):
    on a finished folder it is refused in one line, and nothing changes."""
    args = list(ARGS)
    args[args.index("--chunk-size") + 1] = "1"
    before = snapshot(finished.parent)
    cli(*args, "--out", finished).error(2, str(finished), "another")
    assert_unchanged(before, finished.parent)
