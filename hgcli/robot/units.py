"""Motor signals logged in rotor units, brought to the link side the robot file's way.

Per joint (robot file ``gear_ratio`` N, ``motor_sign`` σ, ``torque_constant`` k_t):

    θ_link = σ θ_rotor / N            τ_link = σ N k_t i   (or σ N τ_rotor without k_t)

and the motor topic's entry ``motor_name`` becomes the joint's own name, so that every
later step sees the log contract (link-side angles and torques, joints by name). A
rotor encoder's zero offset becomes a link-side deflection offset, which identification
estimates (:mod:`hgcli.identify.offset`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np

from hgcli.errors import MissingJointError
from hgcli.logs.contract import Signal
from hgcli.robot.file import JointSpec
from hgcli.signals import SignalSamples


def to_link_side(
    signals: Mapping[Signal, SignalSamples], joints: Sequence[JointSpec], path: Path
) -> dict[Signal, SignalSamples]:
    """The signals with each motor-side entry renamed to its joint, on the link side."""
    out = dict(signals)
    if all(j.motor_name is None and j.units.on_link_side for j in joints):
        return out
    for signal in (Signal.MOTOR_ANGLE, Signal.MOTOR_TORQUE):
        if signal in out:
            out[signal] = _converted(out[signal], signal, joints, path)
    return out


def _converted(
    samples: SignalSamples, signal: Signal, joints: Sequence[JointSpec], path: Path
) -> SignalSamples:
    logged = samples.names or ()
    names = list(logged)
    values = np.array(samples.values, dtype=np.float64, copy=True)
    entries = {j.motor_entry for j in joints}
    for joint in joints:
        entry = joint.motor_entry
        if entry not in logged:
            raise MissingJointError(
                path,
                f"motor entry {entry} of joint {joint.name} is not on topic {samples.topic}"
                f" (it carries {', '.join(logged) or 'no joints'})",
            )
        k = logged.index(entry)
        units = joint.units
        if signal is Signal.MOTOR_ANGLE:
            values[:, k] = units.sign * samples.values[:, k] / units.gear_ratio
        else:
            scale = units.sign * units.gear_ratio * (units.torque_constant or 1.0)
            values[:, k] = scale * samples.values[:, k]
        if joint.name in names and joint.name not in entries:  # an unused entry of that name
            names[names.index(joint.name)] = f"{joint.name} (not this joint's motor)"
        names[k] = joint.name
    return replace(samples, names=tuple(names), values=values)
