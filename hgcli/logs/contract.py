"""The log contract: which topics hold what, and which clock stamps samples."""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

DEFAULT_LINK_TOPIC = "/joint_states"
DEFAULT_MOTOR_TOPIC = "/motor_states"
DEFAULT_SPRING_TOPIC = "/joint_torques"  # what ``hgobs simulate --spring-torque`` writes


class TimeSource(Enum):
    """Where a sample's time comes from."""

    HEADER = "header"  # header.stamp of the message [ns since the epoch]
    LOG = "log"  # the MCAP record's log time [ns]


@dataclass(frozen=True)
class TopicContract:
    """``link``: JointState with link angles [rad] in ``position``; ``motor``: JointState
    with motor angles reflected to the link side [rad] in ``position`` and motor
    torques on the link side [N·m] in ``effort``; ``spring`` (optional): JointState with
    joint torque sensor readings in ``effort``, the torque the joint applies to the link
    [N·m] (Franka's τ_J: M q̈ + c + g); it may be the link topic itself."""

    link: str = DEFAULT_LINK_TOPIC
    motor: str = DEFAULT_MOTOR_TOPIC
    spring: str | None = None
    time_source: TimeSource = TimeSource.HEADER
