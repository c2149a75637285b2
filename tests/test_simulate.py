"""Simulator: rigid-body model, energy conservation, excitation, sensors."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from hgcli.sim.elastic import ElasticDynamics
from hgcli.sim.planar import PlanarArm, PlanarDynamics
from hgcli.sim.presets import build_config
from hgcli.sim.simulate import Sensors, simulate
from hgcli.sim.spring import CatalogSpring, SegmentLaw

from .conftest import simulated


@pytest.mark.parametrize("links", [1, 2, 3, 7])
def test_unforced_frictionless_motion_conserves_energy(links: int) -> None:
    # 7 stiff links need the smallest integration steps: 1.5 s of them swings far enough.
    config = replace(build_config(links, 1.5 if links == 7 else 4.0, 1000.0), unforced=True)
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


def test_the_catalog_spring_is_continuous_odd_and_has_the_catalogs_slopes() -> None:
    spring = CatalogSpring(k1=(550.0,), k2=(850.0,), t1_nm=(8.0,), t2_nm=(25.0,),
                           hysteresis_nm=(0.0,))  # fmt: skip
    law = SegmentLaw.of(spring, (1000.0,))
    phi1, phi2 = (float(c[0]) for c in law.corners_rad)
    assert law.elastic(np.array([phi1]))[0] == pytest.approx(8.0)
    assert law.elastic(np.array([phi2]))[0] == pytest.approx(25.0)
    q = np.linspace(-3 * phi2, 3 * phi2, 20001)[:, None]
    torque = law.elastic(q)[:, 0]
    assert np.allclose(torque, -law.elastic(-q)[:, 0])  # odd
    slope = np.gradient(torque, q[:, 0])
    size = np.abs(q[:, 0])
    middle = (size > 1.1 * phi1) & (size < 0.9 * phi2)
    for inside, k in ((size < 0.9 * phi1, 550.0), (middle, 850.0), (size > 1.1 * phi2, 1000.0)):
        assert slope[inside] == pytest.approx(k, rel=1e-9)
    assert np.max(np.abs(np.diff(torque))) < 1000.0 * (q[1, 0] - q[0, 0]) * 1.0001  # no jump
    # The energy is the torque's integral, the deflection its inverse.
    assert np.gradient(law.energy(q)[:, 0], q[:, 0])[1:-1] == pytest.approx(torque[1:-1], abs=1e-3)
    assert law.deflection(law.elastic(q))[:, 0] == pytest.approx(q[:, 0], abs=1e-12)
    # Equal segments are a linear spring.
    flat = SegmentLaw.of(replace(spring, k1=(1000.0,), k2=(1000.0,)), (1000.0,))
    assert flat.elastic(q)[:, 0] == pytest.approx(1000.0 * q[:, 0])


def test_a_catalog_spring_conserves_energy_and_its_internal_friction_dissipates() -> None:
    base = replace(build_config(1, 2.0, 1000.0), unforced=True)
    spring = CatalogSpring(k1=(500.0,), k2=(700.0,), t1_nm=(3.0,), t2_nm=(9.0,),
                           hysteresis_nm=(0.0,))  # fmt: skip
    model = replace(base.model, catalog=spring)
    free = simulate(replace(base, model=model), [0])
    energy = free.energy_j[0]
    deflection = np.abs(free.link_rad[0] - free.motor_rad[0])
    assert deflection.max() > float(SegmentLaw.of(spring, model.stiffness).corners_rad[1][0])
    assert deflection.min() < float(SegmentLaw.of(spring, model.stiffness).corners_rad[0][0])
    # To a thousandth of the energy the spring was released with, not to 1e-6 as a smooth
    # spring (above): RK4 loses its order on the steps across a corner's kink.
    law = SegmentLaw.of(spring, model.stiffness)
    stored = float(law.energy(free.link_rad[0, :1] - free.motor_rad[0, :1])[0, 0])
    assert np.max(np.abs(energy - energy[0])) < 1e-3 * stored
    lossy = replace(model, catalog=replace(spring, hysteresis_nm=(0.5,)))
    damped = simulate(replace(base, model=lossy), [0]).energy_j[0]
    assert np.all(np.diff(damped) <= 1e-9 * np.max(np.abs(damped)))  # never gains energy
    assert damped[-1] < 0.5 * damped[0]
    # Its loop at zero torque: 2 Fh / K1 wide [arcmin].
    assert lossy.catalog is not None
    assert lossy.catalog.loss_arcmin()[0] == pytest.approx(2 * 0.5 / 500.0 * 180 * 60 / np.pi)
