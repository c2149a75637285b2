"""The message type of a connection, from the definition the log stores, and its fields.

A log says what its messages are: an MCAP schema (``ros2msg``, ``ros1msg`` or
``ros2idl``), a ROS 1 connection header's ``message_definition``, a rosbag2
``message_definitions`` row. That text is parsed with rosbags' typesys; types
it refers to but does not define (and connections without a definition) come
from rosbags' standard typestore for the encoding (ROS 2 Humble, ROS 1
Noetic). The result is a plain table of field definitions that the decoder of
:mod:`hgcli.logs.decode.messages` walks; nothing here reads payloads.

A definition is the log's word, not ours, so it is bounded before anything decodes by
it (docs/security.md): at most ``MAX_DEFINITION_BYTES`` of text and ``MAX_TYPES``
types, no type that includes itself (directly or through others: ROS forbids it, and
a walker would recurse for ever), types nested at most ``MAX_DEPTH`` deep, and no array
of a type that holds no data (its elements cost no payload bytes, so no payload could
bound their count). Every type's smallest encoding [bytes] is computed once
(:func:`minimal_sizes`): a decoder refuses an array before it allocates for it when the
payload is too short to hold its elements.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from dataclasses import field as dataclass_field
from typing import Any

from hgcli.logs.containers.base import Connection
from hgcli.util.text import clipped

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


MAX_DEFINITION_BYTES = 1 << 20  # a real one is a few KB; rosbags' parser is not bounded
MAX_TYPES = 1000  # distinct types one definition may bring
MAX_DEPTH = 32  # types nested inside each other (real messages: under 10)
# Elements of a fixed array of strings or messages: rosbags' code generator writes a line of
# Python per element (a fixed E[2147483647] never finishes generating). Real types: < 100.
MAX_FIXED_ELEMENTS = 1024


class MessageTypeError(ValueError):
    """A type or definition hgobs cannot decode (the message says why)."""


class DefinitionRefusedError(MessageTypeError):
    """A stored definition beyond the bounds: recursive, too deep, too large, or with an
    array no payload can bound. Never a quirk to step over: the log's author must fix it."""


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
    # Smallest encoding of each type [bytes] (minimal_sizes): bounds arrays before a walk.
    sizes: Mapping[str, int] = dataclass_field(default_factory=dict)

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

    size = len(conn.definition.encode("utf-8", errors="replace"))
    if size > MAX_DEFINITION_BYTES:
        raise DefinitionRefusedError(
            f"stored definition of {name} is {size / 2**20:.1f} MiB; over"
            f" {MAX_DEFINITION_BYTES >> 20} MiB is refused"
        )
    try:
        if conn.definition_format == "ros2idl":
            return dict(get_types_from_idl(conn.definition))
        return dict(get_types_from_msg(conn.definition, name))
    except TypesysError as err:
        # rosbags quotes the whole text: the start of its reason says enough
        reason = clipped(" ".join(str(err).split()), 200)
        raise MessageTypeError(f"stored definition of {name} does not parse: {reason}") from None
    except RecursionError:  # its parser recurses per nested construct
        raise DefinitionRefusedError(
            f"stored definition of {name} nests too deep to parse"
        ) from None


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
        if len(seen) > MAX_TYPES:
            raise DefinitionRefusedError(
                f"type {name} uses more than {MAX_TYPES} types; that many are refused"
            )
        pending += [t for _, d in defs[typename] for t in _named(d)]
    sizes = minimal_sizes(defs, name, ros1=conn.encoding == "ros1")
    return MessageType(name, defs, bool(conn.definition.strip()), sizes)


def minimal_sizes(defs: FieldDefs, top: str, ros1: bool) -> dict[str, int]:
    """The smallest encoding [bytes] of ``top`` and every type it uses, alignment aside
    (a lower bound); raises :class:`DefinitionRefusedError` for a type that includes
    itself, nesting deeper than MAX_DEPTH or an array of a type that holds no data.

    Iterative (an explicit stack), so a hostile chain of types costs no recursion. An
    empty type is one uint8 in CDR (``structure_needs_at_least_one_member``, as rosbags
    and the ROS 2 IDL have it) and nothing in ROS 1."""
    sizes: dict[str, int] = {}
    path: list[str] = []  # the types being sized, outermost first
    stack: list[tuple[str, bool]] = [(top, False)]
    while stack:
        typename, done = stack.pop()
        if done:
            path.pop()
            sizes[typename] = _size_of(defs, typename, sizes, ros1)
            continue
        if typename in sizes:
            continue
        if typename in path:
            cycle = " → ".join([*path[path.index(typename) :], typename])
            raise DefinitionRefusedError(f"type {typename} includes itself ({cycle})")
        if typename not in defs:
            raise MessageTypeError(f"type {typename} is not defined")
        if len(path) >= MAX_DEPTH:
            raise DefinitionRefusedError(
                f"type {top} nests types more than {MAX_DEPTH} deep (at {typename});"
                " deeper ones are refused"
            )
        path.append(typename)
        stack.append((typename, True))
        stack += [(t, False) for _, d in defs[typename] for t in _named(d)]
    return sizes


def _size_of(defs: FieldDefs, typename: str, sizes: Mapping[str, int], ros1: bool) -> int:
    total = 0
    for name, desc in defs[typename]:
        kind, detail = desc
        if kind in (ARRAY, SEQUENCE):
            inner = element_size(detail[0], sizes)
            if inner == 0:
                raise DefinitionRefusedError(
                    f"field {name} of {typename} is an array of {spelled(detail[0])}, a type"
                    " that holds no data: no payload bounds its length"
                )
            numbers = detail[0][0] == BASE and detail[0][1][0] in PRIMITIVES
            if kind == ARRAY and not numbers and int(detail[1]) > MAX_FIXED_ELEMENTS:
                raise DefinitionRefusedError(
                    f"field {name} of {typename} is a fixed array of {detail[1]}"
                    f" {spelled(detail[0])}; more than {MAX_FIXED_ELEMENTS} are refused"
                )
            total += 4 if kind == SEQUENCE else inner * int(detail[1])
        else:
            total += element_size(desc, sizes)
    return total if defs[typename] or ros1 else 1


def element_size(desc: FieldDesc, sizes: Mapping[str, int]) -> int:
    """The smallest encoding [bytes] of one value of ``desc`` (``sizes``: each type's)."""
    kind, detail = desc
    if kind == NAME:
        return sizes[normalized(detail)]
    if kind == BASE:
        if detail[0] == "string":
            return 4  # its length; CDR's NUL comes with a non-empty count
        return int(PRIMITIVES.get(detail[0], "x1")[1])
    inner = element_size(detail[0], sizes)  # a nested array (IDL)
    return 4 if kind == SEQUENCE else inner * int(detail[1])


def _named(desc: FieldDesc) -> list[str]:
    kind, detail = desc
    if kind == NAME:
        return [normalized(detail)]
    if kind in (ARRAY, SEQUENCE):
        return _named(detail[0])
    return []
