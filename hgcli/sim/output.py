"""Write a simulated run as a user would have it: MCAP log, robot file, URDF, truth."""

from __future__ import annotations

import contextlib
import json
import shutil
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any, cast

import numpy as np

from hgcli import __version__
from hgcli.errors import UsageError
from hgcli.identify.settings import TorqueHold
from hgcli.logs.contract import DEFAULT_SPRING_TOPIC, Signal, Source, TopicContract
from hgcli.robot.file import JointSpec, MotorUnits, robot_toml
from hgcli.signals import TopicSamples
from hgcli.sim.arm_urdf import planar_urdf
from hgcli.sim.elastic import ElasticArm
from hgcli.sim.formats import Layout, LogFormat
from hgcli.sim.message_topics import MessageTopic
from hgcli.sim.simulate import SimConfig, SimRun, motor_offset, simulate
from hgcli.sim.timing import LogTiming, sampled_topics, spring_topic
from hgcli.sim.vendor_messages import dynamic_joint_states, vendor_state
from hgcli.sim.writers import write_log
from hgcli.util.atomic import write_text


@dataclass(frozen=True)
class SimFiles:
    """Paths written by :func:`write_simulation`."""

    log: Path
    robot: Path
    urdf: Path
    truth: Path


def joint_names(dof: int) -> tuple[str, ...]:
    return tuple(f"joint{i + 1}" for i in range(dof))


def topics_of(
    run: SimRun,
    index: int,
    names: tuple[str, ...],
    contract: TopicContract,
    torque_logged: bool = True,
) -> list[TopicSamples]:
    """The link and motor JointState topics of run ``index`` (and the joint torque
    sensors' topic, when ``contract`` names one); without ``torque_logged`` the motor
    topic's effort is empty.

    The motor topic lists its joints in reverse order and the link topic carries an
    extra joint (a gripper), as real drives do: readers must match joints by name.
    """
    n = len(names)
    link_position = np.column_stack([run.measured_link_rad[index], np.zeros(run.stamps_ns.size)])
    link = TopicSamples(
        topic=contract.link,
        names=(*names, "gripper"),
        stamps_ns=run.stamps_ns,
        position=link_position,
        effort=np.full((run.stamps_ns.size, n + 1), np.nan),
    )
    torque = run.measured_torque_nm[index][:, ::-1]
    motor = TopicSamples(
        topic=contract.motor,
        names=tuple(reversed(names)),
        stamps_ns=run.stamps_ns,
        position=run.measured_motor_rad[index][:, ::-1],
        effort=torque if torque_logged else np.full_like(torque, np.nan),
    )
    topics = [link, motor]
    if contract.spring is not None:
        spring = run.measured_spring_torque_nm[index]
        topics.append(spring_topic(contract.spring, names, run.stamps_ns, spring))
    return topics


CATALOG_UNITS = {
    "spring_model": "linear, cubic or catalog",
    "catalog_k1": "N*m/rad", "catalog_k2": "N*m/rad",
    "catalog_k3": "N*m/rad (= stiffness)",
    "catalog_t1_nm": "N*m", "catalog_t2_nm": "N*m",
    "hysteresis_torque_nm": "N*m (internal friction Fh of Fh tanh(dq_e / v_h))",
    "hysteresis_velocity_rad_per_s": "rad/s (v_h)",
    "hysteresis_loss_arcmin": "arcmin (the loop's width at zero torque, 2 Fh / K1)",
}  # fmt: skip


def _catalog_truth(model: ElasticArm, i: int) -> dict[str, object]:
    """Joint ``i``'s spring model and, for a catalog spring, its segments and friction."""
    spring = model.catalog
    if spring is None:
        return {"spring_model": "cubic" if model.cubic_stiffness and any(model.cubic_stiffness)
                else "linear"}  # fmt: skip
    return {
        "spring_model": "catalog",
        "catalog_k1": spring.k1[i], "catalog_k2": spring.k2[i], "catalog_k3": model.stiffness[i],
        "catalog_t1_nm": spring.t1_nm[i], "catalog_t2_nm": spring.t2_nm[i],
        "hysteresis_torque_nm": spring.hysteresis_nm[i],
        "hysteresis_velocity_rad_per_s": spring.hysteresis_velocity,
        "hysteresis_loss_arcmin": spring.loss_arcmin()[i],
    }  # fmt: skip


def truth_record(config: SimConfig, seed: int, name: str, run: SimRun) -> dict[str, object]:
    """Everything about the simulation, true parameters first, with units in the keys."""
    model, arm = config.model, config.model.arm
    joints = [
        {
            "name": joint,
            "stiffness": model.stiffness[i],
            "rotor_inertia": model.rotor_inertia[i],
            "viscous_friction": model.viscous_friction[i],
            "coulomb_friction": model.coulomb_friction[i],
            "cubic_stiffness": model.cubic_stiffness[i] if model.cubic_stiffness else 0.0,
            **_catalog_truth(model, i),
            "link_mass_kg": arm.link_mass_kg[i],
            "link_length_m": arm.link_length_m[i],
        }
        for i, joint in enumerate(joint_names(model.dof))
    ]
    return {
        "robot": name,
        "units": {
            "stiffness": "N*m/rad",
            "rotor_inertia": "kg*m^2 (link side)",
            "viscous_friction": "N*m*s/rad",
            "coulomb_friction": "N*m",
            "cubic_stiffness": "N*m/rad^3",
            **CATALOG_UNITS,
        },
        "joints": joints,
        "seed": seed,
        "sample_rate_hz": config.sample_rate_hz,
        "duration_s": config.duration_s,
        "samples": int(run.stamps_ns.size),
        "gravity_mps2": arm.gravity_mps2,
        "coulomb_velocity_scale_rad_s": model.coulomb_velocity_scale,
        "sensors": asdict(config.sensors),
        "deflection_offset_rad": [-float(c) for c in motor_offset(config)],
        "excitation": asdict(cast(Any, config.excitation)),  # a MultiSine or a plan's Plan
        "controller": asdict(config.controller),
        "integrator": {"method": "rk4", "substeps_per_sample": run.substeps},
        "torque_delay_s": config.torque_delay_s,
        "torque_sampled": config.torque_sampled,  # samples of a continuous torque, not held
        "hgobs_version": __version__,
    }


# Per joint, proximal first, for the rotor-units layout: a gear, a wiring sign, a motor.
GEAR_RATIO = (100.0, 50.0, 100.0, 50.0, 100.0, 50.0, 30.0)
MOTOR_SIGN = (1, -1, 1, -1, 1, -1, 1)
TORQUE_CONSTANT = (0.11, 0.08, 0.11, 0.08, 0.05, 0.05, 0.03)  # N·m/A


def rotor_units(topics: list[TopicSamples], names: tuple[str, ...]) -> list[TopicSamples]:
    """The motor topic as the motors log it: entries ``<joint>_motor``, the rotor's angle
    σ N θ [rad] and the current τ / (σ N k_t) [A] (:mod:`hgcli.robot.units` inverts it)."""
    link, motor, *rest = topics
    order = [names.index(n) for n in motor.names]
    gear = np.array([GEAR_RATIO[i] for i in order])
    sign = np.array([MOTOR_SIGN[i] for i in order], dtype=float)
    constant = np.array([TORQUE_CONSTANT[i] for i in order])
    rotor = replace(
        motor,
        names=tuple(f"{n}_motor" for n in motor.names),
        position=sign * gear * motor.position,
        effort=motor.effort / (sign * gear * constant),
    )
    return [link, rotor, *rest]


def _motor_specs(names: tuple[str, ...], layout: Layout) -> dict[str, dict[str, object]]:
    """JointSpec fields per joint for ``layout``."""
    if layout is not Layout.ROTOR_UNITS:
        return {n: {} for n in names}
    return {
        n: {"motor_name": f"{n}_motor",
            "units": MotorUnits(GEAR_RATIO[i], MOTOR_SIGN[i], TORQUE_CONSTANT[i])}
        for i, n in enumerate(names)
    }  # fmt: skip


SIMULATION_FILES = ("truth.json", "robot.toml", "log.mcap", "log.bag", "log")


def prepare_folder(out_dir: Path, force: bool = False) -> None:
    """Refuse a folder that is a file, or that holds a simulation (unless ``force``: then
    the earlier simulation's files go first, so none is left stale beside the new one)."""
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise UsageError(out_dir, "is a file, not a folder to write a simulation into")
    found = [name for name in SIMULATION_FILES if (out_dir / name).exists()]
    if not found:
        return
    if not force:
        raise UsageError(
            out_dir,
            f"already holds a simulation ({', '.join(found)}); use --force to replace it",
        )
    previous = out_dir / "truth.json"
    stale = [out_dir / name for name in found]
    if previous.is_file():
        with contextlib.suppress(ValueError, KeyError, TypeError):
            stale.append(out_dir / f"{json.loads(previous.read_text())['robot']}.urdf")
    for path in stale:
        if path.is_dir():
            shutil.rmtree(path)
        elif path.exists():
            path.unlink()


def write_simulation(
    out_dir: Path,
    config: SimConfig,
    seed: int,
    name: str,
    include_rotor_inertia: bool = True,
    fmt: LogFormat = LogFormat.MCAP,
    timing: LogTiming | None = None,
    clock_offset_s: float = 0.0,
    layout: Layout = Layout.JOINT_STATES,
    stage: Callable[[str], None] | None = None,
    simulated: tuple[SimRun, int] | None = None,
) -> SimFiles:
    """Simulate once and write the log, ``robot.toml``, ``<name>.urdf``, ``truth.json``.

    The log is ``log.mcap``, ``log.bag`` or the rosbag2 directory ``log``, as ``fmt``
    says. Without ``timing`` both topics carry the integrator's samples, stamped
    alike, and the torque is held between them (robot file: zero-order hold);
    with it, each topic is sampled at its own jittered instants (robot file:
    first-order hold when a topic's instants leave the integrator's grid, since the
    torque it reports then changes between its samples). ``simulated``: (a run of
    ``config`` over several seeds, the index of ``seed``'s) to write instead of
    simulating (a study simulates its seeds in one vectorized batch).
    """
    layout.check(fmt, timing, clock_offset_s)
    out_dir.mkdir(parents=True, exist_ok=True)
    say = stage or (lambda _: None)
    say(f"simulating {config.duration_s:g} s at {config.sample_rate_hz:g} Hz")
    run, index = simulated or (simulate(config, [seed]), 0)
    names = joint_names(config.model.dof)
    files = SimFiles(
        out_dir / f"log{fmt.suffix}",
        out_dir / "robot.toml",
        out_dir / f"{name}.urdf",
        out_dir / "truth.json",
    )
    sensors = config.sensors
    contract = TopicContract(spring=DEFAULT_SPRING_TOPIC if sensors.spring_torque else None)
    if timing is None:
        topics = topics_of(run, index, names, contract, sensors.motor_torque)
    else:
        topics = sampled_topics(run, index, names, contract, timing, config, seed)
    if clock_offset_s:  # the link driver's clock runs ahead of the motor driver's
        link = topics[0]
        offset = round(clock_offset_s * 1e9)
        topics[0] = replace(link, stamps_ns=link.stamps_ns + offset)
    signals: tuple[tuple[Signal, Source], ...] = ()
    written: list[TopicSamples] | list[MessageTopic] = topics
    if layout is Layout.ROTOR_UNITS:
        written = rotor_units(topics, names)
    elif layout.one_message:
        convert = vendor_state if layout is Layout.VENDOR_STATE else dynamic_joint_states
        written, signals = convert(topics, names)
        if not sensors.motor_torque:
            signals = tuple(s for s in signals if s[0] is not Signal.MOTOR_TORQUE)
    say(f"writing the log ({fmt.value})")
    write_log(files.log, written, fmt)
    write_text(files.urdf, planar_urdf(name, config.model.arm, names))
    motors = _motor_specs(names, layout)
    specs = tuple(
        JointSpec(j, config.model.rotor_inertia[i] if include_rotor_inertia else None,
                  **motors[j])  # type: ignore[arg-type]
        for i, j in enumerate(names)
    )  # fmt: skip
    on_grid = timing is None or (
        timing.link.jitter == timing.motor.jitter == 0.0
        and timing.link.rate_hz == timing.motor.rate_hz == config.sample_rate_hz
    )
    hold = None if on_grid else TorqueHold.FOH  # resampled on a common grid: smooth
    spring = None if signals else contract.spring
    write_text(files.robot, robot_toml(name, specs, files.urdf.name, hold, spring, signals))
    record = truth_record(config, seed, name, run)
    if timing is not None:
        record["timing"] = asdict(timing)
    record["log_format"] = fmt.value
    record["link_clock_offset_s"] = clock_offset_s
    record["layout"] = layout.value
    write_text(files.truth, json.dumps(record, indent=2) + "\n")
    return files
