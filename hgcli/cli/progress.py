"""Progress display on stderr: while a log is read, and while a batch runs."""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Callable, Iterator
from typing import TYPE_CHECKING

from hgcli.logs.reader import ProgressFn
from hgcli.util.text import printable

if TYPE_CHECKING:
    from hgcli.fleet.task import Outcome


@contextlib.contextmanager
def reading_progress(enabled: bool = True) -> Iterator[ProgressFn | None]:
    """A progress callback for the reader, or None when stderr is not a terminal."""
    if not enabled or not sys.stderr.isatty():
        yield None
        return
    from rich.console import Console
    from rich.progress import BarColumn, DownloadColumn, Progress, TimeRemainingColumn

    with Progress(
        "reading log", BarColumn(), DownloadColumn(), TimeRemainingColumn(),
        console=Console(stderr=True), transient=True,
    ) as bar:  # fmt: skip
        task = bar.add_task("read", total=None)

        def update(done: int, total: int) -> None:
            bar.update(task, completed=done, total=total or None)

        yield update


@contextlib.contextmanager
def stages(enabled: bool = True) -> Iterator[Callable[[str], None] | None]:
    """A stage callback showing the current step with a spinner, on a terminal only."""
    if not enabled or not sys.stderr.isatty():
        yield None
        return
    from rich.console import Console
    from rich.progress import Progress, SpinnerColumn, TextColumn, TimeElapsedColumn

    with Progress(SpinnerColumn(), TextColumn("{task.description}"), TimeElapsedColumn(),
                  console=Console(stderr=True), transient=True) as bar:  # fmt: skip
        task = bar.add_task("starting", total=None)

        def stage(name: str) -> None:
            bar.reset(task, description=name, total=None)
            bar.refresh()  # shown now, however short the step

        yield stage


@contextlib.contextmanager
def working(what: str, enabled: bool = True) -> Iterator[None]:
    """A spinner saying ``what`` runs, on a terminal only."""
    with stages(enabled) as stage:
        if stage is not None:
            stage(what)
        yield


@contextlib.contextmanager
def identify_progress(
    enabled: bool = True,
) -> Iterator[tuple[ProgressFn | None, Callable[[str], None] | None]]:
    """``(reading, stage)`` callbacks for ``identify``: a bar while the log is read, then
    the name of each step (observer, link side, recording...) with its elapsed time; both
    None when stderr is not a terminal (logs of scripts stay clean)."""
    if not enabled or not sys.stderr.isatty():
        yield None, None
        return
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        DownloadColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
    )

    with Progress(
        TextColumn("{task.description}"), BarColumn(), DownloadColumn(), TimeElapsedColumn(),
        console=Console(stderr=True), transient=True,
    ) as bar:  # fmt: skip
        task = bar.add_task("reading the log", total=None)
        bar.refresh()

        def update(done: int, total: int) -> None:
            bar.update(task, completed=done, total=total or None)

        def stage(name: str) -> None:
            bar.reset(task, description=name, total=None)
            bar.refresh()  # shown now, however short the step

        yield update, stage


@contextlib.contextmanager
def batch_progress(
    enabled: bool = True,
) -> Iterator[tuple[Callable[[int, int], None], Callable[[Outcome], None]]]:
    """``(on_plan, on_result)`` for the batch runner: a bar with logs done, failed and
    remaining and the ETA on a terminal; else one line per finished log on stderr."""
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

    state = {"total": 0, "done": 0, "failed": 0}
    console = Console(stderr=True, highlight=False)
    tty = enabled and sys.stderr.isatty()
    bar = Progress(
        "batch", BarColumn(), TextColumn("{task.fields[counts]}"), TimeRemainingColumn(),
        console=console, transient=False, disable=not tty,
    )  # fmt: skip
    task = bar.add_task("batch", total=None, counts="")

    def counts() -> str:
        remaining = state["total"] - state["done"]
        return f"{state['done']} done, {state['failed']} failed, {remaining} remaining"

    def on_plan(total: int, skipped: int) -> None:
        state["total"], state["done"] = total, skipped
        bar.update(task, total=total, completed=skipped, counts=counts())
        if enabled and not tty and skipped:
            console.print(f"{skipped} of {total} logs already done with these inputs")

    def on_result(outcome: Outcome) -> None:
        state["done"] += 1
        state["failed"] += outcome.failure is not None
        bar.update(task, completed=state["done"], counts=counts())
        if enabled and not tty:
            what = "ok" if outcome.failure is None else outcome.failure[0].value
            # ids and paths are the manifest's text: shown escaped, never as rich markup
            robot_id, log = printable(outcome.entry.robot_id), printable(str(outcome.entry.log))
            console.print(f"[{counts()}] {robot_id} {log}: {what} ({outcome.seconds:.1f} s)",
                          markup=False)  # fmt: skip

    with bar:
        yield on_plan, on_result
