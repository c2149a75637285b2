"""The log a plan would give: the elastic-joint model driven along the planned motion.

Along a link motion q(t) the reduced model (docs/math.md §1, paper (2a), (2b)) fixes
everything else: the spring carries the link's rigid-body torque τ = M(q) q̈ + c(q, q̇)
+ g(q) (the URDF's, by recursive Newton–Euler), so the deflection is q_e = −τ/E (a
harmonic drive's catalog spring: q_e = −τ_K⁻¹(τ), its three segments inverted), the
motor angle θ = q − q_e, and the motor torque

    u = J θ̈ + b θ̇ + f tanh(θ̇ / v) + τ.

θ̇ and θ̈ take τ's rates by central differences on the sample grid (the motion is smooth:
a relative error of (hω)²/6, 7e-4 at 10 Hz and 1 kHz, in a term that is a small part of
θ̈). The catalog spring's internal friction is left out: along a prescribed link motion
it would make the deflection stick at every reversal of τ and the rotor's acceleration
jump, which only the rotor's own dynamics (not this inverse model) can say; so the
plan predicts the segments' σ, not the friction's. The sensors then quantize the angles
and add the torque's noise as the simulator's do (:class:`hgcli.sim.simulate.Sensors`),
or add the noise an earlier log of the robot measured (:class:`Noise`): what ``hgobs
identify`` reads from such a log is the σ a plan predicts.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from hgcli.model.dynamics import LinkDynamics
from hgcli.plan.reference import Plan
from hgcli.signals import FloatArray, JointSignals
from hgcli.sim.simulate import Sensors, quantize
from hgcli.sim.spring import SegmentLaw

COULOMB_TRANSITION_RAD_S = 0.01  # the simulator's friction law, f tanh(θ̇ / 0.01 rad/s)


@dataclass(frozen=True)
class Drive:
    """What the motor side adds, per joint: J [kg·m²], E [N·m/rad], b [N·m·s/rad], f [N·m];
    ``catalog``: a harmonic drive's spring instead of E q_e (its K3 is E)."""

    rotor_inertia: tuple[float, ...]
    stiffness: tuple[float, ...]
    viscous_friction: tuple[float, ...]
    coulomb_friction: tuple[float, ...]
    catalog: SegmentLaw | None = None

    def deflection(self, link_torque_nm: FloatArray) -> FloatArray:
        """q_e [rad] where the spring carries ``link_torque_nm`` (module docstring)."""
        if self.catalog is not None:
            return -self.catalog.deflection(link_torque_nm)
        return np.asarray(-link_torque_nm / np.asarray(self.stiffness))


@dataclass(frozen=True)
class Motion:
    """The planned motion and what it asks of the robot, on the sample grid (T, joints)."""

    t_s: FloatArray  # (T,) [s]
    link_rad: FloatArray  # q
    link_rate: FloatArray  # q̇ [rad/s]
    link_acceleration: FloatArray  # q̈ [rad/s²]
    motor_rad: FloatArray  # θ, link side
    motor_rate: FloatArray  # θ̇ [rad/s]
    motor_acceleration: FloatArray  # θ̈ [rad/s²]
    torque_nm: FloatArray  # the motor torque u, link side

    @property
    def deflection_rad(self) -> FloatArray:
        """q_e = q − θ [rad]."""
        return np.asarray(self.link_rad - self.motor_rad)


def sample_times(plan: Plan, rate_hz: float) -> FloatArray:
    """The log's sample instants over the plan [s]."""
    return np.arange(round(plan.duration_s * rate_hz) + 1) / rate_hz


def motion(plan: Plan, rate_hz: float, dynamics: LinkDynamics, drive: Drive) -> Motion:
    """The model along ``plan`` sampled at ``rate_hz`` (module docstring)."""
    t = sample_times(plan, rate_hz)
    return along(t, plan.derivatives(t)[:3], dynamics, drive)


def along(t_s: FloatArray, link: FloatArray, dynamics: LinkDynamics, drive: Drive) -> Motion:
    """The model along the link motion ``link`` = (q, q̇, q̈), each (T, joints), at ``t_s``."""
    q, dq, ddq = link
    link = dynamics.inverse_dynamics(q, dq, ddq)
    theta = q - drive.deflection(link)
    step = float(t_s[1] - t_s[0])
    dtheta = np.gradient(theta, step, axis=0)
    ddtheta = np.gradient(dtheta, step, axis=0)
    u = (np.asarray(drive.rotor_inertia) * ddtheta + np.asarray(drive.viscous_friction) * dtheta
         + np.asarray(drive.coulomb_friction) * np.tanh(dtheta / COULOMB_TRANSITION_RAD_S)
         + link)  # fmt: skip
    return Motion(t_s, q, dq, ddq, theta, dtheta, ddtheta, u)


@dataclass(frozen=True)
class Noise:
    """What the sensors of the log to be recorded add: the simulator's model (encoders of
    ``sensors``' counts per revolution quantize, the torque's σ a fraction of the largest
    peak |u|),
    or, measured on an earlier log of the robot (``hgobs plan --like``), white noise of
    the deflection's and the torque's σ per joint [rad, N·m] (the deflection's split
    evenly over the two encoders)."""

    sensors: Sensors = field(default_factory=Sensors)
    deflection_std_rad: tuple[float, ...] = ()  # measured: per joint (then no quantization)
    torque_std_nm: tuple[float, ...] = ()

    @property
    def measured(self) -> bool:
        return bool(self.deflection_std_rad)

    def deflection_variance(self, j: int) -> float:
        """σ² of joint ``j``'s deflection reading [rad²]."""
        if self.measured:
            return self.deflection_std_rad[j] ** 2
        counts = (self.sensors.link_encoder_cpr, self.sensors.motor_encoder_cpr)
        return sum((2.0 * math.pi / c) ** 2 / 12.0 for c in counts if c)

    def torque_std(self, j: int, peak_nm: float) -> float:
        """σ of joint ``j``'s torque reading [N·m] where the largest peak |u| of any joint
        is ``peak_nm`` (the simulator's model takes its fraction of that one peak)."""
        if self.measured:
            return self.torque_std_nm[j]
        return self.sensors.torque_noise_fraction * peak_nm


def logged(motion: Motion, names: Sequence[str], noise: Noise, seed: int) -> JointSignals:
    """The log the motion gives through ``noise``'s sensors (drawn from ``seed``)."""
    rng = np.random.default_rng(seed)
    peak = float(np.abs(motion.torque_nm).max())
    sigma = np.array([noise.torque_std(j, peak) for j in range(motion.torque_nm.shape[1])])
    torque = motion.torque_nm + rng.normal(0.0, 1.0, size=motion.torque_nm.shape) * sigma
    if noise.measured:
        each = np.sqrt(np.asarray(noise.deflection_std_rad) ** 2 / 2.0)
        link = motion.link_rad + rng.normal(0.0, 1.0, size=motion.link_rad.shape) * each
        motor = motion.motor_rad + rng.normal(0.0, 1.0, size=motion.motor_rad.shape) * each
    else:
        link = quantize(motion.link_rad, noise.sensors.link_encoder_cpr)
        motor = quantize(motion.motor_rad, noise.sensors.motor_encoder_cpr)
    stamps = np.round(motion.t_s * 1e9).astype(np.int64)
    return JointSignals(tuple(names), stamps, link, motor, torque)
