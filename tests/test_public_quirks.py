"""Logs as other tools wrote them, read as those tools read them: an old rosbag2
metadata layout, a ROS 1 bag with padding before its index, a broken index_pos, old
bags whose JointState definition says roslib/Header, connection headers that spell the
topic differently from the record."""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from hgcli.cli.app import app
from hgcli.logs.decode.jointstate import Encoding
from hgcli.logs.reader import read_joint_states
from hgcli.signals import TopicSamples
from hgcli.sim.formats import LogFormat
from hgcli.sim.writers import payloads, write_log

runner = CliRunner()
TOPICS = ["/joint_states", "/motor_states"]
JOINT_STATE = "sensor_msgs/msg/JointState"


def _topics(n: int = 400) -> list[TopicSamples]:
    rng = np.random.default_rng(3)
    stamps = 1_700_000_000_000_000_000 + np.arange(n, dtype=np.int64) * 1_000_000
    no_effort = np.full((n, 2), np.nan)
    link = TopicSamples(TOPICS[0], ("a", "b"), stamps, rng.normal(size=(n, 2)), no_effort)
    motor = TopicSamples(TOPICS[1], ("b", "a"), stamps, rng.normal(size=(n, 2)),
                         rng.normal(size=(n, 2)))  # fmt: skip
    return [link, motor]


def _same(path: Path, topics: list[TopicSamples]) -> None:
    read = read_joint_states(path, TOPICS)
    assert not read.scan.losses, read.scan.losses
    for t in topics:
        got = read.topics[t.topic]
        assert got.names == t.names
        assert np.array_equal(got.stamps_ns, t.stamps_ns)
        assert np.array_equal(got.position, t.position)


def _inspect(path: Path) -> str:
    result = runner.invoke(app, ["inspect", str(path)])
    assert result.exit_code == 0, result.stderr
    return result.stdout + result.stderr


def test_rosbag2_metadata_version_3_with_the_folder_as_prefix(tmp_path: Path) -> None:
    topics = _topics()
    bag = tmp_path / "old_bag"
    write_log(bag, topics, LogFormat.ROS2_SQLITE)
    import yaml

    meta = bag / "metadata.yaml"
    info = yaml.safe_load(meta.read_text())
    files = info["rosbag2_bagfile_information"]["relative_file_paths"]
    info["rosbag2_bagfile_information"]["version"] = 3
    info["rosbag2_bagfile_information"]["relative_file_paths"] = [f"old_bag/{f}" for f in files]
    info["rosbag2_bagfile_information"].pop("files", None)
    meta.write_text(yaml.safe_dump(info))
    _same(bag, topics)
    assert "data loss" not in _inspect(bag)


def _ros1_bag(
    path: Path, topics: list[TopicSamples], msgdef: str | None = None, md5sum: str | None = None
) -> None:
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS1_NOETIC)
    text, md5 = store.generate_msgdef(JOINT_STATE)
    with Writer(path) as writer:
        conns = [writer.add_connection(t.topic, JOINT_STATE, msgdef=msgdef or text,
                                       md5sum=md5sum or md5) for t in topics]  # fmt: skip
        data = [payloads(t, Encoding.ROS1) for t in topics]
        for k in range(topics[0].count):
            for conn, t, d in zip(conns, topics, data, strict=True):
                writer.write(conn, int(t.stamps_ns[k]) + 100_000, d[k])


def _index_pos(raw: bytes) -> tuple[int, int]:
    """(offset of the index_pos value in the bag header, its value)."""
    at = raw.index(b"index_pos=") + len(b"index_pos=")
    return at, struct.unpack_from("<Q", raw, at)[0]


def test_ros1_bag_with_padding_before_its_index(tmp_path: Path) -> None:
    topics = _topics()
    plain = tmp_path / "plain.bag"
    _ros1_bag(plain, topics)
    raw = plain.read_bytes()
    at, index_pos = _index_pos(raw)
    padded = raw[:index_pos] + b" " * 4093 + raw[index_pos:]  # not records: not walkable
    padded = padded[:at] + struct.pack("<Q", index_pos + 4093) + padded[at + 8 :]
    path = tmp_path / "padded.bag"
    path.write_bytes(padded)
    from rosbags.rosbag1 import Reader

    with Reader(path) as reader:  # the library reads it as a valid bag
        assert reader.message_count == 2 * topics[0].count
    _same(path, topics)
    assert "data loss" not in _inspect(path)


@pytest.mark.parametrize("where", ["past the end", "at no index record"])
def test_a_broken_index_pos_is_said(tmp_path: Path, where: str) -> None:
    topics = _topics()
    path = tmp_path / "broken.bag"
    _ros1_bag(path, topics)
    raw = bytearray(path.read_bytes())
    at, index_pos = _index_pos(bytes(raw))
    wrong = len(raw) + 10 if where == "past the end" else index_pos - 3
    raw[at : at + 8] = struct.pack("<Q", wrong)
    path.write_bytes(bytes(raw))
    _same(path, topics)
    read = read_joint_states(path, TOPICS)
    assert any(f"index_pos ({wrong})" in n and "read by scanning it whole" in n
               for n in read.scan.notes), read.scan.notes  # fmt: skip


def test_old_bags_with_roslib_header_decode_by_md5(tmp_path: Path) -> None:
    from rosbags.typesys import Stores, get_typestore

    topics = _topics()
    text, _ = get_typestore(Stores.ROS1_NOETIC).generate_msgdef(JOINT_STATE)
    old = text.replace("std_msgs/Header header", "Header header").replace(
        "MSG: std_msgs/Header", "MSG: roslib/Header"
    )
    assert "roslib/Header" in old
    path = tmp_path / "old.bag"
    _ros1_bag(path, topics, old)
    _same(path, topics)
    read = read_joint_states(path, TOPICS)
    assert not any("differs from the standard" in n for n in read.scan.notes), read.scan.notes


def test_undecodable_joint_states_are_data_loss_in_inspect(tmp_path: Path) -> None:
    topics = _topics()
    path = tmp_path / "bad.bag"
    _ros1_bag(path, topics, "float64 nothing_like_a_joint_state\n", "0" * 32)
    result = runner.invoke(app, ["inspect", str(path)])
    assert result.exit_code == 3, result.stdout + result.stderr
    assert "do not decode as sensor_msgs/msg/JointState" in result.stderr


def test_ros1_topic_names_come_from_the_connection_record(tmp_path: Path) -> None:
    topics = _topics()
    path = tmp_path / "spelled.bag"
    _ros1_bag(path, topics)
    raw = path.read_bytes()
    # Each connection record holds the topic twice: in its header, then in the connection
    # header (its data). Respell the second one, as some recorders do.
    respelled = bytearray(raw)
    for topic in (b"topic=/joint_states", b"topic=/motor_states"):
        found = [i for i in range(len(raw)) if raw.startswith(topic, i)]
        for at in found[1::2]:
            respelled[at : at + len(topic)] = b"topic=_" + topic[7:]
    assert bytes(respelled) != raw
    path.write_bytes(bytes(respelled))
    from rosbags.rosbag1 import Reader

    with Reader(path) as reader:
        assert sorted(c.topic for c in reader.connections) == sorted(TOPICS)
    _same(path, topics)


def test_the_kept_joint_state_md5_is_rosbags_own() -> None:
    from hgcli.logs.decode.definitions import JOINT_STATE_MD5, TYPENAME
    from hgcli.logs.decode.msgtypes import standard_md5

    assert standard_md5(TYPENAME) == JOINT_STATE_MD5
