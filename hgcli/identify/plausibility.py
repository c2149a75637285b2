"""Whether a joint's angles can be an elastic joint's at all, checked before any fit.

An elastic joint deflects by milliradians: a harmonic drive at its rated torque by a
few mrad, a series-elastic actuator by up to about 0.1 rad. A deflection q_e = q − θ
whose RMS about its mean exceeds ``MAX_DEFLECTION_RMS_RAD`` is no spring: the motor
angle θ is in other units, on the other side of the gear, or turns the other way. A fit
would call it a nonlinear spring or too little excitation; this module names it. The
ratio of motor to link motion says which (least squares of θ on q, each segment
centred, since a constant offset between the encoders is expected):

* about N with |N| > 1.5: the motor angle is the rotor's (``gear_ratio`` = |N| missing,
  and ``motor_sign`` = −1 too when N < 0);
* about −1: the motor turns against the joint (``motor_sign`` = −1 missing);
* about 1/N: a gear ratio applied to an angle already on the link side;
* anything else, or motion that does not follow the link's: a units error (degrees,
  encoder counts) or the wrong signal.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from hgcli.signals import FloatArray, JointSignals

MAX_DEFLECTION_RMS_RAD = 0.2  # no elastic joint deflects this far in RMS
MIN_CORRELATION = 0.9  # |correlation| of motor motion that follows the link's
GEARED = 1.5  # |ratio| beyond which the motor angle is read as the rotor's


@dataclass(frozen=True)
class MotionRatio:
    """How the motor angle moves with the link angle: θ − mean ≈ ratio · (q − mean)."""

    ratio: float  # [rad of θ per rad of q]
    correlation: float  # of the centred angles (1: θ follows q exactly)


def motion_ratio(link_rad: FloatArray, motor_rad: FloatArray) -> MotionRatio:
    """The least-squares ratio of centred motor to centred link angle (1-D arrays, one
    joint, each already centred per segment)."""
    link_var = float(np.dot(link_rad, link_rad))
    motor_var = float(np.dot(motor_rad, motor_rad))
    if link_var == 0.0 or motor_var == 0.0:
        return MotionRatio(float("nan"), 0.0)
    both = float(np.dot(link_rad, motor_rad))
    return MotionRatio(both / link_var, both / np.sqrt(link_var * motor_var))


def _centred(segments: Sequence[JointSignals], k: int) -> tuple[FloatArray, FloatArray]:
    link = np.concatenate([s.link_rad[:, k] - s.link_rad[:, k].mean() for s in segments])
    motor = np.concatenate([s.motor_rad[:, k] - s.motor_rad[:, k].mean() for s in segments])
    return link, motor


def deflection_rms(segments: Sequence[JointSignals], k: int) -> float:
    """RMS of joint ``k``'s deflection about its mean per segment [rad]."""
    link, motor = _centred(segments, k)
    return float(np.sqrt(np.mean((link - motor) ** 2)))


def implausible(segments: Sequence[JointSignals], k: int) -> str | None:
    """Why joint ``k``'s angles are no elastic joint's (naming the robot-file key that
    would fix it), or None when its deflection is one a spring can have."""
    name = segments[0].names[k]
    rms = deflection_rms(segments, k)
    if rms <= MAX_DEFLECTION_RMS_RAD:
        return None
    link, motor = _centred(segments, k)
    found = motion_ratio(link, motor)
    said = (f"the deflection q − θ has an RMS of {rms:.3g} rad, which no elastic joint has"
            f" (limit {MAX_DEFLECTION_RMS_RAD} rad)")  # fmt: skip
    key = f"[joints.{name}]"
    if abs(found.correlation) < MIN_CORRELATION:
        return (f"{said}, and the motor angle does not follow the link angle (correlation"
                f" {found.correlation:+.2f}): a gear ratio, sign or unit is missing, or a"
                " signal is the wrong one (check the robot file)")  # fmt: skip
    ratio = found.ratio
    moves = f"the motor angle moves {ratio:+.4g}× the link angle"
    if abs(ratio + 1) < 0.1:
        return f"{said}: {moves}: set motor_sign = -1 in {key} (the motor turns against the joint)"
    if abs(ratio) > GEARED:
        sign = ", motor_sign = -1" if ratio < 0 else ""
        return (f"{said}: {moves}: a gear ratio is missing; if the motor angle is the"
                f" rotor's, set gear_ratio to the gearbox's exact ratio (about"
                f" {abs(ratio):.3g}){sign} in {key}")  # fmt: skip
    if 0 < abs(ratio) < 0.7:
        return (f"{said}: {moves}: a gear ratio applied to an angle already on the link side?"
                f" check gear_ratio in {key}")  # fmt: skip
    return f"{said}: {moves}: a units error in the motor or link angle (check the robot file)"
