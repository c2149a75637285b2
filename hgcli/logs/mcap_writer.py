"""Write JointState topics to MCAP the way ``ros2 bag record`` does.

Profile ``ros2``; one ``ros2msg`` schema for sensor_msgs/msg/JointState with its
dependencies; channels with ``cdr`` message encoding and rosbag2's
``offered_qos_profiles`` metadata; zstd-compressed chunks; message indexes and a
summary section. Messages are CDR-encoded by mcap-ros2-support and written in
log-time order across topics.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from types import SimpleNamespace

import numpy as np
from mcap.writer import CompressionType, Writer
from mcap_ros2._dynamic import serialize_dynamic

from hgcli import __version__
from hgcli.atomic import atomic_output
from hgcli.logs.ros2_msgs import DEFAULT_QOS_YAML, JOINT_STATE, joint_state_schema
from hgcli.signals import TopicSamples

CHUNK_SIZE = 768 * 1024  # rosbag2's default MCAP chunk size [bytes]


def write_joint_states(
    path: Path, topics: Sequence[TopicSamples], receive_delay_ns: int = 200_000
) -> None:
    """Write ``topics`` to ``path`` atomically; log time = stamp + ``receive_delay_ns``."""
    schema_text = joint_state_schema()
    encode = serialize_dynamic(JOINT_STATE, schema_text)[JOINT_STATE]
    with atomic_output(path) as handle:
        writer = Writer(handle, chunk_size=CHUNK_SIZE, compression=CompressionType.ZSTD)
        writer.start(profile="ros2", library=f"hgobs {__version__} (rosbag2 layout)")
        schema_id = writer.register_schema(JOINT_STATE, "ros2msg", schema_text.encode())
        channels = [
            writer.register_channel(
                topic.topic, "cdr", schema_id, metadata={"offered_qos_profiles": DEFAULT_QOS_YAML}
            )
            for topic in topics
        ]
        events = [
            (int(t), i, k) for i, topic in enumerate(topics) for k, t in enumerate(topic.stamps_ns)
        ]
        events.sort()
        sequence = [0] * len(topics)
        for stamp, i, k in events:
            topic = topics[i]
            effort = topic.effort[k]
            message = SimpleNamespace(
                header=SimpleNamespace(
                    stamp=SimpleNamespace(
                        sec=stamp // 1_000_000_000, nanosec=stamp % 1_000_000_000
                    ),
                    frame_id="",
                ),
                name=list(topic.names),
                position=topic.position[k].tolist(),
                velocity=[],
                effort=[] if np.all(np.isnan(effort)) else effort.tolist(),
            )
            log_time = stamp + receive_delay_ns
            sequence[i] += 1
            writer.add_message(channels[i], log_time, encode(message), stamp, sequence[i])
        writer.finish()  # type: ignore[no-untyped-call]
