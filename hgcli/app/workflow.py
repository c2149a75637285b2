"""One log, one robot: read, align, identify. The CLI and batch runner call this."""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

from hgcli.app.outputs import check_outputs
from hgcli.errors import (
    DamagedLogError,
    HgobsError,
    LogError,
    MissingTopicError,
    UsageError,
)
from hgcli.identify.pipeline import identify
from hgcli.identify.result import Identification, JointEstimate
from hgcli.identify.settings import (
    IdentifySettings,
    Method,
    ObserverSettings,
    Spring,
    TorqueHold,
)
from hgcli.logs.align import Event, align
from hgcli.logs.containers.base import Scan
from hgcli.logs.contract import Signal, Source, TimeSource, TopicContract
from hgcli.logs.reader import ProgressFn, read_signals
from hgcli.observer.modes import Passes
from hgcli.robot.file import Robot, RobotOrigin
from hgcli.robot.source import WHAT_A_ROBOT_FILE_ADDS, joints_from_log, robot_for
from hgcli.robot.units import to_link_side
from hgcli.signals import JointSignals, SignalSamples, Window
from hgcli.util.text import printable

StageFn = Callable[[str], None]  # told the name of each step as it starts


@dataclass(frozen=True)
class LogSummary:
    """What was read from the log."""

    path: Path
    container: str  # e.g. "MCAP", "ROS 2 bag (sqlite3)", "ROS 1 bag"
    duration_s: float  # first to last used sample
    start_ns: int
    samples: dict[str, int]  # per topic, as read
    used_samples: int  # on the observer's grid, all segments
    bridged_samples: dict[str, int]  # per topic, filled in dropouts of a few samples
    segments: int  # gap-free stretches
    gaps: tuple[tuple[int, int], ...]  # unused spans between segments [ns]
    data_loss: tuple[str, ...]  # what the container reader could not read
    window_s: tuple[float | None, float | None] = (None, None)  # --start, --end [s]


@dataclass(frozen=True)
class Report:
    """Everything ``hgobs identify`` prints and exports, and the settings it ran with."""

    robot: Robot
    log: LogSummary
    result: Identification
    warnings: tuple[str, ...]
    segments: tuple[JointSignals, ...]  # what the observer ran over (for the recording)
    events: tuple[Event, ...]  # gaps, dropped samples and data loss on the time axis
    settings: IdentifySettings
    predicted_stiffness_std: tuple[float | None, ...] = ()  # per joint, from --plan (hgobs plan)

    @property
    def unidentified(self) -> tuple[tuple[str, str], ...]:
        """(joint, why) for every joint of the robot file the headline method gave no
        stiffness; the CLI then exits 1 and ``batch`` calls the log unidentifiable."""
        return tuple(
            (e.name, "; ".join(e.warnings) or "no estimate")
            for e in self.result.joints
            if not e.identified
        )

    @property
    def lost_data(self) -> bool:
        """True when part of the log was unreadable (the CLI then exits with 3)."""
        return bool(self.log.data_loss)


@dataclass(frozen=True)
class RobotSignals:
    """What was read for a robot: its signals, named by joint and on the link side;
    what reading found; the log's first stamp [ns]; the robot, its joints named by the
    log where it has no robot file; and notes on what was left out."""

    signals: dict[Signal, SignalSamples]
    scan: Scan
    origin_ns: int
    robot: Robot
    notes: tuple[str, ...] = ()


def robot_signals(
    log_path: Path,
    robot: Robot,
    contract: TopicContract | None = None,
    progress: ProgressFn | None = None,
    window: Window | None = None,
) -> RobotSignals:
    """The robot's signals from the log (the part in ``window``, seconds from its start);
    a robot without a file (:mod:`hgcli.robot.source`) gets the joints the log names."""
    contract = contract or robot.topics
    sources = contract.sources()
    _check_sources(sources, robot)
    optional = frozenset(s for s in (Signal.MOTOR_TORQUE, Signal.SPRING_TORQUE)
                         if not contract.explicit(s))  # fmt: skip
    try:
        read = read_signals(log_path, sources, contract.time_source, progress, optional)
    except MissingTopicError as err:
        if robot.origin is not RobotOrigin.LOG:
            raise
        # Without a robot file only the JointState contract is known: say how to describe
        # the topics this log has instead.
        raise MissingTopicError(err.path, f"{err.problem}; without a robot file hgobs reads"
                                " JointState on /joint_states and /motor_states: `hgobs robot"
                                f" init --log {printable(str(log_path))} > robot.toml` drafts"
                                " one for this log's topics") from None  # fmt: skip
    notes: tuple[str, ...] = ()
    if robot.origin is RobotOrigin.LOG:
        joints, notes = joints_from_log(read.signals, log_path)
        robot = replace(robot, joints=joints)
        notes += (WHAT_A_ROBOT_FILE_ADDS,)
    signals = to_link_side(_named(read.signals, robot, log_path), robot.joints, log_path)
    origin = int(min(t.stamps_ns.min() for t in signals.values()))
    if window is not None and not window.whole:
        signals = _windowed(signals, origin, window, log_path)
    return RobotSignals(signals, read.scan, origin, robot, notes)


def identify_log(
    log_path: Path,
    robot: Robot,
    settings: IdentifySettings,
    contract: TopicContract | None = None,
    progress: ProgressFn | None = None,
    window: Window | None = None,
    stage: StageFn | None = None,
) -> Report:
    """Identify every joint of ``robot`` from the log at ``log_path`` (the part of it in
    ``window``, seconds from its first stamp); ``stage`` is told each step's name."""
    read = robot_signals(log_path, robot, contract, progress, window)
    signals, scan, origin, robot, notes = (
        read.signals, read.scan, read.origin_ns, read.robot, read.notes
    )  # fmt: skip
    del read  # (it holds the samples as read: ``del signals`` below must free them)
    window = window or Window()
    losses = tuple(loss.describe(origin) for loss in scan.losses)
    # (bridged and resampled as a held command unless it is said to be sampled)
    zoh = settings.observer.torque_hold is not TorqueHold.FOH
    say = stage or (lambda _: None)
    dynamics = None
    if robot.urdf is not None:
        say("loading the URDF")
        from hgcli.model.dynamics import load_link_dynamics

        dynamics = load_link_dynamics(robot.urdf, robot.joint_names, robot.gravity_mps2)
    latest = int(max(t.stamps_ns.max() for t in signals.values()))
    messages = {t.topic: t.count for t in signals.values()}
    try:
        say("aligning the signals")
        aligned = align(signals, robot.joint_names, log_path, torque_zoh=zoh)
        del signals  # the samples as read: the aligned segments hold what is used
        result = identify(
            aligned.segments, robot.rotor_inertia, settings, aligned.resampled, dynamics, stage
        )
        result = _withheld(_refuse_implausible(result, aligned.segments, robot.rotor_inertia))
    except HgobsError as err:
        problem = err.problem
        if losses:
            problem += f" (after data loss: {'; '.join(losses)})"
        if losses:
            raise DamagedLogError(err.path or log_path, problem) from err
        if err.path is None:
            raise type(err)(log_path, problem) from err
        raise
    warnings = [f"data loss: {loss}" for loss in losses]
    if losses:
        warnings.append(
            f"data loss: recovered t = 0.000 s to {(latest - origin) * 1e-9:.3f} s of the log"
            f" ({sum(messages.values())} messages)"
        )
        if scan.remedy:
            warnings.append(f"to repair the file: {scan.remedy}")
    warnings += notes
    warnings += scan.notes
    warnings += dynamics.notes if dynamics is not None else ()
    warnings += aligned.warnings
    if result.observer.segments_used < result.observer.segments:
        dropped = result.observer.segments - result.observer.segments_used
        warnings.append(f"{dropped} segments too short for the observer were not used")
    warnings += _estimate_warnings(result)
    first, last = aligned.segments[0], aligned.segments[-1]
    summary = LogSummary(
        path=log_path,
        container=scan.container,
        duration_s=float(last.stamps_ns[-1] - first.stamps_ns[0]) * 1e-9,
        start_ns=int(first.stamps_ns[0]),
        samples=aligned.samples,
        used_samples=aligned.used_samples,
        bridged_samples=aligned.bridged,
        segments=len(aligned.segments),
        gaps=aligned.gaps,
        data_loss=losses,
        window_s=(window.start_s, window.end_s),
    )
    lost = [
        Event(loss.start_ns, loss.end_ns, f"data loss: {loss.problem}")
        for loss in scan.losses
        if loss.start_ns is not None and loss.end_ns is not None
    ]
    events = tuple(sorted([*aligned.events, *lost], key=lambda e: e.start_ns))
    return Report(robot, summary, result, tuple(warnings), aligned.segments, events, settings)


def _refuse_implausible(
    result: Identification, segments: Sequence[JointSignals], inertia: Sequence[float | None]
) -> Identification:
    """No method's number for a joint whose angles no elastic joint has (a gear ratio,
    sign or unit missing: :mod:`hgcli.identify.plausibility`), only the reason: its fits
    would read the error as a nonlinear spring or too little excitation."""
    from hgcli.identify.plausibility import implausible

    reasons = {k: why for k in range(len(segments[0].names))
               if (why := implausible(segments, k)) is not None}  # fmt: skip
    if not reasons:
        return result
    estimates = {
        method: tuple(
            JointEstimate.refused(e.name, method, e.excitation, reasons[k], inertia[k])
            if k in reasons else e
            for k, e in enumerate(found)
        )
        for method, found in result.estimates.items()
    }  # fmt: skip
    return replace(result, estimates=estimates)


def _withheld(result: Identification) -> Identification:
    """Every method's estimate of a joint the headline method gives no number, without
    numbers: the tool stands behind none of them (its reasons stay in the warnings)."""
    refused = {e.name for e in result.joints if not e.identified}
    if not refused:
        return result
    estimates = {method: tuple(e.withheld() if e.name in refused else e for e in found)
                 for method, found in result.estimates.items()}  # fmt: skip
    return replace(result, estimates=estimates)


def _estimate_warnings(result: Identification) -> list[str]:
    """``method: joint: warning`` lines; one warning shared by several joints or methods
    (no torque in the log, say) is said once, naming them all."""
    shared: dict[str, tuple[list[str], list[str]]] = {}
    for estimates in result.estimates.values():
        for e in estimates:
            for w in e.warnings:
                methods, joints = shared.setdefault(w, ([], []))
                methods += [e.method.value] if e.method.value not in methods else []
                joints += [e.name] if e.name not in joints else []
    return [f"{', '.join(m)}: {', '.join(j)}: {w}" for w, (m, j) in shared.items()]


def _windowed(
    signals: dict[Signal, SignalSamples], origin_ns: int, window: Window, path: Path
) -> dict[Signal, SignalSamples]:
    """Every signal cut to ``window`` [s from ``origin_ns``]."""
    last = (max(int(t.stamps_ns.max()) for t in signals.values()) - origin_ns) * 1e-9
    start = window.start_s or 0.0
    end = window.end_s if window.end_s is not None else last
    if start >= last:
        raise UsageError(path, f"--start {start:g} s is past the log's end ({last:.3f} s)")
    return {
        name: one.between(origin_ns + round(start * 1e9), origin_ns + round(end * 1e9))
        for name, one in signals.items()
    }


def _check_sources(sources: Mapping[Signal, Source], robot: Robot) -> None:
    """Refuse sources that would make the deflection zero or read the motor torque as the
    joint torque sensors'."""
    link, motor = sources[Signal.LINK_ANGLE], sources[Signal.MOTOR_ANGLE]
    if link == motor:
        raise UsageError(
            robot.path,
            f"the link and motor angles are both {link.describe()}: the deflection would be zero",
        )
    if sources.get(Signal.SPRING_TORQUE) == sources[Signal.MOTOR_TORQUE]:
        raise UsageError(
            robot.path,
            f"the joint torque sensors' source is the motor torque's"
            f" ({sources[Signal.MOTOR_TORQUE].describe()}); name"
            " the sensors' own topic (or the link topic)",
        )


def _named(
    signals: Mapping[Signal, SignalSamples], robot: Robot, path: Path
) -> dict[Signal, SignalSamples]:
    """Unnamed entries (a message without a name array) named in the robot file's joint
    order: motor-side ones by the joints' ``motor_name``; a width that differs is refused."""
    out = {}
    for signal, samples in signals.items():
        if samples.names is None:
            width = samples.values.shape[1]
            joints = robot.joint_names
            if width != len(joints):
                raise LogError(
                    path,
                    f"[signals] {signal.value}: {samples.label} has {width} values per message"
                    f" but the robot file has {len(joints)} joints ({', '.join(joints)}); set"
                    ' names = "<string array>" to match them by name',
                )
            entries = [j.motor_entry for j in robot.joints] if signal.motor_side else joints
            samples = replace(samples, names=tuple(entries))
        out[signal] = samples
    return out


@dataclass(frozen=True)
class IdentifyOptions:
    """What a user can set for one identification besides the log and the robot file;
    ``None`` means the robot file's value (else the default). Picklable (batch tasks)."""

    method: Method = Method.JOINT
    spring: Spring = Spring.LINEAR
    passes: Passes = Passes.FORWARD_BACKWARD
    epsilon_s: float | None = None
    torque_hold: TorqueHold | None = None
    link_topic: str | None = None
    motor_topic: str | None = None
    time_source: TimeSource | None = None
    window: Window = field(default_factory=Window)  # --start / --end [s from the log's start]

    def checked_window(self) -> Window:
        """The window, refused (UsageError) unless 0 ≤ start < end, both finite."""
        start, end = self.window.start_s, self.window.end_s
        for option, value in (("--start", start), ("--end", end)):
            if value is not None and not 0.0 <= value < math.inf:
                raise UsageError(None, f"{option} must be a time ≥ 0 [s], not {value}")
        if start is not None and end is not None and not end > start:
            raise UsageError(None, f"--end {end:g} s must be after --start {start:g} s")
        return self.window

    def settings(self, robot: Robot) -> IdentifySettings:
        """The identification settings for ``robot``: these options over its file."""
        if self.epsilon_s is not None and not 0 < self.epsilon_s < math.inf:
            raise UsageError(None, f"--epsilon must be a positive number [s], not {self.epsilon_s}")
        return IdentifySettings(
            method=self.method,
            spring=self.spring,
            observer=ObserverSettings(
                epsilon_s=self.epsilon_s if self.epsilon_s is not None else robot.epsilon_s,
                passes=self.passes,
                torque_hold=self.torque_hold or robot.torque_hold,
            ),
        )

    def contract(self, robot: Robot) -> TopicContract:
        """The topics to read: these options over the robot file's. ``--link-topic`` and
        ``--motor-topic`` move the robot file's [signals] link (motor) angle to that topic,
        field kept, and a motor torque that shared the motor angle's topic with it."""
        topics = robot.topics
        before = topics.sources()
        signals = dict(topics.signals)
        moves = ((self.link_topic, (Signal.LINK_ANGLE,)),
                 (self.motor_topic, (Signal.MOTOR_ANGLE, Signal.MOTOR_TORQUE)))  # fmt: skip
        for topic, which in moves:
            for signal in which:
                if topic and signal in signals and before[signal].topic == before[which[0]].topic:
                    signals[signal] = replace(signals[signal], topic=topic)
        return replace(
            topics,
            link=self.link_topic or topics.link,
            motor=self.motor_topic or topics.motor,
            time_source=self.time_source or topics.time_source,
            signals=tuple(signals.items()),
        )


def identify_file(
    log_path: Path,
    robot_path: Path | None,
    options: IdentifyOptions,
    progress: ProgressFn | None = None,
    outputs: Mapping[str, Path | None] | None = None,
    stage: StageFn | None = None,
) -> Report:
    """``hgobs identify`` up to the results: the one path of the CLI and the batch runner.
    Without ``robot_path``, the robot file beside the log, else the log's joints
    (:mod:`hgcli.robot.source`).

    ``outputs`` (option -> path) are checked against the inputs before any work
    (:func:`hgcli.app.outputs.check_outputs`)."""
    if not Path(log_path).exists():
        raise UsageError(log_path, "no such log file or directory")
    if robot_path is not None and Path(robot_path).is_dir():
        raise UsageError(robot_path, "is a directory, not a robot file")
    if robot_path is not None and not os.path.lexists(robot_path):
        raise UsageError(robot_path, "no such robot file")  # else load_robot says what it is
    robot = robot_for(Path(log_path), robot_path)
    check_outputs(outputs or {}, [log_path, robot.path, robot.urdf])
    settings = options.settings(robot)
    window = options.checked_window()
    return identify_log(log_path, robot, settings, options.contract(robot), progress, window,
                        stage)  # fmt: skip
