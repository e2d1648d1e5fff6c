"""The fault suite's harness: run the CLI as a user would and check how it fails.

Every case runs ``bayeslag.cli.main(argv)`` in this process (the ``cli`` fixture) or, where a
process boundary is the point (kills, Ctrl-C, concurrency, native crashes), ``python -m
bayeslag.cli`` in a subprocess (the ``proc`` fixture). A case then states what a careful user
is owed:

* :meth:`Outcome.error` — the exit status, stderr one line that names the problem (one or more
  words it must contain) and no traceback;
* :meth:`Outcome.ok` — exit 0 and no traceback;

and, with :func:`snapshot`, that no file that existed before the command changed.

Each case is counted by group (its module's ``GROUP``) and kind (``error``: a clear error;
``correct``: the correct result; ``resume``: an interrupted run resumed) by
:func:`pytest_terminal_summary`, which prints the table of the README's Reliability section
(``python -m pytest -m faults tests/faults -n 0`` or with xdist; the table comes from the
controller, which sees every report).
"""

from __future__ import annotations

import contextlib
import os
import subprocess
import sys
from collections import Counter
from pathlib import Path

import pytest

from faults.faultkit import KIND_PROPERTY, Outcome, process_env

REPO_ROOT = Path(__file__).resolve().parents[2]

_GROUP_PROPERTY = "fault_group"


@pytest.fixture
def cli(request, capsys):
    """``cli(*argv)``: run ``bayeslag.cli.main`` in this process; returns an :class:`Outcome`."""
    from bayeslag.cli import main

    def run(*argv: str) -> Outcome:
        argv_l = [str(a) for a in argv]
        capsys.readouterr()
        try:
            status = main(argv_l)
        except SystemExit as exc:  # argparse's exits (--help, usage errors)
            status = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 2)
        out, err = capsys.readouterr()
        return Outcome(argv_l, int(status), out, err, request)

    return run


@pytest.fixture
def proc(request):
    """``proc(*argv, timeout=...)``: ``python -m bayeslag.cli`` in a subprocess; an Outcome."""

    def run(*argv: str, timeout: float = 300, cwd: Path | None = None) -> Outcome:
        argv_l = [str(a) for a in argv]
        r = subprocess.run([sys.executable, "-m", "bayeslag.cli", *argv_l], capture_output=True,
                           text=True, timeout=timeout, env=process_env(), cwd=cwd)
        return Outcome(argv_l, r.returncode, r.stdout, r.stderr, request)

    return run


def _mount_tmpfs(where: Path, size_kib: int) -> bool:
    """Mount a tmpfs of ``size_kib`` KiB at ``where`` (root only); False where not allowed."""
    where.mkdir(parents=True, exist_ok=True)
    if os.environ.get("BAYESLAG_FAULTS_NO_MOUNT") == "1":
        return False
    try:
        r = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size_kib}k", "tmpfs",
                            str(where)], capture_output=True, timeout=20)
    except (OSError, subprocess.TimeoutExpired):
        return False
    return r.returncode == 0


class Disk:
    """A folder on a small filesystem that a case fills up or makes read-only.

    Where the machine allows it (root and ``mount``), a real tmpfs: :meth:`fill` writes a
    filler file that leaves ``leave_kib`` free, :meth:`readonly` remounts it read-only. Elsewhere
    (``mode == "injected"``) a plain folder, and from :meth:`fill`/:meth:`readonly` on every
    ``os.fsync`` of this process fails with ENOSPC/EROFS — where a flushed, fsynced write meets
    a full disk — so in-process cases still run (subprocess cases skip).
    """

    def __init__(self, path: Path, mode: str, monkeypatch) -> None:
        self.path, self.mode, self._mp = path, mode, monkeypatch

    def _inject(self, code: int) -> None:
        def fail(fd):
            raise OSError(code, os.strerror(code))

        self._mp.setattr(os, "fsync", fail)

    def fill(self, leave_kib: int = 0) -> Disk:
        """Use up the free space but ``leave_kib`` KiB."""
        import errno
        import shutil

        if self.mode == "tmpfs":
            free = shutil.disk_usage(self.path).free - leave_kib * 1024
            if free > 0:
                with open(self.path / ".fill", "wb") as fh:
                    with contextlib.suppress(OSError):
                        fh.write(b"\0" * free)
        else:
            self._inject(errno.ENOSPC)
        return self

    def readonly(self) -> Disk:
        """Make the filesystem read-only."""
        import errno

        if self.mode == "tmpfs":
            subprocess.run(["mount", "-o", "remount,ro", str(self.path)], check=True)
        else:
            self._inject(errno.EROFS)
        return self

    def files(self) -> dict[str, str]:
        """The snapshot of the folder without the filler file."""
        from faults.faultkit import snapshot

        return {k: v for k, v in snapshot(self.path).items() if k != ".fill"}


@pytest.fixture
def disk(tmp_path, monkeypatch):
    """``disk(size_kib=4096)``: a :class:`Disk` (a small tmpfs where the machine allows it)."""
    mounted: list[Path] = []

    def make(size_kib: int = 4096) -> Disk:
        where = tmp_path / f"fs{len(mounted)}"
        if _mount_tmpfs(where, size_kib):
            mounted.append(where)
            return Disk(where, "tmpfs", monkeypatch)
        return Disk(where, "injected", monkeypatch)

    yield make
    for where in mounted:
        subprocess.run(["umount", "-l", str(where)], capture_output=True)


# ----------------------------------------------------------------------------------------------
# counting: the Reliability table


def _group_of(item: pytest.Item) -> str:
    mod = getattr(item, "module", None)
    return getattr(mod, "GROUP", Path(str(item.fspath)).stem.removeprefix("test_"))


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config, items):
    """Mark every case of this folder ``faults`` and record its group (for the summary)."""
    for item in items:
        if Path(str(item.fspath)).parent == Path(__file__).parent:
            item.add_marker(pytest.mark.faults)
            item.user_properties.append((_GROUP_PROPERTY, _group_of(item)))


_COUNTS: Counter = Counter()
_FAILED: Counter = Counter()


def pytest_runtest_logreport(report):
    """Count each finished case by (group, kind), and failures by group."""
    props = dict(report.user_properties)
    if _GROUP_PROPERTY not in props:
        return
    if report.when == "call" or (report.when == "setup" and report.outcome != "passed"):
        group = props[_GROUP_PROPERTY]
        if report.outcome == "passed":
            _COUNTS[group, props.get(KIND_PROPERTY, "correct")] += 1
        elif report.outcome == "failed":
            _FAILED[group] += 1
        else:
            _COUNTS[group, "skipped"] += 1


def pytest_terminal_summary(terminalreporter):
    """Print the Reliability table: cases per group, by outcome."""
    if not _COUNTS and not _FAILED:
        return
    groups = sorted({g for g, _ in _COUNTS} | set(_FAILED))
    kinds = ["error", "correct", "resume", "skipped"]
    tr = terminalreporter
    tr.write_sep("=", "fault suite (README: Reliability)")
    tr.write_line("| group | cases | clear error | correct result | resumed | skipped | failed |")
    tr.write_line("|---|---:|---:|---:|---:|---:|---:|")
    total = Counter()
    for g in groups:
        row = [_COUNTS[g, k] for k in kinds]
        n = sum(row) + _FAILED[g]
        total.update({k: _COUNTS[g, k] for k in kinds})
        total["failed"] += _FAILED[g]
        total["n"] += n
        tr.write_line(f"| {g} | {n} | " + " | ".join(str(x) for x in row) + f" | {_FAILED[g]} |")
    tr.write_line(f"| **all** | {total['n']} | " + " | ".join(str(total[k]) for k in kinds)
                  + f" | {total['failed']} |")
