"""The local executor's thread pool: every chunk once, errors raised, bounded look-ahead."""

from __future__ import annotations

import threading
import time
from collections.abc import Sequence

import pytest

from bayeslag.study.executors import LocalExecutor


class _Args(Sequence):
    """Arguments that record when each one is built (as stage 2's loaded chunks are)."""

    def __init__(self, n: int) -> None:
        self.n, self.built = n, []

    def __len__(self) -> int:
        return self.n

    def __getitem__(self, i):
        if not 0 <= i < self.n:
            raise IndexError(i)
        self.built.append(i)
        return (i,)


def test_threads_give_every_result_once_and_overlap():
    running, peak, lock = [0], [0], threading.Lock()

    def work(i):
        with lock:
            running[0] += 1
            peak[0] = max(peak[0], running[0])
        time.sleep(0.02 * (i % 3))
        with lock:
            running[0] -= 1
        return i * i

    args = _Args(12)
    seen = {}
    for i, res in LocalExecutor(threads=2).map_unordered(work, args):
        # never more than 2 × threads built ahead of what was handed back
        assert len(args.built) - len(seen) <= 4
        seen[i] = res
    assert seen == {i: i * i for i in range(12)} and sorted(args.built) == list(range(12))
    assert peak[0] == 2  # two chunks at once, never more
    assert list(LocalExecutor().map_unordered(work, _Args(4))) == [(i, i * i) for i in range(4)]


def test_an_error_in_a_chunk_is_raised():
    def work(i):
        if i == 3:
            raise OSError(28, "No space left on device")
        return i

    with pytest.raises(OSError, match="No space left"):
        for _ in LocalExecutor(threads=2).map_unordered(work, _Args(8)):
            pass
    with pytest.raises(ValueError, match="threads must be >= 1"):
        LocalExecutor(threads=0)


def test_no_call_starts_while_the_first_of_its_kind_runs():
    """kinds: a call starts only after the first call of its kind has finished (that call
    compiles, once); first calls of different kinds run side by side (both cores compile)."""
    spans, lock = {}, threading.Lock()

    def work(i):
        t0 = time.perf_counter()
        time.sleep(0.05 if i < 2 else 0.01)
        with lock:
            spans[i] = (t0, time.perf_counter())
        return i

    kinds = ["a", "b"] + ["a", "b"] * 4
    out = dict(LocalExecutor(threads=2).map_unordered(work, _Args(10), kinds))
    assert out == {i: i for i in range(10)}
    for i in range(2, 10):
        first = kinds.index(kinds[i])
        assert spans[i][0] >= spans[first][1], (i, spans[i], spans[first])
    # the two first calls overlapped (each sleeps 50 ms; sequential would not overlap at all)
    assert spans[1][0] < spans[0][1] and spans[0][0] < spans[1][1]
