"""``hgobs batch``: every log of a fleet through the one identify pipeline, on Dask.

By default a ``LocalCluster`` of worker processes (one thread each: the numerical
work is NumPy/SciPy, which holds the GIL between calls); with ``scheduler`` the tasks
go to an existing cluster unchanged (its workers must see the same paths: logs,
robot files and the output folder, e.g. on a shared file system). Each task is
:func:`hgcli.fleet.task.run_entry`; its outcome is written into the output folder as
soon as it arrives, so an interrupted batch keeps everything finished, and a re-run
skips what is done (:mod:`hgcli.fleet.keys`).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hgcli.app.workflow import IdentifyOptions
from hgcli.errors import ClusterError, HgobsError, LogError, UsageError
from hgcli.fleet import keys, store
from hgcli.fleet.manifest import FleetEntry
from hgcli.fleet.task import FailureKind, Outcome, kind_of, run_entry
from hgcli.robot.file import Robot
from hgcli.robot.source import robot_file_for, robot_for


@dataclass(frozen=True)
class BatchConfig:
    """Everything a batch depends on besides its entries."""

    out_dir: Path
    options: IdentifyOptions
    workers: int = 2  # LocalCluster worker processes (ignored with a scheduler)
    scheduler: str | None = None  # e.g. tcp://host:8786
    rrd: bool = False  # also write each log's Rerun recording
    timeout_s: float | None = None  # a log running longer on its worker fails (timeout)
    no_workers_s: float = 60.0  # a scheduler without workers this long ends the batch
    on_cluster: Callable[[str], None] | None = None  # told the dashboard's address, if any


@dataclass(frozen=True)
class BatchSummary:
    total: int
    skipped: int  # already done with these inputs
    done: int  # identified in this run (with or without a failure)
    failed: int  # entries with a failure row (this run's and skipped ones)
    interrupted: bool = False
    duplicates: int = 0  # manifest rows repeating an earlier one: identified and counted once


FinishedFn = Callable[[Outcome], None]  # called once per finished task


@dataclass(frozen=True)
class _Planned:
    entry: FleetEntry
    slot: str  # index entry: log, robot file and options
    signature: str
    key: str


def _slot(entry: FleetEntry, robot: Robot, options: IdentifyOptions) -> str:
    used = "-" if robot.path is None else robot.path.resolve()
    return f"{entry.log.resolve()}\n{used}\n{keys.options_digest(options)}"


def _signature(entry: FleetEntry, robot: Robot) -> str:
    parts = [keys.stat_signature(entry.log)]
    parts += [keys.stat_signature(f) for f in (robot.path, robot.urdf) if f is not None]
    return "||".join(parts)


@dataclass(frozen=True)
class Plan:
    """What a batch does: entries to run, results already done, entries that fail before
    any task (missing files), and how many rows repeat an earlier one."""

    pending: list[_Planned]
    done: list[dict[str, Any]]
    failed: list[Outcome]
    duplicates: int


def plan(
    entries: Sequence[FleetEntry], config: BatchConfig, index: dict[str, dict[str, str]]
) -> Plan:
    """Sort the entries into a :class:`Plan`. A row naming the same robot id, log, robot
    file and window as an earlier one is that row again: counting it twice would shrink
    the fleet's σ of that robot's level by √2 for no new data."""
    pending, done, failed = [], [], []
    robots: dict[Path | None, Robot] = {}  # a fleet shares few robot files
    hashed: dict[tuple[str, str], str] = {}  # (slot, stats) -> key: each log hashed once
    seen: set[tuple[str, str]] = set()  # (robot id, slot)
    for entry in entries:
        try:
            if not entry.log.exists():
                raise LogError(entry.log, "no such log file or directory")
            if not (entry.log.is_file() or entry.log.is_dir()):  # FIFO, device: would hang
                raise LogError(entry.log, "is not a regular file or a bag folder")
            # The robot file identify_file will use (None: the log's joints), for the key.
            robot_file = robot_file_for(entry.log, entry.robot)
            if robot_file not in robots:
                robots[robot_file] = robot_for(entry.log, entry.robot)
            robot = robots[robot_file]
        except HgobsError as err:  # before any task: this entry fails, the fleet goes on
            failed.append(Outcome(entry, "", None, (kind_of(err), err.message), 0.0))
            continue
        options = entry.options(config.options)
        slot = _slot(entry, robot, options)
        if (entry.robot_id, slot) in seen:
            continue
        seen.add((entry.robot_id, slot))
        signature = _signature(entry, robot)
        known = index.get(slot)
        if known is not None and known.get("signature") == signature:
            key = known["key"]
        elif (slot, signature) in hashed:
            key = hashed[(slot, signature)]
        else:
            key = keys.content_key(entry.log, robot.path, robot.urdf, keys.options_digest(options))
        hashed[(slot, signature)] = key
        stored = store.load_result(store.result_path(config.out_dir, entry, key))
        if stored is not None and stored["batch"].get("signature") == signature:
            done.append(store.relabelled(stored, entry))
        else:
            pending.append(_Planned(entry, slot, signature, key))
    duplicates = len(entries) - len(pending) - len(done) - len(failed)
    return Plan(pending, done, failed, duplicates)


def run_batch(
    entries: Sequence[FleetEntry],
    config: BatchConfig,
    on_plan: Callable[[int, int], None] | None = None,
    on_result: FinishedFn | None = None,
) -> BatchSummary:
    """Identify every entry not done yet; write results, index and fleet tables.

    ``on_plan(total, skipped)`` is called once the work is known, ``on_result`` per
    finished task. Ctrl-C stops the batch after writing what is finished.
    """
    try:
        config.out_dir.mkdir(parents=True, exist_ok=True)
        probe = config.out_dir / ".hgobs-write-test"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as err:
        problem = f"cannot write the output folder: {err.strerror}"
        raise UsageError(config.out_dir, problem) from None
    with store.locked(config.out_dir):
        return _run_batch(entries, config, on_plan, on_result)


def _run_batch(
    entries: Sequence[FleetEntry],
    config: BatchConfig,
    on_plan: Callable[[int, int], None] | None,
    on_result: FinishedFn | None,
) -> BatchSummary:
    index = store.load_index(config.out_dir)
    work = plan(entries, config, index)
    unique = len(entries) - work.duplicates
    if on_plan is not None:
        on_plan(unique, len(work.done))
    # Each result becomes its table rows at once: memory grows by rows, not documents.
    tables = store.Tables()
    for document in work.done:
        tables.add(document)
    finished = 0
    interrupted = False

    def record(planned: _Planned, outcome: Outcome) -> None:
        nonlocal finished
        if outcome.cacheable:
            tables.add(store.save(config.out_dir, outcome, planned.signature))
            index[planned.slot] = {"signature": planned.signature, "key": planned.key}
            store.save_index(config.out_dir, index)
        else:  # in this run's tables, not in the store: the next run tries it again
            tables.add(store.document_of(outcome, ""))
        finished += 1
        if on_result is not None:
            on_result(outcome)

    if work.pending:
        try:
            _run_on_dask(work.pending, config, record)
        except KeyboardInterrupt:
            interrupted = True
    for outcome in work.failed:  # not stored: re-checked next run
        tables.add(store.document_of(outcome, ""))
    store.write_tables(config.out_dir, tables)
    return BatchSummary(unique, len(work.done), finished, tables.failed_logs, interrupted,
                        work.duplicates)  # fmt: skip


POLL_S = 0.5  # how often the client looks at the tasks' state while waiting
IN_FLIGHT_PER_WORKER = 2  # tasks submitted per worker: one running, one queued behind it


def _collect(
    client: Any,
    futures: dict[Any, _Planned],
    config: BatchConfig,
    record: Callable[[_Planned, Outcome], None],
    submit: Callable[[], tuple[Any, _Planned] | None],
) -> None:
    """Record each task as it finishes and submit the next in its place (``submit``:
    None when none is left); a task running longer than the timeout on its worker fails
    (its worker is restarted, which stops it); a scheduler that has no worker for
    ``no_workers_s`` ends the batch (ClusterError) instead of waiting on."""
    from dask.distributed import wait

    def finished(future: Any, outcome: Outcome) -> None:
        planned = futures.pop(future)
        waiting.discard(future)
        future.release()  # the cluster lets go of its result
        record(planned, outcome)
        following = submit()
        if following is not None:
            futures[following[0]] = following[1]
            waiting.add(following[0])

    waiting = set(futures)
    started: dict[str, float] = {}  # task key -> when it was first seen running
    alone_since: float | None = None
    while waiting:
        try:
            done, left = wait(list(waiting), timeout=POLL_S, return_when="FIRST_COMPLETED")
            waiting = set(left)
        except TimeoutError:  # nothing finished in this poll
            done = set()
        for future in done:
            planned = futures[future]
            try:
                outcome = future.result()
            except Exception as err:  # the worker died (e.g. out of memory): one failed log
                outcome = Outcome(planned.entry, planned.key, None,
                                  (FailureKind.INTERNAL, f"the task failed on its worker: {err!r}"),
                                  0.0, False)  # fmt: skip
            finished(future, outcome)
        now = time.monotonic()
        if config.timeout_s is not None and waiting:
            running = {key: worker for worker, keys_ in client.processing().items()
                       for key in keys_}  # fmt: skip
            expired = []
            for future in waiting:
                if future.key in running:
                    started.setdefault(future.key, now)
                    if now - started[future.key] > config.timeout_s:
                        expired.append(future)
            for future in expired:
                planned = futures[future]
                future.cancel()
                problem = f"took longer than --timeout {config.timeout_s:g} s on its worker"
                finished(future, Outcome(planned.entry, planned.key, None,
                                         (FailureKind.TIMEOUT, problem),
                                         now - started[future.key], False))  # fmt: skip
            stuck = sorted({running[f.key] for f in expired})
            if stuck:
                client.restart_workers(stuck)
        if waiting and not client.scheduler_info().get("workers"):
            alone_since = alone_since if alone_since is not None else now
            if now - alone_since > config.no_workers_s:
                problem = (
                    f"the Dask scheduler has had no worker for {config.no_workers_s:g} s;"
                    f" {len(waiting)} logs not identified (start workers, run again)"
                )
                raise ClusterError(None, problem)
        else:
            alone_since = None


def _run_on_dask(
    pending: Sequence[_Planned],
    config: BatchConfig,
    record: Callable[[_Planned, Outcome], None],
) -> None:
    from dask.distributed import Client, LocalCluster

    cluster = None
    if config.scheduler is None:
        # The scheduler's HTTP server on a free port: on Dask's default (8787) a second
        # cluster would warn "Port 8787 is already in use" (dashboard_address=None keeps it).
        # Its processes' logs below CRITICAL are held back: a worker whose heartbeat finds
        # the scheduler gone (an interrupted batch on a loaded machine) logs a traceback at
        # ERROR; what fails in a task is reported through its outcome, a lost worker
        # through its future.
        import dask

        # Not Dask's MALLOC_TRIM_THRESHOLD_ for the workers: a fixed trim threshold turns
        # off glibc's adaptive mmap threshold, so every large array freed went back to
        # the kernel and the next one page-faulted in again: a 10-minute 7-joint log took
        # 60 s (29 s of it in the kernel) instead of 32 s (docs/fleet.md).
        environ = dict(dask.config.get("distributed.nanny.pre-spawn-environ", {}))
        environ.pop("MALLOC_TRIM_THRESHOLD_", None)
        with dask.config.set({"distributed.nanny.pre-spawn-environ": environ}):
            cluster = LocalCluster(
                n_workers=config.workers, threads_per_worker=1, processes=True,
                dashboard_address=":0", silence_logs=logging.CRITICAL,
            )  # fmt: skip
        client = Client(cluster)
    else:
        try:
            client = Client(config.scheduler, timeout="20s")
        except OSError as err:
            problem = f"cannot reach the Dask scheduler {config.scheduler}: {err}"
            raise ClusterError(None, problem) from None
    try:
        import importlib.util

        # Its pages need bokeh on the scheduler's machine (here, for a local cluster).
        pages = cluster is None or importlib.util.find_spec("bokeh") is not None
        serves = "dashboard" in client.scheduler_info().get("services", {})
        if config.on_cluster is not None and serves and pages:
            config.on_cluster(client.dashboard_link)
        queue = list(reversed(pending))
        # A bounded number of tasks in flight: every submitted task holds its arguments
        # and, once done, its result in the cluster until its future is let go; all of a
        # 10 000-log fleet at once grew the client by ~3 MB per finished log.
        slots = max(IN_FLIGHT_PER_WORKER * max(len(client.scheduler_info().get("workers", {})),
                                               config.workers), 2)  # fmt: skip

        def submit() -> tuple[Any, _Planned] | None:
            if not queue:
                return None
            planned = queue.pop()
            result = store.result_path(config.out_dir, planned.entry, planned.key)
            rrd = result.with_suffix(".rrd") if config.rrd else None
            options = planned.entry.options(config.options)
            log_stats = keys.stat_signature(planned.entry.log)
            future = client.submit(run_entry, planned.entry, planned.key, options, rrd,
                                   log_stats, pure=False)  # fmt: skip
            return future, planned

        first = [submit() for _ in range(min(slots, len(queue)))]
        futures = dict(f for f in first if f is not None)
        _collect(client, futures, config, record, submit)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
