"""Sample a simulated run the way real drivers publish: own rates, jitter, lost messages.

The integrator's states at its sample instants carry angles and velocities, so
the true angle at any instant inside a step is the cubic Hermite interpolant of
the two bracketing states (error O(h⁴), about 1e-9 rad here; within a step the
torque is constant, so the motion there is smooth). The torque a topic reports
at an instant is the held value of the step containing it. Sensor models
(encoder quantization, torque noise) are applied at the topic's instants.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hgcli.logs.contract import TopicContract
from hgcli.signals import FloatArray, IntArray, TopicSamples
from hgcli.sim.simulate import SimConfig, SimRun, motor_offset, quantize, spring_torque


@dataclass(frozen=True)
class TopicSchedule:
    """When one topic's messages are stamped."""

    rate_hz: float
    jitter: float = 0.0  # uniform ± this fraction of the period around each nominal instant


@dataclass(frozen=True)
class LogTiming:
    """Timing of both topics, and bursts of dropped messages in each."""

    link: TopicSchedule
    motor: TopicSchedule
    drop_bursts: int = 0  # per topic, at random instants
    drop_burst_s: float = 0.05  # length of each burst [s]
    drop_fraction: float = 0.0  # per topic, of single messages lost at random


def _instants(rate_hz: float, jitter: float, t_end: float, rng: np.random.Generator) -> FloatArray:
    period = 1.0 / rate_hz
    nominal = np.arange(int(t_end / period) + 1) * period
    t = nominal + rng.uniform(-jitter, jitter, nominal.size) * period
    return np.asarray(t[(t >= 0.0) & (t <= t_end)])


def _hermite(t: FloatArray, grid_t: FloatArray, x: FloatArray, v: FloatArray) -> FloatArray:
    """Cubic Hermite interpolation of x (with derivative v), both (T, N), at times t."""
    h = grid_t[1] - grid_t[0]
    k = np.clip(np.floor(t / h).astype(np.int64), 0, grid_t.size - 2)
    s = ((t - grid_t[k]) / h)[:, None]
    h00, h10 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s
    h01, h11 = -2 * s**3 + 3 * s**2, s**3 - s**2
    return np.asarray(h00 * x[k] + h10 * h * v[k] + h01 * x[k + 1] + h11 * h * v[k + 1])


def _drop(t: FloatArray, timing: LogTiming, t_end: float, rng: np.random.Generator) -> FloatArray:
    """``t`` without its bursts and its single lost messages."""
    keep = np.ones(t.size, dtype=bool)
    length = timing.drop_burst_s
    for start in rng.uniform(0.1 * t_end, 0.9 * t_end - length, timing.drop_bursts):
        keep &= ~((t >= start) & (t < start + length))
    if timing.drop_fraction > 0:
        keep &= rng.uniform(size=t.size) >= timing.drop_fraction
    return t[keep]


def sampled_topics(
    run: SimRun,
    index: int,
    names: tuple[str, ...],
    contract: TopicContract,
    timing: LogTiming,
    config: SimConfig,
    seed: int,
) -> list[TopicSamples]:
    """Link and motor topics of run ``index`` sampled at their own jittered instants.

    A joint torque sensor's topic (``config.sensors.spring_torque``) is stamped with the
    link topic's instants; it is appended after the link and motor topics.
    """
    sensors = config.sensors
    rng = np.random.default_rng([seed, 0x5EED])
    grid_t = run.t_s
    t_end = float(grid_t[-1])
    start_ns = int(run.stamps_ns[0])
    link_t = _drop(_instants(timing.link.rate_hz, timing.link.jitter, t_end, rng), timing,
                   t_end, rng)  # fmt: skip
    motor_t = _drop(_instants(timing.motor.rate_hz, timing.motor.jitter, t_end, rng), timing,
                    t_end, rng)  # fmt: skip
    link_cpr, motor_cpr = sensors.link_encoder_cpr, sensors.motor_encoder_cpr
    q = quantize(_hermite(link_t, grid_t, run.link_rad[index], run.link_velocity[index]), link_cpr)
    theta = quantize(
        _hermite(motor_t, grid_t, run.motor_rad[index], run.motor_velocity[index]), motor_cpr
    ) + motor_offset(config)
    h = grid_t[1] - grid_t[0]
    step = np.clip(np.floor(motor_t / h + 1e-9).astype(np.int64), 0, grid_t.size - 1)
    if config.torque_sampled:  # samples of a continuous torque (nearly linear over a step)
        acting = np.column_stack([np.interp(motor_t, grid_t, u) for u in run.torque_nm[index].T])
    else:  # a command held until the next one
        acting = run.torque_nm[index][step]
    torque = sensors.torque_scale * acting + sensors.torque_offset_nm
    if sensors.torque_noise_fraction > 0:
        sigma = sensors.torque_noise_fraction * np.abs(run.torque_nm[index]).max()
        torque = torque + rng.normal(0.0, sigma, torque.shape)

    def stamps(t: FloatArray) -> IntArray:
        return start_ns + np.round(t * 1e9).astype(np.int64)

    n = len(names)
    link = TopicSamples(contract.link, (*names, "gripper"), stamps(link_t),
                        np.column_stack([q, np.zeros(link_t.size)]),
                        np.full((link_t.size, n + 1), np.nan))  # fmt: skip
    if not sensors.motor_torque:
        torque = np.full_like(torque, np.nan)
    motor = TopicSamples(contract.motor, tuple(reversed(names)), stamps(motor_t),
                         theta[:, ::-1], torque[:, ::-1])  # fmt: skip
    topics = [link, motor]
    if sensors.spring_torque and contract.spring is not None:
        true_theta = _hermite(link_t, grid_t, run.motor_rad[index], run.motor_velocity[index])
        true_q = _hermite(link_t, grid_t, run.link_rad[index], run.link_velocity[index])
        relative = run.link_velocity[index] - run.motor_velocity[index]  # q̇_e [rad/s]
        rate = np.column_stack([np.interp(link_t, grid_t, column) for column in relative.T])
        spring = spring_torque(config, true_q - true_theta, rate)
        if sensors.torque_noise_fraction > 0:
            sigma = sensors.torque_noise_fraction * np.abs(spring).max()
            spring = spring + rng.normal(0.0, sigma, spring.shape)
        topics.append(spring_topic(contract.spring, names, stamps(link_t), spring))
    return topics


def spring_topic(
    topic: str, names: tuple[str, ...], stamps_ns: IntArray, spring_nm: FloatArray
) -> TopicSamples:
    """A joint torque sensors' JointState topic: the torques in ``effort``, no position."""
    return TopicSamples(topic, names, stamps_ns, np.full(spring_nm.shape, np.nan), spring_nm)
