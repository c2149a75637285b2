"""A draft robot file from a URDF and/or a log (``hgobs robot init``).

Joints come from the URDF's movable joints (in its order) or else from the log's
name arrays (JointState ``name``, DynamicJointState ``joint_names``). For each
signal the log is searched for candidates, ranked by type and field name:

* JointState: ``position`` is a link or motor angle (a topic or entries named like
  motors: motor), ``effort`` a motor torque (or, on a topic named like torque
  sensors, the joint torque sensors);
* DynamicJointState: the interfaces ``position``, ``motor_position``, ``effort``,
  ``joint_torque`` and their usual spellings;
* any other type: numeric arrays with one entry per joint, by field name (``q``,
  ``theta``, ``tau_m``, ``tau_j``, ...).

The best candidate of each signal is written as the setting, the others as comments;
a signal without a candidate is a comment saying what its absence means. The draft
passes validation as written; what only the user can know (gear ratios, torque
constants, rotor inertias, the base's gravity) is commented with what to check.
"""

from __future__ import annotations

import json
import os
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hgcli.errors import HgobsError, LogError, UsageError
from hgcli.identify.plausibility import GEARED, MIN_CORRELATION, MotionRatio
from hgcli.logs.containers.base import Connection, RawBatch, Scan
from hgcli.logs.contract import Signal, Source
from hgcli.logs.decode.jointstate import MalformedMessageError
from hgcli.logs.decode.messages import Walk, walk
from hgcli.logs.decode.msgtypes import (
    DYNAMIC_JOINT_STATE,
    JOINT_STATE,
    DefinitionRefusedError,
    MessageTypeError,
    message_type,
    normalized,
)
from hgcli.logs.reader import open_log
from hgcli.robot.urdf import movable_joints
from hgcli.util.text import printable

# Field (or interface) names per signal, best first; matched case-insensitively.
_NAMES: dict[Signal, tuple[str, ...]] = {
    Signal.LINK_ANGLE: ("q", "position", "link_position", "joint_position", "link_angle",
                        "measured_position", "q_link"),
    Signal.MOTOR_ANGLE: ("theta", "motor_position", "motor_angle", "rotor_position",
                         "q_motor", "position_motor"),
    Signal.MOTOR_TORQUE: ("tau_m", "motor_torque", "effort", "motor_effort", "torque",
                          "current", "motor_current", "tau"),
    Signal.SPRING_TORQUE: ("tau_j", "joint_torque", "torque_sensor", "spring_torque",
                           "measured_torque", "tau_s"),
}  # fmt: skip
_WHAT = {
    Signal.LINK_ANGLE: "link angles q [rad]",
    Signal.MOTOR_ANGLE: "motor angles θ [rad], link side (rotor side: set gear_ratio per joint)",
    Signal.MOTOR_TORQUE: "motor torques u [N·m], link side (rotor torque or current [A]:"
    " set gear_ratio, torque_constant per joint)",
    Signal.SPRING_TORQUE: "joint torque sensors [N·m], the torque the joint applies to the link",
}
_ABSENT = {
    Signal.LINK_ANGLE: "required: hgobs cannot run without it",
    Signal.MOTOR_ANGLE: "required: hgobs cannot run without it",
    Signal.MOTOR_TORQUE: "without it only the link side (needs the URDF) gives a stiffness",
    Signal.SPRING_TORQUE: "optional: with sensors, a third relation checks the others",
}
_MOTORISH = re.compile(r"motor|drive|actuator|rotor", re.IGNORECASE)
_SENSORISH = re.compile(r"torque|tau|sensor|wrench", re.IGNORECASE)


@dataclass(frozen=True)
class Candidate:
    """One place a signal could come from."""

    topic: str
    msgtype: str
    field: str
    names: tuple[str, ...] | None  # the entries' names, None: unnamed
    rank: int  # lower is likelier

    def line(self, signal: Signal, commented: bool) -> str:
        lead = "# " if commented else ""
        named = f"entries {', '.join(self.names)}" if self.names else "unnamed entries"
        setting = (
            f"{signal.value} = {{ topic = {_quoted(self.topic)}, field = {_quoted(self.field)} }}"
        )
        return f"{lead}{setting}  # {printable(self.msgtype)}; {printable(named)}"


def _quoted(text: str) -> str:
    """A TOML basic string. JSON's escapes are TOML's (quotes, backslashes, C0 controls);
    DEL, C1 controls (U+009B is a terminal's CSI) and every other character that is not
    printable (a right-to-left override) are escaped too: TOML forbids DEL raw, and the
    draft is read on a terminal."""
    return "".join(
        c if c.isprintable() or c in '"\\' else _escape(c)
        for c in json.dumps(text, ensure_ascii=False)
    )


def _escape(char: str) -> str:
    code = ord(char)
    return f"\\u{code:04X}" if code <= 0xFFFF else f"\\U{code:08X}"


def _key(text: str) -> str:
    """A TOML key: bare where it may be, else quoted."""
    return text if re.fullmatch(r"[A-Za-z0-9_-]+", text) else _quoted(text)


def _first_messages(log: Path) -> tuple[Scan, dict[str, tuple[Connection, bytes]]]:
    """One message per topic (the first read), and the log's connections. Reading stops
    once every known topic has one (a topic first seen later in a file without a summary
    may then be missed: the draft is a start, not an inventory)."""
    scan = Scan(log, "")
    first: dict[str, tuple[Connection, bytes]] = {}
    batch: RawBatch
    for conn, batch in open_log(log, scan, lambda c: True):
        if conn.topic not in first and batch.count:
            first[conn.topic] = (conn, batch.payload(0))
        if all(c.topic in first for c in scan.connections.values()):
            break  # one message of every topic known so far: no need to read the rest
    return scan, first


def _walked(log: Path, conn: Connection, payload: bytes) -> tuple[str, Walk] | None:
    """The first message's fields; None for a type hgobs does not know (left out of the
    draft). A definition beyond the bounds is the log's error, said as identify says it."""
    try:
        mtype = message_type(conn)
        return mtype.name, walk(payload, mtype, conn.encoding == "ros1")
    except DefinitionRefusedError as err:
        raise LogError(log, f"topic {printable(conn.topic)}: {err}") from None
    except (MessageTypeError, MalformedMessageError):
        return None


def _rank(signal: Signal, name: str) -> int | None:
    names = _NAMES[signal]
    lowered = name.lower()
    return names.index(lowered) if lowered in names else None


def _strings(w: Walk, key: tuple[str | int, ...]) -> tuple[str, ...]:
    items = sorted((k[-1], v[2]) for k, v in w.strings.items() if k[:-1] == key)
    return tuple(v for _, v in items)


def candidates(log: Path, joints: int | None) -> tuple[dict[Signal, list[Candidate]], list[str]]:
    """Candidates per signal, best first, and the name arrays found (for the joints)."""
    _, first = _first_messages(log)
    found: dict[Signal, list[Candidate]] = {s: [] for s in Signal}
    name_arrays: list[tuple[str, tuple[str, ...]]] = []
    for topic, (conn, payload) in sorted(first.items()):
        walked = _walked(log, conn, payload)
        if walked is None:
            continue
        typename, w = walked
        if typename == JOINT_STATE:
            names = _strings(w, ("name",))
            _bounded(log, topic, names)
            name_arrays.append((topic, names))
            motorish = bool(_MOTORISH.search(topic)) or all(_MOTORISH.search(n) for n in names)
            sensors = bool(_SENSORISH.search(topic)) and not motorish
            angle = Signal.MOTOR_ANGLE if motorish else Signal.LINK_ANGLE
            found[angle].append(Candidate(topic, typename, "position", names, 5 if sensors else 0))
            if w.numbers[("effort",)][2]:
                torque = Signal.SPRING_TORQUE if sensors else Signal.MOTOR_TORQUE
                rank = 0 if motorish or sensors else 1
                found[torque].append(Candidate(topic, typename, "effort", names, rank))
            continue
        if typename == DYNAMIC_JOINT_STATE:
            joint_names = _strings(w, ("joint_names",))
            _bounded(log, topic, joint_names)
            name_arrays.append((topic, joint_names))
            having: dict[str, list[str]] = {}  # interface -> the joints that have it
            for j, joint in enumerate(joint_names):
                for interface in _strings(w, ("interface_values", j, "interface_names")):
                    having.setdefault(interface, []).append(joint)
            for interface, owners in having.items():
                for signal in Signal:
                    place = _rank(signal, interface)
                    if place is not None:
                        found[signal].append(
                            Candidate(topic, typename, interface, tuple(owners), place)
                        )
            continue
        for key, (_, _, count) in w.numbers.items():
            if any(isinstance(part, int) for part in key) or key[0] == "header":
                continue
            if joints is not None and count != joints:
                continue
            field = ".".join(str(p) for p in key)
            for signal in Signal:
                place = _rank(signal, str(key[-1]))
                if place is not None:
                    found[signal].append(Candidate(topic, normalized(typename), field, None, place))
    for signal in Signal:
        found[signal].sort(key=lambda c: c.rank)
    return found, _joints(found, name_arrays)


def _bounded(log: Path, topic: str, names: tuple[str, ...]) -> None:
    """Refuse a name array no robot has: the draft matches joints to motor entries by
    prefix, pairwise (100 000 names would take minutes), and a robot has tens."""
    from hgcli.robot.urdf import MAX_URDF_JOINTS

    if len(names) > MAX_URDF_JOINTS:
        raise LogError(log, f"topic {printable(topic)} names {len(names)} joints; a draft takes"
                            f" at most {MAX_URDF_JOINTS} (a robot has tens)")  # fmt: skip


def _joints(
    found: dict[Signal, list[Candidate]], name_arrays: list[tuple[str, tuple[str, ...]]]
) -> list[str]:
    """The log's joints: the best link candidate's names that the motor signals carry too
    (as such or as the start of a motor entry: joint1_motor), else every name array's."""
    link = found[Signal.LINK_ANGLE][0].names if found[Signal.LINK_ANGLE] else None
    motor = found[Signal.MOTOR_ANGLE][0].names if found[Signal.MOTOR_ANGLE] else None
    if link and motor:
        both = [n for n in link if any(m == n or m.startswith(n) for m in motor)]
        if both:
            return both
    names: list[str] = []
    for topic, array in name_arrays:
        if not _MOTORISH.search(topic):
            names += [n for n in array if n not in names and not _MOTORISH.search(n)]
    return names


def draft(urdf: Path | None, log: Path | None, written_to: Path | None = None) -> str:
    """The text of a commented draft robot file (raises UsageError without inputs); the
    URDF's path relative to the file ``written_to``, else absolute (printed: its place is
    not known)."""
    if urdf is None and log is None:
        raise UsageError(None, "give --urdf, --log or both")
    name, joints = "robot", tuple[str, ...]()
    if urdf is not None:
        name, joints = movable_joints(urdf)
    found: dict[Signal, list[Candidate]] = {s: [] for s in Signal}
    if log is not None:
        if not log.exists():
            raise UsageError(log, "no such log file or directory")
        found, logged = candidates(log, len(joints) or None)
        if not joints:
            joints = tuple(logged)
            name = log.stem if log.is_file() else log.name
    if not joints:
        raise LogError(log, "no joint names in the log's JointState or DynamicJointState"
                            " messages; give --urdf")  # fmt: skip
    joints = tuple(dict.fromkeys(joints))  # a name twice would be two [joints.x] tables
    # Paths are the user's text: shown escaped, so a newline in one cannot start a TOML line.
    lines = [
        f"# Draft robot file from `hgobs robot init`"
        f"{' --urdf ' + printable(str(urdf)) if urdf else ''}"
        f"{' --log ' + printable(str(log)) if log else ''}.",
        "# Check every line; then `hgobs inspect LOG --robot THIS_FILE` says whether the log fits.",
        f"name = {_quoted(name)}",
    ]
    if urdf is not None:
        where = str(urdf.resolve())
        if written_to is not None:  # as robot files name it: relative to the file's folder
            where = os.path.relpath(urdf.resolve(), written_to.resolve().parent)
        how = (
            "relative to this file"
            if written_to is not None
            else "absolute, or relative to this file"
        )
        lines.append(f"urdf = {_quoted(where)}  # {how}")
    lines += ["# gravity [m/s²] in the URDF's base frame: check it for a wall or ceiling mount",
              "gravity = [0.0, 0.0, -9.81]", "", "[signals]"]  # fmt: skip
    for signal in Signal:
        lines.append(f"# {signal.value}: {_WHAT[signal]}")
        options = found[signal]
        if not options:
            lines.append(f"# {signal.value}: no candidate in the log ({_ABSENT[signal]})")
            continue
        lines += [c.line(signal, i > 0) for i, c in enumerate(options)]
    motors = found[Signal.MOTOR_ANGLE][0].names if found[Signal.MOTOR_ANGLE] else None
    entries = {joint: next((m for m in motors or () if m != joint and m.startswith(joint)),
                           None) for joint in joints}  # fmt: skip
    ratios = _ratios(log, found, entries) if log is not None else {}
    for joint in joints:
        lines += ["", f"[joints.{_key(joint)}]", "# rotor_inertia = 0.0  # J [kg·m²], link side;"
                  " left out, it is estimated"]  # fmt: skip
        entry = entries[joint]
        if entry is not None:
            lines.append(f"motor_name = {_quoted(entry)}  # its entry in the motor signals")
        if entry is not None or joint in ratios:
            lines += _units_lines(ratios.get(joint))
    return "\n".join(lines) + "\n"


_GEAR = "# gear_ratio = 1.0  # N if the motor angle is the rotor's"
_SIGN = "# motor_sign = 1  # -1 if the motor turns against the joint"
_TORQUE = "# torque_constant = 1.0  # N·m/A if the torque is a current"


def _units_lines(found: MotionRatio | None) -> list[str]:
    """gear_ratio and motor_sign: estimated where the motor angle moves N× (or −1×) the
    link angle, else the commented defaults."""
    if found is None or not abs(found.correlation) >= MIN_CORRELATION:
        return [_GEAR, _SIGN, _TORQUE]
    how = (f"estimated from the log: the motor angle moves {found.ratio:+.4g}× the link angle"
           f" (correlation {abs(found.correlation):.3f})")  # fmt: skip
    ratio = abs(found.ratio)
    gear = f"gear_ratio = {ratio:.4g}  # {how}; use the gearbox's exact ratio"
    return [gear if ratio > GEARED else _GEAR, f"motor_sign = -1  # {how}" if found.ratio < 0
            else _SIGN, _TORQUE]  # fmt: skip


def _ratios(
    log: Path, found: dict[Signal, list[Candidate]], entries: dict[str, str | None]
) -> dict[str, MotionRatio]:
    """Per joint, how the best motor-angle candidate moves with the best link-angle one
    over the whole log (the motor entry matched by name, ``entries``); {} when the log has
    no such pair or it cannot be read."""
    from hgcli.identify.plausibility import motion_ratio
    from hgcli.logs.reader import read_signals

    if not found[Signal.LINK_ANGLE] or not found[Signal.MOTOR_ANGLE]:
        return {}
    link, motor = found[Signal.LINK_ANGLE][0], found[Signal.MOTOR_ANGLE][0]
    if link.names is None or motor.names is None:
        return {}
    sources = {Signal.LINK_ANGLE: Source(link.topic, link.field),
               Signal.MOTOR_ANGLE: Source(motor.topic, motor.field)}  # fmt: skip
    try:
        read = read_signals(log, sources).signals
    except HgobsError:
        return {}
    q, theta = read[Signal.LINK_ANGLE], read[Signal.MOTOR_ANGLE]
    out = {}
    for joint, entry in entries.items():
        name = entry if entry is not None else joint
        if q.names is None or theta.names is None or joint not in q.names or name not in (
                theta.names):  # fmt: skip
            continue
        link_rad = q.values[:, q.names.index(joint)]
        motor_rad = np.interp(
            q.stamps_ns, theta.stamps_ns, theta.values[:, theta.names.index(name)]
        )
        keep = np.isfinite(link_rad) & np.isfinite(motor_rad)
        if keep.sum() < 10:
            continue
        centred = link_rad[keep] - link_rad[keep].mean(), motor_rad[keep] - motor_rad[keep].mean()
        out[joint] = motion_ratio(*centred)
    return out
