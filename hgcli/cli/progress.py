"""Progress display while a log is read (stderr, only on a terminal)."""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Iterator

from hgcli.logs.reader import ProgressFn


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
