"""Which decoder fits a connection: check its stored definition against the standard one.

The fast decoder (:mod:`hgcli.logs.decode.jointstate`) knows the standard
sensor_msgs/JointState layout. A connection whose stored definition (MCAP
schema, rosbag2 message_definitions, ROS 1 connection header) parses (rosbags
typesys) to the same fields as the standard ROS 2 Humble or ROS 1 Noetic type
uses it; a different stored definition is decoded message by message with
rosbags from that definition; no stored definition falls back to the standard
type, and says so.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from hgcli.logs.containers.base import Connection, RawBatch
from hgcli.logs.decode.jointstate import (
    Encoding,
    JointStateBlock,
    MalformedMessageError,
    decode,
)
from hgcli.logs.decode.msgtypes import FieldDefs, MessageTypeError, message_type
from hgcli.logs.decode.ros2_msgs import joint_state_schema

JOINT_STATE_TYPES = {"sensor_msgs/msg/JointState", "sensor_msgs/JointState"}
_STANDARD = {Encoding.CDR: "ros2_humble", Encoding.ROS1: "ros1_noetic"}
_ENCODINGS = {"cdr": Encoding.CDR, "ros1": Encoding.ROS1, "json": Encoding.JSON}
TYPENAME = "sensor_msgs/msg/JointState"
# ROS 1's MD5 sum of the standard JointState (rosbags computes the same, tested), kept
# here so that reading a ROS 1 bag needs no typestore (its import is 65 ms of `inspect`).
JOINT_STATE_MD5 = "3066dcd76a6cfaef579bd0f34173e9fd"


def is_joint_state(conn: Connection) -> bool:
    return conn.msgtype in JOINT_STATE_TYPES


def encoding_of(conn: Connection) -> Encoding | None:
    return _ENCODINGS.get(conn.encoding)


@dataclass(frozen=True)
class Decoder:
    """How to decode one connection's JointState messages, and what the user should know."""

    encoding: Encoding
    note: str  # "" when the stored definition is the standard one
    custom: Callable[[bytes], Any] | None = None  # per-message deserializer for others

    def decode(self, batch: RawBatch) -> list[JointStateBlock]:
        if self.custom is None:
            return decode(batch, self.encoding)
        return _decode_custom(batch, self.custom)


def decoder_for(conn: Connection) -> Decoder:
    """The decoder for a JointState connection (raises MalformedMessageError if none fits)."""
    encoding = encoding_of(conn)
    if encoding is None:
        raise MalformedMessageError(f"message encoding {conn.encoding!r} is not cdr, ros1 or json")
    if encoding is Encoding.JSON:
        return Decoder(encoding, "")
    if encoding is Encoding.ROS1 and conn.md5 == JOINT_STATE_MD5 and conn.definition.strip():
        return Decoder(encoding, "")  # ROS 1 types are equal when their MD5 sums are
    if (
        encoding is Encoding.CDR
        and conn.definition_format == "ros2msg"
        and (_fields_only(conn.definition) == _STANDARD_ROS2_TEXT)
    ):
        return Decoder(encoding, "")  # rosbag2's text of the standard type, comments aside
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores(_STANDARD[encoding]))
    if not conn.definition.strip():
        return Decoder(
            encoding,
            f"topic {conn.topic}: no message definition stored; decoded as the standard"
            f" {TYPENAME} of the rosbags {_STANDARD[encoding]} typestore",
        )
    fields = _fields(conn)
    if TYPENAME in fields and all(
        name in store.fielddefs and list(store.fielddefs[name][1]) == list(defs)
        for name, defs in fields.items()
    ):
        return Decoder(encoding, "")
    custom = get_typestore(Stores.EMPTY)
    custom.register({name: ([], defs) for name, defs in fields.items()})
    if encoding is Encoding.CDR:

        def deserialize(raw: bytes) -> Any:
            return custom.deserialize_cdr(raw, TYPENAME)
    else:

        def deserialize(raw: bytes) -> Any:
            return custom.deserialize_ros1(raw, TYPENAME)

    return Decoder(
        encoding,
        f"topic {conn.topic}: stored {TYPENAME} definition differs from the standard one;"
        " decoded message by message from the stored definition (slower)",
        deserialize,
    )


def _fields_only(text: str) -> tuple[str, ...]:
    """A .msg text's lines without comments, blank lines and extra spaces."""
    lines = (" ".join(line.split("#", 1)[0].split()) for line in text.splitlines())
    return tuple(line for line in lines if line)


# The standard JointState as rosbag2 stores it (its dependencies after it), comments aside:
# a stored text equal to it needs no typestore (importing one is 65 ms of `inspect`).
_STANDARD_ROS2_TEXT = _fields_only(joint_state_schema())


def _fields(conn: Connection) -> FieldDefs:
    """The stored definition's types, checked against the bounds every definition meets
    (:func:`hgcli.logs.decode.msgtypes.message_type`: no recursion, bounded depth and size)."""
    try:
        return message_type(conn).fields
    except MessageTypeError as err:
        raise MalformedMessageError(str(err)) from err


def _decode_custom(batch: RawBatch, deserialize: Callable[[bytes], Any]) -> list[JointStateBlock]:
    groups: dict[tuple[str, ...], list[tuple[int, int, list[float], list[float]]]] = {}
    for i in range(batch.count):
        try:
            m = deserialize(batch.payload(i))
            stamp = int(m.header.stamp.sec) * 1_000_000_000 + int(m.header.stamp.nanosec)
            names = tuple(str(n) for n in m.name)
            position, effort = list(m.position), list(m.effort)
        except Exception as err:
            raise MalformedMessageError(f"cannot deserialize: {err}") from err
        if len(position) != len(names) or len(effort) not in (0, len(names)):
            raise MalformedMessageError(f"{len(names)} names, {len(position)} positions")
        groups.setdefault(names, []).append((i, stamp, position, effort or [np.nan] * len(names)))
    return [
        JointStateBlock(
            names=names,
            rows=np.array([r[0] for r in rows], dtype=np.int64),
            header_ns=np.array([r[1] for r in rows], dtype=np.int64),
            position=np.array([r[2] for r in rows], dtype=float).reshape(len(rows), len(names)),
            effort=np.array([r[3] for r in rows], dtype=float).reshape(len(rows), len(names)),
        )
        for names, rows in groups.items()
    ]
