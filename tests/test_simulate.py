"""Simulator: rigid-body model, energy conservation, excitation, sensors."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from hgcli.sim.elastic import ElasticDynamics
from hgcli.sim.planar import PlanarArm, PlanarDynamics
from hgcli.sim.presets import build_config
from hgcli.sim.simulate import Sensors, simulate

from .conftest import simulated


@pytest.mark.parametrize("links", [1, 2, 3, 7])
def test_unforced_frictionless_motion_conserves_energy(links: int) -> None:
    config = replace(build_config(links, 4.0, 1000.0), unforced=True)
    run = simulate(config, [0])
    energy = run.energy_j[0]
    swing = np.max(np.abs(run.link_rad[0] - run.link_rad[0, 0]))
    assert swing > 0.01  # it really moves
    kinetic_scale = np.max(energy) - np.min(energy) + np.max(np.abs(energy))
    assert np.max(np.abs(energy - energy[0])) < 1e-6 * kinetic_scale


def test_gravity_torque_is_the_gradient_of_the_potential() -> None:
    dyn = PlanarDynamics.of(PlanarArm((3.0, 2.0, 1.5), (0.5, 0.4, 0.3)))
    q = np.array([-0.7, 0.4, 0.9])
    step = 1e-6
    numeric = [
        (dyn.potential_energy(q + step * e) - dyn.potential_energy(q - step * e)) / (2 * step)
        for e in np.eye(3)
    ]
    assert dyn.gravity_torque(q) == pytest.approx(numeric, rel=1e-6)


def test_one_link_is_a_pendulum() -> None:
    # A uniform rod about its end: (m l²/3) q̈ = τ - m g (l/2) cos q.
    m, length = 2.0, 0.6
    dyn = PlanarDynamics.of(PlanarArm((m,), (length,)))
    q, tau = np.array([[0.3]]), np.array([[1.5]])
    expected = (tau - m * 9.81 * length / 2 * np.cos(q)) / (m * length**2 / 3)
    assert dyn.link_acceleration(q, np.zeros((1, 1)), tau) == pytest.approx(expected)


def test_link_acceleration_inverts_the_mass_matrix() -> None:
    dyn = PlanarDynamics.of(PlanarArm((3.0, 2.0), (0.5, 0.4)))
    q, tau = np.array([[0.2, -0.5]]), np.array([[3.0, -1.0]])
    ddq = dyn.link_acceleration(q, np.zeros((1, 2)), tau)
    mass = dyn.mass_matrix(q)[0]
    assert mass @ ddq[0] == pytest.approx(tau[0] - dyn.gravity_torque(q)[0])
    assert np.all(np.linalg.eigvalsh(mass) > 0)
    assert mass == pytest.approx(mass.T)


def test_excitation_gives_clearly_nonzero_varied_deflections() -> None:
    run = simulated(3, False)
    deflection = run.link_rad[0] - run.motor_rad[0]
    assert np.all(np.std(deflection, axis=0) > 1e-3)  # rad: far above encoder resolution
    # The motion is not a static hold: every joint swings by a tenth of a radian or more.
    assert np.all(np.ptp(run.link_rad[0], axis=0) > 0.1)


def test_sensor_models() -> None:
    config = replace(build_config(2, 2.0, 500.0), sensors=Sensors(2**12, 2**14, 0.01))
    run = simulate(config, [5])
    step_link, step_motor = 2 * np.pi / 2**12, 2 * np.pi / 2**14
    counts = run.measured_link_rad[0] / step_link
    assert counts == pytest.approx(np.round(counts), abs=1e-6)
    assert np.max(np.abs(run.measured_link_rad - run.link_rad)) <= step_link / 2 + 1e-12
    assert np.max(np.abs(run.measured_motor_rad - run.motor_rad)) <= step_motor / 2 + 1e-12
    noise = run.measured_torque_nm - run.torque_nm
    assert np.std(noise) == pytest.approx(0.01 * np.max(np.abs(run.torque_nm)), rel=0.05)


def test_batched_runs_match_single_runs() -> None:
    config = build_config(2, 2.0, 1000.0)
    batch = simulate(config, [3, 4])
    single = simulate(config, [4])
    assert batch.link_rad[1] == pytest.approx(single.link_rad[0], abs=1e-12)


def test_fastest_rate_bounds_the_spring_mode() -> None:
    config = build_config(1, 2.0, 1000.0)
    dyn = ElasticDynamics.of(config.model)
    j, e = config.model.rotor_inertia[0], config.model.stiffness[0]
    assert dyn.fastest_rate(np.zeros(1)) >= np.sqrt(e / j)
