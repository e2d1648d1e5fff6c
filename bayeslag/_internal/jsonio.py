"""The one JSON encoder, the one atomic file writer and the one provenance writer.

Every file bayeslag writes goes through :func:`atomic_open` (a temporary file beside the
target, flushed and fsynced, then renamed into place), so a file is either absent or complete.
The encoder knows NumPy and paths only: no domain types.
"""

from __future__ import annotations

import contextlib
import datetime
import importlib.metadata
import json
import math
import os
import platform
import shlex
import subprocess
import sys
import tempfile
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "atomic_open",
    "atomic_path",
    "atomic_savez",
    "atomic_write_text",
    "dumps",
    "git_revision",
    "json_default",
    "package_versions",
    "provenance",
    "to_plain",
    "write_json",
    "write_provenance",
]

_PACKAGES = ("bayeslag", "jax", "jaxlib", "numpyro", "numpy", "scipy", "astropy", "arviz",
             "arviz-base", "arviz-stats", "arviz-plots", "xarray", "matplotlib", "jaxns", "dask",
             "distributed")


# ----------------------------------------------------------------------------------------------
# encoding


def json_default(obj: Any) -> Any:
    """``default=`` hook of :func:`json.dumps`: NumPy arrays and scalars, paths."""
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.integer | np.floating | np.bool_):
        return obj.item()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def to_plain(obj: Any, *, nonfinite_as_none: bool = False) -> Any:
    """Plain Python (dict, list, str, int, float, bool, None) from nested containers of NumPy.

    Parameters
    ----------
    obj : any
        Mappings, lists, tuples, NumPy arrays and scalars, paths, plain values.
    nonfinite_as_none : bool
        Write NaN and ±inf as None (JSON ``null``) instead of keeping them.
    """
    if isinstance(obj, Mapping):
        return {k: to_plain(v, nonfinite_as_none=nonfinite_as_none) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [to_plain(v, nonfinite_as_none=nonfinite_as_none) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_plain(obj.tolist(), nonfinite_as_none=nonfinite_as_none)
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, Path):
        return str(obj)
    if nonfinite_as_none and isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def dumps(obj: Any, **kwargs: Any) -> str:
    """:func:`json.dumps` with :func:`json_default`."""
    return json.dumps(obj, default=json_default, **kwargs)


# ----------------------------------------------------------------------------------------------
# atomic writing


def _umask_mode() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


@contextlib.contextmanager
def atomic_open(path: str | os.PathLike[str], mode: str = "w") -> Iterator[Any]:
    """Open a temporary file beside ``path`` for writing, moved onto ``path`` when complete.

    On success the file is flushed, fsynced and renamed onto ``path`` (``os.replace``), so
    ``path`` is either absent, its old content, or complete; on failure the temporary file is
    removed and ``path`` is untouched.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.chmod(tmp, _umask_mode())  # mkstemp makes 0600; results are ordinary files
    try:
        with os.fdopen(fd, mode, **({} if "b" in mode else
                                    {"encoding": "utf-8", "newline": ""})) as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """A temporary path beside ``path`` for a library that writes by file name.

    The block writes the file at the yielded path (same suffix as ``path``, so format detection
    by suffix still works); when it completes the file is fsynced and renamed onto ``path``. On
    failure the temporary file is removed and ``path`` is untouched.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.",
                               suffix=f".tmp{path.suffix}")
    os.close(fd)
    os.chmod(tmp, _umask_mode())
    try:
        yield Path(tmp)
        fd = os.open(tmp, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def atomic_write_text(path: str | os.PathLike[str], text: str) -> Path:
    """Write a text file atomically (:func:`atomic_open`); returns the path."""
    with atomic_open(path, "w") as fh:
        fh.write(text)
    return Path(path)


def atomic_savez(path: str | os.PathLike[str], arrays: Mapping[str, Any]) -> Path:
    """Write an .npz atomically (:func:`atomic_open`); returns the path."""
    with atomic_open(path, "wb") as fh:
        np.savez(fh, **arrays)
    return Path(path)


def write_json(path: str | os.PathLike[str], obj: Any, *, indent: int | None = 2,
               **kwargs: Any) -> Path:
    """Write ``obj`` as JSON (:func:`dumps`, newline-terminated) atomically."""
    return atomic_write_text(path, dumps(obj, indent=indent, **kwargs) + "\n")


# ----------------------------------------------------------------------------------------------
# provenance


def package_versions() -> dict[str, str]:
    """Installed versions of bayeslag and the libraries its results depend on."""
    out = {}
    for name in _PACKAGES:
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            continue
    return out


def git_revision(start: Path | None = None) -> str:
    """The git commit of the checkout bayeslag runs from (``+dirty`` if modified), or 'unknown'."""
    where = start or Path(__file__).resolve().parent
    try:
        rev = subprocess.run(["git", "rev-parse", "HEAD"], cwd=where, capture_output=True,
                             text=True, timeout=10, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                               cwd=where, capture_output=True, text=True, timeout=10).stdout
        return rev + ("+dirty" if dirty.strip() else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def provenance(command: list[str] | None = None, config: dict[str, Any] | None = None
               ) -> dict[str, Any]:
    """A JSON-serialisable record of how a result was made.

    Parameters
    ----------
    command : list of str, optional
        The command's arguments after ``bayeslag`` (default: ``sys.argv[1:]``).
    config : dict, optional
        The configuration of the run.

    Returns
    -------
    dict
        ``command``, ``config``, ``git_revision``, ``versions``, ``python``, ``platform``,
        ``created_utc``.
    """
    return {
        # shlex.join: an empty argument (--statistics '') survives, the command stays runnable
        "command": shlex.join(["bayeslag",
                               *(command if command is not None else sys.argv[1:])]),
        "config": config or {},
        "git_revision": git_revision(),
        "versions": package_versions(),
        "python": platform.python_version(),
        "platform": platform.platform(),
        "created_utc": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
    }


def write_provenance(path: str | os.PathLike[str], command: list[str] | None = None,
                     config: dict[str, Any] | None = None, *,
                     record: dict[str, Any] | None = None) -> dict[str, Any]:
    """Write ``provenance.json`` (the given ``record``, else a new :func:`provenance`)."""
    record = provenance(command, config) if record is None else record
    write_json(path, record)
    return record
