"""``hgobs plan``: a robot file and what the user asks for in, a designed excitation and
the σ it predicts out (plan.json, plan.csv); the design is :mod:`hgcli.plan.design`'s."""

from __future__ import annotations

import io
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from hgcli.errors import PlanError, RobotFileError
from hgcli.identify.unknowns import UNKNOWNS, Unknown
from hgcli.plan.design import Design, Limits, Robot, design
from hgcli.plan.reference import Plan
from hgcli.plan.synthesis import Drive, Noise, logged
from hgcli.robot.file import load_robot
from hgcli.sim.spring import CatalogSpring, SegmentLaw
from hgcli.util.atomic import write_text

if TYPE_CHECKING:
    from hgcli.app.workflow import Report
    from hgcli.identify.result import JointEstimate
    from hgcli.sim.presets import CatalogOptions

PREDICTION_SEEDS = (101, 102)  # noise draws the predicted σ is the RMS over
RAMP_S = 1.0  # ramp in and out [s]
PLAN_VERSION = 1


@dataclass(frozen=True)
class Request:
    """What the user asks of a plan (each per joint, robot-file order)."""

    duration_s: float
    rate_hz: float
    stiffness: tuple[float, ...]  # nominal E [N·m/rad]
    viscous_friction: tuple[float, ...]
    coulomb_friction: tuple[float, ...]
    max_velocity: tuple[float, ...] | None  # None: the URDF's
    max_torque: tuple[float, ...] | None
    max_deflection: tuple[float, ...] | None  # None: unlimited
    offsets: tuple[float, ...] | None  # None: the middle of the position bounds (or 0)
    noise: Noise
    epsilon_s: float
    catalog: CatalogSpring | None = None  # a harmonic drive's spring (K3 = stiffness)
    max_acceleration: tuple[float, ...] | None = None  # [rad/s²] None: unlimited
    min_position: tuple[float, ...] | None = None  # [rad] None: the URDF's
    max_position: tuple[float, ...] | None = None

    def drive(self, rotor_inertia: tuple[float, ...]) -> Drive:
        """The drives the plan is for."""
        law = None if self.catalog is None else SegmentLaw.of(self.catalog, self.stiffness)
        return Drive(rotor_inertia, self.stiffness, self.viscous_friction,
                     self.coulomb_friction, law)  # fmt: skip


@dataclass(frozen=True)
class Planned:
    """A design and the σ it predicts per joint of every unknown ``hgobs identify`` gives
    one for (in the unknown's unit)."""

    robot_file: Path
    names: tuple[str, ...]
    request: Request
    limits: Limits
    design: Design
    predicted: tuple[Mapping[Unknown, float], ...]

    @property
    def predicted_std(self) -> tuple[float, ...]:
        """The predicted σ of E per joint [N·m/rad] (K3 for a catalog spring)."""
        return tuple(p[Unknown.STIFFNESS] for p in self.predicted)

    def catalog_lines(self) -> list[str]:
        """Per joint of a catalog plan, the segments' predicted σ and the spring torque range
        the plan covers (none for a linear spring)."""
        if not self.design.coverage:  # a linear spring
            return []
        out = []
        for j, (name, cover) in enumerate(zip(self.names, self.design.coverage, strict=True)):
            low, high = cover.range_nm
            stds = ", ".join(
                f"{label} {self.predicted[j][u]:.3g}{unit}"
                for label, u, unit in (("K1", Unknown.CATALOG_K1, ""),
                                       ("K2", Unknown.CATALOG_K2, ""),
                                       ("T1", Unknown.CATALOG_T1, " N·m"),
                                       ("T2", Unknown.CATALOG_T2, " N·m"))
                if u in self.predicted[j])  # fmt: skip
            out.append(f"{name}: catalog spring, predicted σ {stds} (K in N·m/rad);"
                       f" its torque spans {low:.3g} to {high:.3g} N·m")  # fmt: skip
        return out


def make_plan(robot_file: Path, request: Request) -> Planned:
    """Design the excitation for the robot of ``robot_file`` (its URDF and rotor inertias
    are needed) and predict its σ by identifying the logs it would give."""
    from hgcli.identify.choices import Spring
    from hgcli.identify.pipeline import identify
    from hgcli.identify.settings import IdentifySettings, ObserverSettings
    from hgcli.model.dynamics import load_link_dynamics

    robot = load_robot(robot_file)
    if robot.urdf is None:
        why = "a plan needs the robot's URDF (`urdf = ...`): a motion's torque comes from it"
        raise RobotFileError(robot_file, why)
    names = robot.joint_names
    inertia = [j.rotor_inertia for j in robot.joints]
    if any(j is None for j in inertia):
        missing = ", ".join(n for n, j in zip(names, inertia, strict=True) if j is None)
        raise RobotFileError(robot_file, f"add rotor_inertia for {missing}: a plan needs"
                                         " the motor torque its motion asks for")  # fmt: skip
    rotor = tuple(float(j) for j in inertia if j is not None)
    dynamics = load_link_dynamics(robot.urdf, names, robot.gravity_mps2)
    limits = _limits(dynamics, request, len(names))
    offsets = request.offsets or tuple(
        0.0 if not (math.isfinite(lo) and math.isfinite(hi)) else 0.5 * (lo + hi)
        for lo, hi in limits.position)  # fmt: skip
    model = Robot(names, dynamics, request.drive(rotor), request.rate_hz, request.noise,
                  request.epsilon_s)  # fmt: skip
    chosen = design(model, request.duration_s, RAMP_S, offsets, limits)
    spring = Spring.CATALOG if request.catalog else Spring.LINEAR
    settings = IdentifySettings(observer=ObserverSettings(epsilon_s=request.epsilon_s),
                                spring=spring)  # fmt: skip
    draws = [identify([logged(chosen.motion, names, request.noise, seed)], rotor, settings,
                      dynamics=dynamics).joints for seed in PREDICTION_SEEDS]  # fmt: skip
    predicted = []
    for j, name in enumerate(names):
        stds: dict[Unknown, float] = {}
        for unknown in UNKNOWNS:  # those every draw gives a σ for, the RMS of the draws
            found = [s for d in draws if (s := d[j].std(unknown)) is not None and math.isfinite(s)]
            if len(found) == len(draws):
                stds[unknown] = math.sqrt(float(np.mean(np.square(found))))
        if Unknown.STIFFNESS not in stds:
            raise PlanError(robot_file, f"{name}: the planned motion identifies no stiffness"
                                        " (too little deflection under these limits):"
                                        " allow more torque or velocity")  # fmt: skip
        predicted.append(stds)
    return Planned(robot_file, names, request, limits, chosen, tuple(predicted))


@dataclass(frozen=True)
class Earlier:
    """An earlier identification (``--from result.json``): its headline per joint."""

    path: Path
    joints: Mapping[str, JointEstimate]

    def values(self, unknown: Unknown, names: Sequence[str]) -> tuple[float | None, ...]:
        """``unknown``'s value per joint of ``names`` (None where the result has none)."""
        return tuple(e.value(unknown) if (e := self.joints.get(n)) else None for n in names)


def earlier_result(path: Path) -> Earlier:
    """The result.json of an earlier identification (PlanError where it is not one)."""
    from hgcli.app.document import read_document

    try:
        document = read_document(json.loads(path.read_text()), path)
    except (OSError, ValueError) as err:
        raise PlanError(path, f"cannot be read as a result: {err}") from None
    return Earlier(path, {e.name: e for e in document.result.joints})


def nominal_drive(
    stiffness: str | None, earlier: Earlier | None, names: tuple[str, ...]
) -> tuple[tuple[float, ...], tuple[float, ...], tuple[float, ...]]:
    """E, b, f per joint: from ``--stiffness`` (no friction), or an earlier result's
    headline."""
    from hgcli.errors import UsageError
    from hgcli.sim.presets import parse_values

    if (stiffness is None) == (earlier is None):
        raise UsageError(None, "give the nominal stiffness: --stiffness K1,K2,... or --from"
                               " result.json")  # fmt: skip
    if stiffness is not None:
        values = parse_values(stiffness, len(names), (), "stiffness")
        if not all(v > 0 and math.isfinite(v) for v in values):
            raise UsageError(None, f"--stiffness must be positive, not {stiffness}")
        zero = (0.0,) * len(names)
        return values, zero, zero
    assert earlier is not None
    found = earlier.values(Unknown.STIFFNESS, names)
    missing = [n for n, v in zip(names, found, strict=True) if v is None]
    if missing:
        raise PlanError(earlier.path, f"no stiffness for {', '.join(missing)}: give --stiffness")

    def of(unknown: Unknown) -> tuple[float, ...]:
        return tuple(v or 0.0 for v in earlier.values(unknown, names))

    return of(Unknown.STIFFNESS), of(Unknown.VISCOUS_FRICTION), of(Unknown.COULOMB_FRICTION)


def catalog_options(
    given: CatalogOptions, earlier: Earlier | None, names: Sequence[str]
) -> CatalogOptions:
    """The catalog options, each not given taken from an earlier catalog result
    (``--from``); K1, K2 keep the defaults' fractions of E where it has none."""
    from hgcli.sim.presets import CatalogOptions

    if earlier is None:
        return given
    taken = {}
    for field, unknown in (("t1_nm", Unknown.CATALOG_T1), ("t2_nm", Unknown.CATALOG_T2),
                           ("k1", Unknown.CATALOG_K1), ("k2", Unknown.CATALOG_K2)):  # fmt: skip
        values = earlier.values(unknown, names)
        if getattr(given, field) is not None:
            taken[field] = getattr(given, field)
        elif all(v is not None for v in values):
            taken[field] = ",".join(f"{v:.17g}" for v in values if v is not None)
        elif field in ("t1_nm", "t2_nm"):
            raise PlanError(earlier.path, f"no {unknown.value} for every joint (not a catalog"
                                          f" result?): give --catalog-{field[:2]}")  # fmt: skip
    return CatalogOptions(taken.get("t1_nm"), taken.get("t2_nm"), taken.get("k1"),
                          taken.get("k2"))  # fmt: skip


def _limits(dynamics: Any, request: Request, n: int) -> Limits:
    """The request's limits, the URDF's where the request gives none."""
    model, order = dynamics.model, dynamics.order
    velocity = request.max_velocity or tuple(float(model.velocityLimit[i]) for i in order)
    torque = request.max_torque or tuple(float(model.effortLimit[i]) for i in order)
    low = request.min_position or tuple(float(model.lowerPositionLimit[i]) for i in order)
    high = request.max_position or tuple(float(model.upperPositionLimit[i]) for i in order)
    deflection = request.max_deflection or (math.inf,) * n
    acceleration = request.max_acceleration or (math.inf,) * n
    for what, values in (("velocity", velocity), ("torque", torque)):
        if not all(v > 0 and math.isfinite(v) for v in values):
            raise PlanError(dynamics.urdf, f"no positive {what} limit for every joint: give"
                                           f" --max-{what}")  # fmt: skip
    for what, values in (("deflection", deflection), ("acceleration", acceleration)):
        if not all(v > 0 for v in values):
            raise PlanError(None, f"--max-{what} must be positive, not {values}")
    if not all(a < b for a, b in zip(low, high, strict=True)):
        why = f"the position bounds need min < max per joint, not {low} and {high}"
        raise PlanError(None, f"{why} (--min-position, --max-position or the URDF's)")
    return Limits(velocity, torque, deflection, tuple(zip(low, high, strict=True)), acceleration)


def plan_json(planned: Planned) -> dict[str, Any]:
    """plan.json: the reference per joint, what it predicts and the limits it keeps."""
    plan, peaks, limits = planned.design.plan, planned.design.peaks, planned.limits
    joints = []
    for j, joint in enumerate(plan.joints):
        joints.append({
            "name": joint.name,
            "reference": {"offset_rad": joint.offset_rad,
                          "sines": [asdict(s) for s in joint.sines]},
            "nominal_stiffness": planned.request.stiffness[j],
            **_spring_json(planned, j),
            "predicted": {UNKNOWNS[u].std_key(u): std for u, std in planned.predicted[j].items()},
            "limits": {"max_velocity_rad_per_s": limits.max_velocity[j],
                       "max_acceleration_rad_per_s2": _finite(limits.max_acceleration[j]),
                       "max_torque_nm": limits.max_torque[j],
                       "max_deflection_rad": _finite(limits.max_deflection[j]),
                       "position_rad": [_finite(v) for v in limits.position[j]]},
            "peaks": {"velocity_rad_per_s": peaks.velocity[j],
                      "acceleration_rad_per_s2": peaks.acceleration[j],
                      "torque_nm": peaks.torque[j],
                      "deflection_rad": peaks.deflection[j],
                      "position_rad": [peaks.position_low[j], peaks.position_high[j]]},
        })  # fmt: skip
    return {
        "plan_version": PLAN_VERSION,
        "robot_file": str(planned.robot_file),
        "duration_s": plan.duration_s,
        "ramp_s": plan.ramp_s,
        "sample_rate_hz": planned.request.rate_hz,
        "epsilon_s": planned.request.epsilon_s,
        "noise": _noise_json(planned.request.noise),
        "joints": joints,
    }  # fmt: skip


def _spring_json(planned: Planned, j: int) -> dict[str, Any]:
    """Joint ``j``'s catalog spring as planned for and where the plan loads it (nothing
    for a linear spring)."""
    catalog = planned.request.catalog
    if catalog is None:
        return {}
    cover = planned.design.coverage[j]
    return {
        "spring_model": "catalog",
        "nominal_catalog": {"catalog_k1": catalog.k1[j], "catalog_k2": catalog.k2[j],
                            "catalog_k3": planned.request.stiffness[j],
                            "catalog_t1_nm": catalog.t1_nm[j], "catalog_t2_nm": catalog.t2_nm[j]},
        "coverage": {"spring_torque_range_nm": list(cover.range_nm),
                     "share_below_t1": cover.below_t1,
                     "share_between_t1_t2": list(cover.between),
                     "share_beyond_t2": list(cover.beyond),
                     "reversals_between_t1_t2": list(cover.reversals_between),
                     "reversals_beyond_t2": list(cover.reversals_beyond)},
    }  # fmt: skip


def _noise_json(noise: Noise) -> dict[str, Any]:
    """The noise the prediction assumed: measured on a log (--like), or the sensors'."""
    if noise.measured:
        return {"measured": True, "deflection_std_rad": list(noise.deflection_std_rad),
                "torque_std_nm": list(noise.torque_std_nm)}  # fmt: skip
    sensors = noise.sensors
    return {"measured": False, "link_encoder_cpr": sensors.link_encoder_cpr,
            "motor_encoder_cpr": sensors.motor_encoder_cpr,
            "torque_noise_fraction": sensors.torque_noise_fraction}  # fmt: skip


def measured_noise(log: Path, robot_file: Path) -> tuple[Noise, float]:
    """The noise and sample rate [Hz] of an earlier log of the robot (``--like``), as
    ``hgobs inspect --robot`` measures them (:mod:`hgcli.app.preflight`)."""
    from hgcli.app.preflight import preflight
    from hgcli.logs.contract import Signal

    found = preflight(log, load_robot(robot_file))
    torque = [j.torque_noise_nm for j in found.joints]
    if any(t is None for t in torque):
        raise PlanError(log, "holds no motor torque to measure its noise from: plan with"
                             " --torque-noise instead of --like")  # fmt: skip
    rate = next(s.rate_hz for s in found.signals if s.signal is Signal.LINK_ANGLE)
    noise = Noise(deflection_std_rad=tuple(j.deflection_noise_rad for j in found.joints),
                  torque_std_nm=tuple(float(t) for t in torque if t is not None))  # fmt: skip
    return noise, rate


def _finite(value: float) -> float | None:
    return value if math.isfinite(value) else None


@dataclass(frozen=True)
class PlanFile:
    """A plan.json read back: the reference and each joint's predicted σ of E [N·m/rad]."""

    reference: Plan
    predicted_std: dict[str, float]


def read_plan(path: Path) -> PlanFile:
    """A plan.json (PlanError naming ``path`` where it is not one)."""
    from hgcli.plan.reference import JointReference, Sine

    try:
        data = json.loads(path.read_text())
        if data.get("plan_version") != PLAN_VERSION:
            raise ValueError(f"plan_version {data.get('plan_version')!r}")
        joints = tuple(
            JointReference(str(j["name"]), float(j["reference"]["offset_rad"]),
                           tuple(Sine(float(s["frequency_hz"]), float(s["amplitude_rad"]),
                                      float(s["phase_rad"])) for s in j["reference"]["sines"]))
            for j in data["joints"])  # fmt: skip
        predicted = {str(j["name"]): float(j["predicted"]["stiffness_std"]) for j in data["joints"]}
        return PlanFile(Plan(float(data["duration_s"]), float(data["ramp_s"]), joints), predicted)
    except FileNotFoundError:
        raise PlanError(path, "no such plan file") from None
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as err:
        raise PlanError(path, f"not an hgobs plan (version {PLAN_VERSION}): {err}") from None


def plan_csv(planned: Planned) -> str:
    """plan.csv: time and each joint's position, velocity, acceleration at the log's rate."""
    m = planned.design.motion
    acceleration = m.link_acceleration
    quantities = ("position_rad", "velocity_rad_per_s", "acceleration_rad_per_s2")
    header = ["time_s", *(f"{n}_{what}" for n in planned.names for what in quantities)]
    columns = [m.t_s[:, None], *(np.stack([m.link_rad[:, j], m.link_rate[:, j],
                                          acceleration[:, j]], axis=1)
                                 for j in range(len(planned.names)))]  # fmt: skip
    out = io.StringIO()
    np.savetxt(out, np.hstack(columns), fmt="%.17g", delimiter=",",
               header=",".join(header), comments="")  # fmt: skip
    return out.getvalue()


TRAJECTORY_TOPIC = "/joint_trajectory"
TRAJECTORY_TYPE = "trajectory_msgs/msg/JointTrajectory"


def write_trajectory(planned: Planned, path: Path) -> None:
    """plan.mcap: the planned motion as one ``trajectory_msgs/msg/JointTrajectory`` on
    :data:`TRAJECTORY_TOPIC` (CDR, rosbag2's layout), a point per sample of the log's
    rate with positions, velocities and accelerations, so a ROS 2 controller (a
    joint_trajectory_controller's action or topic) can play it."""
    from mcap.writer import CompressionType, Writer
    from rosbags.typesys import Stores, get_typestore

    from hgcli import __version__
    from hgcli.util.atomic import atomic_output

    store = get_typestore(Stores.ROS2_HUMBLE)
    types = store.types
    m = planned.design.motion
    acceleration = m.link_acceleration
    empty = np.zeros(0)
    points = []
    point, duration_of = (types["trajectory_msgs/msg/JointTrajectoryPoint"],
                          types["builtin_interfaces/msg/Duration"])  # fmt: skip
    for k, t in enumerate(m.t_s):
        ns = round(float(t) * 1e9)
        duration = duration_of(sec=ns // 10**9, nanosec=ns % 10**9)
        points.append(point(positions=m.link_rad[k].copy(), velocities=m.link_rate[k].copy(),
                            accelerations=acceleration[k].copy(), effort=empty,
                            time_from_start=duration))  # fmt: skip
    stamp = types["builtin_interfaces/msg/Time"](sec=0, nanosec=0)
    header = types["std_msgs/msg/Header"](stamp=stamp, frame_id="")
    message = types[TRAJECTORY_TYPE](header=header, joint_names=list(planned.names), points=points)
    data = bytes(store.serialize_cdr(message, TRAJECTORY_TYPE))
    schema_text, _ = store.generate_msgdef(TRAJECTORY_TYPE, ros_version=2)
    with atomic_output(path) as handle:
        writer = Writer(handle, compression=CompressionType.ZSTD)
        writer.start(profile="ros2", library=f"hgobs {__version__} plan")
        schema = writer.register_schema(TRAJECTORY_TYPE, "ros2msg", schema_text.encode())
        channel = writer.register_channel(TRAJECTORY_TOPIC, "cdr", schema)
        writer.add_message(channel, 0, data, 0, 1)
        writer.finish()  # type: ignore[no-untyped-call]


def plan_paths(out_dir: Path) -> dict[str, Path]:
    """What ``hgobs plan --out`` writes, as :func:`hgcli.app.outputs.check_outputs` takes
    outputs (option → path)."""
    return {f"--out ({name})": out_dir / name for name in ("plan.json", "plan.csv", "plan.mcap")}


def write_plan(planned: Planned, out_dir: Path) -> tuple[Path, ...]:
    """Write :func:`plan_paths` (each atomically; checked beforehand by the caller)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = tuple(plan_paths(out_dir).values())
    write_text(paths[0], json.dumps(plan_json(planned), indent=2) + "\n")
    write_text(paths[1], plan_csv(planned))
    write_trajectory(planned, paths[2])
    return paths


PLAN_MISMATCH = 2.0  # achieved σ over predicted beyond which identify --plan warns


def against_plan(report: Report, predicted: dict[str, float], path: Path) -> Report:
    """``report`` with each joint's predicted σ beside it, and a warning per joint whose
    achieved σ is over :data:`PLAN_MISMATCH` times the prediction."""
    values: list[float | None] = []
    warnings = list(report.warnings)
    for estimate in report.result.joints:
        planned = predicted.get(estimate.name)
        values.append(planned if estimate.identified else None)
        achieved = estimate.stiffness_std
        if planned is None:
            warnings.append(f"{estimate.name}: not in the plan {path}")
        elif achieved is not None and achieved > PLAN_MISMATCH * planned:
            warnings.append(
                f"{estimate.name}: σ of E {achieved:.3g} N·m/rad is {achieved / planned:.1f}"
                f" times what the plan {path} predicted ({planned:.3g}): the robot did not"
                " follow the plan, or the noise is worse than planned")  # fmt: skip
    return replace(report, predicted_stiffness_std=tuple(values), warnings=tuple(warnings))
