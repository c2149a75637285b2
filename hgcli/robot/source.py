"""Which robot description a log is identified with.

1. The robot file given (``--robot``, or a batch manifest's ``robot`` column).
2. Else ``robot.toml`` beside the log (for a ROS 2 bag folder: inside it, else beside it).
3. Else none: the joints are the names the link-angle and motor topics share (in the
   link topic's order), every rotor inertia is estimated, and there is no link side.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

from hgcli.errors import LogError
from hgcli.logs.contract import Signal
from hgcli.robot.file import JointSpec, Robot, RobotOrigin, load_robot
from hgcli.signals import SignalSamples

ROBOT_FILE_NAME = "robot.toml"
WHAT_A_ROBOT_FILE_ADDS = (
    "no robot file: every rotor inertia is estimated and only the motor side is fitted; a"
    " robot file would add the link side (from a URDF), torque-scale detection and known"
    " inertias (draft one with `hgobs robot init --log LOG`)"
)


def beside(log: Path) -> Path | None:
    """``robot.toml`` inside the bag folder the log is, else beside the log; None if absent."""
    folders = [log, log.parent] if log.is_dir() else [log.parent]
    found = [f / ROBOT_FILE_NAME for f in folders if (f / ROBOT_FILE_NAME).is_file()]
    return found[0] if found else None


def robot_file_for(log: Path, robot_file: Path | None) -> Path | None:
    """The robot file a log is identified with: the one given, else the one beside it."""
    return robot_file if robot_file is not None else beside(log)


def robot_for(log: Path, robot_file: Path | None) -> Robot:
    """The robot file given, else the one beside the log, else a description whose joints
    the log will name (:func:`joints_from_log`, once its topics are read)."""
    found = robot_file_for(log, robot_file)
    if found is not None:
        origin = RobotOrigin.OPTION if robot_file is not None else RobotOrigin.BESIDE_LOG
        return load_robot(found, origin)
    stem = log.name if log.is_dir() else log.stem
    return Robot(name=stem or "robot", path=None, joints=(), origin=RobotOrigin.LOG)


def joints_from_log(
    signals: Mapping[Signal, SignalSamples], log: Path
) -> tuple[tuple[JointSpec, ...], tuple[str, ...]]:
    """The joints both the link-angle and the motor-angle topics name, in the link topic's
    order, and a note naming those only one of them carries; a LogError listing what each
    carries when they share none."""
    link, motor = signals[Signal.LINK_ANGLE], signals[Signal.MOTOR_ANGLE]
    carried = {s.label: s.names or () for s in (link, motor)}
    shared = [name for name in link.names or () if name in set(motor.names or ())]
    if not shared:
        listed = "; ".join(
            f"{label}: {', '.join(names) if names else 'no names'}"
            for label, names in carried.items()
        )
        raise LogError(
            log,
            f"the link and motor topics name no joint in common ({listed}); give a robot"
            " file (--robot) that maps them (motor_name per joint; `hgobs robot init --log"
            " LOG` drafts one)",
        )
    notes = tuple(
        f"{label} also names {', '.join(alone)}, which the other topic does not: not identified"
        for label, names in carried.items()
        if (alone := [n for n in names if n not in shared])
    )
    return tuple(JointSpec(name) for name in shared), notes
