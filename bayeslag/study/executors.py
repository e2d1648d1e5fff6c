"""Where the study's chunks are computed, and the progress bars.

In this process (:class:`LocalExecutor`) or on a dask.distributed cluster
(:class:`DaskExecutor`), both yielding results as they finish; the progress bars are counted in
estimated work per chunk.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterator, Mapping, Sequence
from typing import Any

from bayeslag.sources import load_source
from bayeslag.study.config import StudyConfig
from bayeslag.study.specs import block_rows

__all__ = ["DaskExecutor", "LocalExecutor", "analysis_work", "grid_work", "progress_bar"]


class LocalExecutor:
    """Executor that computes the chunks in this process, ``threads`` of them at a time.

    With ``threads`` > 1 the chunks run in a thread pool: XLA releases the GIL while it
    computes, and the threads share this process's compiled functions (no second compilation,
    unlike worker processes), so two chunks keep two cores busy where one chunk's kernels use
    about 1.5 of them. Each chunk's numbers depend only on its own seeds, not on the order in
    which the chunks finish; the results are handed to the caller (who writes them) one at a
    time. At most ``2 × threads`` chunks are submitted ahead (the arguments of stage 2 are
    loaded from disk when submitted).
    """

    def __init__(self, threads: int = 1) -> None:
        if threads < 1:
            raise ValueError(f"threads must be >= 1, got {threads}")
        self.threads = int(threads)

    def map_unordered(self, fn: Callable, args: Sequence[tuple],
                      kinds: Sequence[Any] | None = None) -> Iterator[tuple[int, Any]]:
        """Compute ``fn(*a)`` for each ``a`` of ``args``.

        Parameters
        ----------
        fn : callable
            The chunk function.
        args : sequence of tuple
            The positional arguments of each call.
        kinds : sequence, optional
            A hashable kind per call (what its compiled functions depend on: source, shapes).
            No call starts while the first call of its kind runs, so that each compilation is
            done once and not by two threads at the same time; first calls of different kinds
            run side by side (their compilations use both cores).

        Yields
        ------
        tuple of (int, object)
            The index of the arguments in ``args`` and the result, as each call finishes (in
            order with one thread).
        """
        if self.threads == 1:
            for i, a in enumerate(args):
                yield i, fn(*a)
            return
        from concurrent.futures import FIRST_COMPLETED, ThreadPoolExecutor, wait

        pool = ThreadPoolExecutor(max_workers=self.threads, thread_name_prefix="bayeslag-chunk")
        pending: dict[Any, int] = {}
        firsts: dict[Any, Any] = {}  # kind → the future of its first call

        def finished(block: bool):
            if not pending:
                return []
            done, _ = wait(pending, return_when=FIRST_COMPLETED) if block else (
                [f for f in pending if f.done()], None)
            return [(pending.pop(f), f) for f in sorted(done, key=pending.__getitem__)]

        # the first call of every kind first: their compilations run side by side
        order = list(range(len(args)))
        if kinds is not None:
            first: dict[Any, int] = {}
            for i in order:
                first.setdefault(kinds[i], i)
            heads = sorted(first.values())
            head_set = set(heads)
            order = heads + [i for i in order if i not in head_set]
        try:
            for i in order:
                kind = None if kinds is None else kinds[i]
                first_of_kind = firsts.get(kind)
                while first_of_kind is not None and not first_of_kind.done():
                    # a later call of a kind whose first call (its compilation) still runs
                    for j, fut in finished(True):
                        yield j, fut.result()
                fut_i = pool.submit(fn, *args[i])
                pending[fut_i] = i
                if kind is not None and kind not in firsts:
                    firsts[kind] = fut_i
                while len(pending) >= 2 * self.threads:
                    for j, fut in finished(True):
                        yield j, fut.result()
                for j, fut in finished(False):
                    yield j, fut.result()
            while pending:
                for j, fut in finished(True):
                    yield j, fut.result()
        finally:
            # on an error or Ctrl-C: start nothing new; the running chunks finish in the
            # background (their results are discarded: nothing is written for them)
            pool.shutdown(wait=False, cancel_futures=True)

    def close(self) -> None:
        """No-op: a local executor holds no resources (the interface of :class:`DaskExecutor`)."""
        pass


class DaskExecutor:
    """Executor that computes the chunks on a dask.distributed cluster.

    Parameters
    ----------
    address : str or None
        Address of a running scheduler; None starts a :class:`distributed.LocalCluster` of
        ``n_workers`` single-threaded workers.
    n_workers : int
        Number of workers of the local cluster (ignored with ``address``).
    processes : bool
        Whether the local cluster's workers are processes (else threads).
    """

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

    def map_unordered(self, fn: Callable, args: Sequence[tuple],
                      kinds: Sequence[Any] | None = None) -> Iterator[tuple[int, Any]]:
        """Submit ``fn(*a)`` for each ``a`` of ``args`` and yield the results as they finish.

        ``kinds`` (see :meth:`LocalExecutor.map_unordered`) is accepted and not needed: each
        worker process compiles its own functions.

        Parameters
        ----------
        fn : callable
            The chunk function (picklable).
        args : sequence of tuple
            The positional arguments of each call.

        Yields
        ------
        tuple of (int, object)
            The index of the arguments in ``args`` and the result, in order of completion; each
            future is released once its result is taken.
        """
        from distributed import as_completed

        futures = {}
        for i, a in enumerate(args):
            fut = self.client.submit(fn, *a, pure=False)
            futures[fut] = i
        for fut in as_completed(futures):
            yield futures[fut], fut.result()
            fut.release()

    def close(self) -> None:
        """Close the client, and the local cluster if this executor started one."""
        self.client.close()
        if self._cluster is not None:
            self._cluster.close()


def progress_bar(total: float, desc: str, position: int, enabled: bool) -> Any:
    """A tqdm progress bar counted in estimated work units (see :func:`grid_work`).

    Parameters
    ----------
    total : float
        Total estimated work of the bar.
    desc : str
        Label of the bar.
    position : int
        Line of the bar (0: the overall bar, which is left on screen when done).
    enabled : bool
        False disables the bar.

    Returns
    -------
    tqdm.tqdm
        The bar (update it with the work of each finished chunk).
    """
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
    """Estimated work of one grid chunk: rows × grid points × (events + a fixed cost).

    Parameters
    ----------
    spec : mapping
        A grid chunk specification (:func:`bayeslag.study.specs.grid_chunk_specs`).

    Returns
    -------
    float
        The work, in the units of the progress bars.
    """
    events = float(spec["boost"]) * load_source(spec["source"]).num_events
    return float(spec["num_simulated"]) * spec["grid_points"] * (events + _FIXED_EVENTS)


def analysis_work(spec: Mapping[str, Any], config: StudyConfig) -> float:
    """Estimated work of one analysis chunk: a fixed amount per realisation of its block.

    Parameters
    ----------
    spec : mapping
        An analysis chunk specification (:func:`bayeslag.study.specs.analysis_chunk_specs`).
    config : StudyConfig
        The study's configuration.

    Returns
    -------
    float
        The work, in the units of the progress bars (see :func:`grid_work`).
    """
    return _ANALYSIS_WORK * block_rows(config, int(spec["block"]))
