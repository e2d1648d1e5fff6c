"""Output folders and locks: a run's results replace a folder as a whole, or not at all.

A command that writes a result folder (``fit``, ``compare``, ``reproduce``) claims it with
:func:`output_folder`:

* an advisory lock beside the folder (``.NAME.lock``, :class:`~bayeslag._internal.locks.RunLock`)
  is held for the run, so that two runs cannot write one folder; a lock left by a dead process
  on this host is recognised and taken over;
* the run writes into a staging folder beside it (``.NAME.partial``) that carries a marker,
  ``.bayeslag-output.json``, with the kind of run and a fingerprint of its configuration;
* when the run is complete the staging folder is renamed onto ``NAME`` (the old folder, if any,
  is renamed aside first and removed after), so a reader sees the old results or the new ones,
  never a mixture;
* a folder that holds another run's results (another fingerprint, or a bayeslag folder without a
  marker) is refused unless ``overwrite``; a non-empty folder that bayeslag did not write is
  always refused, even with ``overwrite`` (bayeslag never deletes files it did not make);
* a resumable run (``resume=True``: ``reproduce``) whose staging folder or finished folder has
  the same fingerprint continues there instead of starting afresh.

Errors are :class:`OutputFolderError` (an existing folder; a ``FileExistsError``) and
:class:`~bayeslag._internal.locks.FolderInUse` (locked by a live process).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import shutil
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

from bayeslag._internal.jsonio import atomic_write_text, dumps
from bayeslag._internal.locks import RunLock

__all__ = [
    "MARKER",
    "OutputFolderError",
    "fingerprint",
    "fsync_dir",
    "output_folder",
]

#: The marker file of a result folder written by bayeslag.
MARKER = ".bayeslag-output.json"


class OutputFolderError(FileExistsError):
    """An output folder that holds other results (or files bayeslag did not write)."""


def fingerprint(kind: str, config: Mapping[str, Any]) -> str:
    """A short hash of a run's kind and configuration (canonical JSON, sorted keys)."""
    text = dumps({"kind": kind, "config": config}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def fsync_dir(folder: str | os.PathLike[str]) -> None:
    """Flush a directory to disk (fsync) so that renames inside it survive a crash (best effort)."""
    with contextlib.suppress(OSError):
        fd = os.open(folder, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def _read_marker(folder: Path) -> dict[str, Any] | None:
    try:
        return json.loads((folder / MARKER).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None


def _state(folder: Path) -> tuple[str, dict[str, Any] | None]:
    """("absent" | "empty" | "bayeslag" | "foreign", marker)."""
    if not folder.exists():
        return "absent", None
    if not folder.is_dir():
        raise OutputFolderError(f"{folder} exists and is not a folder; give a folder name")
    marker = _read_marker(folder)
    if marker is not None:
        return "bayeslag", marker
    entries = [p for p in folder.iterdir()]
    if not entries:
        return "empty", None
    prov = folder / "provenance.json"
    if prov.is_file():
        with contextlib.suppress(OSError, ValueError):
            doc = json.loads(prov.read_text(encoding="utf-8"))
            if isinstance(doc, dict) and "bayeslag" in json.dumps(doc.get("versions", {})):
                return "bayeslag", {}
    return "foreign", None


@contextlib.contextmanager
def output_folder(out: str | os.PathLike[str], *, kind: str, config: Mapping[str, Any],
                  overwrite: bool = False, resume: bool = False) -> Iterator[Path]:
    """Claim the result folder ``out`` for one run; yields the folder to write into.

    Parameters
    ----------
    out : path
        The result folder.
    kind : str
        The kind of run (``fit``, ``compare``, ``reproduce``), recorded in the marker.
    config : mapping
        The run's configuration (JSON-able); its :func:`fingerprint` tells a rerun of the same
        command from another run.
    overwrite : bool
        Replace a folder holding another bayeslag run's results (as a whole, at the end).
    resume : bool
        Continue in the staging folder, or in ``out`` itself, when it holds this
        configuration's (partial) results.

    Raises
    ------
    OutputFolderError
        ``out`` holds other results and ``overwrite`` is false, or holds files bayeslag did not
        write.
    FolderInUse
        Another live run holds the folder's lock.
    """
    out = Path(os.path.abspath(out))
    for parent in out.parents:
        if parent.exists() and not parent.is_dir():
            raise OutputFolderError(f"{out}: {parent} is a file, not a folder")
    out.parent.mkdir(parents=True, exist_ok=True)
    fp = fingerprint(kind, config)
    marker = {"kind": kind, "fingerprint": fp, "config": config}
    with RunLock(out, fp, path=out.parent / f".{out.name}.lock"):
        state, found = _state(out)
        if state == "foreign":
            raise OutputFolderError(
                f"{out} holds files not written by bayeslag; choose a new or empty folder "
                "(--overwrite only replaces bayeslag result folders)")
        same = state == "bayeslag" and found is not None and found.get("fingerprint") == fp
        if state == "bayeslag" and not same and not overwrite:
            what = (f"the results of another {found.get('kind', 'bayeslag')} run"
                    if found else "the results of another bayeslag run")
            raise OutputFolderError(
                f"{out} holds {what}; choose another folder, or replace it as a whole with "
                "--overwrite (overwrite=True)")
        if resume and same:
            atomic_write_text(out / MARKER, dumps(marker, indent=2) + "\n")
            yield out
            return
        staging = out.with_name(f".{out.name}.partial")
        staged = _read_marker(staging) if staging.is_dir() else None
        if staging.exists() and not (resume and staged is not None
                                     and staged.get("fingerprint") == fp):
            shutil.rmtree(staging) if staging.is_dir() else staging.unlink()
        staging.mkdir(exist_ok=True)
        atomic_write_text(staging / MARKER, dumps(marker, indent=2) + "\n")
        try:
            yield staging
        except BaseException:
            if not resume:
                shutil.rmtree(staging, ignore_errors=True)
            raise
        fsync_dir(staging)
        if out.exists():
            old = out.with_name(f".{out.name}.old-{os.getpid()}")
            os.rename(out, old)
            os.rename(staging, out)
            fsync_dir(out.parent)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.rename(staging, out)
            fsync_dir(out.parent)
