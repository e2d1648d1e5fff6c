"""The files of a study directory: chunk paths, reading and checking chunks, the directory.

Reading a chunk checks that it is a complete ``.npz`` archive (every member read to its end, so
the archive's CRC-32 checks catch a flipped bit), that it carries the study's configuration
hash, and that it holds the arrays of its stage with their shapes (:func:`chunk_layout`). A
chunk that fails the first or the last check is *unreadable* (:func:`chunk_problem` says why):
a resumed run moves it aside (:func:`move_aside`, into ``chunks/<stage>/corrupt/``; nothing is
deleted) and computes it again. A readable chunk of another configuration is never moved: the
run is refused (:class:`~bayeslag.study.config.StudyConfigMismatch`).

Preparing the directory writes ``config.json`` once, refuses a directory of another
configuration or whose ``config.json`` cannot be read or was altered
(:class:`~bayeslag.study.config.StudyCorrupt`: bayeslag does not guess which configuration made
the chunks), and removes the temporary chunk files a killed run left behind. Callers hold the
directory's :class:`~bayeslag.study.lock.RunLock` meanwhile.
"""

from __future__ import annotations

import contextlib
import datetime
import json
import os
import struct
import zipfile
import zlib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from bayeslag._internal.jsonio import atomic_write_text
from bayeslag.study.config import (
    ANALYSIS_QUANTITIES,
    STUDY_FORMAT,
    StudyConfig,
    StudyConfigError,
    StudyConfigMismatch,
    StudyCorrupt,
)

__all__ = [
    "CORRUPT_DIR",
    "check_hash",
    "chunk_layout",
    "chunk_path",
    "chunk_problem",
    "load_chunk",
    "move_aside",
    "prepare_dir",
    "read_config",
    "read_timings",
    "stored_config",
]

#: The folder (inside ``chunks/<stage>/``) that unreadable chunks are moved into.
CORRUPT_DIR = "corrupt"
#: A layout: array name → (shape, dtype kind: "f" float, "i" integer, "U" string).
Layout = Mapping[str, tuple[tuple[int, ...], str]]
# What reading a damaged archive raises (a header that claims a huge shape: MemoryError).
_READ_ERRORS = (OSError, EOFError, ValueError, KeyError, zipfile.BadZipFile, zlib.error,
                NotImplementedError, struct.error, OverflowError, MemoryError)
_ZIP_MAGIC = b"PK\x03\x04"


def chunk_path(out_dir: Path, stage: str, key: str) -> Path:
    """Path of a chunk file: ``<out_dir>/chunks/<stage>/<key>.npz``."""
    return out_dir / "chunks" / stage / f"{key}.npz"


def chunk_layout(config: StudyConfig, stage: str, spec: Mapping[str, Any]) -> Layout:
    """The arrays a chunk of ``stage`` holds, with their shapes and dtype kinds.

    Parameters
    ----------
    config : StudyConfig
        The study's configuration.
    stage : {"grid", "analysis"}
        The chunk's stage.
    spec : mapping
        The chunk's specification (:mod:`bayeslag.study.specs`): a grid chunk's
        ``grid_points`` and ``num_kept``, an analysis chunk's ``block``.

    Returns
    -------
    dict of str to (tuple of int, str)
        Array name → (shape, dtype kind).
    """
    if stage == "grid":
        n, rows = int(spec["grid_points"]), int(spec["num_kept"])
        return {"grid": ((n,), "f"), "values": ((rows, n), "f"),
                "derivatives": ((rows, n), "f"), "num_events": ((rows,), "i"),
                "seconds": ((2,), "f"), "config_hash": ((), "U")}
    if stage != "analysis":
        raise ValueError(f"stage must be 'grid' or 'analysis', got {stage!r}")
    block = int(spec["block"])
    rows = min(config.chunk_size, config.realizations - block * config.chunk_size)
    shape = (rows, len(config.models))
    out: dict[str, tuple[tuple[int, ...], str]] = {
        f"{name}/{q}": (shape, "f") for name, _ in config.groups for q in ANALYSIS_QUANTITIES}
    out["seconds"] = ((1,), "f")
    out["config_hash"] = ((), "U")
    return out


def _reason(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    text = text if len(text) <= 160 else text[:159] + "…"
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


class _Unreadable(Exception):
    """A chunk file that is not a complete archive of its stage (the message says why)."""


def _read(path: Path) -> dict[str, np.ndarray]:
    """The arrays of an ``.npz`` file, each read to its end; _Unreadable if it is damaged."""
    try:
        if path.is_dir():
            raise _Unreadable("a folder, not a file")
        with open(path, "rb") as fh:  # np.load(path) leaks its file when the zip is bad
            head = fh.read(4)
            if head != _ZIP_MAGIC:
                raise _Unreadable("empty file" if not head else
                                  f"not an .npz (zip) archive: it begins {head!r}")
            fh.seek(0)
            with np.load(fh, allow_pickle=False) as z:
                return {k: z[k] for k in z.files}
    except PermissionError:  # the system refuses: not damage (exit 1 in the CLI)
        raise
    except _READ_ERRORS as exc:
        raise _Unreadable(_reason(exc)) from None


def _check_config_hash(path: Path, data: Mapping[str, np.ndarray], config_hash: str) -> None:
    found = str(data["config_hash"]) if "config_hash" in data else ""
    if found != config_hash:
        raise StudyConfigMismatch(f"{path} was made by configuration {found or '(none)'}, not "
                                  f"{config_hash}; use a new directory")


def chunk_problem(path: Path, config_hash: str, layout: Layout) -> str | None:
    """Why a finished chunk file cannot be used, or None when it is sound.

    Parameters
    ----------
    path : Path
        The chunk's ``.npz`` file.
    config_hash : str
        The hash of the study's configuration (:attr:`StudyConfig.hash`).
    layout : mapping
        The arrays it must hold (:func:`chunk_layout`).

    Returns
    -------
    str or None
        What is wrong with it (truncated, not an archive, a failed CRC check, missing arrays,
        wrong shapes), or None.

    Raises
    ------
    StudyConfigMismatch
        The chunk is readable but was made by another configuration (never moved aside).
    """
    try:
        data = _read(path)
    except _Unreadable as exc:
        return str(exc)
    if "config_hash" in data and data["config_hash"].dtype.kind == "U" \
            and data["config_hash"].shape == ():
        _check_config_hash(path, data, config_hash)
    try:
        _read_layout(data, layout)
    except _Unreadable as exc:
        return str(exc)
    return None


def _read_layout(data: Mapping[str, np.ndarray], layout: Layout) -> None:
    missing = [k for k in layout if k not in data]
    if missing:
        raise _Unreadable(f"{len(missing)} of its {len(layout)} arrays missing "
                          f"({', '.join(missing[:3])}{', …' if len(missing) > 3 else ''})")
    for k, (shape, kind) in layout.items():
        a = data[k]
        if tuple(a.shape) != tuple(shape) or a.dtype.kind != kind:
            raise _Unreadable(f"array {k} has shape {tuple(a.shape)} and dtype {a.dtype}, "
                              f"expected {tuple(shape)} of kind {kind!r}")


def load_chunk(path: Path, config_hash: str, layout: Layout | None = None
               ) -> dict[str, np.ndarray]:
    """The arrays of a chunk file, checked against the study's configuration hash.

    Parameters
    ----------
    path : Path
        The chunk's ``.npz`` file.
    config_hash : str
        The hash of the study's configuration (:attr:`StudyConfig.hash`).
    layout : mapping, optional
        The arrays it must hold (:func:`chunk_layout`); None checks only that it is readable.

    Returns
    -------
    dict of str to ndarray
        The chunk's arrays, without ``config_hash``.

    Raises
    ------
    StudyConfigMismatch
        When the chunk was made by another configuration.
    StudyCorrupt
        When it cannot be read (the message names it; rerunning the study recomputes it).
    """
    try:
        data = _read(path)
    except _Unreadable as exc:
        raise StudyCorrupt(_chunk_damaged(path, str(exc))) from None
    _check_config_hash(path, data, config_hash)
    if layout is not None:
        try:
            _read_layout(data, layout)
        except _Unreadable as exc:
            raise StudyCorrupt(_chunk_damaged(path, str(exc))) from None
    data.pop("config_hash")
    return data


def _chunk_damaged(path: Path, why: str) -> str:
    return (f"{path} cannot be read ({why}); run the study again with the same configuration "
            "to move it aside and compute it again")


def _stamp() -> str:
    return datetime.datetime.now(datetime.UTC).strftime("%Y%m%dT%H%M%S.%fZ")


def move_aside(path: Path, folder: Path | None = None) -> Path:
    """Move an unreadable file into ``folder`` (default: ``<its folder>/corrupt``), never delete.

    Parameters
    ----------
    path : Path
        The file (or whatever stands at its place).
    folder : Path, optional
        Where to move it; created if absent.

    Returns
    -------
    Path
        Its new path, ``<folder>/<name>.<UTC time stamp>`` (unique).
    """
    folder = path.parent / CORRUPT_DIR if folder is None else folder
    folder.mkdir(parents=True, exist_ok=True)
    for i in range(1000):
        dest = folder / f"{path.name}.{_stamp()}{f'-{i}' if i else ''}"
        if not dest.exists():
            os.rename(path, dest)
            return dest
    raise FileExistsError(f"no free name to move {path} aside in {folder}")  # pragma: no cover


def read_config(path: Path) -> dict[str, Any]:
    """The stored configuration of a study directory (``config.json``) as a dict.

    Parameters
    ----------
    path : Path
        The ``config.json`` file.

    Returns
    -------
    dict
        Its fields (as written by :func:`prepare_dir`: the hash and :meth:`StudyConfig.to_dict`).

    Raises
    ------
    FileNotFoundError
        When it does not exist.
    StudyCorrupt
        When it is not a JSON object (truncated, edited, not a file).
    """
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise
    except PermissionError:
        raise
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise StudyCorrupt(_config_damaged(path, _reason(exc))) from None
    if not isinstance(doc, dict):
        raise StudyCorrupt(_config_damaged(path, f"not a JSON object: {type(doc).__name__}"))
    return doc


def _config_damaged(path: Path, why: str) -> str:
    return (f"{path} cannot be read as a study configuration ({why}); it records which "
            f"configuration made the chunks of {path.parent}, and bayeslag does not guess: "
            "restore it, or use a new directory")


def stored_config(path: Path, doc: Mapping[str, Any] | None = None) -> StudyConfig:
    """The configuration stored in a study directory's ``config.json``, checked.

    Parameters
    ----------
    path : Path
        The ``config.json`` file.
    doc : mapping, optional
        Its contents, if already read (:func:`read_config`).

    Returns
    -------
    StudyConfig
        The configuration; its hash is the stored one.

    Raises
    ------
    FileNotFoundError
        When it does not exist.
    StudyCorrupt
        When it cannot be read, is not a valid configuration or its fields do not give its
        stored hash (the message names the file).
    """
    doc = read_config(path) if doc is None else doc
    try:
        stored = StudyConfig.from_dict(doc)
    except (StudyConfigError, KeyError, TypeError, ValueError) as exc:
        raise StudyCorrupt(_config_damaged(path, f"not a valid configuration: "
                                                 f"{_reason(exc)}")) from None
    if stored.hash != doc.get("hash"):
        raise StudyCorrupt(_config_damaged(path, f"its fields give hash {stored.hash}, not the "
                                                 f"stored {doc.get('hash')}"))
    return stored


def prepare_dir(config: StudyConfig, out_dir: Path) -> None:
    """Prepare a study directory for a (possibly resumed) run.

    Creates it, writes ``config.json`` (the configuration and its hash) if absent and removes
    the temporary files a killed run left behind (``.<name>.<random>.tmp`` of a chunk,
    ``timings.json`` or ``config.json``). Call it holding the directory's
    :class:`~bayeslag.study.lock.RunLock` (a live run's temporary files are not stale).

    Parameters
    ----------
    config : StudyConfig
        The study's configuration.
    out_dir : Path
        The study directory.

    Raises
    ------
    StudyConfigMismatch
        When the directory holds a study of another configuration (the message names the
        fields that differ) or of another study format.
    StudyCorrupt
        When its ``config.json`` cannot be read, or its fields do not match its hash.
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / "config.json"
    mine = {"hash": config.hash, **config.to_dict()}
    if path.exists() or path.is_symlink():
        old = read_config(path)
        if old.get("format") != STUDY_FORMAT:
            raise StudyConfigMismatch(
                f"{out_dir} holds a study of format {old.get('format')!r}, not "
                f"{STUDY_FORMAT} (another bayeslag version); use a new directory")
        if old != mine:
            stored_config(path, old)  # StudyCorrupt when its fields and hash disagree
            diff = sorted(k for k in set(old) | set(mine) if old.get(k) != mine.get(k)
                          and k != "hash")
            raise StudyConfigMismatch(
                f"{out_dir} holds a study with another configuration (differs in "
                f"{', '.join(diff) or 'hash'}: existing {old.get('hash')}, requested "
                f"{config.hash}); use a new directory or the same configuration")
    else:
        atomic_write_text(path, json.dumps(mine, indent=2, sort_keys=True) + "\n")
    # left by a killed run (chunks, timings.json, config.json): never complete, never renamed
    for pattern in ("chunks/*/.*.tmp", ".*.tmp"):
        for stale in out_dir.glob(pattern):
            with contextlib.suppress(FileNotFoundError):
                stale.unlink()


def read_timings(path: Path) -> tuple[dict[str, Any], dict[str, str] | None]:
    """The run records of ``timings.json``; one that cannot be read is moved aside.

    Parameters
    ----------
    path : Path
        The ``timings.json`` file.

    Returns
    -------
    tuple of (dict, dict or None)
        ``{"runs": [...]}`` (empty when absent or unreadable) and, when it was unreadable,
        ``{"file", "moved_to", "reason"}``.
    """
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
        if isinstance(doc, dict) and isinstance(doc.get("runs"), list):
            return doc, None
        why = "not an object with a list of runs"
    except FileNotFoundError:
        return {"runs": []}, None
    except PermissionError:
        raise
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        why = _reason(exc)
    dest = move_aside(path, path.parent)
    return {"runs": []}, {"file": str(path), "moved_to": str(dest), "reason": why}


def check_hash(path: Path, config_hash: str) -> None:
    """Check that a finished chunk file was made by this configuration.

    Parameters
    ----------
    path : Path
        The chunk's ``.npz`` file.
    config_hash : str
        The hash of the study's configuration (:attr:`StudyConfig.hash`).

    Raises
    ------
    StudyConfigMismatch
        When the chunk carries another hash, or none.
    StudyCorrupt
        When it cannot be read.
    """
    load_chunk(path, config_hash)
