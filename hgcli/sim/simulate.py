"""Simulate an elastic-joint planar arm and the sensors that log it.

Integration is classical fixed-step RK4, vectorized over a batch of runs (one per
seed), with the controller's torque held constant over each sample period
(zero-order hold, as a digital drive applies it). With ``torque_sampled`` the
controller runs in continuous time instead (its law evaluated at every RK4 stage, the
reference a cubic spline through its samples) and the log holds *samples* of that
continuous, smooth torque, as a drive's measured current or a torque sensor gives them.
The step is a fraction of the fastest mode's period (``|λ| h ≤ 0.1``), so the
integration error is far below the accuracy identification is tested to (checked by
energy conservation).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from hgcli.signals import FloatArray
from hgcli.sim.elastic import ElasticArm, ElasticDynamics
from hgcli.sim.excitation import MotorPD, MultiSine, Reference

DEFAULT_START_NS = 1_767_225_600_000_000_000  # 2026-01-01T00:00:00Z


@dataclass(frozen=True)
class Sensors:
    """Sensor models; ``None`` or 0 means ideal."""

    link_encoder_cpr: int | None = None  # counts per revolution, link side
    motor_encoder_cpr: int | None = None  # counts per revolution, reflected to link side
    torque_noise_fraction: float = 0.0  # Gaussian σ as a fraction of peak |u|
    torque_scale: float = 1.0  # logged / acting torque (a torque-constant error)
    torque_offset_nm: float = 0.0  # added to the logged torque (a current-sensor offset) [N·m]
    motor_offset_rad: tuple[float, ...] = ()  # motor encoder zero offsets, link side [rad]
    motor_torque: bool = True  # False: the drives log no effort
    spring_torque: bool = False  # joint torque sensors (link side, as Franka's τ_J) are logged


@dataclass(frozen=True)
class SimConfig:
    """Everything a simulated log depends on (besides the seed)."""

    model: ElasticArm
    sample_rate_hz: float = 1000.0
    duration_s: float = 10.0
    excitation: Reference = field(default_factory=MultiSine)  # (or hgobs plan's Plan)
    controller: MotorPD = field(default_factory=MotorPD)
    sensors: Sensors = field(default_factory=Sensors)
    start_offset_rad: tuple[float, ...] | None = None  # mean link angles; default below
    start_time_ns: int = DEFAULT_START_NS
    max_step_rate: float = 0.1  # |λ_max| h of the integrator
    unforced: bool = False  # no controller: free motion from a deflected start
    torque_delay_s: float = 0.0  # the logged torque acts this much later (whole samples) [s]
    torque_sampled: bool = False  # log samples of a continuous torque, not a held command

    @property
    def samples(self) -> int:
        return round(self.duration_s * self.sample_rate_hz) + 1

    def offset(self) -> FloatArray:
        if self.start_offset_rad is not None:
            return np.asarray(self.start_offset_rad, dtype=float)
        # First link 60° below the horizontal, the others bent a little: gravity
        # loads every joint, and no link is near a singular stretched pose.
        n = self.model.dof
        return np.array([-np.pi / 3] + [0.4] * (n - 1))


@dataclass(frozen=True)
class SimRun:
    """True and measured signals of a batch of runs; arrays are ``(batch, T, N)``."""

    stamps_ns: NDArray[np.int64]
    motor_rad: FloatArray
    link_rad: FloatArray
    motor_velocity: FloatArray  # rad/s
    link_velocity: FloatArray  # rad/s
    torque_nm: FloatArray  # held: commanded at t_k, applied over [t_k+d, t_k+1+d), d the
    # delay; sampled: the continuous applied torque at t_k + d
    measured_motor_rad: FloatArray
    measured_link_rad: FloatArray
    measured_torque_nm: FloatArray
    measured_spring_torque_nm: (
        FloatArray  # torque the joint applies to the link: −E q_e (− k3 q_e³)
    )
    energy_j: FloatArray  # (batch, T)
    substeps: int

    @property
    def t_s(self) -> FloatArray:
        return np.asarray((self.stamps_ns - self.stamps_ns[0]) * 1e-9)


TorqueLaw = Callable[[FloatArray, float], FloatArray]  # (state, t [s]) -> torque [N·m]


def _held(u: FloatArray) -> TorqueLaw:
    """The law of a torque held at ``u`` [N·m] whatever the state and time."""
    return lambda _x, _t: u


def _rk4(dyn: ElasticDynamics, x: FloatArray, u: TorqueLaw, t: float, h: float) -> FloatArray:
    # (each stage's state once, for the torque law and the derivative alike)
    k1 = dyn.derivative(x, u(x, t))
    x2 = x + 0.5 * h * k1
    k2 = dyn.derivative(x2, u(x2, t + 0.5 * h))
    x3 = x + 0.5 * h * k2
    k3 = dyn.derivative(x3, u(x3, t + 0.5 * h))
    x4 = x + h * k3
    k4 = dyn.derivative(x4, u(x4, t + h))
    return np.asarray(x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4))


def quantize(x: FloatArray, cpr: int | None) -> FloatArray:
    if not cpr:
        return np.array(x, copy=True)
    step = 2.0 * np.pi / cpr
    return np.asarray(np.round(x / step) * step)


def motor_offset(config: SimConfig) -> FloatArray:
    """The motor encoders' zero offsets [rad] (link side), one per joint."""
    offset = config.sensors.motor_offset_rad
    return np.asarray(offset, dtype=float) if offset else np.zeros(config.model.dof)


def spring_torque(
    config: SimConfig, deflection_rad: FloatArray, deflection_rate: FloatArray
) -> FloatArray:
    """The torque the joint applies to the link [N·m] (= M q̈ + c + g): −E q_e − k3 q_e³,
    or the catalog's spring with its internal friction at the rate [rad/s]."""
    return -ElasticDynamics.of(config.model).spring(deflection_rad, deflection_rate)


def simulate(config: SimConfig, seeds: Sequence[int]) -> SimRun:
    """Run one simulation per seed (vectorized); seeds set phases and sensor noise."""
    dyn = ElasticDynamics.of(config.model)
    n, batch, samples = config.model.dof, len(seeds), config.samples
    h = 1.0 / config.sample_rate_hz
    lag = round(config.torque_delay_s * config.sample_rate_hz)  # transport delay [samples]
    # A sampled torque logged d early is the applied torque d after each stamp: the run
    # goes on for the delay's samples so the last stamps have theirs.
    run_samples = samples + (lag if config.torque_sampled else 0)
    t = np.arange(run_samples, dtype=float) * h
    rngs = [np.random.default_rng(seed) for seed in seeds]
    offset = config.offset()
    q_ref = np.stack([config.excitation.reference(t, offset, rng) for rng in rngs])
    g_ref = dyn.links.gravity_torque(q_ref)
    theta_ref = q_ref + dyn.rest_deflection(g_ref)
    inertia0 = np.diag(dyn.links.mass_matrix(offset)) + dyn.J
    kp, kd = config.controller.gains(inertia0)

    start_q = q_ref[:, 0, :]
    start_theta = theta_ref[:, 0, :]
    if config.unforced:
        start_theta = start_q + 0.02  # deflected springs, released at rest
    state = np.concatenate([start_theta, start_q, np.zeros((batch, 2 * n))], axis=-1)
    rate = dyn.fastest_rate(offset)
    substeps = max(1, math.ceil(rate * h / config.max_step_rate))
    hs = h / substeps

    def pd(ref: FloatArray, feed: FloatArray, x: FloatArray) -> FloatArray:
        """The controller's torque [N·m] towards ``ref`` with feed-forward ``feed``."""
        return np.asarray(kp * (ref - x[:, :n]) - kd * x[:, 2 * n : 3 * n] + feed)

    # A continuous law follows a smooth reference: a cubic spline through the samples.
    # (Linear between them, the torque had a kink at every sample instant, a part that
    # is exactly linear between samples and one that is smooth, which no reading of the
    # log's samples can take apart: a delay of −2.7 µs at 1 kHz, h², noise-free.)
    from scipy.interpolate import CubicSpline

    spline = (CubicSpline(t, np.concatenate([theta_ref, g_ref], axis=-1), axis=1).c
              if config.torque_sampled and not config.unforced else None)  # fmt: skip

    def law(x: FloatArray, time_s: float) -> FloatArray:
        """The PD law in continuous time on the spline of the reference."""
        if spline is None:
            return np.zeros((batch, n))
        k = min(int(time_s / h), run_samples - 2)
        a = time_s - k * h
        both = ((spline[0, k] * a + spline[1, k]) * a + spline[2, k]) * a + spline[3, k]
        return pd(both[..., :n], both[..., n:], x)

    states = np.empty((batch, run_samples, 4 * n))
    torque = np.zeros((batch, run_samples, n))
    for k in range(run_samples):
        states[:, k] = state
        if not config.unforced:
            torque[:, k] = pd(theta_ref[:, k], g_ref[:, k], state)
        if k + 1 < run_samples:
            if config.torque_sampled:
                for i in range(substeps):
                    state = _rk4(dyn, state, law, k * h + i * hs, hs)
                continue
            held = _held(torque[:, max(k - lag, 0)])
            for _ in range(substeps):
                state = _rk4(dyn, state, held, 0.0, hs)
    if config.torque_sampled:  # logged at t_k: the torque that acts at t_k + d
        states, torque = states[:, :samples], torque[:, lag : lag + samples]
        t = t[:samples]

    theta, q, dtheta, dq = (states[..., i * n : (i + 1) * n] for i in range(4))
    sensors = config.sensors
    noisy_torque = sensors.torque_scale * torque + sensors.torque_offset_nm
    if sensors.torque_noise_fraction > 0:
        for b, rng in enumerate(rngs):
            sigma = sensors.torque_noise_fraction * np.abs(torque[b]).max()
            noisy_torque[b] += rng.normal(0.0, sigma, size=torque[b].shape)
    spring = -dyn.spring(q - theta, dq - dtheta)  # spring_torque, with the dynamics at hand
    if sensors.torque_noise_fraction > 0:  # the joint torque sensor is as noisy as the drive's
        for b, rng in enumerate(rngs):
            sigma = sensors.torque_noise_fraction * np.abs(spring[b]).max()
            spring[b] += rng.normal(0.0, sigma, size=spring[b].shape)
    stamps = config.start_time_ns + np.round(t * 1e9).astype(np.int64)
    return SimRun(
        stamps_ns=stamps,
        motor_rad=theta,
        link_rad=q,
        motor_velocity=dtheta,
        link_velocity=dq,
        torque_nm=torque,
        measured_motor_rad=quantize(theta, sensors.motor_encoder_cpr) + motor_offset(config),
        measured_link_rad=quantize(q, sensors.link_encoder_cpr),
        measured_torque_nm=noisy_torque,
        measured_spring_torque_nm=spring,
        energy_j=dyn.energy(states),
        substeps=substeps,
    )
