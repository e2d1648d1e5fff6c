"""The files of a study directory: the chunk paths, loading a chunk (checking the configuration
hash it carries), and preparing the directory (``config.json`` written once, a directory of
another configuration refused, stale temporary files of a killed run removed)."""

from __future__ import annotations

import contextlib
import json
from pathlib import Path

import numpy as np

from bayeslag._internal.jsonio import atomic_write_text
from bayeslag.study.config import StudyConfig, StudyConfigMismatch

__all__ = ["check_hash", "chunk_path", "load_chunk", "prepare_dir"]


def chunk_path(out_dir: Path, stage: str, key: str) -> Path:
    return out_dir / "chunks" / stage / f"{key}.npz"


def load_chunk(path: Path, config_hash: str) -> dict[str, np.ndarray]:
    with np.load(path, allow_pickle=False) as z:
        data = {k: z[k] for k in z.files}
    found = str(data.pop("config_hash", np.asarray("")))
    if found != config_hash:
        raise StudyConfigMismatch(f"{path} was made by configuration {found}, not "
                                  f"{config_hash}; use a new directory")
    return data


def prepare_dir(config: StudyConfig, out_dir: Path) -> None:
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
    with np.load(path, allow_pickle=False) as z:
        found = str(z["config_hash"]) if "config_hash" in z.files else ""
    if found != config_hash:
        raise StudyConfigMismatch(f"{path} was made by configuration {found}, not "
                                  f"{config_hash}; use a new directory")
