"""One batch task: identify one log exactly as ``hgobs identify`` does, on a worker.

The task returns plain data (picklable, JSON-able): the result document of
``hgobs identify --out`` (:func:`hgcli.app.document.report_dict`) or the failure, never an
exception. This and the batch runner are the only places that catch errors besides
the CLI: a damaged log must not stop the fleet.
"""

from __future__ import annotations

import traceback
from dataclasses import dataclass
from datetime import datetime, timezone
from enum import Enum
from pathlib import Path
from typing import Any

from hgcli.app.workflow import IdentifyOptions, identify_file
from hgcli.errors import (
    BadSamplesError,
    DamagedLogError,
    HgobsError,
    IdentificationError,
    LogError,
    MissingJointError,
    MissingTopicError,
    OutputError,
    RecordingError,
    RobotFileError,
    UsageError,
)
from hgcli.fleet.manifest import FleetEntry
from hgcli.util.text import clipped


class FailureKind(Enum):
    """Why a log has no (complete) result; the ``kind`` column of failures.csv."""

    UNREADABLE_LOG = "unreadable-log"  # not a log, or no usable messages
    DAMAGED_LOG = "damaged-log"  # part unreadable, and too little left to identify
    MISSING_TOPIC = "missing-topic"
    MISSING_JOINT = "missing-joint"
    BAD_SAMPLES = "bad-samples"
    ROBOT_FILE = "robot-file"
    UNIDENTIFIABLE = "unidentifiable"  # read fine, but a joint got no stiffness
    DATA_LOSS = "data-loss"  # identified from what was readable; part of the log lost
    USAGE = "usage"
    TIMEOUT = "timeout"  # ran longer than --timeout (not stored: tried again next time)
    OUTPUT = "output"  # a result could not be written (a full disk; not stored)
    INTERNAL = "internal"  # a bug: the message holds the traceback's last line


_KINDS: tuple[tuple[type[HgobsError], FailureKind], ...] = (
    (DamagedLogError, FailureKind.DAMAGED_LOG),
    (MissingTopicError, FailureKind.MISSING_TOPIC),
    (MissingJointError, FailureKind.MISSING_JOINT),
    (BadSamplesError, FailureKind.BAD_SAMPLES),
    (LogError, FailureKind.UNREADABLE_LOG),
    (RobotFileError, FailureKind.ROBOT_FILE),
    (RecordingError, FailureKind.ROBOT_FILE),  # its URDF does not fit the robot file
    (OutputError, FailureKind.OUTPUT),
    (IdentificationError, FailureKind.UNIDENTIFIABLE),
    (UsageError, FailureKind.USAGE),
)


def kind_of(error: HgobsError) -> FailureKind:
    return next((kind for cls, kind in _KINDS if isinstance(error, cls)), FailureKind.INTERNAL)


@dataclass(frozen=True)
class Outcome:
    """What a task returns: the result document and/or the failure."""

    entry: FleetEntry
    key: str
    document: dict[str, Any] | None  # the identify JSON (None when nothing was identified)
    failure: tuple[FailureKind, str] | None
    seconds: float
    cached: bool = True  # False: decided by the environment (a worker, a path), not the
    # log's content, or the log changed while read: kept out of the store, tried again

    @property
    def cacheable(self) -> bool:
        transient = (FailureKind.INTERNAL, FailureKind.OUTPUT)
        return self.cached and (self.failure is None or self.failure[0] not in transient)


def run_entry(
    entry: FleetEntry, key: str, options: IdentifyOptions, rrd: Path | None, planned: str = ""
) -> Outcome:
    """Identify ``entry``'s log (and write its recording to ``rrd``), catching every error.
    ``planned``: the log's file stats when it was keyed; a log that changed since, or that
    this worker cannot see, gives an outcome that is not stored."""
    import time

    from hgcli.app.document import report_dict
    from hgcli.fleet.keys import stat_signature

    start = time.perf_counter()
    if not entry.log.exists():  # this worker does not see it (no shared file system?)
        problem = f"{entry.log}: not found on the worker that ran it"
        return Outcome(entry, key, None, (FailureKind.UNREADABLE_LOG, problem), 0.0, False)
    try:
        report = identify_file(entry.log, entry.robot, options)
        document = report_dict(report)
        recorded = entry.recorded_at or datetime.fromtimestamp(
            report.log.start_ns * 1e-9, tz=timezone.utc
        )
        document["batch"] = {"recorded_at": recorded.isoformat()}  # the rest: store
        if rrd is not None:
            from hgcli.review.recording import write_recording

            written = write_recording(rrd, report)
            document["warnings"] = [*document.get("warnings", []), *written.warnings]
        failure = None
        if report.unidentified:
            named = "; ".join(f"{joint}: {why}" for joint, why in report.unidentified)
            failure = (FailureKind.UNIDENTIFIABLE, named)
        elif report.lost_data:
            failure = (FailureKind.DATA_LOSS, "; ".join(report.log.data_loss))
        unchanged = not planned or stat_signature(entry.log) == planned  # keyed what was read
        return Outcome(entry, key, document, failure, time.perf_counter() - start, unchanged)
    except HgobsError as err:
        problem = clipped(err.message)  # a 50 MB definition quoted whole is no table cell
        return Outcome(entry, key, None, (kind_of(err), problem), time.perf_counter() - start)
    except Exception as err:  # a bug must not stop the fleet; it is reported as one
        last = traceback.format_exception_only(type(err), err)[-1].strip()
        return Outcome(entry, key, None, (FailureKind.INTERNAL, last), time.perf_counter() - start)
