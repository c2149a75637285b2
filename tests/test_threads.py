"""Worker threads: how many, and that mapped work comes back in order."""

from __future__ import annotations

import os
import threading

import pytest

from hgcli.util.threads import mapped, worker_threads


def test_worker_threads_follow_omp_num_threads(monkeypatch: pytest.MonkeyPatch) -> None:
    cores = len(os.sched_getaffinity(0))
    monkeypatch.setenv("OMP_NUM_THREADS", "1")
    assert worker_threads() == 1
    monkeypatch.setenv("OMP_NUM_THREADS", str(cores + 5))  # never more than the cores
    assert worker_threads() == cores
    monkeypatch.setenv("OMP_NUM_THREADS", "not a number")
    assert worker_threads() == cores
    monkeypatch.delenv("OMP_NUM_THREADS")
    assert worker_threads() == cores


def test_mapped_keeps_the_order_and_runs_inline_on_one_thread(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    here = threading.get_ident()
    monkeypatch.setenv("OMP_NUM_THREADS", "1")
    assert mapped(lambda k: (k * k, threading.get_ident()), range(5)) == [
        (k * k, here) for k in range(5)
    ]
    # Two cores, as this machine has (and whatever the one running the test has: threads
    # run side by side on one core too, by turns).
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0, 1})
    monkeypatch.setenv("OMP_NUM_THREADS", "2")
    assert worker_threads() == 2
    barrier = threading.Barrier(2, timeout=10)  # both items at once: two threads, or a hang

    def square(k: int) -> tuple[int, int]:
        barrier.wait()
        return k * k, threading.get_ident()

    found = mapped(square, [3, 4])
    assert [value for value, _ in found] == [9, 16]
    assert here not in {ident for _, ident in found}
    assert mapped(square, []) == []
