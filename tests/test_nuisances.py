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
    from hgcli.robot import load_robot
    from hgcli.sim.output import write_simulation
    from hgcli.workflow import identify_log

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
