"""Excitation: a multi-sine reference tracked by a motor-side PD loop.

Reference per joint ``q_ref(t) = q0 + w(t) Σ_k a_k sin(2π f_k t + ϕ_k)`` with a
smooth fade-in ``w`` (so the arm starts at rest), frequencies spread
logarithmically over a band, amplitudes falling as ``1/f_k`` (similar velocity per
component) and random phases. The controller, sampled with zero-order hold, is

    u = Kp (θ_ref - θ) - Kd θ̇ + g(q_ref),   θ_ref = q_ref + D(E)⁻¹ g(q_ref)

i.e. PD on the motor angle towards the reference shifted by the static spring
deflection, plus gravity feed-forward.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from hgcli.signals import FloatArray


class Reference(Protocol):
    """What the simulated arm follows: the link reference q_ref [rad], (T, joints), at
    ``t_s`` about ``offset_rad``, its random choices from ``rng`` (a :class:`MultiSine`,
    or a plan of ``hgobs plan``, :class:`hgcli.plan.reference.Plan`)."""

    def reference(
        self, t_s: FloatArray, offset_rad: FloatArray, rng: np.random.Generator
    ) -> FloatArray: ...


@dataclass(frozen=True)
class MultiSine:
    """Multi-sine reference settings (shared by all joints, phases drawn per joint)."""

    amplitude_rad: float = 0.5  # peak of the sum, per joint [rad]
    band_hz: tuple[float, float] = (0.3, 3.0)
    components: int = 6
    fade_in_s: float = 0.5

    def reference(
        self, t_s: FloatArray, offset_rad: FloatArray, rng: np.random.Generator
    ) -> FloatArray:
        """``q_ref`` [rad], shape ``(len(t_s), len(offset_rad))``."""
        n = offset_rad.shape[0]
        freqs = np.geomspace(self.band_hz[0], self.band_hz[1], self.components)
        # Different joints get slightly different frequencies so they are not collinear.
        freqs = freqs[None, :] * rng.uniform(0.85, 1.15, size=(n, self.components))
        phases = rng.uniform(0.0, 2.0 * np.pi, size=(n, self.components))
        weights = 1.0 / freqs
        weights *= self.amplitude_rad / weights.sum(axis=1, keepdims=True)
        arg = 2.0 * np.pi * t_s[:, None, None] * freqs[None] + phases[None]
        waves = np.sum(weights[None] * np.sin(arg), axis=-1)
        fade = np.clip(t_s / self.fade_in_s, 0.0, 1.0) if self.fade_in_s > 0 else 1.0
        smooth = fade * fade * (3.0 - 2.0 * fade)  # smoothstep: zero slope at both ends
        return np.asarray(offset_rad[None, :] + np.reshape(smooth, (-1, 1)) * waves)


@dataclass(frozen=True)
class MotorPD:
    """Motor PD gains set by a closed-loop bandwidth and damping per joint."""

    bandwidth_hz: float = 4.0
    damping: float = 0.7

    def gains(self, rotor_inertia: FloatArray) -> tuple[FloatArray, FloatArray]:
        """``(Kp [N·m/rad], Kd [N·m·s/rad])`` for rotors of inertia J [kg·m²]."""
        omega = 2.0 * np.pi * self.bandwidth_hz
        return rotor_inertia * omega**2, 2.0 * self.damping * rotor_inertia * omega
