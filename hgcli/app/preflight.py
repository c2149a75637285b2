"""Whether a log fits a robot file, before a long run (``hgobs inspect LOG --robot R``).

Reads the robot file's signals as identification would (same sources, names, units,
alignment), then per joint compares the deflection's excitation with its noise and
predicts the stiffness' uncertainty from the motor torque's noise:

* noise levels as identification measures them (fourth differences,
  :func:`hgcli.observer.epsilon.noise_level`; the deflection's with identification's
  floor, :func:`hgcli.identify.regression.deflection_noise`);
* excitation: RMS of the deflection q_e about its mean, against its noise: below the
  ratio identification refuses a joint at (``ExcitationLimits.min_deflection_snr``) it
  warns;
* predicted σ_E ≈ σ_u / (RMS(q_e − mean) · √T), the least-squares σ of the motor
  side's E in u = E q_e + … with white torque noise over T samples: a lower bound for
  that relation (coloured noise, friction and the other unknowns only widen it; on the
  fixture-like logs of the tests it is 0.6-1x the calibrated σ); the link side (with a
  URDF) and joint torque sensors can do better; without motor torque, none.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hgcli.identify.settings import ExcitationLimits
from hgcli.logs.align import align
from hgcli.logs.contract import Signal, TopicContract
from hgcli.robot.file import Robot
from hgcli.signals import SignalSamples, Window

_UNITS = {
    Signal.LINK_ANGLE: "rad",
    Signal.MOTOR_ANGLE: "rad, link side",
    Signal.MOTOR_TORQUE: "N·m, link side",
    Signal.SPRING_TORQUE: "N·m",
}


@dataclass(frozen=True)
class SignalFound:
    """One signal as read: where from, how many samples, at what rate, in what units."""

    signal: Signal
    label: str
    samples: int
    rate_hz: float
    units: str


@dataclass(frozen=True)
class JointPreflight:
    """One joint's excitation and the predicted uncertainty of its stiffness."""

    name: str
    deflection_rms_rad: float
    deflection_noise_rad: float
    torque_noise_nm: float | None
    predicted_stiffness_std: float | None  # N·m/rad, motor side, a lower bound
    implausible: str | None = None  # why no elastic joint has these angles (units, gear, sign)

    @property
    def excitation(self) -> float:
        """Deflection RMS in noise σ (the noise is floored: never zero)."""
        return self.deflection_rms_rad / self.deflection_noise_rad

    def warning(self) -> str | None:
        if self.implausible is not None:
            return None  # said as this joint's problem, not as a lack of excitation
        if self.excitation < ExcitationLimits().min_deflection_snr:
            return (f"{self.name}: the deflection's RMS ({self.deflection_rms_rad:.3g} rad) is only"
                    f" {self.excitation:.2g}x its noise ({self.deflection_noise_rad:.3g} rad): too"
                    " little excitation for a stiffness")  # fmt: skip
        return None


@dataclass(frozen=True)
class Preflight:
    """What ``inspect --robot`` reports."""

    signals: tuple[SignalFound, ...]  # those with data
    joints: tuple[JointPreflight, ...]
    duration_s: float
    used_samples: int
    warnings: tuple[str, ...]
    empty: tuple[SignalFound, ...] = ()  # read, but every value empty (NaN): no data

    @property
    def problems(self) -> tuple[str, ...]:
        """``joint: why`` for every joint no stiffness can come from as the file stands."""
        return tuple(f"{j.name}: {j.implausible}" for j in self.joints if j.implausible)

    @property
    def verdict(self) -> str:
        """One line: whether identify can run on this log with this robot file."""
        if self.problems:
            names = ", ".join(j.name for j in self.joints if j.implausible)
            return f"verdict: the log does not fit the robot file ({names}: see the errors)"
        weak = [j.name for j in self.joints if j.warning() is not None]
        if weak:
            names = ", ".join(weak)
            return f"verdict: the log fits, but {names} may get no stiffness (see the warnings)"
        return "verdict: the log fits the robot file"


def _units(signal: Signal, robot: Robot) -> str:
    if signal is Signal.MOTOR_ANGLE and any(j.units.gear_ratio != 1 for j in robot.joints):
        return "rad on the rotor, ÷ gear_ratio to the link side"
    if signal is Signal.MOTOR_TORQUE and any(j.units.torque_constant for j in robot.joints):
        return "A, × torque_constant · gear_ratio to N·m on the link side"
    if signal is Signal.MOTOR_TORQUE and any(j.units.gear_ratio != 1 for j in robot.joints):
        return "N·m on the rotor, × gear_ratio to the link side"
    return _UNITS[signal]


def _rate(samples: SignalSamples) -> float:
    steps = np.diff(np.sort(samples.stamps_ns))
    steps = steps[steps > 0]
    return 1e9 / float(np.median(steps.astype(float))) if steps.size else float("nan")


def preflight(
    log: Path, robot: Robot, contract: TopicContract | None = None, window: Window | None = None
) -> Preflight:
    """Read the robot's signals from ``log`` and size up each joint (module docstring)."""
    from hgcli.app.workflow import robot_signals
    from hgcli.identify.plausibility import implausible
    from hgcli.identify.regression import deflection_noise
    from hgcli.observer.epsilon import noise_level

    read = robot_signals(log, robot, contract, window=window)
    signals, robot = read.signals, read.robot
    found = tuple(
        SignalFound(signal, s.label, s.count, _rate(s), _units(signal, robot))
        for signal, s in signals.items()
    )
    empty = tuple(f for f in found if not np.isfinite(signals[f.signal].values).any())
    aligned = align(signals, robot.joint_names, log)
    segments = aligned.segments
    noise = np.median([deflection_noise(seg) for seg in segments], axis=0)  # as identify does
    torque = all(seg.torque_nm is not None for seg in segments)
    if torque:
        u_noise = np.median([noise_level(seg.motor_torque()) for seg in segments], axis=0)
    joints = []
    for k, name in enumerate(robot.joint_names):
        centred = np.concatenate([seg.deflection_rad[:, k] - seg.deflection_rad[:, k].mean()
                                  for seg in segments])  # fmt: skip
        rms = float(np.sqrt(np.mean(centred**2)))
        torque_noise = predicted = None
        if torque:
            torque_noise = float(u_noise[k])
            if rms > 0 and torque_noise > 0:  # noise-free torque: nothing to predict from
                predicted = torque_noise / (rms * math.sqrt(centred.size))
        joints.append(JointPreflight(name, rms, float(noise[k]), torque_noise, predicted,
                               implausible(segments, k)))  # fmt: skip
    warnings = [*aligned.warnings, *(w for j in joints if (w := j.warning()) is not None)]
    first, last = aligned.segments[0], aligned.segments[-1]
    duration = float(last.stamps_ns[-1] - first.stamps_ns[0]) * 1e-9
    with_data = tuple(f for f in found if f not in empty)
    return Preflight(with_data, tuple(joints), duration, aligned.used_samples, tuple(warnings),
                     empty)  # fmt: skip
