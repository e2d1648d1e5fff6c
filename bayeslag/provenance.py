"""What made a result: command, configuration, git revision, package versions, time."""

from __future__ import annotations

import datetime as _dt
import importlib.metadata
import json
import platform
import subprocess
import sys
from pathlib import Path
from typing import Any

_PACKAGES = ("bayeslag", "jax", "jaxlib", "numpyro", "numpy", "scipy", "astropy", "arviz",
             "arviz-base", "arviz-stats", "arviz-plots", "xarray", "matplotlib", "jaxns", "dask",
             "distributed")


def package_versions() -> dict[str, str]:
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
    """A JSON-serialisable record of how a result was made."""
    return {
        "command": " ".join(["bayeslag", *(command if command is not None else sys.argv[1:])]),
        "config": config or {},
        "git_revision": git_revision(),
        "versions": package_versions(),
        "python": platform.python_version(),
        "platform": platform.platform(),
        "created_utc": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
    }


def write_provenance(path: Path, command: list[str] | None = None,
                     config: dict[str, Any] | None = None) -> dict[str, Any]:
    record = provenance(command, config)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(record, indent=2) + "\n")
    return record
