"""Motor signals logged in rotor units, brought to the link side the robot file's way.

Per joint (robot file ``gear_ratio`` N, ``motor_sign`` σ, ``torque_constant`` k_t):

    θ_link = σ θ_rotor / N            τ_link = σ N k_t i   (or σ N τ_rotor without k_t)

and the motor topic's entry ``motor_name`` becomes the joint's own name, so that every
later step sees the log contract (link-side angles and torques, joints by name). A
rotor encoder's zero offset becomes a link-side deflection offset, which identification
estimates (:mod:`hgcli.identify.offset`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

from hgcli.errors import MissingJointError
from hgcli.robot import JointSpec
from hgcli.signals import TopicSamples


def to_link_side(motor: TopicSamples, joints: Sequence[JointSpec], path: Path) -> TopicSamples:
    """The motor topic with each joint's entry renamed to the joint, on the link side."""
    if all(j.motor_name is None and j.units.on_link_side for j in joints):
        return motor
    names = list(motor.names)
    position, effort = motor.position.copy(), motor.effort.copy()
    entries = {j.motor_entry for j in joints}
    for joint in joints:
        entry = joint.motor_entry
        if entry not in motor.names:
            raise MissingJointError(
                path,
                f"motor entry {entry} of joint {joint.name} is not on topic {motor.topic}"
                f" (it carries {', '.join(motor.names) or 'no joints'})",
            )
        k = motor.names.index(entry)
        units = joint.units
        position[:, k] = units.sign * motor.position[:, k] / units.gear_ratio
        effort[:, k] = units.sign * units.gear_ratio * (units.torque_constant or 1.0) * (
            motor.effort[:, k]
        )  # fmt: skip
        if joint.name in names and joint.name not in entries:  # an unused entry of that name
            names[names.index(joint.name)] = f"{joint.name} (not this joint's motor)"
        names[k] = joint.name
    return replace(motor, names=tuple(names), position=position, effort=effort)
