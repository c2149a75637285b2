"""The log a plan would give: the elastic-joint model driven along the planned motion.

Along a link motion q(t) the reduced model (docs/math.md §1, paper (2a), (2b)) fixes
everything else: the spring carries the link's rigid-body torque τ = M(q) q̈ + c(q, q̇)
+ g(q) (the URDF's, by recursive Newton–Euler), so the deflection is q_e = −τ/E, the
motor angle θ = q + τ/E, and the motor torque

    u = J θ̈ + b θ̇ + f tanh(θ̇ / v) + τ.

θ̇ and θ̈ take τ's rates by central differences on the sample grid (the motion is smooth:
a relative error of (hω)²/6, 7e-4 at 10 Hz and 1 kHz, in a term that is a small part of
θ̈). The sensors then quantize the angles and add the torque's noise as the simulator's
do (:class:`hgcli.sim.simulate.Sensors`): what ``hgobs identify`` reads from such a log
is the σ a plan predicts.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from hgcli.model.dynamics import LinkDynamics
from hgcli.plan.reference import Plan
from hgcli.signals import FloatArray, JointSignals
from hgcli.sim.simulate import Sensors, quantize

COULOMB_TRANSITION_RAD_S = 0.01  # the simulator's friction law, f tanh(θ̇ / 0.01 rad/s)


@dataclass(frozen=True)
class Drive:
    """What the motor side adds, per joint: J [kg·m²], E [N·m/rad], b [N·m·s/rad], f [N·m]."""

    rotor_inertia: tuple[float, ...]
    stiffness: tuple[float, ...]
    viscous_friction: tuple[float, ...]
    coulomb_friction: tuple[float, ...]


@dataclass(frozen=True)
class Motion:
    """The planned motion and what it asks of the robot, on the sample grid (T, joints)."""

    t_s: FloatArray
    link_rad: FloatArray
    link_rate: FloatArray
    link_acceleration: FloatArray
    motor_rad: FloatArray
    torque_nm: FloatArray  # the motor torque u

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
    theta = q + link / np.asarray(drive.stiffness)
    step = float(t_s[1] - t_s[0])
    dtheta = np.gradient(theta, step, axis=0)
    ddtheta = np.gradient(dtheta, step, axis=0)
    u = (np.asarray(drive.rotor_inertia) * ddtheta + np.asarray(drive.viscous_friction) * dtheta
         + np.asarray(drive.coulomb_friction) * np.tanh(dtheta / COULOMB_TRANSITION_RAD_S)
         + link)  # fmt: skip
    return Motion(t_s, q, dq, ddq, theta, u)


def logged(motion: Motion, names: Sequence[str], sensors: Sensors, seed: int) -> JointSignals:
    """The log the motion gives through ``sensors`` (noise drawn from ``seed``)."""
    rng = np.random.default_rng(seed)
    torque = motion.torque_nm.copy()
    if sensors.torque_noise_fraction > 0:
        sigma = sensors.torque_noise_fraction * np.abs(motion.torque_nm).max()
        torque += rng.normal(0.0, sigma, size=torque.shape)
    stamps = np.round(motion.t_s * 1e9).astype(np.int64)
    return JointSignals(tuple(names), stamps, quantize(motion.link_rad, sensors.link_encoder_cpr),
                        quantize(motion.motor_rad, sensors.motor_encoder_cpr), torque)  # fmt: skip
