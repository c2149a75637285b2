"""Write JointState topics in every container hgobs reads (``hgobs simulate``, tests, benchmarks).

The first message of each topic is serialized by the ecosystem's own library
(mcap-ros2-support for CDR, rosbags for ROS 1, :mod:`json`); the rest are made
by writing each message's stamp and float64 values into a copy of that template
at the offsets :mod:`hgcli.logs.decode.jointstate` finds, which is exact for a topic
whose joint names and array sizes do not change (always so here). Containers
are written by their libraries: mcap's Writer, rosbags' rosbag2 Writer (sqlite3
or MCAP storage) and rosbag1 Writer (chunks uncompressed, bz2 or lz4).
Outputs appear atomically (written under a temporary name, then renamed).
"""

from __future__ import annotations

import json
import shutil
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np

from hgcli import __version__
from hgcli.logs.decode.jointstate import Encoding, _layout
from hgcli.logs.decode.ros2_msgs import DEFAULT_QOS_YAML, JOINT_STATE, joint_state_schema
from hgcli.signals import FloatArray, TopicSamples
from hgcli.sim.formats import LogFormat
from hgcli.sim.message_topics import MessageTopic
from hgcli.util.atomic import atomic_output

CHUNK_SIZE = 768 * 1024  # rosbag2's default MCAP chunk size [bytes]


def _message(topic: TopicSamples, k: int) -> SimpleNamespace:
    stamp = int(topic.stamps_ns[k])
    effort = topic.effort[k]
    return SimpleNamespace(
        header=SimpleNamespace(
            seq=k,
            stamp=SimpleNamespace(sec=stamp // 1_000_000_000, nanosec=stamp % 1_000_000_000),
            frame_id="",
        ),
        name=list(topic.names),
        position=topic.position[k].tolist(),
        velocity=[],
        effort=[] if np.all(np.isnan(topic.effort)) else effort.tolist(),
    )


def _ros1_serializer() -> tuple[Any, Callable[[SimpleNamespace], bytes]]:
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS1_NOETIC)
    types = store.types
    msg_type, header_type, time_type = (
        types[JOINT_STATE], types["std_msgs/msg/Header"], types["builtin_interfaces/msg/Time"]
    )  # fmt: skip

    def serialize(m: SimpleNamespace) -> bytes:
        typed = msg_type(
            header=header_type(
                seq=m.header.seq,
                stamp=time_type(sec=m.header.stamp.sec, nanosec=m.header.stamp.nanosec),
                frame_id=m.header.frame_id,
            ),
            name=m.name,
            position=np.asarray(m.position, dtype=float),
            velocity=np.asarray(m.velocity, dtype=float),
            effort=np.asarray(m.effort, dtype=float),
        )
        return bytes(store.serialize_ros1(typed, JOINT_STATE))

    return store, serialize


def payloads(topic: TopicSamples, encoding: Encoding) -> list[bytes]:
    """Every message of ``topic`` serialized in ``encoding``."""
    if encoding is Encoding.JSON:
        return [_json(topic, k) for k in range(topic.count)]
    if encoding is Encoding.CDR:
        from mcap_ros2._dynamic import serialize_dynamic

        serialize = serialize_dynamic(JOINT_STATE, joint_state_schema())[JOINT_STATE]
    else:
        _, serialize = _ros1_serializer()
    template = bytes(serialize(_message(topic, 0)))
    layout = _layout(template, encoding)
    rows = np.tile(np.frombuffer(template, dtype=np.uint8), (topic.count, 1))
    e = layout.endian
    sec = topic.stamps_ns // 1_000_000_000
    nsec = topic.stamps_ns % 1_000_000_000
    rows[:, layout.sec_at : layout.sec_at + 4] = sec.astype(e + "u4").view(np.uint8).reshape(-1, 4)
    rows[:, layout.nsec_at : layout.nsec_at + 4] = (
        nsec.astype(e + "u4").view(np.uint8).reshape(-1, 4)
    )
    n = len(topic.names)
    at = layout.position_at
    rows[:, at : at + 8 * n] = topic.position.astype(e + "f8").view(np.uint8).reshape(-1, 8 * n)
    if layout.effort_count:
        at = layout.effort_at
        rows[:, at : at + 8 * n] = topic.effort.astype(e + "f8").view(np.uint8).reshape(-1, 8 * n)
    if encoding is Encoding.ROS1:
        seq_ = np.arange(topic.count, dtype="<u4").view(np.uint8).reshape(-1, 4)
        rows[:, 0:4] = seq_
    return [row.tobytes() for row in rows]


def _json(topic: TopicSamples, k: int) -> bytes:
    stamp = int(topic.stamps_ns[k])

    def finite(values: FloatArray) -> list[float | None]:
        return [float(v) if np.isfinite(v) else None for v in values]

    effort = [] if np.all(np.isnan(topic.effort)) else finite(topic.effort[k])
    message = {
        "header": {"stamp": {"sec": stamp // 1_000_000_000, "nanosec": stamp % 1_000_000_000},
                   "frame_id": ""},
        "name": list(topic.names),
        "position": finite(topic.position[k]),
        "velocity": [],
        "effort": effort,
    }  # fmt: skip
    return json.dumps(message, separators=(",", ":")).encode()


Topic = TopicSamples | MessageTopic  # JointState, or any message type


def _payloads(topic: Topic, encoding: Encoding) -> list[bytes]:
    if isinstance(topic, TopicSamples):
        return payloads(topic, encoding)
    if encoding is Encoding.JSON:
        raise ValueError(f"{topic.msgtype} is written in CDR or ROS 1 only, not JSON")
    return topic.payloads(encoding is Encoding.ROS1)


def _events(topics: Sequence[Topic], receive_delay_ns: int) -> list[tuple[int, int, int]]:
    """(log time, topic index, message index) in log-time order across topics."""
    log_times = [t.stamps_ns + receive_delay_ns for t in topics]
    which = np.concatenate([np.full(t.count, i) for i, t in enumerate(topics)])
    index = np.concatenate([np.arange(t.count) for t in topics])
    times = np.concatenate(log_times)
    order = np.lexsort((which, times))
    return list(
        zip(times[order].tolist(), which[order].tolist(), index[order].tolist(), strict=True)
    )


def write_log(
    path: Path,
    topics: Sequence[Topic],
    fmt: LogFormat = LogFormat.MCAP,
    receive_delay_ns: int = 200_000,
    chunk_size: int = CHUNK_SIZE,
    compressed: bool = True,
) -> None:
    """Write ``topics`` to ``path`` in ``fmt``; log time = stamp + ``receive_delay_ns``."""
    if fmt.is_directory:
        _write_rosbag2(path, topics, fmt, receive_delay_ns)
    elif fmt in (LogFormat.ROS1, LogFormat.ROS1_BZ2, LogFormat.ROS1_LZ4):
        _write_ros1(path, topics, fmt, receive_delay_ns)
    else:
        _write_mcap(path, topics, fmt, receive_delay_ns, chunk_size, compressed)


def _write_mcap(
    path: Path,
    topics: Sequence[Topic],
    fmt: LogFormat,
    delay: int,
    chunk_size: int,
    compressed: bool,
) -> None:
    from mcap.writer import CompressionType, Writer

    encoding = {LogFormat.MCAP: Encoding.CDR, LogFormat.MCAP_JSON: Encoding.JSON,
                LogFormat.MCAP_ROS1: Encoding.ROS1}[fmt]  # fmt: skip
    data = [_payloads(t, encoding) for t in topics]
    with atomic_output(path) as handle:
        compression = CompressionType.ZSTD if compressed else CompressionType.NONE
        writer = Writer(handle, chunk_size=chunk_size, compression=compression)
        if encoding is Encoding.CDR:
            writer.start(profile="ros2", library=f"hgobs {__version__} (rosbag2 layout)")
            schema = writer.register_schema(JOINT_STATE, "ros2msg", joint_state_schema().encode())
            metadata = {"offered_qos_profiles": DEFAULT_QOS_YAML}
        elif encoding is Encoding.ROS1:
            store, _ = _ros1_serializer()
            text, _ = store.generate_msgdef(JOINT_STATE)
            writer.start(profile="ros1", library=f"hgobs {__version__}")
            schema = writer.register_schema("sensor_msgs/JointState", "ros1msg", text.encode())
            metadata = {}
        else:
            writer.start(profile="", library=f"hgobs {__version__}")
            schema = writer.register_schema(JOINT_STATE, "jsonschema", _JSON_SCHEMA.encode())
            metadata = {}
        schemas: dict[str, int] = {}
        for t in topics:
            if isinstance(t, MessageTopic) and t.msgtype not in schemas:
                name, text = t.schema(encoding is Encoding.ROS1)
                kind = "ros1msg" if encoding is Encoding.ROS1 else "ros2msg"
                schemas[t.msgtype] = writer.register_schema(name, kind, text.encode())
        channels = [
            writer.register_channel(
                t.topic, encoding.value,
                schemas[t.msgtype] if isinstance(t, MessageTopic) else schema, metadata=metadata,
            )
            for t in topics
        ]  # fmt: skip
        sequence = [0] * len(topics)
        for log_time, i, k in _events(topics, delay):
            sequence[i] += 1
            stamp = int(topics[i].stamps_ns[k])
            writer.add_message(channels[i], log_time, data[i][k], stamp, sequence[i])
        writer.finish()  # type: ignore[no-untyped-call]


_JSON_SCHEMA = json.dumps(
    {
        "type": "object",
        "properties": {
            "header": {"type": "object"},
            "name": {"type": "array", "items": {"type": "string"}},
            "position": {"type": "array", "items": {"type": "number"}},
            "velocity": {"type": "array", "items": {"type": "number"}},
            "effort": {"type": "array", "items": {"type": "number"}},
        },
    }
)


def _store(topics: Sequence[Topic], ros1: bool) -> Any:
    """rosbags' standard typestore with every message topic's type registered."""
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    for t in topics:
        if isinstance(t, MessageTopic):
            t.typestore(ros1, store)
    return store


def _msgtype(topic: Topic) -> str:
    return topic.msgtype if isinstance(topic, MessageTopic) else JOINT_STATE


def _write_rosbag2(path: Path, topics: Sequence[Topic], fmt: LogFormat, delay: int) -> None:
    from rosbags.rosbag2 import StoragePlugin, Writer

    store = _store(topics, ros1=False)
    data = [_payloads(t, Encoding.CDR) for t in topics]
    plugin = StoragePlugin.SQLITE3 if fmt is LogFormat.ROS2_SQLITE else StoragePlugin.MCAP
    path.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=path.parent, prefix=f".{path.name}.") as tmp:
        staging = Path(tmp) / path.name
        with Writer(staging, version=9, storage_plugin=plugin) as writer:
            conns = [writer.add_connection(t.topic, _msgtype(t), typestore=store) for t in topics]
            for log_time, i, k in _events(topics, delay):
                writer.write(conns[i], log_time, data[i][k])
        if path.exists():
            shutil.rmtree(path)
        staging.rename(path)


def _write_ros1(path: Path, topics: Sequence[Topic], fmt: LogFormat, delay: int) -> None:
    from rosbags.rosbag1 import Writer

    store = _store(topics, ros1=True)
    data = [_payloads(t, Encoding.ROS1) for t in topics]
    path.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=path.parent, prefix=f".{path.name}.") as tmp:
        staging = Path(tmp) / path.name
        writer = Writer(staging)
        if fmt is LogFormat.ROS1_BZ2:
            writer.set_compression(Writer.CompressionFormat.BZ2)
        elif fmt is LogFormat.ROS1_LZ4:
            writer.set_compression(Writer.CompressionFormat.LZ4)
        with writer:
            conns = [writer.add_connection(t.topic, _msgtype(t), typestore=store) for t in topics]
            for log_time, i, k in _events(topics, delay):
                writer.write(conns[i], log_time, data[i][k])
        staging.replace(path)
