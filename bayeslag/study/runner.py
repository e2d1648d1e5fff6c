"""Running a study (:func:`run_study`): both stages into a study directory.

Each chunk is written atomically by this process as it finishes, finished chunks are skipped on
a resumed run, and the timings of every run are appended to ``timings.json``.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from bayeslag._internal.config import require_x64
from bayeslag._internal.jsonio import atomic_savez, atomic_write_text
from bayeslag.study.analysis import analysis_chunk
from bayeslag.study.config import StudyConfig
from bayeslag.study.executors import (
    DaskExecutor,
    LocalExecutor,
    analysis_work,
    grid_work,
    progress_bar,
)
from bayeslag.study.grids import grid_chunk
from bayeslag.study.specs import analysis_chunk_specs, grid_chunk_specs
from bayeslag.study.store import check_hash, chunk_path, load_chunk, prepare_dir

__all__ = ["run_study"]


def run_study(config: StudyConfig, out_dir: str | Path, *, executor: str = "local",
              address: str | None = None, n_workers: int = 2, processes: bool = True,
              progress: bool = True) -> Path:
    """Run (or resume) a study into ``out_dir``; finished chunks are never recomputed.

    Parameters
    ----------
    config : StudyConfig
    out_dir : path
        The study directory (``config.json``, ``chunks/``, ``timings.json``).
    executor : {"local", "dask"}
    address : str, optional
        Scheduler address (``tcp://host:port``) for ``executor="dask"``; without one a
        LocalCluster of ``n_workers`` single-threaded workers is started and closed.
    n_workers : int
    processes : bool
        LocalCluster workers as processes (True; each compiles its own JAX code) or threads
        in this process (False; they share this process's compiled code).
    progress : bool
        tqdm bars for the whole study and the current stage (with their ETA).

    Returns
    -------
    Path of the study directory (pass it to :func:`aggregate`).

    Raises
    ------
    StudyConfigMismatch
        ``out_dir`` holds chunks of another configuration.
    """
    require_x64()
    if executor not in ("local", "dask"):
        raise ValueError(f"executor must be 'local' or 'dask', got {executor!r}")
    out = Path(out_dir)
    prepare_dir(config, out)
    h = config.hash
    grid_specs = grid_chunk_specs(config)
    analysis_specs = analysis_chunk_specs(config)
    todo1 = [s for s in grid_specs if not chunk_path(out, "grid", s["key"]).exists()]
    todo2 = [s for s in analysis_specs
             if not chunk_path(out, "analysis", s["key"]).exists()]
    # finished chunks of another configuration: refuse, never mix
    for stage, specs in (("grid", grid_specs), ("analysis", analysis_specs)):
        for s in specs:
            p = chunk_path(out, stage, s["key"])
            if p.exists():
                check_hash(p, h)
    timings_path = out / "timings.json"
    timings = json.loads(timings_path.read_text()) if timings_path.exists() else {"runs": []}
    run_record: dict[str, Any] = {"executor": executor, "started": time.time(),
                                  "grid_chunks": len(todo1), "analysis_chunks": len(todo2)}
    ex: Any = LocalExecutor() if executor == "local" else DaskExecutor(address, n_workers,
                                                                         processes)
    work1 = [grid_work(s) for s in todo1]
    work2 = [analysis_work(s, config) for s in todo2]
    overall = progress_bar(sum(work1) + sum(work2), "study (work)", 0, progress)
    try:
        t0 = time.perf_counter()
        stage = progress_bar(sum(work1), f"1/2 simulate + likelihood grids ({len(todo1)} chunks)",
                          1, progress)
        sim_s = grid_s = 0.0
        for i, res in ex.map_unordered(grid_chunk, [(s,) for s in todo1]):
            sim_s += float(res["seconds"][0])
            grid_s += float(res["seconds"][1])
            atomic_savez(chunk_path(out, "grid", todo1[i]["key"]),
                          {**res, "config_hash": np.asarray(h)})
            stage.update(work1[i])
            overall.update(work1[i])
        stage.close()
        t1 = time.perf_counter()
        stage = progress_bar(sum(work2), f"2/2 cards: limits, posteriors, ln Z ({len(todo2)} "
                          "chunks)", 1, progress)
        ana_s = 0.0

        def args_of(spec):
            return (spec, {s: load_chunk(chunk_path(out, "grid", k), h)
                           for s, k in spec["grid_keys"].items()})

        for i, res in ex.map_unordered(analysis_chunk, _LazyArgs(todo2, args_of)):
            ana_s += float(res["seconds"][0])
            atomic_savez(chunk_path(out, "analysis", todo2[i]["key"]),
                          {**res, "config_hash": np.asarray(h)})
            stage.update(work2[i])
            overall.update(work2[i])
        stage.close()
        t2 = time.perf_counter()
    finally:
        overall.close()
        ex.close()
    run_record.update({"wall_grid_stage_s": t1 - t0, "wall_analysis_stage_s": t2 - t1,
                       "chunk_simulate_s": sim_s, "chunk_grid_s": grid_s,
                       "chunk_analysis_s": ana_s})
    timings["runs"].append(run_record)
    atomic_write_text(timings_path, json.dumps(timings, indent=2) + "\n")
    return out


class _LazyArgs(Sequence):
    """Arguments built on demand (stage 2 loads its four grid chunks only when submitted)."""

    def __init__(self, specs: Sequence[Mapping[str, Any]], build: Callable) -> None:
        self._specs, self._build = specs, build

    def __len__(self) -> int:
        return len(self._specs)

    def __getitem__(self, i):  # type: ignore[override]
        return self._build(self._specs[i])
