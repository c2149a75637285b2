"""A corpus of damaged and hostile logs, each run through the real ``hgobs`` process.

Every case has a documented behaviour (docs/ingestion.md): exit code 0 (read
fine, maybe with warnings), 1 (cannot be used), 3 (used, with data loss), one
clear line naming the file and the problem, never a traceback, a few seconds
and well under 1 GiB of memory.
"""

from __future__ import annotations

import os
import resource
import shutil
import sqlite3
import struct
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from hgcli.logs.contract import TopicContract
from hgcli.robot.file import JointSpec, robot_toml
from hgcli.signals import TopicSamples
from hgcli.sim.formats import LogFormat
from hgcli.sim.output import topics_of
from hgcli.sim.writers import write_log

from .conftest import arm_config, simulated

NAMES = ("joint1", "joint2")
SECONDS = 4000  # samples (4 s at 1 kHz)
MAX_SECONDS = 15.0  # per case, including interpreter start-up
MAX_RSS_BYTES = 1 << 30


@dataclass(frozen=True)
class Base:
    dir: Path
    robot: Path
    topics: tuple[TopicSamples, TopicSamples]
    mcap: Path  # zstd chunks of 32 KiB
    plain: Path  # uncompressed chunks
    ros1: Path
    sqlite: Path  # rosbag2 directory

    def chunks(self, path: Path):  # type: ignore[no-untyped-def]
        with open(path, "rb") as stream:
            return make_reader(stream).get_summary().chunk_indexes


def _cut(t: TopicSamples, n: int) -> TopicSamples:
    return TopicSamples(t.topic, t.names, t.stamps_ns[:n], t.position[:n], t.effort[:n])


@pytest.fixture(scope="module")
def base(tmp_path_factory: pytest.TempPathFactory) -> Base:
    out = tmp_path_factory.mktemp("corpus")
    link, motor = (
        _cut(t, SECONDS) for t in topics_of(simulated(2, True), 0, NAMES, TopicContract())
    )
    inertia = arm_config(2, True).model.rotor_inertia
    robot = out / "robot.toml"
    robot.write_text(
        robot_toml("planar2", tuple(JointSpec(n, j) for n, j in zip(NAMES, inertia, strict=True)))
    )
    paths = {}
    for name, fmt in (("ros1", LogFormat.ROS1), ("sqlite", LogFormat.ROS2_SQLITE)):
        paths[name] = out / f"base-{fmt.value}{fmt.suffix}"
        write_log(paths[name], [link, motor], fmt)
    mcap, plain = out / "base.mcap", out / "plain.mcap"
    write_log(mcap, [link, motor], chunk_size=32 * 1024)
    write_log(plain, [link, motor], chunk_size=32 * 1024, compressed=False)
    return Base(out, robot, (link, motor), mcap, plain, paths["ros1"], paths["sqlite"])


def _run(log: Path, robot: Path, *extra: str) -> tuple[int, str, float]:
    start = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-m", "hgcli", "identify", str(log), "--robot", str(robot), "-q", *extra],
        capture_output=True, text=True, timeout=60, check=False,
    )  # fmt: skip
    return proc.returncode, proc.stderr + proc.stdout, time.perf_counter() - start


def _fresh(path: Path) -> Path:
    """``path`` with nothing there (cases are made again by the second test)."""
    if path.is_dir():
        shutil.rmtree(path)
    elif path.exists():
        path.unlink()
    return path


def _copy(base: Base, path: Path, name: str) -> Path:
    target = _fresh(base.dir / name)
    if path.is_dir():
        shutil.copytree(path, target)
    else:
        shutil.copy(path, target)
    return target


def _patch(path: Path, offset: int, data: bytes) -> None:
    with open(path, "r+b") as handle:
        handle.seek(offset)
        handle.write(data)


def _chunk_data_offset(base: Base, path: Path, k: int) -> tuple[int, int]:
    """(offset of chunk k's record, offset of its compressed data)."""
    index = base.chunks(path)[k]
    fixed = 9 + 8 + 8 + 8 + 4
    return index.chunk_start_offset, index.chunk_start_offset + fixed + 4 + len(
        index.compression
    ) + 8


# --- the cases: each makes a file and says what hgobs must do with it ---------------------------


def empty(base: Base) -> Path:
    path = base.dir / "empty.mcap"
    path.write_bytes(b"")
    return path


def random_bytes(base: Base) -> Path:
    path = base.dir / "random.mcap"
    path.write_bytes(np.random.default_rng(0).bytes(200_000))
    return path


def wrong_magic(base: Base) -> Path:
    path = _copy(base, base.mcap, "magic.mcap")
    _patch(path, 0, b"\x88")
    return path


def truncated(fraction: float) -> Callable[[Base], Path]:
    def make(base: Base) -> Path:
        data = base.mcap.read_bytes()
        path = base.dir / f"truncated{int(fraction * 100)}.mcap"
        path.write_bytes(data[: int(len(data) * fraction)])
        return path

    make.__name__ = f"truncated_{int(fraction * 100)}pct"
    return make


def flip_compressed(base: Base) -> Path:
    path = _copy(base, base.mcap, "flip-zstd.mcap")
    _, data_at = _chunk_data_offset(base, path, 5)
    byte = path.read_bytes()[data_at + 3000]
    _patch(path, data_at + 3000, bytes([byte ^ 0x10]))
    return path


def flip_uncompressed(base: Base) -> Path:
    path = _copy(base, base.plain, "flip-plain.mcap")
    _, data_at = _chunk_data_offset(base, path, 5)
    byte = path.read_bytes()[data_at + 3001]
    _patch(path, data_at + 3001, bytes([byte ^ 0x01]))  # one bit of a position double
    return path


def flip_unchunked(base: Base) -> Path:
    """Messages outside chunks are covered only by the data section's CRC."""
    from mcap.writer import Writer

    from hgcli.logs.decode.jointstate import Encoding
    from hgcli.logs.decode.ros2_msgs import JOINT_STATE, joint_state_schema
    from hgcli.sim.writers import payloads

    path = _fresh(base.dir / "flip-unchunked.mcap")
    with open(path, "wb") as handle:
        writer = Writer(handle, use_chunking=False, enable_data_crcs=True)
        writer.start(profile="ros2")
        schema = writer.register_schema(JOINT_STATE, "ros2msg", joint_state_schema().encode())
        for topic in base.topics:
            cid = writer.register_channel(topic.topic, "cdr", schema)
            for k, p in enumerate(payloads(topic, Encoding.CDR)):
                writer.add_message(cid, int(topic.stamps_ns[k]), p, int(topic.stamps_ns[k]))
        writer.finish()
    middle = path.stat().st_size // 3
    byte = path.read_bytes()[middle]
    _patch(path, middle, bytes([byte ^ 0x04]))
    return path


def unknown_compression(base: Base) -> Path:
    path = _copy(base, base.mcap, "zstx.mcap")
    _start, data_at = _chunk_data_offset(base, path, 3)
    _patch(path, data_at - 8 - 4, b"zstx")
    return path


def _summary_start(path: Path) -> int:
    data = path.read_bytes()
    return int(struct.unpack_from("<Q", data, len(data) - 8 - 20)[0])


def summary_removed(base: Base) -> Path:
    data = base.mcap.read_bytes()
    start = _summary_start(base.mcap)
    footer = struct.pack("<BQQQI", 2, 20, 0, 0, 0)
    path = base.dir / "nosummary.mcap"
    path.write_bytes(data[:start] + footer + data[-8:])
    return path


def huge_chunk_length(base: Base) -> Path:
    path = _copy(base, base.mcap, "huge-record.mcap")
    start, _ = _chunk_data_offset(base, path, 4)
    _patch(path, start + 1, struct.pack("<Q", 1 << 62))
    return path


def huge_uncompressed_size(base: Base) -> Path:
    path = _copy(base, base.mcap, "huge-size.mcap")
    start, _ = _chunk_data_offset(base, path, 4)
    _patch(path, start + 9 + 16, struct.pack("<Q", 1 << 40))
    return path


def bomb(base: Base) -> Path:
    """A chunk that decompresses to more than it claims."""
    path = _copy(base, base.mcap, "bomb.mcap")
    start, _ = _chunk_data_offset(base, path, 4)
    _patch(path, start + 9 + 16, struct.pack("<Q", 1000))
    return path


def huge_record_no_summary(base: Base) -> Path:
    path = _copy(base, summary_removed(base), "huge-nosummary.mcap")
    start, _ = _chunk_data_offset(base, base.mcap, 4)
    _patch(path, start + 1, struct.pack("<Q", 1 << 62))
    return path


def _rewritten(
    base: Base, name: str, edit: Callable[[TopicSamples, TopicSamples], list[TopicSamples]]
) -> Path:
    path = base.dir / name
    write_log(path, edit(*base.topics))
    return path


def non_finite(base: Base) -> Path:
    def edit(link: TopicSamples, motor: TopicSamples) -> list[TopicSamples]:
        position = link.position.copy()
        position[1500:1505, 0] = np.nan
        position[2500, 1] = np.inf
        return [TopicSamples(link.topic, link.names, link.stamps_ns, position, link.effort), motor]

    return _rewritten(base, "nan.mcap", edit)


def _write_as_received(path: Path, topics: list[TopicSamples]) -> None:
    """Each topic's messages in the given order, log (receive) time increasing in that order."""
    from mcap.writer import Writer

    from hgcli.logs.decode.jointstate import Encoding
    from hgcli.logs.decode.ros2_msgs import JOINT_STATE, joint_state_schema
    from hgcli.sim.writers import payloads

    with open(path, "wb") as handle:
        writer = Writer(handle, chunk_size=32 * 1024)
        writer.start(profile="ros2")
        schema = writer.register_schema(JOINT_STATE, "ros2msg", joint_state_schema().encode())
        channels: dict[str, int] = {}
        for topic in topics:
            cid = channels.setdefault(
                topic.topic, writer.register_channel(topic.topic, "cdr", schema)
            )
            start = int(topics[0].stamps_ns[0])
            for k, p in enumerate(payloads(topic, Encoding.CDR)):
                writer.add_message(cid, start + k * 1_000_000, p, int(topic.stamps_ns[k]))
        writer.finish()


def duplicated_and_out_of_order(base: Base) -> Path:
    link, motor = base.topics
    rows = np.arange(motor.count)
    rows[2000:2100] = rows[2000:2100][::-1]
    rows = np.concatenate([rows[:3000], rows[100:150], rows[3000:]])
    picked = TopicSamples(motor.topic, motor.names, motor.stamps_ns[rows],
                          motor.position[rows], motor.effort[rows])  # fmt: skip
    path = base.dir / "disorder.mcap"
    _write_as_received(path, [link, picked])
    return path


def reordered_names(base: Base) -> Path:
    link, motor = base.topics
    half = motor.count // 2
    first = TopicSamples(motor.topic, motor.names, motor.stamps_ns[:half],
                         motor.position[:half], motor.effort[:half])  # fmt: skip
    second = TopicSamples(motor.topic, motor.names[::-1], motor.stamps_ns[half:],
                          motor.position[half:, ::-1], motor.effort[half:, ::-1])  # fmt: skip
    path = base.dir / "reordered.mcap"
    _write_as_received(path, [link, first, second])
    return path


def no_schema(base: Base) -> Path:
    from mcap.writer import Writer

    from hgcli.logs.decode.jointstate import Encoding
    from hgcli.sim.writers import payloads

    path = base.dir / "noschema.mcap"
    with open(path, "wb") as handle:
        writer = Writer(handle)
        writer.start()
        for topic in base.topics:
            cid = writer.register_channel(topic.topic, "cdr", 0)
            for k, p in enumerate(payloads(topic, Encoding.CDR)):
                writer.add_message(cid, int(topic.stamps_ns[k]), p, int(topic.stamps_ns[k]))
        writer.finish()
    return path


def ros1_truncated(base: Base) -> Path:
    data = base.ros1.read_bytes()
    path = base.dir / "truncated.bag"
    path.write_bytes(data[: int(0.6 * len(data))])
    return path


def ros1_unindexed(base: Base) -> Path:
    data = bytearray(base.ros1.read_bytes())
    at = data.index(b"index_pos=") + len(b"index_pos=")
    (index_pos,) = struct.unpack_from("<Q", data, at)
    data[at : at + 8] = struct.pack("<Q", 0)
    path = base.dir / "unindexed.bag"
    path.write_bytes(bytes(data[:index_pos]))
    return path


def sqlite_corrupt_page(base: Base) -> Path:
    bag = _copy(base, base.sqlite, "corrupt-bag")
    (db,) = bag.glob("*.db3")
    size = db.stat().st_size
    page = 4096
    _patch(db, (size // page // 2) * page, np.random.default_rng(1).bytes(page))
    return bag


def sqlite_wal(base: Base) -> Path:
    """A bag whose last rows are still in the write-ahead journal of a crashed recorder."""
    staging = _copy(base, base.sqlite, "wal-staging")
    (db,) = staging.glob("*.db3")
    con = sqlite3.connect(db)
    rows = con.execute("SELECT topic_id, timestamp, data FROM messages WHERE id > 6000").fetchall()
    con.execute("DELETE FROM messages WHERE id > 6000")
    con.commit()
    con.close()
    con = sqlite3.connect(db)
    con.execute("PRAGMA journal_mode=WAL")
    con.execute("PRAGMA wal_autocheckpoint=0")
    con.executemany("INSERT INTO messages (topic_id, timestamp, data) VALUES (?, ?, ?)", rows)
    con.commit()
    crashed = _fresh(base.dir / "wal-bag")
    crashed.mkdir()
    for f in staging.iterdir():  # copy while the recorder still holds the journal
        shutil.copy(f, crashed / f.name)
    con.close()
    (crashed / f"{db.name}-shm").unlink(missing_ok=True)
    assert (crashed / f"{db.name}-wal").stat().st_size > 0
    return crashed


def empty_directory(base: Base) -> Path:
    path = base.dir / "empty-dir"
    path.mkdir()
    return path


def directory_without_bag(base: Base) -> Path:
    path = base.dir / "not-a-bag"
    path.mkdir()
    (path / "notes.txt").write_text("hello")
    return path


def missing_topic(base: Base) -> Path:
    return base.mcap


CASES: list[tuple[Callable[[Base], Path], int, tuple[str, ...], tuple[str, ...]]] = [
    # (make, exit code, fragments of stderr, extra options)
    (empty, 1, ("empty.mcap", "is empty"), ()),
    (random_bytes, 1, ("random.mcap", "not a log hgobs can read"), ()),
    (wrong_magic, 1, ("magic.mcap", "not a log hgobs can read"), ()),
    (
        truncated(0.01),
        1,
        ("truncated1.mcap", "no topic /joint_states", "after data loss", "mcap recover"),
        (),
    ),
    (truncated(0.10), 3, ("data loss", "truncated or corrupt", "recovered t = 0.000 s to 0.3"), ()),
    (truncated(0.50), 3, ("data loss", "truncated", "mcap recover", "recovered t = 0.000 s"), ()),
    (truncated(0.99), 3, ("data loss", "truncated", "recovered t = 0.000 s to 3.9"), ()),
    (flip_compressed, 3, ("data loss", "chunk at byte", "lost)"), ()),
    (flip_uncompressed, 3, ("data loss", "fails its CRC", "lost)"), ()),
    (flip_unchunked, 1, ("data section fails its CRC", "messages outside chunks are not used"), ()),
    (unknown_compression, 3, ("data loss", "unknown compression 'zstx'"), ()),
    (summary_removed, 0, (), ()),
    (huge_chunk_length, 3, ("data loss", "not where the index says"), ()),
    (huge_uncompressed_size, 3, ("data loss", "over hgobs' limit of 64 MiB per chunk"), ()),
    (bomb, 3, ("data loss", "decompresses to 1001 bytes, not 1000"), ()),
    (huge_record_no_summary, 3, ("data loss", "claims 4611686018427387904 bytes"), ()),
    (
        missing_topic,
        1,
        (
            "no topic /drive",
            "topics in the log: /joint_states [sensor_msgs/msg/JointState],"
            " /motor_states [sensor_msgs/msg/JointState]",
        ),
        ("--motor-topic", "/drive"),
    ),
    (non_finite, 0, ("dropped 6 samples with NaN/Inf", "t = 1.500-1.504 s, 2.500 s"), ()),
    (
        duplicated_and_out_of_order,
        0,
        (
            "/motor_states: 149 samples out of stamp order; sorted",
            "50 samples repeat an earlier stamp",
        ),
        (),
    ),
    (reordered_names, 0, (), ()),
    (no_schema, 1, ("noschema.mcap", "has no schema"), ()),
    (ros1_truncated, 3, ("data loss", "truncated", "rosbag reindex"), ()),
    (ros1_unindexed, 0, ("unindexed", "rosbag reindex"), ()),
    (sqlite_corrupt_page, 3, ("data loss", "unreadable", ".recover"), ()),
    (sqlite_wal, 0, ("write-ahead journal", "input is untouched"), ()),
    (empty_directory, 1, ("empty-dir", "empty directory"), ()),
    (directory_without_bag, 1, ("not-a-bag", "not a ROS 2 bag"), ()),
]


def _snapshot(path: Path) -> dict[str, bytes]:
    files = [path] if path.is_file() else sorted(p for p in path.rglob("*") if p.is_file())
    return {str(f): f.read_bytes() for f in files}


@pytest.mark.parametrize(("make", "code", "fragments", "extra"), CASES,
                         ids=[c[0].__name__ for c in CASES])  # fmt: skip
def test_damaged_file(base: Base, make, code: int, fragments: tuple[str, ...], extra) -> None:  # type: ignore[no-untyped-def]
    path = make(base)
    before = _snapshot(path)
    exit_code, output, seconds = _run(path, base.robot, *extra)
    assert "Traceback" not in output
    assert exit_code == code, output
    for fragment in fragments:
        assert fragment in output, output
    if code == 1:
        errors = [line for line in output.splitlines() if line.startswith("hgobs: error:")]
        assert len(errors) == 1, output
        assert errors == output.strip().splitlines()[-1:], output
    assert seconds < MAX_SECONDS
    assert _snapshot(path) == before  # inputs are never modified, nothing written beside them
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    assert usage.ru_maxrss * 1024 < MAX_RSS_BYTES


def test_recovered_data_is_right(base: Base) -> None:
    """What survives damage is exactly the original data, never altered numbers."""
    from hgcli.logs.reader import read_joint_states

    link, motor = base.topics
    for make in (flip_uncompressed, flip_compressed, truncated(0.5), summary_removed, sqlite_wal,
                 sqlite_corrupt_page, ros1_truncated, ros1_unindexed):  # fmt: skip
        name = make.__name__
        path = base.dir / f"check-{name}"
        made = make(base)
        os.replace(made, _fresh(path))
        read = read_joint_states(path, [link.topic, motor.topic])
        for original in (link, motor):
            got = read.topics[original.topic]
            rows = np.searchsorted(original.stamps_ns, got.stamps_ns)
            assert np.array_equal(original.stamps_ns[rows], got.stamps_ns), name
            assert np.array_equal(original.position[rows], got.position), name
        if name in ("summary_removed", "sqlite_wal", "ros1_unindexed"):
            assert read.topics[motor.topic].count == motor.count, name
            assert not read.scan.losses, name
        else:
            assert read.topics[motor.topic].count < motor.count, name
            assert read.scan.losses, name
