"""MCAP files as ros2 bag record writes them, read back into arrays."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from hgcli.errors import LogError, MissingJointError, MissingTopicError
from hgcli.logs.assemble import assemble
from hgcli.logs.contract import TimeSource
from hgcli.logs.mcap_reader import read_mcap
from hgcli.logs.mcap_writer import write_joint_states
from hgcli.logs.ros2_msgs import JOINT_STATE
from hgcli.signals import TopicSamples

TOPICS = ["/joint_states", "/motor_states"]


def test_written_file_has_the_rosbag2_layout(planar2_files) -> None:  # type: ignore[no-untyped-def]
    with open(planar2_files.log, "rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        header, summary = reader.get_header(), reader.get_summary()
        assert header.profile == "ros2"
        assert summary is not None
        assert summary.statistics is not None
        (schema,) = summary.schemas.values()
        assert schema.name == JOINT_STATE
        assert schema.encoding == "ros2msg"
        text = schema.data.decode()
        assert "MSG: std_msgs/Header" in text
        assert "MSG: builtin_interfaces/Time" in text
        assert {c.topic for c in summary.channels.values()} == set(TOPICS)
        for channel in summary.channels.values():
            assert channel.message_encoding == "cdr"
            assert "offered_qos_profiles" in channel.metadata
        assert summary.chunk_indexes
        assert all(c.compression == "zstd" for c in summary.chunk_indexes)
        assert summary.statistics.message_count == 2 * 6001
        # Decodes with the standard ROS 2 decoder, header stamp and names as written.
        _, channel, message, decoded = next(reader.iter_decoded_messages(topics=["/motor_states"]))
        assert decoded.name == ["joint2", "joint1"]
        stamp = decoded.header.stamp.sec * 10**9 + decoded.header.stamp.nanosec
        assert message.log_time > stamp
        assert message.publish_time == stamp


def test_round_trip_is_exact(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    stamps = 1_700_000_000_123_456_789 + np.arange(50, dtype=np.int64) * 1_000_000
    link = TopicSamples("/joint_states", ("a", "b", "c"), stamps, rng.normal(size=(50, 3)),
                        np.full((50, 3), np.nan))  # fmt: skip
    motor = TopicSamples("/motor_states", ("c", "a", "b"), stamps, rng.normal(size=(50, 3)),
                         rng.normal(size=(50, 3)))  # fmt: skip
    path = tmp_path / "rt.mcap"
    write_joint_states(path, [link, motor])
    back = read_mcap(path, TOPICS)
    for original in (link, motor):
        got = back[original.topic]
        assert got.names == original.names
        assert got.stamps_ns.dtype == np.int64
        assert np.array_equal(got.stamps_ns, original.stamps_ns)
        assert np.array_equal(got.position, original.position)
        assert np.array_equal(got.effort, original.effort, equal_nan=True)
    signals = assemble(back["/joint_states"], back["/motor_states"], ("b", "c"), path).signals
    assert np.array_equal(signals.link_rad, link.position[:, [1, 2]])
    assert np.array_equal(signals.motor_rad, motor.position[:, [2, 0]])
    assert np.array_equal(signals.torque_nm, motor.effort[:, [2, 0]])
    # Log time is the receive time: the stamp plus the writer's delay.
    by_log_time = read_mcap(path, TOPICS, TimeSource.LOG)
    assert np.array_equal(by_log_time["/joint_states"].stamps_ns, stamps + 200_000)


def test_missing_topic_lists_the_topics_present(planar2_files) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(
        MissingTopicError, match=r"/nope .*topics in the log: /joint_states, /motor_states"
    ):
        read_mcap(planar2_files.log, ["/joint_states", "/nope"])


def test_robot_joint_missing_from_the_log_is_named(planar2_files) -> None:  # type: ignore[no-untyped-def]
    topics = read_mcap(planar2_files.log, TOPICS)
    with pytest.raises(MissingJointError, match=r"joint elbow .* /joint_states"):
        assemble(
            topics["/joint_states"], topics["/motor_states"], ("joint1", "elbow"), planar2_files.log
        )


def test_not_an_mcap_file(tmp_path: Path) -> None:
    path = tmp_path / "junk.mcap"
    path.write_bytes(b"this is not an mcap file at all" * 10)
    with pytest.raises(LogError, match=r"junk\.mcap"):
        read_mcap(path, TOPICS)
