"""The files of a study directory: chunk paths, loading chunks and preparing the directory.

Loading a chunk checks the configuration hash it carries; preparing the directory writes
``config.json`` once, refuses a directory of another configuration and removes stale temporary
files of a killed run.
"""

from __future__ import annotations

import contextlib
import json
from pathlib import Path

import numpy as np

from bayeslag._internal.jsonio import atomic_write_text
from bayeslag.study.config import StudyConfig, StudyConfigMismatch

__all__ = ["check_hash", "chunk_path", "load_chunk", "prepare_dir"]


def chunk_path(out_dir: Path, stage: str, key: str) -> Path:
    """Path of a chunk file: ``<out_dir>/chunks/<stage>/<key>.npz``."""
    return out_dir / "chunks" / stage / f"{key}.npz"


def load_chunk(path: Path, config_hash: str) -> dict[str, np.ndarray]:
    """The arrays of a chunk file, checked against the study's configuration hash.

    Parameters
    ----------
    path : Path
        The chunk's ``.npz`` file.
    config_hash : str
        The hash of the study's configuration (:attr:`StudyConfig.hash`).

    Returns
    -------
    dict of str to ndarray
        The chunk's arrays, without ``config_hash``.

    Raises
    ------
    StudyConfigMismatch
        When the chunk was made by another configuration.
    """
    with np.load(path, allow_pickle=False) as z:
        data = {k: z[k] for k in z.files}
    found = str(data.pop("config_hash", np.asarray("")))
    if found != config_hash:
        raise StudyConfigMismatch(f"{path} was made by configuration {found}, not "
                                  f"{config_hash}; use a new directory")
    return data


def prepare_dir(config: StudyConfig, out_dir: Path) -> None:
    """Prepare a study directory for a (possibly resumed) run.

    Creates it, writes ``config.json`` (the configuration and its hash) if absent and removes
    the temporary chunk files a killed run left behind.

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
        fields that differ).
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / "config.json"
    mine = {"hash": config.hash, **config.to_dict()}
    if path.exists():
        old = json.loads(path.read_text(encoding="utf-8"))
        if old.get("hash") != config.hash:
            diff = sorted(k for k in set(old) | set(mine) if old.get(k) != mine.get(k)
                          and k != "hash")
            raise StudyConfigMismatch(
                f"{out_dir} holds a study with another configuration (differs in "
                f"{', '.join(diff) or 'hash'}: existing {old.get('hash')}, requested "
                f"{config.hash}); use a new directory or the same configuration")
    else:
        atomic_write_text(path, json.dumps(mine, indent=2, sort_keys=True) + "\n")
    for stale in out_dir.glob("chunks/*/.*.tmp"):  # left by a killed run: never complete
        with contextlib.suppress(FileNotFoundError):
            stale.unlink()


def check_hash(path: Path, config_hash: str) -> None:
    """Check that a finished chunk file was made by this configuration (reads only the hash).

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
    """
    with np.load(path, allow_pickle=False) as z:
        found = str(z["config_hash"]) if "config_hash" in z.files else ""
    if found != config_hash:
        raise StudyConfigMismatch(f"{path} was made by configuration {found}, not "
                                  f"{config_hash}; use a new directory")
