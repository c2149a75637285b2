"""The robot description file (TOML); schema in docs/robot-file.md.

    name = "planar2"
    urdf = "planar2.urdf"        # optional, relative to this file
    [joints.joint1]
    rotor_inertia = 0.8          # J [kg·m²], reflected to the link side; optional
    [joints.joint2]
    rotor_inertia = 0.3
    [signals]                    # optional: any field of any message type
    link_angle = { topic = "/robot_state", field = "q" }
    [topics]                     # optional; defaults shown (JointState topics)
    link = "/joint_states"
    motor = "/motor_states"
    spring_torque = "/joint_torques"  # optional: joint torque sensors (effort [N·m])
    time_source = "header"       # or "log"
    [observer]                   # optional
    epsilon_s = 0.005            # high gain ε [s]; default: chosen from the data
    torque_hold = "auto"         # or "zoh" (a held command), "foh" (a sampled torque)

Joint order is the file's order. Unknown keys are errors (they are usually typos).
"""

from __future__ import annotations

import math
import os
import sys
from dataclasses import dataclass, field, replace
from enum import Enum
from pathlib import Path
from typing import Any

from hgcli.errors import RobotFileError
from hgcli.identify.settings import TorqueHold
from hgcli.logs.contract import Signal, Source, TimeSource, TopicContract
from hgcli.robot import urdf as urdf_file
from hgcli.util.files import regular_file
from hgcli.util.text import printable

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib  # type: ignore[import-not-found]


@dataclass(frozen=True)
class MotorUnits:
    """How one joint's motor signals are logged, when not on the link side already.

    Link-side motor angle = ``sign`` · angle / ``gear_ratio``; link-side motor torque =
    ``sign`` · ``gear_ratio`` · effort, times ``torque_constant`` [N·m/A] when the effort
    is a current [A] (else it is the rotor's torque [N·m]).
    """

    gear_ratio: float = 1.0
    sign: int = 1
    torque_constant: float | None = None

    @property
    def on_link_side(self) -> bool:
        return self == MotorUnits()


@dataclass(frozen=True)
class JointSpec:
    """One joint: its name in the log, if known its rotor inertia J [kg·m²], and where
    its motor signals are (the motor topic's entry ``motor_name``, in ``units``)."""

    name: str
    rotor_inertia: float | None = None
    motor_name: str | None = None  # default: the joint's own name
    units: MotorUnits = field(default_factory=MotorUnits)

    @property
    def motor_entry(self) -> str:
        return self.motor_name or self.name


class RobotOrigin(Enum):
    """Where the robot description came from; the value is the JSON's ``robot_source``."""

    OPTION = "option"  # --robot (or a batch manifest's robot column)
    BESIDE_LOG = "beside-log"  # robot.toml found beside the log (or inside its bag folder)
    LOG = "log"  # no robot file: the joints are the names the log's topics share

    @property
    def joints_from(self) -> str:
        """Where the joints were named, for people."""
        return "the log's topics" if self is RobotOrigin.LOG else "the robot file"


@dataclass(frozen=True)
class Robot:
    """A robot description: a parsed robot file, or (``origin`` LOG, ``path`` None) the
    joints the log names, with nothing else known."""

    name: str
    path: Path | None
    joints: tuple[JointSpec, ...]
    urdf: Path | None = None
    topics: TopicContract = field(default_factory=TopicContract)
    epsilon_s: float | None = None
    torque_hold: TorqueHold = TorqueHold.AUTO
    gravity_mps2: tuple[float, float, float] = (0.0, 0.0, -9.81)  # in the URDF's base frame
    origin: RobotOrigin = RobotOrigin.OPTION

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(j.name for j in self.joints)

    @property
    def description(self) -> str:
        """Which description this is, for people: the file, and how it was found."""
        if self.origin is RobotOrigin.LOG or self.path is None:
            return "no robot file: the joints the log's topics share"
        found = ", found beside the log" if self.origin is RobotOrigin.BESIDE_LOG else ""
        return f"robot file {self.path}{found}"

    @property
    def rotor_inertia(self) -> tuple[float | None, ...]:
        return tuple(j.rotor_inertia for j in self.joints)


_TOP_KEYS = {"name", "urdf", "gravity", "joints", "signals", "topics", "observer"}
_SIGNAL_KEYS = {"topic", "field", "names"}
# [topics] keys that say where a signal is, as [signals] would
_SAME_AS = {Signal.LINK_ANGLE: "link", Signal.MOTOR_ANGLE: "motor",
            Signal.SPRING_TORQUE: "spring_torque"}  # fmt: skip
_JOINT_KEYS = {"rotor_inertia", "motor_name", "gear_ratio", "motor_sign", "torque_constant"}
_TOPIC_KEYS = {"link", "motor", "spring_torque", "time_source"}
_OBSERVER_KEYS = {"epsilon_s", "torque_hold"}


def _table(value: Any, where: str, path: Path) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise RobotFileError(path, f"{where} must be a table")
    return value


def _check_keys(table: dict[str, Any], allowed: set[str], where: str, path: Path) -> None:
    unknown = sorted(set(table) - allowed)
    if unknown:
        raise RobotFileError(
            path,
            f"unknown key {', '.join(unknown)} in {where} (allowed: {', '.join(sorted(allowed))})",
        )


MAX_ROBOT_FILE_BYTES = 1 << 20  # a robot file is a page of TOML


def _finite(value: Any, where: str, path: Path, what: str = "a number") -> float:
    """A finite number (an int of hundreds of digits, NaN and ±inf are refused)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise RobotFileError(path, f"{where} must be {what}, not {_shown(value)}")
    try:
        number = float(value)
    except OverflowError:
        raise RobotFileError(path, f"{where} is too large: {_shown(value)}") from None
    if not math.isfinite(number):
        raise RobotFileError(path, f"{where} must be finite, not {_shown(value)}")
    return number


def _positive(value: Any, where: str, path: Path) -> float:
    number = _finite(value, where, path, "a positive number")
    if not number > 0:
        raise RobotFileError(path, f"{where} must be a positive number, not {_shown(value)}")
    return number


def _shown(value: Any, limit: int = 40) -> str:
    """``repr(value)``, cut to ``limit`` characters (a 400-digit number is not shown whole)."""
    text = repr(value)
    return text if len(text) <= limit else f"{text[: limit - 3]}..."


def _string(value: Any, where: str, path: Path) -> str:
    if not isinstance(value, str) or not value:
        raise RobotFileError(path, f"{where} must be a non-empty string, not {value!r}")
    return value


def _choice(value: Any, enum: type[TorqueHold] | type[TimeSource], where: str, path: Path) -> Any:
    options = [m.value for m in enum]
    if value not in options:
        raise RobotFileError(path, f"{where} must be one of {', '.join(options)}, not {value!r}")
    return enum(value)


def _signals(raw: Any, topics_raw: dict[str, Any], path: Path) -> tuple[tuple[Signal, Source], ...]:
    """The [signals] table: per signal {topic, field, names?}."""
    table = _table(raw, "[signals]", path)
    _check_keys(table, {s.value for s in Signal}, "[signals]", path)
    out = []
    for key, spec in table.items():
        signal = Signal(key)
        where = f"[signals] {key}"
        spec = _table(spec, where, path)
        _check_keys(spec, _SIGNAL_KEYS, where, path)
        for needed in ("topic", "field"):
            if needed not in spec:
                raise RobotFileError(path, f'{where} needs {needed} = "..."')
        same = _SAME_AS.get(signal)
        if same in topics_raw:
            raise RobotFileError(
                path, f"{where} and [topics] {same} both say where it is; keep one"
            )
        names = spec.get("names")
        field_ = _string(spec["field"], f"{where} field", path)
        if any(not part for part in field_.split(".")):
            raise RobotFileError(path, f"{where} field {field_!r} is not a dotted field path")
        out.append((signal, Source(
            _string(spec["topic"], f"{where} topic", path), field_,
            None if names is None else _string(names, f"{where} names", path),
        )))  # fmt: skip
    return tuple(out)


def load_robot(path: Path, origin: RobotOrigin = RobotOrigin.OPTION) -> Robot:
    """Parse and validate a robot file; every problem is a one-line RobotFileError."""
    path = Path(path)
    if not os.path.lexists(path):
        raise RobotFileError(path, "no such robot file")
    regular_file(path, RobotFileError, "a robot file", MAX_ROBOT_FILE_BYTES)
    try:
        text = path.read_text(encoding="utf-8")
        raw = tomllib.loads(text)
    except UnicodeDecodeError as err:
        raise RobotFileError(path, "is not UTF-8 text") from err
    except tomllib.TOMLDecodeError as err:
        if "<robot" in text[:4096] and text.lstrip("\ufeff \t\r\n").startswith("<"):
            raise RobotFileError(path, "is a URDF, not a robot file; `hgobs robot init --urdf"
                                       f" {printable(str(path))} > robot.toml` drafts one that"
                                       " names it") from None  # fmt: skip
        raise RobotFileError(path, f"malformed TOML: {err}") from err
    _check_keys(raw, _TOP_KEYS, "the top level", path)
    if "name" not in raw:
        raise RobotFileError(path, 'missing "name" (the robot\'s name)')
    name = _string(raw["name"], "name", path)
    if "joints" not in raw:
        raise RobotFileError(path, "missing [joints.<name>] tables: the robot has no joints")
    joint_tables = _table(raw["joints"], "joints", path)
    if not joint_tables:
        raise RobotFileError(path, "[joints] is empty: the robot has no joints")
    joints = []
    for joint_name, spec in joint_tables.items():
        where = f"[joints.{joint_name}]"
        spec = _table(spec, where, path)
        _check_keys(spec, _JOINT_KEYS, where, path)
        inertia = spec.get("rotor_inertia")
        sign = spec.get("motor_sign", 1)
        if sign not in (1, -1) or isinstance(sign, bool):
            raise RobotFileError(path, f"{where} motor_sign must be 1 or -1, not {_shown(sign)}")
        constant = spec.get("torque_constant")
        joints.append(
            JointSpec(
                joint_name,
                None if inertia is None else _positive(inertia, f"{where} rotor_inertia", path),
                None
                if "motor_name" not in spec
                else _string(spec["motor_name"], f"{where} motor_name", path),
                MotorUnits(
                    _positive(spec.get("gear_ratio", 1.0), f"{where} gear_ratio", path),
                    int(sign),
                    None
                    if constant is None
                    else _positive(constant, f"{where} torque_constant", path),
                ),
            )
        )
    urdf = None
    if "urdf" in raw:
        given = path.parent / _string(raw["urdf"], "urdf", path)
        urdf = Path(os.path.realpath(given))  # never raises, unlike resolve() on a loop
        try:
            regular_file(given, RobotFileError, "a URDF")  # its size: urdf_file.check, of itself
        except RobotFileError as err:  # said of the key that names it
            raise RobotFileError(path, f"urdf {_shown(raw['urdf'])} {err.problem}"
                                       f" (looked for {urdf})") from None  # fmt: skip
        urdf_file.check(urdf)
    gravity = raw.get("gravity", [0.0, 0.0, -9.81])
    if not isinstance(gravity, list) or len(gravity) != 3:
        raise RobotFileError(path, f"gravity must be 3 numbers [m/s²], not {_shown(gravity)}")
    gravity = [_finite(g, "gravity [m/s²]", path) for g in gravity]
    topics_raw = _table(raw.get("topics", {}), "[topics]", path)
    _check_keys(topics_raw, _TOPIC_KEYS, "[topics]", path)
    defaults = TopicContract()
    topics = TopicContract(
        link=_string(topics_raw.get("link", defaults.link), "[topics] link", path),
        motor=_string(topics_raw.get("motor", defaults.motor), "[topics] motor", path),
        spring=(
            None
            if "spring_torque" not in topics_raw
            else _string(topics_raw["spring_torque"], "[topics] spring_torque", path)
        ),
        time_source=_choice(
            topics_raw.get("time_source", defaults.time_source.value),
            TimeSource, "[topics] time_source", path,
        ),
    )  # fmt: skip
    topics = replace(topics, signals=_signals(raw.get("signals", {}), topics_raw, path))
    observer = _table(raw.get("observer", {}), "[observer]", path)
    _check_keys(observer, _OBSERVER_KEYS, "[observer]", path)
    epsilon = observer.get("epsilon_s")
    return Robot(
        name=name,
        path=path,
        joints=tuple(joints),
        urdf=urdf,
        topics=topics,
        epsilon_s=None if epsilon is None else _positive(epsilon, "[observer] epsilon_s", path),
        torque_hold=_choice(
            observer.get("torque_hold", TorqueHold.AUTO.value),
            TorqueHold,
            "[observer] torque_hold",
            path,
        ),
        gravity_mps2=(float(gravity[0]), float(gravity[1]), float(gravity[2])),
        origin=origin,
    )


def robot_toml(
    name: str,
    joints: tuple[JointSpec, ...],
    urdf: str | None = None,
    torque_hold: TorqueHold | None = None,
    spring_topic: str | None = None,
    signals: tuple[tuple[Signal, Source], ...] = (),
) -> str:
    """The text of a robot file (written by ``hgobs simulate``)."""
    lines = [f'name = "{name}"']
    if urdf:
        lines.append(f'urdf = "{urdf}"')
    if signals:
        lines += ["", "[signals]"]
        for signal, source in signals:
            names = f', names = "{source.names}"' if source.names else ""
            lines.append(
                f'{signal.value} = {{ topic = "{source.topic}", field = "{source.field}"{names} }}'
            )
    if spring_topic is not None:
        lines += ["", "[topics]", f'spring_torque = "{spring_topic}"  # joint torque sensors']
    if torque_hold is not None:
        lines += ["", "[observer]", f'torque_hold = "{torque_hold.value}"']
    for joint in joints:
        lines += ["", f"[joints.{joint.name}]"]
        if joint.rotor_inertia is not None:
            lines.append(f"rotor_inertia = {joint.rotor_inertia!r}  # kg*m^2, link side")
        if joint.motor_name is not None:
            lines.append(f'motor_name = "{joint.motor_name}"  # its entry on the motor topic')
        units = joint.units
        if not units.on_link_side:
            lines.append(f"gear_ratio = {units.gear_ratio!r}  # motor angle is the rotor's")
            lines.append(f"motor_sign = {units.sign}")
        if units.torque_constant is not None:
            lines.append(f"torque_constant = {units.torque_constant!r}  # N*m/A: effort is A")
    return "\n".join(lines) + "\n"
