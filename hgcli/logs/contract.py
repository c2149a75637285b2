"""The log contract: where each signal comes from, and which clock stamps samples.

By default (the JointState contract) the link angles are the ``position`` of the
link topic's JointState, the motor angles and torques the ``position`` and
``effort`` of the motor topic's, the joint torque sensors the ``effort`` of their
own topic's. A robot file's ``[signals]`` table points any signal at any field of
any message type instead (:class:`Source`).
"""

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


class Signal(Enum):
    """What identification reads from a log (units after the robot file's conversion)."""

    LINK_ANGLE = "link_angle"  # q [rad]
    MOTOR_ANGLE = "motor_angle"  # θ [rad], link side (or rotor side with gear_ratio)
    MOTOR_TORQUE = "motor_torque"  # u [N·m], link side (or rotor torque / current [A])
    SPRING_TORQUE = "spring_torque"  # joint torque sensors [N·m], the joint on the link

    @property
    def motor_side(self) -> bool:
        """Entries named by the joints' ``motor_name`` and converted by their units."""
        return self in (Signal.MOTOR_ANGLE, Signal.MOTOR_TORQUE)


@dataclass(frozen=True)
class Source:
    """One signal's place in a log: a topic, a dotted field path (for ros2_control's
    DynamicJointState: an interface), the string array naming its entries (None: the
    message's own, else the robot file's joint order)."""

    topic: str
    field: str
    names: str | None = None

    def describe(self) -> str:
        return f"{self.topic} {self.field}"


@dataclass(frozen=True)
class TopicContract:
    """``link``: JointState with link angles [rad] in ``position``; ``motor``: JointState
    with motor angles reflected to the link side [rad] in ``position`` and motor
    torques on the link side [N·m] in ``effort``; ``spring`` (optional): JointState with
    joint torque sensor readings in ``effort``, the torque the joint applies to the link
    [N·m] (Franka's τ_J: M q̈ + c + g); it may be the link topic itself. ``signals``:
    the robot file's ``[signals]``, each over its default."""

    link: str = DEFAULT_LINK_TOPIC
    motor: str = DEFAULT_MOTOR_TOPIC
    spring: str | None = None
    time_source: TimeSource = TimeSource.HEADER
    signals: tuple[tuple[Signal, Source], ...] = ()

    def sources(self) -> dict[Signal, Source]:
        """Where each signal comes from. Motor torque and spring torque are optional: a
        default source whose topic is not in the log is left out, an explicit one is
        required."""
        out = {
            Signal.LINK_ANGLE: Source(self.link, "position"),
            Signal.MOTOR_ANGLE: Source(self.motor, "position"),
            Signal.MOTOR_TORQUE: Source(self.motor, "effort"),
        }
        if self.spring is not None:
            out[Signal.SPRING_TORQUE] = Source(self.spring, "effort")
        out.update(dict(self.signals))
        return out

    def explicit(self, signal: Signal) -> bool:
        """True when the robot file names this signal's source (in [signals] or [topics])."""
        if signal is Signal.SPRING_TORQUE and self.spring is not None:
            return True
        return signal in dict(self.signals) or signal in (Signal.LINK_ANGLE, Signal.MOTOR_ANGLE)
