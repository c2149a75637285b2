"""One log, one robot: read, align, identify. The CLI and batch runner call this."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from hgcli.errors import HgobsError
from hgcli.identify.pipeline import identify
from hgcli.identify.result import Identification
from hgcli.identify.settings import IdentifySettings
from hgcli.logs.align import Event, align
from hgcli.logs.contract import TopicContract
from hgcli.logs.reader import ProgressFn, read_joint_states
from hgcli.observer.chain import Hold
from hgcli.robot import Robot
from hgcli.signals import JointSignals


@dataclass(frozen=True)
class LogSummary:
    """What was read from the log."""

    path: Path
    container: str  # e.g. "MCAP", "ROS 2 bag (sqlite3)", "ROS 1 bag"
    duration_s: float  # first to last used sample
    start_ns: int
    samples: dict[str, int]  # per topic, as read
    used_samples: int  # on the observer's grid, all segments
    segments: int  # gap-free stretches
    gaps: tuple[tuple[int, int], ...]  # unused spans between segments [ns]
    data_loss: tuple[str, ...]  # what the container reader could not read


@dataclass(frozen=True)
class Report:
    """Everything ``hgobs identify`` prints and exports."""

    robot: Robot
    log: LogSummary
    result: Identification
    warnings: tuple[str, ...]
    segments: tuple[JointSignals, ...]  # what the observer ran over (for the recording)
    events: tuple[Event, ...]  # gaps, dropped samples and data loss on the time axis

    @property
    def lost_data(self) -> bool:
        """True when part of the log was unreadable (the CLI then exits with 3)."""
        return bool(self.log.data_loss)


def identify_log(
    log_path: Path,
    robot: Robot,
    settings: IdentifySettings,
    contract: TopicContract | None = None,
    progress: ProgressFn | None = None,
) -> Report:
    """Identify every joint of ``robot`` from the log at ``log_path``."""
    contract = contract or robot.topics
    read = read_joint_states(
        log_path, [contract.link, contract.motor], contract.time_source, progress
    )
    topics, scan = read.topics, read.scan
    origin = int(min(t.stamps_ns.min() for t in topics.values()))
    losses = tuple(loss.describe(origin) for loss in scan.losses)
    zoh = settings.observer.torque_hold is Hold.ZOH
    dynamics = None
    if robot.urdf is not None:
        from hgcli.model.dynamics import load_link_dynamics

        dynamics = load_link_dynamics(robot.urdf, robot.joint_names, robot.gravity_mps2)
    try:
        aligned = align(topics[contract.link], topics[contract.motor], robot.joint_names,
                        log_path, torque_zoh=zoh)  # fmt: skip
        result = identify(
            aligned.segments, robot.rotor_inertia, settings, aligned.resampled, dynamics
        )
    except HgobsError as err:
        problem = err.problem
        if losses:
            problem += f" (after data loss: {'; '.join(losses)})"
        if err.path is None or losses:
            raise type(err)(err.path or log_path, problem) from err
        raise
    warnings = [f"data loss: {loss}" for loss in losses]
    if losses:
        latest = int(max(t.stamps_ns.max() for t in topics.values()))
        warnings.append(
            f"data loss: recovered t = 0.000 s to {(latest - origin) * 1e-9:.3f} s of the log"
            f" ({sum(t.count for t in topics.values())} messages)"
        )
        if scan.remedy:
            warnings.append(f"to repair the file: {scan.remedy}")
    warnings += scan.notes
    warnings += aligned.warnings
    if result.observer.segments_used < result.observer.segments:
        dropped = result.observer.segments - result.observer.segments_used
        warnings.append(f"{dropped} segments too short for the observer were not used")
    for estimates in result.estimates.values():
        warnings += [f"{e.method.value}: {e.name}: {w}" for e in estimates for w in e.warnings]
    first, last = aligned.segments[0], aligned.segments[-1]
    summary = LogSummary(
        path=log_path,
        container=scan.container,
        duration_s=float(last.stamps_ns[-1] - first.stamps_ns[0]) * 1e-9,
        start_ns=int(first.stamps_ns[0]),
        samples=aligned.samples,
        used_samples=aligned.used_samples,
        segments=len(aligned.segments),
        gaps=aligned.gaps,
        data_loss=losses,
    )
    lost = [
        Event(loss.start_ns, loss.end_ns, f"data loss: {loss.problem}")
        for loss in scan.losses
        if loss.start_ns is not None and loss.end_ns is not None
    ]
    events = tuple(sorted([*aligned.events, *lost], key=lambda e: e.start_ns))
    return Report(robot, summary, result, tuple(warnings), aligned.segments, events)
