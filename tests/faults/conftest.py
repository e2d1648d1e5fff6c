"""The fault suite's harness: run the CLI as a user would and check how it fails.

Every case runs ``bayeslag.cli.main(argv)`` in this process (the ``cli`` fixture) or, where a
process boundary is the point (kills, Ctrl-C, concurrency, native crashes), ``python -m
bayeslag.cli`` in a subprocess (the ``proc`` fixture). A case then states what a careful user is owed:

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

import os
import subprocess
import sys
from collections import Counter
from pathlib import Path

import pytest
from faultkit import KIND_PROPERTY, Outcome, process_env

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


def _mount_tmpfs(where: Path, size_kib: int, readonly: bool) -> bool:
    """Mount a tmpfs of ``size_kib`` KiB at ``where`` (root only); False where not allowed."""
    where.mkdir(parents=True, exist_ok=True)
    opts = f"size={size_kib}k" + (",ro" if readonly else "")
    try:
        r = subprocess.run(["mount", "-t", "tmpfs", "-o", opts, "tmpfs", str(where)],
                           capture_output=True, timeout=20)
    except (OSError, subprocess.TimeoutExpired):
        return False
    return r.returncode == 0


@pytest.fixture
def disk(tmp_path, monkeypatch):
    """``disk(size_kib=64, readonly=False, seed=None)``: a folder on a small filesystem.

    Where the machine allows it (root, ``mount``), a real tmpfs of that size (read-only if
    asked; ``seed`` is a folder whose files are copied in first, through a writable mount
    that is then remounted read-only). Elsewhere a plain folder, and every ``os.fsync`` in
    this process fails with ENOSPC (or EROFS), which is where a full disk makes a flushed,
    fsynced write fail. Returns ``(path, mode)`` with ``mode`` "tmpfs" or "injected".
    """
    import errno
    import shutil

    mounted: list[Path] = []

    def make(size_kib: int = 64, readonly: bool = False,
             seed: Path | None = None) -> tuple[Path, str]:
        where = tmp_path / f"fs{len(mounted)}"
        if os.environ.get("BAYESLAG_FAULTS_NO_MOUNT") != "1" and _mount_tmpfs(
                where, max(size_kib, 4 if seed is None else 4096), False):
            mounted.append(where)
            if seed is not None:
                for p in Path(seed).iterdir():
                    if p.is_file():
                        shutil.copy2(p, where / p.name)
            if readonly:
                subprocess.run(["mount", "-o", "remount,ro", str(where)], check=True)
            elif seed is not None and size_kib < 4096:  # fill the rest: leave size_kib free
                fill = where / ".fill"
                free = shutil.disk_usage(where).free - size_kib * 1024
                if free > 0:
                    fill.write_bytes(b"\0" * free)
            return where, "tmpfs"
        where.mkdir(parents=True, exist_ok=True)
        if seed is not None:
            for p in Path(seed).iterdir():
                if p.is_file():
                    shutil.copy2(p, where / p.name)
        code = errno.EROFS if readonly else errno.ENOSPC

        def fail(fd):
            raise OSError(code, os.strerror(code))

        monkeypatch.setattr(os, "fsync", fail)
        return where, "injected"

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
