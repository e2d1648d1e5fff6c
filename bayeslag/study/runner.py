"""Running a study (:func:`run_study`): both stages into a study directory.

A run holds the directory's lock (:class:`~bayeslag._internal.locks.RunLock`, ``DIR/.lock``) from
before it reads ``config.json`` to its end. Each chunk is written atomically by this process as
it finishes; finished chunks are skipped on a resumed run after they are read in full and
checked (:func:`~bayeslag.study.store.chunk_problem`): an unreadable one is moved aside into
``chunks/<stage>/corrupt/`` and computed again, one line on stderr (or ``log``) for each. The
timings of every run are appended to ``timings.json``, with the chunks it moved aside and the
stale lock it took over.
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from bayeslag._internal.config import require_x64
from bayeslag._internal.jsonio import atomic_savez, atomic_write_text
from bayeslag._internal.locks import RunLock
from bayeslag.study.analysis import analysis_chunk
from bayeslag.study.config import StudyConfig, StudyLocked
from bayeslag.study.executors import (
    DaskExecutor,
    LocalExecutor,
    analysis_work,
    grid_work,
    progress_bar,
)
from bayeslag.study.grids import grid_chunk
from bayeslag.study.specs import analysis_chunk_specs, block_rows, grid_chunk_specs
from bayeslag.study.store import (
    chunk_layout,
    chunk_path,
    chunk_problem,
    load_chunk,
    move_aside,
    prepare_dir,
    read_timings,
)

__all__ = ["run_study"]


def _note(message: str) -> None:
    """Print a note of a run on stderr (the default ``log`` of :func:`run_study`)."""
    print(f"bayeslag: note: {message}", file=sys.stderr, flush=True)


def run_study(config: StudyConfig, out_dir: str | Path, *, executor: str = "local",
              address: str | None = None, n_workers: int = 2, threads: int = 1,
              processes: bool = True,
              progress: bool = True, log: Callable[[str], None] | None = None) -> Path:
    """Run (or resume) a study into ``out_dir``; finished chunks are never recomputed.

    Parameters
    ----------
    config : StudyConfig
    out_dir : path
        The study directory (``config.json``, ``chunks/``, ``timings.json``, and ``.lock``
        while a run holds it).
    executor : {"local", "dask"}
    address : str, optional
        Scheduler address (``tcp://host:port``) for ``executor="dask"``; without one a
        LocalCluster of ``n_workers`` single-threaded workers is started and closed.
    n_workers : int
        The LocalCluster's workers (``dask`` without an address).
    threads : int
        Chunks computed at once by threads of this process (``local``; 2 keeps two cores busy
        on a full study, ~5 % faster there; 1 for compilation-dominated small runs).
    processes : bool
        LocalCluster workers as processes (True; each compiles its own JAX code) or threads
        in this process (False; they share this process's compiled code).
    progress : bool
        tqdm bars for the whole study and the current stage (with their ETA).
    log : callable, optional
        Called with one line for each finished chunk (or ``timings.json``) that could not be
        read and was moved aside; default: printed on stderr as ``bayeslag: note: ...``.

    Returns
    -------
    Path of the study directory (pass it to :func:`aggregate`).

    Raises
    ------
    StudyLocked
        Another run holds ``out_dir`` (the message names it: pid, host, since when).
    StudyConfigMismatch
        ``out_dir`` holds chunks of another configuration.
    StudyCorrupt
        ``out_dir/config.json`` cannot be read or does not match its hash.
    """
    require_x64()
    if executor not in ("local", "dask"):
        raise ValueError(f"executor must be 'local' or 'dask', got {executor!r}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    with RunLock(out, config.hash, error=StudyLocked) as lock:
        _run_locked(config, out, lock, executor=executor, address=address,
                    n_workers=n_workers, threads=threads, processes=processes, progress=progress,
                    log=log or _note)
    return out


def _finished(out: Path, config: StudyConfig, specs: Sequence[Mapping[str, Any]],
              stage: str) -> tuple[list[Mapping[str, Any]], list[tuple[Path, str]]]:
    """(the specs still to compute, the finished chunk files that cannot be read, and why).

    Every finished chunk is read in full; one of another configuration raises
    StudyConfigMismatch before anything is moved.
    """
    todo, bad = [], []
    for s in specs:
        p = chunk_path(out, stage, s["key"])
        if not (p.exists() or p.is_symlink()):
            todo.append(s)
            continue
        problem = chunk_problem(p, config.hash, chunk_layout(config, stage, s))
        if problem is not None:
            bad.append((p, problem))
            todo.append(s)
    return todo, bad


def _run_locked(config: StudyConfig, out: Path, lock: RunLock, *, executor: str,
                address: str | None, n_workers: int, threads: int, processes: bool,
                progress: bool,
                log: Callable[[str], None]) -> None:
    """The run of :func:`run_study`, holding the directory's lock."""
    prepare_dir(config, out)
    h = config.hash
    grid_specs = grid_chunk_specs(config)
    analysis_specs = analysis_chunk_specs(config)
    # every finished chunk is read and checked; another configuration's: refuse, never mix
    todo1, bad1 = _finished(out, config, grid_specs, "grid")
    todo2, bad2 = _finished(out, config, analysis_specs, "analysis")
    moved = []
    for p, problem in bad1 + bad2:
        dest = move_aside(p)
        moved.append({"chunk": str(p.relative_to(out)), "moved_to": str(dest.relative_to(out)),
                      "reason": problem})
        log(f"{p} cannot be read ({problem}); moved it to {dest} and computing it again")
    timings_path = out / "timings.json"
    timings, timings_moved = read_timings(timings_path)
    if timings_moved is not None:
        log(f"{timings_path} cannot be read ({timings_moved['reason']}); moved it to "
            f"{timings_moved['moved_to']} and starting a new one")
    run_record: dict[str, Any] = {"executor": executor, "started": time.time(),
                                  "grid_chunks": len(todo1), "analysis_chunks": len(todo2)}
    if moved:
        run_record["moved_aside"] = moved
    if timings_moved is not None:
        run_record["timings_moved_aside"] = {
            "moved_to": str(Path(timings_moved["moved_to"]).relative_to(out)),
            "reason": timings_moved["reason"]}
    if lock.taken_over is not None:
        run_record["lock_taken_over"] = lock.taken_over
    timings["runs"].append(run_record)
    if moved or timings_moved is not None or lock.taken_over is not None:
        # what was moved aside or taken over is on record even if this run is killed
        atomic_write_text(timings_path, json.dumps({**timings, "runs": [
            *timings["runs"][:-1], {**run_record, "complete": False}]}, indent=2) + "\n")
    ex: Any = LocalExecutor(threads=threads) if executor == "local" else DaskExecutor(
        address, n_workers, processes)
    work1 = [grid_work(s) for s in todo1]
    work2 = [analysis_work(s, config) for s in todo2]
    overall = progress_bar(sum(work1) + sum(work2), "study (work)", 0, progress)
    try:
        t0 = time.perf_counter()
        stage = progress_bar(sum(work1), f"1/2 simulate + likelihood grids ({len(todo1)} chunks)",
                          1, progress)
        sim_s = grid_s = 0.0
        kinds1 = [(s["source"], s["boost"], s["num_simulated"], s["num_kept"]) for s in todo1]
        for i, res in ex.map_unordered(grid_chunk, [(s,) for s in todo1], kinds1):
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
        layouts = {s["key"]: chunk_layout(config, "grid", s) for s in grid_specs}

        def args_of(spec):
            return (spec, {s: load_chunk(chunk_path(out, "grid", k), h, layouts[k])
                           for s, k in spec["grid_keys"].items()})

        # what stage 2's compiled programs depend on (every shape): chunks of one kind share
        # them, so only the first of a kind compiles; statistics and injection do not matter
        kinds2 = [(block_rows(config, int(s["block"])), tuple(sorted(s["grid_points"].items())),
                   tuple(s["models"]), int(s["quadrature_points"]),
                   tuple((n, tuple(g["sources"])) for n, g in s["groups"].items()))
                  for s in todo2]
        for i, res in ex.map_unordered(analysis_chunk, _LazyArgs(todo2, args_of), kinds2):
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
    atomic_write_text(timings_path, json.dumps(timings, indent=2) + "\n")


class _LazyArgs(Sequence):
    """Arguments built on demand (stage 2 loads its four grid chunks only when submitted)."""

    def __init__(self, specs: Sequence[Mapping[str, Any]], build: Callable) -> None:
        self._specs, self._build = specs, build

    def __len__(self) -> int:
        return len(self._specs)

    def __getitem__(self, i):  # type: ignore[override]
        return self._build(self._specs[i])
