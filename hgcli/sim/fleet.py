"""A simulated fleet: weekly calibration logs of many robots, with known flaws.

Every robot is the same 2-link arm (one shared ``robot.toml`` and URDF), its joints'
stiffness off the nominal by a fixed manufacturing spread; one robot's joint is much
softer (``outlier``), one robot's stiffness falls linearly week by week (``drift``).
Optionally damaged files and a log without excitation (the arm holds still) are
added. Writes the logs (MCAP), ``manifest.csv`` (log, robot_id, recorded_at) and
``truth.json``; each log's stamps start at its ``recorded_at``.
"""

from __future__ import annotations

import csv
import io
import json
from dataclasses import dataclass, replace
from datetime import datetime, timedelta, timezone
from pathlib import Path

import numpy as np

from hgcli.logs.contract import TopicContract
from hgcli.robot.file import JointSpec, robot_toml
from hgcli.sim.arm_urdf import planar_urdf
from hgcli.sim.excitation import MultiSine
from hgcli.sim.formats import LogFormat
from hgcli.sim.output import joint_names, topics_of
from hgcli.sim.presets import build_config
from hgcli.sim.simulate import Sensors, SimConfig, simulate
from hgcli.sim.writers import write_log
from hgcli.util.atomic import write_text

FIRST_WEEK = datetime(2026, 1, 5, 8, 0, tzinfo=timezone.utc)
NOISY = Sensors(link_encoder_cpr=2**19, motor_encoder_cpr=2**20, torque_noise_fraction=0.003)


@dataclass(frozen=True)
class FleetSpec:
    """The fleet to simulate; robot and joint indices count from 0."""

    robots: int = 5
    weeks: int = 4  # weekly logs per robot
    duration_s: float = 3.0
    spread: float = 0.01  # σ of the manufacturing spread (fraction of nominal)
    outlier: tuple[int, int, float] | None = (2, 1, 0.85)  # robot, joint, factor
    drift: tuple[int, float, int] | None = (4, 0.02, 8)  # robot, fall per week, weeks
    damaged: int = 2  # extra files that are not readable logs
    unexcited: int = 1  # extra logs in which the arm holds still
    seed: int = 0


def robot_id(index: int) -> str:
    return f"r{index + 1:02d}"


def _base(duration_s: float) -> SimConfig:
    config = build_config(2, duration_s, 1000.0)
    model = replace(config.model, viscous_friction=(0.5, 0.3), coulomb_friction=(0.4, 0.2))
    return replace(config, model=model, sensors=NOISY)


def write_fleet(out_dir: Path, spec: FleetSpec = FleetSpec()) -> Path:
    """Simulate and write the fleet into ``out_dir``; returns the manifest's path."""
    out_dir.mkdir(parents=True, exist_ok=True)
    base = _base(spec.duration_s)
    names = joint_names(2)
    nominal = np.asarray(base.model.stiffness)
    rng = np.random.default_rng(spec.seed)
    factors = 1.0 + spec.spread * np.clip(rng.standard_normal((spec.robots, 2)), -2, 2)
    if spec.outlier is not None:
        factors[spec.outlier[0], spec.outlier[1]] *= spec.outlier[2]
    write_text(out_dir / "arm.urdf", planar_urdf("arm", base.model.arm, names))
    specs = tuple(JointSpec(j, base.model.rotor_inertia[i]) for i, j in enumerate(names))
    write_text(out_dir / "robot.toml", robot_toml("arm", specs, "arm.urdf", None))
    rows: list[dict[str, str]] = []
    truth: list[dict[str, object]] = []

    def write(robot: int, weeks: list[int], run_config: SimConfig, tag: str = "") -> None:
        """Simulate ``weeks`` logs of one robot in one vectorized run and write them."""
        run = simulate(run_config, [1000 * robot + week for week in weeks])
        for b, week in enumerate(weeks):
            when = FIRST_WEEK + timedelta(weeks=week)
            start = int(when.timestamp()) * 1_000_000_000 - int(run.stamps_ns[0])
            dated = replace(run, stamps_ns=run.stamps_ns + start)
            name = f"{robot_id(robot)}_{when:%Y-%m-%d}{tag}.mcap"
            write_log(out_dir / name, topics_of(dated, b, names, TopicContract()), LogFormat.MCAP)
            rows.append({"log": name, "robot_id": robot_id(robot),
                         "recorded_at": when.isoformat()})  # fmt: skip
            truth.append({"log": name, "robot_id": robot_id(robot),
                          "recorded_at": when.isoformat(),
                          "stiffness": list(run_config.model.stiffness)})  # fmt: skip

    def model(robot: int, fall: float) -> SimConfig:
        stiffness = nominal * factors[robot] * (1.0 - fall)
        arm = replace(base.model, stiffness=tuple(float(e) for e in stiffness))
        return replace(base, model=arm)

    for robot in range(spec.robots):
        if spec.drift is not None and spec.drift[0] == robot:
            for week in range(spec.drift[2]):  # the stiffness differs from week to week
                write(robot, [week], model(robot, spec.drift[1] * week))
        else:
            write(robot, list(range(spec.weeks)), model(robot, 0.0))
    assert isinstance(base.excitation, MultiSine)  # (a fleet is simulated, never planned)
    still = replace(base, excitation=replace(base.excitation, amplitude_rad=0.0))
    for k in range(spec.unexcited):
        write(k % spec.robots, [spec.weeks + k], still, "-still")
    after = (FIRST_WEEK + timedelta(weeks=spec.weeks)).isoformat()
    for k in range(spec.damaged):
        name = f"{robot_id(k % spec.robots)}_damaged{k + 1}.mcap"
        if k % 2 == 0:
            (out_dir / name).write_bytes(b"this is not a log\n" * 100)
        else:  # a real log cut short inside its first chunk: nothing is recoverable
            full = (out_dir / rows[0]["log"]).read_bytes()
            (out_dir / name).write_bytes(full[:300])
        rows.append({"log": name, "robot_id": robot_id(k % spec.robots), "recorded_at": after})
    out = io.StringIO()
    writer = csv.DictWriter(out, fieldnames=["log", "robot_id", "recorded_at"],
                            lineterminator="\n")  # fmt: skip
    writer.writeheader()
    writer.writerows(rows)
    write_text(out_dir / "manifest.csv", out.getvalue())
    write_text(out_dir / "truth.json", json.dumps(
        {"spec": {k: getattr(spec, k) for k in spec.__dataclass_fields__}, "logs": truth},
        indent=2) + "\n")  # fmt: skip
    return out_dir / "manifest.csv"
