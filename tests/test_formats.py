"""Every container and encoding hgobs reads: written by the real libraries, read back exactly."""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from hgcli.app.workflow import identify_log
from hgcli.errors import LogError, MissingJointError, MissingTopicError
from hgcli.identify.settings import IdentifySettings
from hgcli.logs.align import align, signals_of
from hgcli.logs.contract import TimeSource
from hgcli.logs.decode.jointstate import Encoding, RawBatch, decode
from hgcli.logs.decode.ros2_msgs import JOINT_STATE
from hgcli.logs.reader import read_joint_states
from hgcli.robot.file import load_robot
from hgcli.signals import TopicSamples
from hgcli.sim.formats import LogFormat
from hgcli.sim.writers import payloads, write_log

TOPICS = ["/joint_states", "/motor_states"]


def _topics(n: int = 300, seed: int = 0) -> tuple[TopicSamples, TopicSamples]:
    rng = np.random.default_rng(seed)
    stamps = 1_700_000_000_123_456_789 + np.arange(n, dtype=np.int64) * 1_000_000
    link = TopicSamples("/joint_states", ("a", "b", "c"), stamps, rng.normal(size=(n, 3)),
                        np.full((n, 3), np.nan))  # fmt: skip
    motor = TopicSamples("/motor_states", ("c", "a", "b"), stamps, rng.normal(size=(n, 3)),
                         rng.normal(size=(n, 3)))  # fmt: skip
    return link, motor


def _path(tmp: Path, fmt: LogFormat) -> Path:
    return tmp / f"log-{fmt.value}{fmt.suffix}"


def test_written_mcap_has_the_rosbag2_layout(planar2_files) -> None:  # type: ignore[no-untyped-def]
    with open(planar2_files.log, "rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        header, summary = reader.get_header(), reader.get_summary()
        assert header.profile == "ros2"
        assert summary is not None
        assert summary.statistics is not None
        (schema,) = summary.schemas.values()
        assert schema.name == JOINT_STATE
        assert schema.encoding == "ros2msg"
        assert "MSG: std_msgs/Header" in schema.data.decode()
        for channel in summary.channels.values():
            assert channel.message_encoding == "cdr"
            assert "offered_qos_profiles" in channel.metadata
        assert all(c.compression == "zstd" for c in summary.chunk_indexes)
        # The standard ROS 2 decoder reads what the vectorized writer made.
        _, _, message, decoded = next(reader.iter_decoded_messages(topics=["/motor_states"]))
        assert decoded.name == ["joint2", "joint1"]
        assert (
            message.publish_time == decoded.header.stamp.sec * 10**9 + decoded.header.stamp.nanosec
        )


@pytest.mark.parametrize("fmt", list(LogFormat), ids=lambda f: f.value)
def test_every_format_round_trips_exactly(tmp_path: Path, fmt: LogFormat) -> None:
    link, motor = _topics()
    path = _path(tmp_path, fmt)
    write_log(path, [link, motor], fmt)
    for source in (TimeSource.HEADER, TimeSource.LOG):
        read = read_joint_states(path, TOPICS, source)
        assert not read.scan.losses
        for original in (link, motor):
            got = read.topics[original.topic]
            assert got.names == original.names
            assert got.stamps_ns.dtype == np.int64
            expected = original.stamps_ns + (200_000 if source is TimeSource.LOG else 0)
            assert np.array_equal(got.stamps_ns, expected)
            assert np.array_equal(got.position, original.position)
            assert np.array_equal(got.effort, original.effort, equal_nan=True)


def test_vectorized_payloads_equal_the_libraries_serializers() -> None:
    from types import SimpleNamespace

    from mcap_ros2._dynamic import serialize_dynamic
    from rosbags.typesys import Stores, get_typestore

    from hgcli.logs.decode.ros2_msgs import joint_state_schema

    _link, motor = _topics(20)
    cdr = payloads(motor, Encoding.CDR)
    ros1 = payloads(motor, Encoding.ROS1)
    encode = serialize_dynamic(JOINT_STATE, joint_state_schema())[JOINT_STATE]
    store = get_typestore(Stores.ROS1_NOETIC)
    for k in (0, 7, 19):
        stamp = int(motor.stamps_ns[k])
        sec, nsec = divmod(stamp, 10**9)
        message = SimpleNamespace(
            header=SimpleNamespace(stamp=SimpleNamespace(sec=sec, nanosec=nsec), frame_id=""),
            name=list(motor.names), position=motor.position[k].tolist(), velocity=[],
            effort=motor.effort[k].tolist(),
        )  # fmt: skip
        assert cdr[k] == bytes(encode(message))
        decoded = store.deserialize_ros1(ros1[k], JOINT_STATE)
        assert decoded.header.seq == k
        assert decoded.header.stamp.sec == sec
        assert decoded.header.stamp.nanosec == nsec
        assert np.array_equal(decoded.position, motor.position[k])


def test_messages_with_other_layouts_fall_back_to_the_scalar_parser() -> None:
    link, motor = _topics(10)
    chunks = payloads(motor, Encoding.CDR)[:5] + payloads(link, Encoding.CDR)[5:]
    # Same byte length is not enough: names differ, so the template check must split them.
    data = np.frombuffer(b"".join(chunks), dtype=np.uint8)
    lengths = np.array([len(c) for c in chunks], dtype=np.int64)
    offsets = np.concatenate([[0], np.cumsum(lengths)[:-1]]).astype(np.int64)
    blocks = decode(RawBatch(data, offsets, lengths, np.zeros(10, np.int64)), Encoding.CDR)
    by_names = {b.names: b for b in blocks}
    assert set(by_names) == {motor.names, link.names}
    assert np.array_equal(by_names[motor.names].position, motor.position[:5])
    assert np.array_equal(by_names[link.names].position, link.position[5:])
    assert by_names[link.names].effort is None  # no effort in those messages


def test_a_custom_stored_definition_is_decoded_from_the_file(tmp_path: Path) -> None:
    """A JointState whose stored definition has an extra field is not decoded as the standard."""
    from mcap.writer import Writer
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    text = (
        "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\n"
        "float64[] effort\nuint8 mode\n" + "=" * 80 + "\nMSG: std_msgs/Header\n"
        "builtin_interfaces/Time stamp\nstring frame_id\n" + "=" * 80 + "\n"
        "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n"
    )
    store = get_typestore(Stores.EMPTY)
    store.register(get_types_from_msg(text, JOINT_STATE))
    humble = get_typestore(Stores.ROS2_HUMBLE)
    header_t, time_t = (
        humble.types["std_msgs/msg/Header"],
        humble.types["builtin_interfaces/msg/Time"],
    )
    message_t = store.types[JOINT_STATE]
    path = tmp_path / "custom.mcap"
    with open(path, "wb") as handle:
        writer = Writer(handle)
        writer.start(profile="ros2")
        schema = writer.register_schema(JOINT_STATE, "ros2msg", text.encode())
        channels = [writer.register_channel(t, "cdr", schema) for t in TOPICS]
        for k in range(50):
            for cid in channels:
                msg = message_t(
                    header=header_t(stamp=time_t(sec=1, nanosec=k * 1000), frame_id=""),
                    name=["a"], position=np.array([0.5 * k]), velocity=np.array([]),
                    effort=np.array([float(k)]), mode=3,
                )  # fmt: skip
                writer.add_message(cid, k, bytes(store.serialize_cdr(msg, JOINT_STATE)), k)
        writer.finish()
    read = read_joint_states(path, TOPICS)
    assert any("differs from the standard" in note for note in read.scan.notes)
    got = read.topics["/motor_states"]
    assert np.array_equal(got.position[:, 0], 0.5 * np.arange(50))
    assert np.array_equal(got.stamps_ns, 1_000_000_000 + 1000 * np.arange(50))


def test_same_identification_from_every_format(tmp_path: Path, planar2_files) -> None:  # type: ignore[no-untyped-def]
    robot = load_robot(planar2_files.robot)
    original = read_joint_states(planar2_files.log, TOPICS)
    link, motor = original.topics["/joint_states"], original.topics["/motor_states"]
    reference = identify_log(planar2_files.log, robot, IdentifySettings())
    for fmt in LogFormat:
        path = _path(tmp_path, fmt)
        write_log(path, [link, motor], fmt)
        report = identify_log(path, robot, IdentifySettings())
        assert [asdict(e) for e in report.result.joints] == [
            asdict(e) for e in reference.result.joints
        ], fmt
        assert report.log.data_loss == ()


def test_split_bag_and_storage_file_given_directly(tmp_path: Path) -> None:
    import shutil

    import yaml

    link, motor = _topics(400)
    first, second = tmp_path / "a", tmp_path / "b"
    half = 200

    def part(t: TopicSamples, s: slice) -> TopicSamples:
        return TopicSamples(t.topic, t.names, t.stamps_ns[s], t.position[s], t.effort[s])

    write_log(
        first, [part(link, slice(0, half)), part(motor, slice(0, half))], LogFormat.ROS2_SQLITE
    )
    write_log(second, [part(link, slice(half, None)), part(motor, slice(half, None))],
              LogFormat.ROS2_SQLITE)  # fmt: skip
    bag = tmp_path / "split"
    bag.mkdir()
    (db0,) = first.glob("*.db3")
    (db1,) = second.glob("*.db3")
    shutil.copy(db0, bag / "split_0.db3")
    shutil.copy(db1, bag / "split_1.db3")
    meta = yaml.safe_load((first / "metadata.yaml").read_text())
    meta["rosbag2_bagfile_information"]["relative_file_paths"] = ["split_0.db3", "split_1.db3"]
    (bag / "metadata.yaml").write_text(yaml.safe_dump(meta))
    whole = read_joint_states(bag, TOPICS)
    assert np.array_equal(whole.topics["/motor_states"].position, motor.position)
    assert whole.scan.container.endswith("(2 files)")
    one = read_joint_states(bag / "split_1.db3", TOPICS)
    assert np.array_equal(one.topics["/motor_states"].position, motor.position[half:])
    assert any("1 of 2 files" in note for note in one.scan.notes)
    (bag / "metadata.yaml").unlink()
    again = read_joint_states(bag, TOPICS)
    assert np.array_equal(again.topics["/motor_states"].position, motor.position)
    assert any("no metadata.yaml" in note and "reindex" in note for note in again.scan.notes)


def test_a_bag_without_stored_definitions_uses_the_standard_typestore(tmp_path: Path) -> None:
    import sqlite3

    link, motor = _topics()
    path = tmp_path / "bag"
    write_log(path, [link, motor], LogFormat.ROS2_SQLITE)
    (db,) = path.glob("*.db3")
    with sqlite3.connect(db) as con:
        con.execute("DELETE FROM message_definitions")
    con.close()
    read = read_joint_states(path, TOPICS)
    assert np.array_equal(read.topics["/motor_states"].effort, motor.effort)
    assert any("standard" in n and "ros2_humble" in n for n in read.scan.notes)


def test_missing_topic_lists_the_topics_present(planar2_files) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(
        MissingTopicError,
        match=r"/nope .*in the log: /joint_states \[sensor_msgs/msg/JointState\], /motor_states",
    ):
        read_joint_states(planar2_files.log, ["/joint_states", "/nope"])


def test_robot_joint_missing_from_the_log_is_named(planar2_files) -> None:  # type: ignore[no-untyped-def]
    topics = read_joint_states(planar2_files.log, TOPICS).topics
    with pytest.raises(MissingJointError, match=r"joint elbow .* /joint_states"):
        align(signals_of(topics["/joint_states"], topics["/motor_states"]), ("joint1", "elbow"),
              planar2_files.log)  # fmt: skip


def test_not_a_log(tmp_path: Path) -> None:
    path = tmp_path / "junk.mcap"
    path.write_bytes(b"this is not an mcap file at all" * 10)
    with pytest.raises(LogError, match=r"junk\.mcap.*not a log"):
        read_joint_states(path, TOPICS)


def test_names_that_change_order_or_grow_midway_are_matched_by_name(tmp_path: Path) -> None:
    """The reader's preallocated arrays give way when a message's names differ."""
    from mcap.writer import Writer

    from hgcli.logs.decode.ros2_msgs import joint_state_schema

    _link, motor = _topics(400)
    first = TopicSamples(motor.topic, motor.names, motor.stamps_ns[:150], motor.position[:150],
                         motor.effort[:150])  # fmt: skip
    swapped = TopicSamples(motor.topic, motor.names[::-1], motor.stamps_ns[150:300],
                           motor.position[150:300, ::-1], motor.effort[150:300, ::-1])  # fmt: skip
    grown = TopicSamples(motor.topic, (*motor.names, "extra"), motor.stamps_ns[300:],
                         np.column_stack([motor.position[300:], np.ones(100)]),
                         np.column_stack([motor.effort[300:], np.ones(100)]))  # fmt: skip
    path = tmp_path / "names.mcap"
    with open(path, "wb") as handle:
        writer = Writer(handle, chunk_size=4096)
        writer.start(profile="ros2")
        schema = writer.register_schema(JOINT_STATE, "ros2msg", joint_state_schema().encode())
        channel = writer.register_channel(motor.topic, "cdr", schema)
        for part in (first, swapped, grown):
            for k, payload in enumerate(payloads(part, Encoding.CDR)):
                stamp = int(part.stamps_ns[k])
                writer.add_message(channel, stamp, payload, stamp)
        writer.finish()
    got = read_joint_states(path, [motor.topic]).topics[motor.topic]
    assert got.names == (*motor.names, "extra")
    assert np.array_equal(got.position[:, :3], motor.position)
    assert np.array_equal(got.effort[:, :3], motor.effort)
    assert np.all(np.isnan(got.position[:300, 3]))
    assert np.all(got.position[300:, 3] == 1.0)
