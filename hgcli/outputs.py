"""Output paths checked before any work: never onto an input, always somewhere writable.

Inputs are never modified; an output path that resolves to one of them (the log, any
file of a bag folder, the robot file, its URDF), that is a directory, or whose folder
cannot be written is refused up front (a usage error, exit 2), before a long run whose
results would then be lost. A write that still fails at the end (a full disk) is an
:class:`~hgcli.errors.OutputError` (exit 1); the CLI has printed the results by then.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Mapping
from pathlib import Path

from hgcli.errors import UsageError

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
                found.add(child.resolve())
        found.add(path.resolve())
    return found


def check_outputs(outputs: Mapping[str, Path | None], inputs: Iterable[Path | None]) -> None:
    """Refuse (UsageError) output paths onto an input, onto each other, onto a directory,
    under a file or in a folder that cannot be written; ``outputs``: option -> path."""
    protected = input_files(inputs)
    seen: dict[Path, str] = {}
    for option, path in outputs.items():
        if path is None:
            continue
        target = Path(path).resolve()
        if target in protected:
            raise UsageError(path, f"{option} would overwrite an input; choose another path")
        if target in seen:
            raise UsageError(path, f"{option} and {seen[target]} name the same file")
        seen[target] = option
        if target.is_dir():
            raise UsageError(path, f"{option} is a directory, not a file")
        folder = _existing_parent(target)
        if not folder.is_dir():
            raise UsageError(path, f"{option}: {folder} is a file, not a folder")
        if not os.access(folder, os.W_OK | os.X_OK):
            raise UsageError(path, f"{option}: the folder {folder} is not writable")


def _existing_parent(path: Path) -> Path:
    """The nearest ancestor of ``path`` that exists (outputs create missing folders)."""
    parent = path.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    return parent
