"""The link-side relation M q̈ + c + g = −E q_e from the URDF: needs no torque."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from hgcli.identify.link_side import fine_torque, torque_terms
from hgcli.identify.pipeline import identify
from hgcli.identify.settings import IdentifySettings, Method
from hgcli.observer.chain import Chain, Realization
from hgcli.observer.gains import default_gains
from hgcli.observer.modes import Hold
from hgcli.sim.simulate import Sensors, simulate

from .conftest import arm_config, measured, planar_dynamics, simulated


@pytest.mark.parametrize("links", [2, 3])
def test_noise_free_full_model_methods_meet_their_accuracy(tmp_path: Path, links: int) -> None:
    """Acceptance: paper-full within 2%, link-side within 0.5%, the joint default 0.1%."""
    config = arm_config(links, noisy=False)
    result = identify([measured(simulated(links, False))], config.model.rotor_inertia,
                      IdentifySettings(), dynamics=planar_dynamics(tmp_path, links))  # fmt: skip
    assert result.method is Method.JOINT
    # (method, acceptance, what it achieves here)
    for method, accepted, achieved in (
        (Method.PAPER_FULL, 2e-2, 5e-3),
        (Method.LINK, 5e-3, 1e-4),
        (Method.JOINT, 1e-3, 2e-5),
    ):
        for estimate, truth in zip(result.estimates[method], config.model.stiffness, strict=True):
            assert estimate.stiffness is not None
            assert abs(estimate.stiffness - truth) / truth < accepted
            assert abs(estimate.stiffness - truth) / truth < achieved, method
            # No noise: σ covers what limits the estimate (|z| was up to 16 for paper-full).
            assert estimate.stiffness_std is not None
            assert abs(estimate.stiffness - truth) <= 4.0 * estimate.stiffness_std, method


def test_the_rigid_body_terms_carry_the_filters_commutator(tmp_path: Path) -> None:
    """G τ of a noise-free 3-link log equals G applied to the simulated spring torque
    (the link side's truth, −E q_e) but for the discretization's (h/ε)⁴ part: under
    3e-5 of its RMS at ε = 4 ms, 16 times less at 2ε. Without the commutator term,
    τ(Gq, sGq, s²Gq) alone, the error was 5e-4-1.5e-3 and grew as ε²."""
    config = replace(arm_config(3, noisy=False), duration_s=4.0, sensors=Sensors())
    run = simulate(config, [0])
    signals, dynamics = measured(run), planar_dynamics(tmp_path, 3)
    fine = [fine_torque(dynamics, signals)]
    errors = []
    for epsilon_s in (0.004, 0.008):
        chain = Chain(default_gains(3), epsilon_s, 1e-3, realization=Realization.FILTER)
        trim, every = 200, 2
        terms = torque_terms([signals], dynamics, chain, trim, every, fine)
        bank = replace(chain, hold=Hold.FOH)
        truth = bank(run.measured_spring_torque_nm[0], 1)[0][trim : signals.samples - trim : every]
        errors.append(np.sqrt(np.mean((terms - truth) ** 2, axis=0) / np.mean(truth**2, axis=0)))
    assert np.all(errors[0] < 3e-5), errors
    assert np.all(errors[1] < errors[0] / 10.0), errors


def test_link_side_ignores_the_torque_signal(tmp_path: Path) -> None:
    """A torque sensor off by 15% biases the motor side, not the link side."""
    config = arm_config(2, noisy=True)
    signals = measured(simulated(2, True))
    scaled = replace(signals, torque_nm=0.85 * signals.torque_nm)
    result = identify([scaled], config.model.rotor_inertia, IdentifySettings(),
                      dynamics=planar_dynamics(tmp_path, 2))  # fmt: skip
    pairs = zip(result.estimates[Method.LINK], result.estimates[Method.REGRESSION],
                config.model.stiffness, strict=True)  # fmt: skip
    for link, motor, truth in pairs:
        assert link.stiffness is not None
        assert link.stiffness_std is not None
        assert abs(link.stiffness - truth) < 4 * link.stiffness_std
        assert motor.stiffness is not None
        assert abs(motor.stiffness - truth) > 0.05 * truth


def test_link_side_without_a_urdf_is_a_clear_error() -> None:
    from hgcli.errors import IdentificationError

    config = arm_config(1, noisy=False)
    settings = IdentifySettings(method=Method.LINK)
    with pytest.raises(IdentificationError, match="link-side needs a URDF"):
        identify([measured(simulated(1, False))], config.model.rotor_inertia, settings)


def test_link_side_errors_are_within_a_few_sigma_on_noisy_logs(tmp_path: Path) -> None:
    config = arm_config(2, noisy=True)
    run = simulated(2, True, seeds=(11, 12, 13, 14))
    dynamics = planar_dynamics(tmp_path, 2)
    normalized = []
    for b in range(4):
        result = identify([measured(run, b)], config.model.rotor_inertia, IdentifySettings(),
                          dynamics=dynamics)  # fmt: skip
        for e, truth in zip(result.estimates[Method.LINK], config.model.stiffness, strict=True):
            assert e.stiffness is not None
            assert e.stiffness_std is not None
            normalized.append((e.stiffness - truth) / e.stiffness_std)
    assert np.max(np.abs(normalized)) < 4.0
