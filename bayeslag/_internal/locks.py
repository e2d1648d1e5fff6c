"""Advisory folder locks (:class:`RunLock`): one run at a time in a folder.

A study run holds ``DIR/.lock`` from before it reads or writes ``config.json`` until it ends
(also by an exception or Ctrl-C); a command writing a result folder holds ``.NAME.lock`` beside
it (:func:`bayeslag._internal.outputs.output_folder`). The lock file is created atomically
(``os.open`` with ``O_CREAT | O_EXCL``: of two runs started together exactly one creates it)
and holds one JSON object::

    {"format": 1, "pid": 1234, "host": "node7", "started": "2026-07-01T12:00:00Z",
     "started_unix": 1782907200.0, "process_start": 987654, "command": "bayeslag reproduce ...",
     "config_hash": "c0477afcbdbad4a1", "token": "<uuid4 hex>"}

(``process_start``: the holder's start time in clock ticks since boot, from ``/proc``, or null;
``token``: what the holder checks before it removes the file.) A second run is refused with
:class:`FolderInUse` (a ``ValueError``: one line and exit 2 in the CLI; the study raises its
subclass :class:`~bayeslag.study.config.StudyLocked`), whose message names the folder, the
holder and the lock file.

A lock is *stale* when its holder is gone: same host and the pid is not running (``os.kill(pid,
0)`` raises ``ProcessLookupError``), is a zombie, or is another process that reused the pid (its
start time differs). A stale lock is taken over: under a short-lived breaker file
(the lock file's name + ``.break``, created with ``O_EXCL``, so that of several runs that
found the same stale lock one breaks it) the lock is checked to be unchanged and renamed aside,
then the run creates its own with ``O_EXCL`` again; what was taken over is returned in
:attr:`RunLock.taken_over` (the runner records it in ``timings.json``). A lock from another host
is never judged stale (its pid means nothing here): the message says so and names the file to
remove once that run is known to be gone. A lock file that cannot be read (empty, not JSON)
after a short wait — a live holder writes it within microseconds of creating it — is refused
the same way.
"""

from __future__ import annotations

import contextlib
import datetime
import json
import os
import shlex
import socket
import sys
import time
import uuid
from pathlib import Path
from typing import Any

__all__ = ["LOCK_NAME", "FolderInUse", "RunLock"]


class FolderInUse(ValueError):
    """A folder locked by another run (the message names the holder and the lock file)."""


#: The lock file's name inside the locked folder.
LOCK_NAME = ".lock"
_FORMAT = 1
_UNREADABLE_WAIT_S = 2.0  # how long a lock file may stay unreadable before it is refused
_BREAKER_STALE_S = 10.0  # a breaker file older than this was left by a dead process
_TRY_S = 30.0  # how long to keep trying while other runs create, break and release the lock


def _process_start(pid: int) -> int | None:
    """Start time of ``pid`` in clock ticks since boot (``/proc``), or None where unknown."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text(encoding="ascii", errors="replace")
        return int(text[text.rindex(")") + 2:].split()[19])
    except (OSError, ValueError, IndexError):
        return None


def _process_state(pid: int) -> str | None:
    """The one-letter state of ``pid`` (``/proc``: R, S, Z, ...), or None where unknown."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text(encoding="ascii", errors="replace")
        return text[text.rindex(")") + 2:].split()[0]
    except (OSError, ValueError, IndexError):
        return None


def _gone(pid: int, process_start: Any) -> bool:
    """Whether process ``pid`` of this host (started at ``process_start``) no longer runs."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    except OSError:  # PermissionError: it exists (another user's); anything else: assume alive
        return False
    if _process_state(pid) in ("Z", "X"):  # exited, not yet reaped
        return True
    now = _process_start(pid)
    return isinstance(process_start, int) and now is not None and now != process_start


class RunLock:
    """The advisory lock of one folder for the duration of a run (a context manager).

    Parameters
    ----------
    folder : path
        The locked folder (it must exist, unless ``path`` is given); the lock file is
        ``folder/.lock``.
    config_hash : str, optional
        The hash of the run's configuration, recorded in the lock (for the message of a
        second run).
    path : path, optional
        Another lock file (e.g. ``.NAME.lock`` beside a folder that does not exist yet).
    error : type
        The exception raised when the folder is in use (a :class:`FolderInUse` subclass).

    Attributes
    ----------
    path : Path
        The lock file.
    taken_over : dict or None
        The record of the stale lock this run took over (with ``reason``), or None.
    """

    def __init__(self, folder: str | os.PathLike[str], config_hash: str | None = None, *,
                 path: str | os.PathLike[str] | None = None,
                 error: type[FolderInUse] = FolderInUse) -> None:
        self.folder = Path(folder)
        self.path = self.folder / LOCK_NAME if path is None else Path(path)
        self.config_hash = config_hash
        self.error = error
        self.taken_over: dict[str, Any] | None = None
        self._token: str | None = None

    # -- the record ------------------------------------------------------------------------

    def _record(self) -> dict[str, Any]:
        now = time.time()
        stamp = datetime.datetime.fromtimestamp(now, datetime.UTC)
        return {"format": _FORMAT, "pid": os.getpid(), "host": socket.gethostname(),
                "started": stamp.strftime("%Y-%m-%dT%H:%M:%SZ"), "started_unix": now,
                "process_start": _process_start(os.getpid()),
                "command": shlex.join(sys.argv)[:2000], "config_hash": self.config_hash,
                "token": uuid.uuid4().hex}

    def _read(self) -> tuple[bytes | None, dict[str, Any] | None]:
        """(raw bytes or None when absent, the record or None when it cannot be read)."""
        try:
            raw = self.path.read_bytes()
        except FileNotFoundError:
            return None, None
        except OSError:
            return b"", None
        try:
            doc = json.loads(raw.decode("utf-8"))
        except (UnicodeDecodeError, ValueError):
            return raw, None
        if not isinstance(doc, dict) or not isinstance(doc.get("pid"), int) \
                or not isinstance(doc.get("host"), str):
            return raw, None
        return raw, doc

    def _stale(self, holder: dict[str, Any]) -> str | None:
        """Why the lock of ``holder`` is stale, or None when its holder may be running."""
        if holder["host"] != socket.gethostname():
            return None
        pid = holder["pid"]
        if pid <= 0:
            return None
        if _gone(pid, holder.get("process_start")):
            return f"pid {pid} on this host is no longer running"
        return None

    def _message(self, holder: dict[str, Any]) -> str:
        since = holder.get("started") or "an unknown time"
        what = f"{self.folder} is in use by pid {holder['pid']} on host {holder['host']} " \
               f"since {since}"
        if holder.get("config_hash"):
            what += f" (configuration {holder['config_hash']})"
        if holder["host"] != socket.gethostname():
            return (f"{what}; a lock from another host is not judged stale automatically: wait "
                    f"for that run to finish, or remove {self.path} if no process on "
                    f"{holder['host']} uses the folder")
        return f"{what}; wait for it to finish, or remove {self.path} if that process is gone"

    # -- taking and releasing --------------------------------------------------------------

    def acquire(self) -> RunLock:
        """Take the lock (taking over a stale one).

        Returns
        -------
        RunLock
            This lock, held.

        Raises
        ------
        FolderInUse
            Another run holds the lock (or its lock file cannot be read); the ``error`` class.
        """
        if self._token is not None:
            raise RuntimeError(f"{self.path} is already held by this RunLock")
        first_unreadable: float | None = None
        deadline = time.monotonic() + _TRY_S
        while time.monotonic() < deadline:
            record = self._record()
            try:
                fd = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                raw, holder = self._read()
                if raw is None:  # released meanwhile: try again
                    continue
                if holder is None:
                    now = time.monotonic()
                    first_unreadable = first_unreadable if first_unreadable is not None else now
                    if now - first_unreadable < _UNREADABLE_WAIT_S:
                        time.sleep(0.05)
                        continue
                    raise self.error(
                        f"{self.folder} is locked by {self.path}, which cannot be read (not a "
                        f"lock record: {raw[:60]!r}); remove it if no run uses the folder"
                    ) from None
                reason = self._stale(holder)
                if reason is None:
                    raise self.error(self._message(holder)) from None
                self._break(raw, holder, reason)
                continue
            try:
                with os.fdopen(fd, "w", encoding="utf-8") as fh:
                    fh.write(json.dumps(record) + "\n")
                    fh.flush()
                    os.fsync(fh.fileno())
            except BaseException:
                with contextlib.suppress(OSError):
                    os.unlink(self.path)
                raise
            self._token = record["token"]
            return self
        raise self.error(f"{self.folder}: could not take the lock {self.path} (it keeps "
                          "changing); is another run starting there?")

    def _break(self, raw: bytes, holder: dict[str, Any], reason: str) -> None:
        """Move the stale lock ``raw`` aside, if it is still there, under the breaker file."""
        breaker = self.path.with_name(self.path.name + ".break")
        try:
            fd = os.open(breaker, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:  # another run is breaking it, or died doing so
            try:
                age = time.time() - breaker.stat().st_mtime
            except FileNotFoundError:
                return
            if age > _BREAKER_STALE_S:
                with contextlib.suppress(FileNotFoundError):
                    breaker.unlink()
            else:
                time.sleep(0.01)
            return
        try:
            os.write(fd, f"{os.getpid()}\n".encode())
            os.close(fd)
            try:
                if self.path.read_bytes() != raw:  # changed meanwhile: judge it again
                    return
            except FileNotFoundError:
                return
            aside = self.path.with_name(f"{self.path.name}.stale-{holder['pid']}-{os.getpid()}-"
                                        f"{uuid.uuid4().hex[:8]}")
            os.rename(self.path, aside)
            with contextlib.suppress(OSError):
                aside.unlink()
            self.taken_over = {**holder, "reason": reason}
        finally:
            with contextlib.suppress(FileNotFoundError):
                breaker.unlink()

    def release(self) -> None:
        """Remove the lock file if it is still this lock's (a no-op when not held)."""
        if self._token is None:
            return
        token, self._token = self._token, None
        _, holder = self._read()
        if holder is not None and holder.get("token") == token:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(self.path)

    @property
    def held(self) -> bool:
        """Whether this lock is held."""
        return self._token is not None

    def __enter__(self) -> RunLock:
        return self.acquire()

    def __exit__(self, *exc: object) -> None:
        self.release()
