"""How many threads the heavy NumPy, SciPy and pinocchio work may use."""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable
from concurrent.futures import ThreadPoolExecutor
from typing import TypeVar

A = TypeVar("A")
R = TypeVar("R")


def worker_threads() -> int:
    """The machine's cores (those this process may run on), or ``OMP_NUM_THREADS`` where
    it is set: a Dask worker sets it to 1, so a batch's workers do not crowd the cores
    that each already uses."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    try:
        asked = int(os.environ.get("OMP_NUM_THREADS", ""))
    except ValueError:
        asked = 0
    return max(1, min(asked, cores or 1) if asked > 0 else (cores or 1))


def mapped(function: Callable[[A], R], items: Iterable[A]) -> list[R]:
    """``function`` of each item, in order, on :func:`worker_threads` threads; in this
    thread where that is one (a Dask worker's; a profile's, which sees no other) or there
    is one item. For work that releases the GIL (NumPy's products and copies, the FFTs,
    lfilter, pinocchio's batched calls); the rest runs one thread at a time anyway."""
    items = list(items)
    threads = min(worker_threads(), len(items))
    if threads <= 1:
        return [function(item) for item in items]
    with ThreadPoolExecutor(max_workers=threads) as workers:
        return list(workers.map(function, items))
