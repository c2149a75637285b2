"""A planned reference: per joint a finite Fourier series, ramped in and out.

    q(t) = q0 + w(t) Σ_k a_k sin(2π f_k t + φ_k)

with w a C³ window: the septic smoothstep s(x) = 35x⁴ − 84x⁵ + 70x⁶ − 20x⁷ over the
ramp at either end (its first three derivatives vanish there), 1 between, so the robot
starts and stops at rest with no jump in velocity, acceleration or jerk. Derivatives to
the fourth order are exact (Leibniz's rule on the window's polynomial and the sines'):
the motor angle θ = q + τ(q, q̇, q̈)/E of an elastic joint needs q'''' for θ̈.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hgcli.signals import FloatArray

ORDER = 4  # derivatives a reference gives: q, q̇, q̈, q⃛, q''''
_SMOOTHSTEP = np.polynomial.Polynomial([0, 0, 0, 0, 35, -84, 70, -20])


@dataclass(frozen=True)
class Sine:
    """One component a sin(2π f t + φ)."""

    frequency_hz: float
    amplitude_rad: float
    phase_rad: float


@dataclass(frozen=True)
class JointReference:
    """One joint's reference: its offset q0 [rad] and its sines."""

    name: str
    offset_rad: float
    sines: tuple[Sine, ...]

    def scaled(self, factor: float) -> JointReference:
        """The same sines at ``factor`` times their amplitude."""
        sines = (Sine(s.frequency_hz, factor * s.amplitude_rad, s.phase_rad) for s in self.sines)
        return JointReference(self.name, self.offset_rad, tuple(sines))


@dataclass(frozen=True)
class Plan:
    """A reference for every joint over ``duration_s``, ramped over ``ramp_s`` at each end."""

    duration_s: float
    ramp_s: float
    joints: tuple[JointReference, ...]

    def derivatives(self, t_s: FloatArray) -> FloatArray:
        """(ORDER + 1, T, joints): q [rad] and its first four time derivatives [rad/sⁿ]."""
        window = _window(t_s, self.duration_s, self.ramp_s)
        out = np.zeros((ORDER + 1, len(t_s), len(self.joints)))
        for j, joint in enumerate(self.joints):
            sums = np.zeros((ORDER + 1, len(t_s)))
            for sine in joint.sines:
                w = 2.0 * math.pi * sine.frequency_hz
                for n in range(ORDER + 1):  # dⁿ/dtⁿ sin(wt + φ) = wⁿ sin(wt + φ + nπ/2)
                    sums[n] += sine.amplitude_rad * w**n * np.sin(
                        w * t_s + sine.phase_rad + n * math.pi / 2.0)  # fmt: skip
            for n in range(ORDER + 1):
                out[n, :, j] = sum(math.comb(n, k) * window[k] * sums[n - k] for k in range(n + 1))
            out[0, :, j] += joint.offset_rad
        return out

    def reference(
        self, t_s: FloatArray, offset_rad: FloatArray, rng: np.random.Generator
    ) -> FloatArray:
        """q(t) [rad], (T, joints): the simulator's reference (its offsets and draws unused:
        the plan has its own)."""
        del offset_rad, rng
        return np.asarray(self.derivatives(t_s)[0])


def _window(t_s: FloatArray, duration_s: float, ramp_s: float) -> FloatArray:
    """(ORDER + 1, T): the window w and its derivatives."""
    out = np.zeros((ORDER + 1, len(t_s)))
    out[0] = 1.0
    if ramp_s <= 0:
        return out
    for start, sign in ((0.0, 1.0), (duration_s, -1.0)):
        x = sign * (t_s - start) / ramp_s  # 0 at the end point, 1 a ramp inside
        inside = (x >= 0.0) & (x < 1.0)
        poly = _SMOOTHSTEP
        for n in range(ORDER + 1):
            out[n, inside] = poly(x[inside]) * (sign / ramp_s) ** n if n else poly(x[inside])
            poly = poly.deriv()
        out[:, x < 0.0] = 0.0
    return out
