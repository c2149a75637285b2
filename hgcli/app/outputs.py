"""Output paths checked before any work: never onto an input, always somewhere writable.

Inputs are never modified; an output path that resolves to one of them (the log, any
file of a bag folder, the robot file, its URDF), that is a directory, a block device or
a socket, or whose folder cannot be written is refused up front (a usage error, exit
2), before a long run whose results would then be lost. A write that still fails at
the end (a full disk) is an :class:`~hgcli.errors.OutputError` (exit 1); the CLI has
printed the results by then. How each kind of path is written: :mod:`hgcli.util.atomic`.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Mapping
from pathlib import Path

from hgcli.errors import UsageError
from hgcli.util.atomic import STDOUT, Kind, target

MAX_INPUT_FILES = 100_000  # files of a bag folder compared against (a folder is small)


def input_files(paths: Iterable[Path | None]) -> set[Path]:
    """Every file the inputs consist of, resolved: a folder (a ROS 2 bag) by its files."""
    found: set[Path] = set()
    for path in paths:
        if path is None:
            continue
        path = Path(path)
        if path.is_dir():
            for count, child in enumerate(path.rglob("*")):
                if count >= MAX_INPUT_FILES:
                    break
                found.add(Path(os.path.realpath(child)))
        found.add(Path(os.path.realpath(path)))  # never raises, unlike resolve() on a loop
    return found


def check_outputs(outputs: Mapping[str, Path | None], inputs: Iterable[Path | None]) -> None:
    """Refuse (UsageError) output paths onto an input, onto each other, onto what is
    not a file, FIFO or character device (:func:`hgcli.util.atomic.target`), under a file or
    in a folder that cannot be written; ``outputs``: option -> path."""
    protected = input_files(inputs)
    seen: dict[Path, str] = {}
    for option, path in outputs.items():
        if path is None:
            continue
        try:
            where = target(path)
        except UsageError as err:
            raise UsageError(path, f"{option} {err.problem}") from None
        key = where.given if where.kind is not Kind.FILE else where.real
        if where.real in protected:
            raise UsageError(path, f"{option} would overwrite an input; choose another path")
        if key in seen and where.kind is not Kind.STREAM:  # two outputs into /dev/null: fine
            raise UsageError(path, f"{option} and {seen[key]} name the same file")
        seen[key] = option
        if where.kind is not Kind.FILE:
            continue
        folder = _existing_parent(where.real)
        if not folder.is_dir():
            raise UsageError(path, f"{option}: {folder} is a file, not a folder")
        if not os.access(folder, os.W_OK | os.X_OK):
            raise UsageError(path, f"{option}: the folder {folder} is not writable")


def writes_stdout(outputs: Mapping[str, Path | None]) -> bool:
    """Whether an output is ``-`` (standard output, which the table then leaves alone)."""
    return any(path is not None and str(path) == STDOUT for path in outputs.values())


def _existing_parent(path: Path) -> Path:
    """The nearest ancestor of ``path`` that exists (outputs create missing folders)."""
    parent = path.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    return parent
