"""Shared simulated logs: simulated once per test session, vectorized over seeds."""

from __future__ import annotations

import json
from dataclasses import replace
from functools import cache
from pathlib import Path

import jsonschema
import pytest

from hgcli.app.schema import SCHEMA_FILE
from hgcli.identify.result import JointEstimate
from hgcli.identify.unknowns import Unknown
from hgcli.model.dynamics import LinkDynamics, load_link_dynamics
from hgcli.signals import JointSignals
from hgcli.sim.arm_urdf import planar_urdf
from hgcli.sim.elastic import ElasticArm
from hgcli.sim.presets import build_config
from hgcli.sim.simulate import Sensors, SimConfig, SimRun, simulate

# The acceptance noise: link/motor encoders of 2^19/2^20 counts/rev, torque noise
# 0.3% of peak, viscous and Coulomb motor friction.
NOISY_SENSORS = Sensors(
    link_encoder_cpr=2**19, motor_encoder_cpr=2**20, torque_noise_fraction=0.003
)
VISCOUS = (0.5, 0.3, 0.1)  # N·m·s/rad
COULOMB = (0.4, 0.2, 0.1)  # N·m


def arm_config(links: int, noisy: bool, duration_s: float = 8.0) -> SimConfig:
    config = build_config(links, duration_s, 1000.0)
    if not noisy:
        return config
    model: ElasticArm = replace(
        config.model, viscous_friction=VISCOUS[:links], coulomb_friction=COULOMB[:links]
    )
    return replace(config, model=model, sensors=NOISY_SENSORS)


@cache
def simulated(
    links: int, noisy: bool, seeds: tuple[int, ...] = (1,), duration_s: float = 8.0
) -> SimRun:
    return simulate(arm_config(links, noisy, duration_s), list(seeds))


def measured(run: SimRun, index: int = 0) -> JointSignals:
    names = tuple(f"joint{i + 1}" for i in range(run.link_rad.shape[-1]))
    return JointSignals(
        names,
        run.stamps_ns,
        run.measured_link_rad[index],
        run.measured_motor_rad[index],
        run.measured_torque_nm[index],
    )


def planar_dynamics(tmp_path: Path, links: int) -> LinkDynamics:
    """The link dynamics of the simulated planar arm, from its URDF (written to tmp_path)."""
    names = tuple(f"joint{i + 1}" for i in range(links))
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(planar_urdf("arm", arm_config(links, False).model.arm, names))
    return load_link_dynamics(urdf, names)


@pytest.fixture(scope="session")
def planar2_files(tmp_path_factory: pytest.TempPathFactory):  # type: ignore[no-untyped-def]
    """A noisy 2-link simulation written by ``write_simulation`` (log, robot, URDF, truth)."""
    from hgcli.sim.output import write_simulation

    out = tmp_path_factory.mktemp("planar2")
    return write_simulation(out, arm_config(2, noisy=True, duration_s=6.0), seed=3, name="planar2")


def estimated(estimate: JointEstimate, unknown: Unknown) -> tuple[float, float]:
    """(value, σ) of an unknown the estimate must carry with an uncertainty."""
    found = estimate.get(unknown)
    assert found is not None, f"{estimate.name}: no {unknown.value}"
    assert found.std is not None, f"{estimate.name}: {unknown.value} has no σ"
    return found.value, found.std


COMMITTED_SCHEMA = Path(__file__).parents[1] / "docs" / SCHEMA_FILE


def schema_errors(document: object) -> list[str]:
    """Where a JSON document breaks the committed identify schema (none: [])."""
    schema = json.loads(COMMITTED_SCHEMA.read_text())
    jsonschema.Draft202012Validator.check_schema(schema)
    found = jsonschema.Draft202012Validator(schema).iter_errors(document)
    return [f"{list(e.absolute_path)}: {e.message[:160]}" for e in found]
