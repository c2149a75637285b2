"""Real-log nuisances (issue 5 §2) that the default identification already handles."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from hgcli.identify.pipeline import identify
from hgcli.identify.settings import IdentifySettings, Method
from hgcli.sim.simulate import simulate

from .conftest import arm_config, measured, simulated


def test_unknown_rotor_inertia_is_estimated_with_its_sigma() -> None:
    config = arm_config(2, noisy=True)
    result = identify([measured(simulated(2, True))], (None, None), IdentifySettings())
    truths = zip(config.model.stiffness, config.model.rotor_inertia, strict=True)
    for estimate, (stiffness, inertia) in zip(result.joints, truths, strict=True):
        assert estimate.stiffness is not None
        assert abs(estimate.stiffness - stiffness) < 0.01 * stiffness
        assert estimate.rotor_inertia is not None
        assert estimate.rotor_inertia_std is not None
        assert abs(estimate.rotor_inertia - inertia) < 4 * estimate.rotor_inertia_std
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
