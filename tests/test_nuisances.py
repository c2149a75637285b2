"""Real-log nuisances that the default identification already handles."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from hgcli.identify.pipeline import identify
from hgcli.identify.settings import IdentifySettings, Method
from hgcli.identify.unknowns import Unknown
from hgcli.sim.simulate import simulate

from .conftest import arm_config, estimated, measured, planar_dynamics, simulated


def test_unknown_rotor_inertia_is_estimated_with_its_sigma() -> None:
    config = arm_config(2, noisy=True)
    result = identify([measured(simulated(2, True))], (None, None), IdentifySettings())
    truths = zip(config.model.stiffness, config.model.rotor_inertia, strict=True)
    for estimate, (stiffness, inertia) in zip(result.joints, truths, strict=True):
        assert estimate.stiffness is not None
        assert abs(estimate.stiffness - stiffness) < 0.01 * stiffness
        assert estimate.value(Unknown.ROTOR_INERTIA) is not None
        assert estimate.std(Unknown.ROTOR_INERTIA) is not None
        assert abs(estimate.value(Unknown.ROTOR_INERTIA) - inertia) < 4 * estimate.std(
            Unknown.ROTOR_INERTIA
        )
    assert all(e.stiffness is None for e in result.estimates[Method.PAPER])  # needs J


def test_200_hz_logs_are_within_two_percent() -> None:
    config = replace(arm_config(2, noisy=True), sample_rate_hz=200.0)
    run = simulate(config, [5])
    result = identify([measured(run)], config.model.rotor_inertia, IdentifySettings())
    assert result.observer.sample_step_s == 0.005
    for estimate, truth in zip(result.joints, config.model.stiffness, strict=True):
        assert estimate.stiffness is not None
        assert estimate.stiffness_std is not None
        assert abs(estimate.stiffness - truth) < 0.02 * truth
        assert abs(estimate.stiffness - truth) < 4 * estimate.stiffness_std
    assert np.isclose(result.observer.epsilon_s, 0.02)  # ε at its upper clamp (4h = 20 ms)


def test_heavy_noise_is_within_three_percent_and_sigma_stays_honest(tmp_path: Path) -> None:
    """Encoders of 2^16 / 2^18 counts per revolution and torque noise 2% of peak."""
    from hgcli.sim.simulate import Sensors

    sensors = Sensors(link_encoder_cpr=2**16, motor_encoder_cpr=2**18, torque_noise_fraction=0.02)
    config = replace(arm_config(2, noisy=True), sensors=sensors)
    run = simulate(config, [1, 2, 3, 4, 5, 6])
    dynamics = planar_dynamics(tmp_path, 2)
    normalized: dict[Method, list[float]] = {Method.JOINT: [], Method.REGRESSION: []}
    for b in range(6):
        result = identify([measured(run, b)], config.model.rotor_inertia, IdentifySettings(),
                          dynamics=dynamics)  # fmt: skip
        for method, found in normalized.items():
            for estimate, truth in zip(result.estimates[method], config.model.stiffness,
                                       strict=True):  # fmt: skip
                assert estimate.stiffness is not None
                assert estimate.stiffness_std is not None
                assert abs(estimate.stiffness - truth) < 0.03 * truth
                found.append((estimate.stiffness - truth) / estimate.stiffness_std)
    for method, found in normalized.items():
        assert np.max(np.abs(found)) < 3.0, method  # 12 intervals each, none off by 3σ


def test_torque_transport_delay_is_estimated_and_corrected() -> None:
    """The drive applies the logged torque 3 ms late; E within 1%, the delay within 3σ."""
    config = replace(arm_config(2, noisy=True), torque_delay_s=0.003)
    run = simulate(config, [3])
    result = identify([measured(run)], config.model.rotor_inertia, IdentifySettings())
    for estimate, truth in zip(result.joints, config.model.stiffness, strict=True):
        assert estimate.stiffness is not None
        assert abs(estimate.stiffness - truth) < 0.01 * truth
        assert estimate.value(Unknown.TORQUE_DELAY) is not None
        assert estimate.std(Unknown.TORQUE_DELAY) is not None
        assert abs(estimate.value(Unknown.TORQUE_DELAY) - 0.003) < 3 * estimate.std(
            Unknown.TORQUE_DELAY
        )


@pytest.mark.parametrize(("sampled", "delay_s"), [(False, 0.003), (True, 0.0), (False, 0.0)])
def test_the_torque_hold_is_found_from_the_log_and_the_delay_follows(
    sampled: bool, delay_s: float
) -> None:
    """A held command 3 ms late and a sampled torque (a measured current) with none: the
    default (``--torque-hold auto``) tells them apart, each delay within 3σ. (What no log
    tells apart, a sampled torque logged late from a held one, is in docs/nuisances.md.)"""
    from hgcli.observer.modes import Hold

    config = replace(arm_config(2, noisy=True, duration_s=6.0), torque_delay_s=delay_s,
                     torque_sampled=sampled)  # fmt: skip
    result = identify([measured(simulate(config, [4]))], config.model.rotor_inertia,
                      IdentifySettings())  # fmt: skip
    observer = result.observer
    assert observer.torque_hold is (Hold.FOH if sampled else Hold.ZOH)
    assert observer.torque_hold_basis.startswith("sampled" if sampled else "held")
    assert "from the log" in observer.torque_hold_basis
    for estimate, truth in zip(result.joints, config.model.stiffness, strict=True):
        assert estimate.stiffness is not None
        assert abs(estimate.stiffness - truth) < 0.01 * truth
        delay, delay_std = estimated(estimate, Unknown.TORQUE_DELAY)
        assert abs(delay - delay_s) < 3 * delay_std, (estimate.name, delay, delay_std)


def test_a_sampled_torque_taken_as_held_shows_half_a_sample_early() -> None:
    """The bias ``auto`` avoids: ``--torque-hold zoh`` on a sampled torque puts its
    delay near −h/2, many σ from the true 0."""
    from hgcli.identify.settings import ObserverSettings, TorqueHold

    config = replace(arm_config(2, noisy=True, duration_s=6.0), torque_sampled=True)
    held = IdentifySettings(observer=ObserverSettings(torque_hold=TorqueHold.ZOH))
    result = identify([measured(simulate(config, [4]))], config.model.rotor_inertia, held)
    assert result.observer.torque_hold_basis == "set by the robot file or --torque-hold"
    for estimate in result.joints:
        delay, delay_std = estimated(estimate, Unknown.TORQUE_DELAY)
        assert abs(delay + 0.0005) < 3 * delay_std
        assert abs(delay) > 5 * delay_std


@pytest.fixture(scope="module")
def clean():  # type: ignore[no-untyped-def]
    """The noisy 2-link log without delay or clock offset, identified once."""
    return identify([measured(simulated(2, True))], arm_config(2, True).model.rotor_inertia,
                    IdentifySettings())  # fmt: skip


def test_no_delay_is_found_where_there_is_none(clean) -> None:  # type: ignore[no-untyped-def]
    for estimate in clean.joints:
        delay, delay_std = estimated(estimate, Unknown.TORQUE_DELAY)
        assert abs(delay) < 3 * delay_std
        assert abs(delay) < 1e-4


def test_clock_offset_between_the_topics_is_estimated(tmp_path) -> None:  # type: ignore[no-untyped-def]
    """The link driver's clock runs 1.5 ms ahead: E within 1%, the offset within 3σ."""
    from hgcli.app.workflow import identify_log
    from hgcli.robot.file import load_robot
    from hgcli.sim.output import write_simulation

    config = arm_config(2, noisy=True)
    files = write_simulation(tmp_path, config, 3, "planar2", clock_offset_s=0.0015)
    report = identify_log(files.log, load_robot(files.robot), IdentifySettings())
    assert report.result.observer.resampled  # the stamps no longer coincide
    for estimate, truth in zip(report.result.joints, config.model.stiffness, strict=True):
        assert estimate.stiffness is not None
        assert abs(estimate.stiffness - truth) < 0.01 * truth
        assert estimate.value(Unknown.LINK_CLOCK_OFFSET) is not None
        assert estimate.std(Unknown.LINK_CLOCK_OFFSET) is not None
        assert abs(estimate.value(Unknown.LINK_CLOCK_OFFSET) - 0.0015) < 3 * estimate.std(
            Unknown.LINK_CLOCK_OFFSET
        )
    # The link side re-samples the motor angle by its own estimate of the offset.
    pairs = zip(report.result.estimates[Method.LINK], config.model.stiffness, strict=True)
    for estimate, truth in pairs:
        assert estimate.stiffness is not None
        assert abs(estimate.stiffness - truth) < 1e-3 * truth
        offset, _ = estimated(estimate, Unknown.LINK_CLOCK_OFFSET)
        assert abs(offset - 0.0015) < 1e-5


def test_no_clock_offset_is_found_where_there_is_none(clean) -> None:  # type: ignore[no-untyped-def]
    for estimate in clean.joints:
        assert estimate.value(Unknown.LINK_CLOCK_OFFSET) is not None
        assert estimate.std(Unknown.LINK_CLOCK_OFFSET) is not None
        assert abs(estimate.value(Unknown.LINK_CLOCK_OFFSET)) < 3 * estimate.std(
            Unknown.LINK_CLOCK_OFFSET
        )


def _everything(cubic: tuple[float, float] | None = None):  # type: ignore[no-untyped-def]
    """The 2-link arm with every nuisance at once (benchmarks/all_at_once.py, 12 s)."""
    from hgcli.sim.timing import LogTiming, TopicSchedule

    base = arm_config(2, noisy=True, duration_s=12.0)
    if cubic is not None:
        base = replace(base, model=replace(base.model, cubic_stiffness=cubic))
    sensors = replace(base.sensors, link_encoder_cpr=2**16, motor_encoder_cpr=2**18,
                      torque_noise_fraction=0.02, torque_scale=1.08, torque_offset_nm=0.3,
                      motor_offset_rad=(0.02, -0.01))  # fmt: skip
    timing = LogTiming(TopicSchedule(1000.0), TopicSchedule(1000.0), drop_bursts=2,
                       drop_burst_s=0.1, drop_fraction=0.005)  # fmt: skip
    return replace(base, sensors=sensors, torque_delay_s=0.003), timing


def _identify_everything(tmp_path: Path, cubic: tuple[float, float] | None = None):  # type: ignore[no-untyped-def]
    from hgcli.app.workflow import identify_log
    from hgcli.robot.file import load_robot
    from hgcli.sim.output import write_simulation

    config, timing = _everything(cubic)
    files = write_simulation(tmp_path, config, 3001, "planar2", timing=timing,
                             clock_offset_s=0.0015)  # fmt: skip
    robot = load_robot(files.robot)
    return config, identify_log(files.log, robot, IdentifySettings(), robot.topics)


def test_every_nuisance_at_once_is_estimated_within_its_sigma(tmp_path: Path) -> None:
    """Delay, torque scale and offset, clock and encoder offsets, lost messages, together:
    each within 3σ. (The motor side cannot resolve the clock where the delay and the
    friction share its direction: it is refitted with the link side's δ; before, the
    delay came out 4.2 ± 0.06 ms and b −0.84 N·m·s/rad.)"""
    config, report = _identify_everything(tmp_path)
    truths = {Unknown.TORQUE_DELAY: (0.003, 0.003), Unknown.TORQUE_SCALE: (1.08, 1.08),
              Unknown.TORQUE_OFFSET: (0.3, 0.3), Unknown.LINK_CLOCK_OFFSET: (0.0015, 0.0015),
              Unknown.DEFLECTION_OFFSET: (-0.02, 0.01),
              Unknown.VISCOUS_FRICTION: config.model.viscous_friction}  # fmt: skip
    for i, joint in enumerate(report.result.joints):
        assert joint.stiffness is not None
        assert joint.stiffness_std is not None
        assert abs(joint.stiffness - config.model.stiffness[i]) < 3 * joint.stiffness_std
        for unknown, truth in truths.items():
            value, std = estimated(joint, unknown)
            assert abs(value - truth[i]) < 3 * std, (joint.name, unknown, value, std)
        assert not any("nonlinear" in w for w in joint.warnings)


def test_a_stiffening_spring_is_said_where_the_torque_is_scaled(tmp_path: Path) -> None:
    """The same log with springs about 20% stiffer at the largest deflection: the joint
    solution reports from the motor side's J-free fit, which checks linearity too."""
    _, report = _identify_everything(tmp_path, cubic=(3.9e4, 1.0e5))
    for joint in report.result.joints:
        said = [w for w in joint.warnings if "nonlinear spring" in w]
        assert len(said) == 1, joint.warnings
        assert "stiffer at the largest deflection" in said[0]


def test_a_spurious_motor_side_clock_does_not_reach_the_friction(tmp_path: Path) -> None:
    """With a URDF the link side resolves the clock offset (σ of tens of ns). On this
    1-link log without any, the motor side alone keeps a clock offset of −0.30 ± 0.10 ms,
    and b = b' + Eδ, which shares the θ̇ direction with it, comes out 0.23 ± 0.09 for a
    true 0.5 N·m·s/rad; the joint solution refits the motor side with the link side's
    clock where the two differ by 2σ."""
    config = replace(arm_config(1, noisy=True), torque_sampled=True)
    run = simulate(config, [7039])
    result = identify([measured(run)], config.model.rotor_inertia, IdentifySettings(),
                      dynamics=planar_dynamics(tmp_path, 1))  # fmt: skip
    alone, _ = estimated(result.estimates[Method.REGRESSION][0], Unknown.LINK_CLOCK_OFFSET)
    alone_b, alone_b_std = estimated(result.estimates[Method.REGRESSION][0],
                                     Unknown.VISCOUS_FRICTION)  # fmt: skip
    truth = config.model.viscous_friction[0]
    assert abs(alone) > 2.5e-4  # the motor side's own clock: what this test is about
    assert abs(alone_b - truth) > max(2.5 * alone_b_std, 0.4 * truth)
    joint = result.joints[0]
    b, b_std = estimated(joint, Unknown.VISCOUS_FRICTION)
    assert abs(b - truth) < 3 * b_std
    clock = joint.get(Unknown.LINK_CLOCK_OFFSET)
    assert clock is not None
    assert abs(clock.value) < 1e-6


def test_the_friction_law_is_the_logs_and_b_and_f_stand_within_sigma() -> None:
    """The simulator's Coulomb friction is f tanh(θ̇ / v_s), v_s = 0.01 rad/s. On 1-link
    logs the motor side picks v_f near it, and b and f come out within 3σ (with a sign
    for the tanh they were off by 1 %, 2σ, all in one direction)."""
    config = arm_config(1, noisy=True)
    truth = config.model
    run = simulated(1, True, (7000, 7002, 7004, 7006))
    for b in range(run.link_rad.shape[0]):
        result = identify([measured(run, b)], truth.rotor_inertia, IdentifySettings())
        motor = result.estimates[Method.REGRESSION][0]
        chosen = motor.value(Unknown.COULOMB_VELOCITY)
        assert chosen is not None
        assert 0.5 * truth.coulomb_velocity_scale < chosen < 2.0 * truth.coulomb_velocity_scale
        viscous, viscous_std = estimated(motor, Unknown.VISCOUS_FRICTION)
        coulomb, coulomb_std = estimated(motor, Unknown.COULOMB_FRICTION)
        assert abs(viscous - truth.viscous_friction[0]) < 3 * viscous_std
        assert abs(coulomb - truth.coulomb_friction[0]) < 3 * coulomb_std
