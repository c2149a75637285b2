"""Topics of any message type, serialized fast for writing (``hgobs simulate --layout``).

One message is built and serialized by rosbags (CDR or ROS 1) from the type's
``.msg`` definition; :func:`hgcli.logs.decode.messages.walk` finds where its fields
lie, and every other message is that template with its stamp and numeric fields
written at those offsets, which is exact for a topic whose strings and array
sizes do not change (always so here). The same walker reads them back, so the
writer also checks the reader's offsets against rosbags' own serializer.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from hgcli.logs.containers.base import Connection
from hgcli.logs.decode.messages import walk
from hgcli.logs.decode.msgtypes import message_type
from hgcli.signals import FloatArray, IntArray

Build = Callable[[Any, bool], Any]  # (rosbags types namespace, ros1) -> one message


@dataclass(frozen=True)
class MessageTopic:
    """A topic of type ``msgtype`` (``pkg/msg/Name``, defined by ``definition``: its .msg
    text followed by each dependency's, rosbag2's ``ros2msg`` layout): a template from
    ``build`` and, per dotted field key, one row of values per message."""

    topic: str
    msgtype: str
    definition: str
    stamps_ns: IntArray
    build: Build
    values: dict[str, FloatArray]  # e.g. "q" -> (T, 7), "interface_values.0.values" -> (T, 3)

    @property
    def count(self) -> int:
        return int(self.stamps_ns.size)

    def typestore(self, ros1: bool, store: Any = None) -> Any:
        """rosbags' standard typestore for the encoding (or ``store``) with this type
        registered; standard types keep the store's definition (a ROS 1 Header its seq)."""
        from rosbags.typesys import Stores, get_types_from_msg, get_typestore

        if store is None:
            store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
        parsed = get_types_from_msg(self.definition, self.msgtype)
        store.register({k: v for k, v in parsed.items() if k not in store.fielddefs})
        return store

    def schema(self, ros1: bool) -> tuple[str, str]:
        """(schema name, definition text) as MCAP stores them for the encoding."""
        if not ros1:
            return self.msgtype, self.definition
        text, _ = self.typestore(True).generate_msgdef(self.msgtype)
        return self.msgtype.replace("/msg/", "/"), str(text)

    def payloads(self, ros1: bool) -> list[bytes]:
        """Every message serialized (CDR little endian, or ROS 1)."""
        store = self.typestore(ros1)
        serialize = store.serialize_ros1 if ros1 else store.serialize_cdr
        template = bytes(serialize(self.build(store.types, ros1), self.msgtype))
        name, text = self.schema(ros1)
        conn = Connection("0", self.topic, name, "ros1" if ros1 else "cdr", text,
                          "ros1msg" if ros1 else "ros2msg")  # fmt: skip
        w = walk(template, message_type(conn), ros1)
        rows = np.tile(np.frombuffer(template, dtype=np.uint8), (self.count, 1))
        e = w.endian

        def put(at: int, column: np.ndarray[Any, Any], code: str) -> None:
            raw = np.ascontiguousarray(column.astype(e + code)).view(np.uint8)
            rows[:, at : at + raw.shape[1]] = raw

        sec, nsec = np.divmod(self.stamps_ns, 1_000_000_000)
        put(w.numbers[("header", "stamp", "sec")][0], sec.reshape(-1, 1), "i4")
        put(w.numbers[("header", "stamp", "nanosec")][0], nsec.reshape(-1, 1), "u4")
        if ros1:
            put(w.numbers[("header", "seq")][0], np.arange(self.count).reshape(-1, 1), "u4")
        for key, values in self.values.items():
            parts = tuple(int(p) if p.isdigit() else p for p in key.split("."))
            at, code, count = w.numbers[parts]
            if values.shape != (self.count, count):
                raise ValueError(f"{key}: {values.shape} values for {count} entries")
            put(at, values, code)
        return [row.tobytes() for row in rows]
