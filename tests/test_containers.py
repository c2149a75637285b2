"""Each container reader on its own (hgcli.logs.containers): tiny logs written by the real
libraries (mcap, rosbags), read back message for message, in seconds, no simulation."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest

from hgcli.errors import LogError
from hgcli.logs.containers import mcap, ros1, ros2
from hgcli.logs.containers.base import Connection, ContainerReader, RawBatch, Scan
from hgcli.logs.decode.jointstate import Encoding
from hgcli.signals import TopicSamples
from hgcli.sim.formats import LogFormat
from hgcli.sim.writers import payloads, write_log

DELAY_NS = 200_000  # write_log's receive delay: log time = stamp + this
COUNT = 60
READERS: dict[LogFormat, tuple[ContainerReader, Encoding, str]] = {
    LogFormat.MCAP: (mcap.read, Encoding.CDR, "MCAP"),
    LogFormat.MCAP_JSON: (mcap.read, Encoding.JSON, "MCAP"),
    LogFormat.MCAP_ROS1: (mcap.read, Encoding.ROS1, "MCAP"),
    LogFormat.ROS1: (ros1.read, Encoding.ROS1, "ROS 1 bag"),
    LogFormat.ROS1_BZ2: (ros1.read, Encoding.ROS1, "ROS 1 bag"),
    LogFormat.ROS1_LZ4: (ros1.read, Encoding.ROS1, "ROS 1 bag"),
    LogFormat.ROS2_SQLITE: (ros2.read_directory, Encoding.CDR, "ROS 2 bag"),
    LogFormat.ROS2_MCAP: (ros2.read_directory, Encoding.CDR, "ROS 2 bag"),
}


def _topics() -> list[TopicSamples]:
    """Two JointState topics, 100 Hz, interleaved stamps, distinct values in every message."""
    t = np.arange(COUNT, dtype=np.int64) * 10_000_000 + 1_700_000_000_000_000_000
    k = np.arange(COUNT, dtype=float)[:, None]
    names = ("joint1", "joint2")
    link = TopicSamples("/joint_states", names, t, np.hstack([k, -k]) * 1e-3,
                        np.full((COUNT, 2), np.nan))  # fmt: skip
    motor = TopicSamples("/motor_states", names, t + 5_000_000,
                         np.hstack([k, k]) * 2e-3, np.hstack([k, -k]) * 0.5)  # fmt: skip
    return [link, motor]


def _written(tmp_path: Path, fmt: LogFormat) -> Path:
    path = tmp_path / f"log{fmt.suffix}"
    write_log(path, _topics(), fmt, receive_delay_ns=DELAY_NS, chunk_size=1024)
    return path


Messages = dict[str, list[tuple[int, bytes]]]  # topic -> (log time [ns], payload)


def _read(
    reader: ContainerReader, path: Path, want: Callable[[Connection], bool] | None = None
) -> tuple[Scan, Messages]:
    """Every (log time, payload) per topic, and the reader's scan."""
    scan = Scan(path, "")
    found: Messages = {}
    batches: Iterator[tuple[Connection, RawBatch]] = reader(path, scan, want or (lambda c: True))
    for conn, batch in batches:
        found.setdefault(conn.topic, []).extend(
            (int(batch.log_time_ns[i]), batch.payload(i)) for i in range(batch.count)
        )
    return scan, found


@pytest.mark.parametrize("fmt", list(READERS), ids=[f.value for f in READERS])
def test_a_reader_returns_every_message_as_written(tmp_path: Path, fmt: LogFormat) -> None:
    """Every message of every topic, its bytes and log time as the library wrote them, the
    connections with their type and encoding, and no loss."""
    reader, encoding, container = READERS[fmt]
    scan, found = _read(reader, _written(tmp_path, fmt))
    assert scan.container.startswith(container)
    assert scan.losses == []
    for topic in _topics():
        got = sorted(found[topic.topic])
        assert [p for _, p in got] == payloads(topic, encoding)
        assert [t for t, _ in got] == (topic.stamps_ns + DELAY_NS).tolist()
    connections = {c.topic: c for c in scan.connections.values()}
    assert set(connections) == {"/joint_states", "/motor_states"}
    for conn in connections.values():
        assert conn.msgtype in ("sensor_msgs/msg/JointState", "sensor_msgs/JointState")
        assert conn.encoding == encoding.value


@pytest.mark.parametrize("fmt", list(READERS), ids=[f.value for f in READERS])
def test_a_reader_yields_only_what_is_wanted_and_lists_the_rest(
    tmp_path: Path, fmt: LogFormat
) -> None:
    reader = READERS[fmt][0]
    scan, found = _read(reader, _written(tmp_path, fmt), lambda c: c.topic == "/motor_states")
    assert set(found) == {"/motor_states"}
    assert len(found["/motor_states"]) == COUNT
    assert {c.topic for c in scan.connections.values()} == {"/joint_states", "/motor_states"}


def _storage(path: Path) -> Path:
    """The file whose bytes hold the messages (a bag directory's storage file)."""
    if not path.is_dir():
        return path
    (stored,) = [p for p in path.iterdir() if p.suffix in (".db3", ".mcap")]
    return stored


@pytest.mark.parametrize("fmt", list(READERS), ids=[f.value for f in READERS])
def test_a_cut_file_gives_what_survived_and_says_what_was_lost(
    tmp_path: Path, fmt: LogFormat
) -> None:
    """The file cut at 60 % (a recording killed mid-write): each message read is one that
    was written, unchanged, and the loss is reported (a compressed ROS 1 chunk or a
    rosbag2 MCAP's one chunk cut is lost whole); a cut sqlite3 database is refused in one
    error that names its repair."""
    reader, encoding, _ = READERS[fmt]
    path = _written(tmp_path, fmt)
    stored = _storage(path)
    data = stored.read_bytes()
    stored.write_bytes(data[: int(0.6 * len(data))])
    if fmt is LogFormat.ROS2_SQLITE:
        with pytest.raises(LogError, match=r"malformed.*sqlite3 FILE \.recover"):
            _read(reader, path)
        return
    scan, found = _read(reader, path)
    written = {
        t.topic: dict(zip((t.stamps_ns + DELAY_NS).tolist(), payloads(t, encoding), strict=True))
        for t in _topics()
    }
    total = 0
    for topic, messages in found.items():
        for log_time, payload in messages:
            assert written[topic][log_time] == payload
        total += len(messages)
    assert total < 2 * COUNT
    assert scan.losses, "a cut file's loss must be reported"
