"""The message type of a connection, from the definition the log stores, and its fields.

A log says what its messages are: an MCAP schema (``ros2msg``, ``ros1msg`` or
``ros2idl``), a ROS 1 connection header's ``message_definition``, a rosbag2
``message_definitions`` row. That text is parsed with rosbags' typesys; types
it refers to but does not define (and connections without a definition) come
from rosbags' standard typestore for the encoding (ROS 2 Humble, ROS 1
Noetic). The result is a plain table of field definitions that the decoder of
:mod:`hgcli.logs.messages` walks; nothing here reads payloads.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from hgcli.logs.container import Connection

# rosbags' Nodetype values (rosbags.typesys.base.Nodetype): BASE, NAME, ARRAY, SEQUENCE
BASE, NAME, ARRAY, SEQUENCE = 1, 2, 3, 4

# Primitive ROS types as NumPy type codes (without byte order) and their sizes [bytes].
PRIMITIVES: dict[str, str] = {
    "bool": "u1", "byte": "u1", "char": "u1", "octet": "u1", "int8": "i1", "uint8": "u1",
    "int16": "i2", "uint16": "u2", "int32": "i4", "uint32": "u4", "int64": "i8",
    "uint64": "u8", "float32": "f4", "float64": "f8",
}  # fmt: skip

JOINT_STATE = "sensor_msgs/msg/JointState"
DYNAMIC_JOINT_STATE = "control_msgs/msg/DynamicJointState"
HEADER = "std_msgs/msg/Header"
# Name arrays a type carries itself: entries are matched to joints by them.
OWN_NAMES = {JOINT_STATE: "name", DYNAMIC_JOINT_STATE: "joint_names"}

FieldDesc = Any  # rosbags' (nodetype, details) tuple
FieldDefs = Mapping[str, list[tuple[str, FieldDesc]]]
_STANDARD = {"cdr": "ros2_humble", "ros1": "ros1_noetic"}


class MessageTypeError(ValueError):
    """A type or definition hgobs cannot decode (the message says why)."""


def normalized(msgtype: str) -> str:
    """``pkg/msg/Name`` for ``pkg/Name`` (ROS 1 spelling) or ``pkg/msg/Name``."""
    parts = msgtype.split("/")
    return f"{parts[0]}/msg/{parts[1]}" if len(parts) == 2 else msgtype


@dataclass(frozen=True)
class MessageType:
    """A connection's message type: its name and every field definition it needs."""

    name: str
    fields: FieldDefs  # type name -> [(field name, rosbags field description)]
    from_log: bool  # False: the standard typestore's definition (the log stores none)

    def top(self) -> list[tuple[str, FieldDesc]]:
        return self.fields[self.name]

    def has_header(self) -> bool:
        return any(n == "header" and d == (NAME, HEADER) for n, d in self.top())

    def describe(self, typename: str | None = None) -> str:
        """'a (float64[7]), b (string), ...' for a type's fields."""
        return ", ".join(f"{n} ({spelled(d)})" for n, d in self.fields[typename or self.name])

    def resolve(self, path: str) -> tuple[str, FieldDesc] | None:
        """(parent type, description) of a dotted field path; None if it is not a field.
        A path may step into nested messages, not into arrays of them."""
        typename: str = self.name
        desc: FieldDesc = None
        for i, part in enumerate(path.split(".")):
            if i:
                if desc is None or desc[0] != NAME:
                    return None
                typename = str(desc[1])
            found = dict(self.fields.get(typename, [])).get(part)
            if found is None:
                return None
            desc = found
        return typename, desc


def spelled(desc: FieldDesc) -> str:
    """A field description as the .msg syntax writes it (float64[7], string[], Pose)."""
    kind, detail = desc
    if kind == BASE:
        return str(detail[0])
    if kind == NAME:
        return str(detail)
    inner, size = detail
    return f"{spelled(inner)}[{size if kind == ARRAY else ''}]"


def is_numeric(desc: FieldDesc) -> bool:
    """A number or a fixed or variable array of numbers."""
    kind, detail = desc
    if kind == BASE:
        return detail[0] in PRIMITIVES
    if kind in (ARRAY, SEQUENCE):
        return bool(detail[0][0] == BASE and detail[0][1][0] in PRIMITIVES)
    return False


def is_string_array(desc: FieldDesc) -> bool:
    kind, detail = desc
    return kind in (ARRAY, SEQUENCE) and detail[0][0] == BASE and detail[0][1][0] == "string"


def standard_md5(typename: str) -> str:
    """The MD5 sum ROS 1 gives the standard (Noetic) definition of ``typename`` ("" if
    rosbags does not know it). ROS 1 types are equal when their sums are: old bags spell
    the header ``roslib/Header`` where newer ones say ``std_msgs/Header``."""
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS1_NOETIC)
    if typename not in store.fielddefs:
        return ""
    return str(store.generate_msgdef(typename)[1])


def parse_definition(conn: Connection, name: str) -> dict[str, Any]:
    """rosbags' types from the definition ``conn`` stores (``ros2idl`` or .msg text, with
    ``name`` the type it defines); raises :class:`MessageTypeError`."""
    from rosbags.typesys import TypesysError, get_types_from_idl, get_types_from_msg

    try:
        if conn.definition_format == "ros2idl":
            return dict(get_types_from_idl(conn.definition))
        return dict(get_types_from_msg(conn.definition, name))
    except TypesysError as err:
        raise MessageTypeError(f"stored definition of {name} does not parse: {err}") from err


def message_type(conn: Connection) -> MessageType:
    """The type of ``conn``'s messages (raises :class:`MessageTypeError` when none is known)."""
    from rosbags.typesys import Stores, get_typestore

    if not conn.msgtype:
        raise MessageTypeError("has no schema, so its message type is unknown")
    name = normalized(conn.msgtype)
    standard = _STANDARD.get(conn.encoding)
    if standard is None:
        raise MessageTypeError(f"message encoding {conn.encoding!r} is not cdr or ros1")
    defs: dict[str, list[tuple[str, FieldDesc]]] = {}
    text = conn.definition.strip()
    store = get_typestore(Stores(standard))
    if text and conn.encoding == "ros1" and conn.md5 and conn.md5 == standard_md5(name):
        text = ""  # the standard type (its MD5 sum): an old spelling of its definition
    if text:
        defs = {normalized(k): list(v[1]) for k, v in parse_definition(conn, name).items()}
    known = store.fielddefs
    pending, seen = [name], set()
    while pending:  # every type reached from the top one, from the log or the standard store
        typename = pending.pop()
        if typename in seen:
            continue
        seen.add(typename)
        if typename not in defs:
            if typename not in known:
                where = "the log's definition" if text else "the log (no definition stored)"
                raise MessageTypeError(
                    f"type {typename} is defined neither in {where} nor in rosbags'"
                    f" {standard} typestore"
                )
            defs[typename] = list(known[typename][1])
        pending += [t for _, d in defs[typename] for t in _named(d)]
    return MessageType(name, defs, bool(conn.definition.strip()))


def _named(desc: FieldDesc) -> list[str]:
    kind, detail = desc
    if kind == NAME:
        return [normalized(detail)]
    if kind in (ARRAY, SEQUENCE):
        return _named(detail[0])
    return []
