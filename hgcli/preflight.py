"""Whether a log fits a robot file, before a long run (``hgobs inspect LOG --robot R``).

Reads the robot file's signals as identification would (same sources, names, units,
alignment), then per joint compares the deflection's excitation with its noise and
predicts the stiffness' uncertainty from the motor torque's noise:

* white-noise level of a signal x: σ_x = 1.4826 · MAD(Δ²x) / √6 (second differences
  remove the smooth motion up to a fraction of the sample rate; Var Δ²n = 6 σ²);
* excitation: RMS of the deflection q_e about its mean, against σ of q_e (floored at
  a tenth of a 2^24-count encoder's step for noise-free data);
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

from hgcli.logs.align import align
from hgcli.logs.contract import Signal, TopicContract
from hgcli.robot import Robot
from hgcli.signals import FloatArray, SignalSamples, Window

EXCITATION_WARN = 10.0  # deflection RMS below this many noise σ: too little excitation
# Noise floor of a deflection [rad] when its measured noise is smaller (noise-free data):
# a tenth of the step of a 2^24-count encoder, below any real joint's resolution.
DEFLECTION_FLOOR_RAD = 2 * math.pi / 2**24 / 10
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
class JointFit:
    """One joint's excitation and the predicted uncertainty of its stiffness."""

    name: str
    deflection_rms_rad: float
    deflection_noise_rad: float
    torque_noise_nm: float | None
    predicted_stiffness_std: float | None  # N·m/rad, motor side, a lower bound

    @property
    def excitation(self) -> float:
        """Deflection RMS in noise σ (the noise floored at DEFLECTION_FLOOR_RAD)."""
        return self.deflection_rms_rad / max(self.deflection_noise_rad, DEFLECTION_FLOOR_RAD)

    def warning(self) -> str | None:
        if self.excitation < EXCITATION_WARN:
            noise = max(self.deflection_noise_rad, DEFLECTION_FLOOR_RAD)
            return (f"{self.name}: the deflection's RMS ({self.deflection_rms_rad:.3g} rad) is only"
                    f" {self.excitation:.2g}x its noise ({noise:.3g} rad): too little excitation"
                    " for a stiffness")  # fmt: skip
        return None


@dataclass(frozen=True)
class Preflight:
    """What ``inspect --robot`` reports."""

    signals: tuple[SignalFound, ...]
    joints: tuple[JointFit, ...]
    duration_s: float
    used_samples: int
    warnings: tuple[str, ...]


def noise_std(x: FloatArray) -> float:
    """White-noise σ of a sampled signal from its second differences (module docstring)."""
    d2 = np.diff(x, n=2)
    if d2.size == 0:
        return float("nan")
    return float(1.4826 * np.median(np.abs(d2 - np.median(d2))) / math.sqrt(6.0))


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
    return 1e9 / float(np.median(steps)) if steps.size else float("nan")


def preflight(
    log: Path, robot: Robot, contract: TopicContract | None = None, window: Window | None = None
) -> Preflight:
    """Read the robot's signals from ``log`` and size up each joint (module docstring)."""
    from hgcli.workflow import robot_signals

    signals, _, _ = robot_signals(log, robot, contract, window=window)
    found = tuple(
        SignalFound(signal, s.label, s.count, _rate(s), _units(signal, robot))
        for signal, s in signals.items()
    )
    aligned = align(signals, robot.joint_names, log)
    joints = []
    for k, name in enumerate(robot.joint_names):
        q_e = [seg.deflection_rad[:, k] for seg in aligned.segments]
        centred = np.concatenate([x - x.mean() for x in q_e])
        rms = float(np.sqrt(np.mean(centred**2)))
        noise = float(np.median([noise_std(x) for x in q_e]))
        torque_noise = predicted = None
        if all(seg.torque_nm is not None for seg in aligned.segments):
            torque_noise = float(np.median([noise_std(seg.motor_torque()[:, k])
                                            for seg in aligned.segments]))  # fmt: skip
            if rms > 0 and torque_noise > 0:  # noise-free torque: nothing to predict from
                predicted = torque_noise / (rms * math.sqrt(centred.size))
        joints.append(JointFit(name, rms, noise, torque_noise, predicted))
    warnings = [*aligned.warnings, *(w for j in joints if (w := j.warning()) is not None)]
    first, last = aligned.segments[0], aligned.segments[-1]
    duration = float(last.stamps_ns[-1] - first.stamps_ns[0]) * 1e-9
    return Preflight(found, tuple(joints), duration, aligned.used_samples, tuple(warnings))
