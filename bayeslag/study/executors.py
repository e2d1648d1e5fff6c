"""Where the study's chunks are computed: in this process (:class:`LocalExecutor`) or on a
dask.distributed cluster (:class:`DaskExecutor`), both yielding results as they finish; and the
progress bars, counted in estimated work per chunk."""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterator, Mapping, Sequence
from typing import Any

from bayeslag.sources import load_source
from bayeslag.study.config import StudyConfig
from bayeslag.study.specs import block_rows

__all__ = ["DaskExecutor", "LocalExecutor", "analysis_work", "grid_work", "progress_bar"]


class LocalExecutor:
    def map_unordered(self, fn: Callable, args: Sequence[tuple]) -> Iterator[tuple[int, Any]]:
        for i, a in enumerate(args):
            yield i, fn(*a)

    def close(self) -> None:
        pass


class DaskExecutor:
    def __init__(self, address: str | None, n_workers: int, processes: bool) -> None:
        from distributed import Client, LocalCluster

        self._cluster = None
        if address is None:
            self._cluster = LocalCluster(n_workers=n_workers, threads_per_worker=1,
                                         processes=processes, dashboard_address=None,
                                         silence_logs=logging.ERROR)
            self.client = Client(self._cluster)
        else:
            self.client = Client(address)

    def map_unordered(self, fn: Callable, args: Sequence[tuple]) -> Iterator[tuple[int, Any]]:
        from distributed import as_completed

        futures = {}
        for i, a in enumerate(args):
            fut = self.client.submit(fn, *a, pure=False)
            futures[fut] = i
        for fut in as_completed(futures):
            yield futures[fut], fut.result()
            fut.release()

    def close(self) -> None:
        self.client.close()
        if self._cluster is not None:
            self._cluster.close()


def progress_bar(total: float, desc: str, position: int, enabled: bool) -> Any:
    from tqdm.auto import tqdm

    return tqdm(total=total, desc=desc, position=position, leave=position == 0,
                disable=not enabled, unit="", unit_scale=True, dynamic_ncols=True,
                bar_format="{l_bar}{bar}| {percentage:3.0f}% [{elapsed}<{remaining}]")


# Progress is counted in estimated work, so that the ETA holds although chunks differ by ~100×
# in cost: a grid chunk costs ∝ rows × points × (events + 1500) (measured: ~46 ns per event and
# point for PKS 2155-304, plus ~70 µs per point and realisation of fixed cost, on 2 cores); an
# analysis chunk ≈ 0.5e6 such units per realisation (~1 s per 50 realisations).
_FIXED_EVENTS = 1500.0
_ANALYSIS_WORK = 0.5e6


def grid_work(spec: Mapping[str, Any]) -> float:
    events = float(spec["boost"]) * load_source(spec["source"]).num_events
    return float(spec["num_simulated"]) * spec["grid_points"] * (events + _FIXED_EVENTS)


def analysis_work(spec: Mapping[str, Any], config: StudyConfig) -> float:
    return _ANALYSIS_WORK * block_rows(config, int(spec["block"]))
