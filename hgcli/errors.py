"""The one exception hierarchy of hgobs.

Every error a user can cause (a bad file, a missing topic, a malformed robot
description) is a :class:`HgobsError`. Its message is one line that names the
file and what is wrong with it. The CLI catches these, and only these, and
prints them; anything else is a bug and keeps its traceback. (The decoders' own
``ValueError`` subclasses, a malformed message or definition, never leave the reader:
it reports them as data loss or a :class:`LogError`.)
"""

from __future__ import annotations

from pathlib import Path


class HgobsError(Exception):
    """Base of every error hgobs reports to a user."""

    exit_code = 1

    def __init__(self, path: Path | str | None, problem: str) -> None:
        self.path = None if path is None else Path(path)
        self.problem = problem
        super().__init__(self.message)

    @property
    def message(self) -> str:
        """One line: ``<file>: <problem>``."""
        return self.problem if self.path is None else f"{self.path}: {self.problem}"


class UsageError(HgobsError):
    """A command-line option is invalid (exit code 2, like the mcap CLI)."""

    exit_code = 2


class RobotFileError(HgobsError):
    """The robot description (TOML) is missing, malformed or incomplete."""


class LogError(HgobsError):
    """The log cannot be read or does not hold what identification needs."""


class DamagedLogError(LogError):
    """Part of the log is unreadable and what survived does not suffice."""


class MissingTopicError(LogError):
    """A topic the log contract asks for is not in the log."""


class MissingJointError(LogError):
    """A joint of the robot description is not in the log's messages."""


class BadSamplesError(LogError):
    """Samples are non-finite, out of order or otherwise unusable."""


class IdentificationError(HgobsError):
    """The data cannot support an estimate at all (e.g. far too short a log)."""


class OutputError(HgobsError):
    """An output could not be written (the disk is full, the folder went away, ...)."""


class RecordingError(HgobsError):
    """The review recording cannot be made (e.g. the URDF does not match the robot file)."""


class DocumentError(HgobsError):
    """A JSON document is not an identify result of this schema version (a result read
    back: a batch's stored one)."""


class ClusterError(HgobsError):
    """The Dask cluster a batch was pointed at cannot be used."""


class PlanError(HgobsError):
    """An excitation cannot be planned as asked (limits, duration, stiffness)."""
