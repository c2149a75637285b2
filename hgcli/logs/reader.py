"""The one reader interface: any log in, JointState topics out as arrays.

:func:`read_joint_states` recognises the container (MCAP file, ROS 2 bag
directory or its sqlite3 / MCAP storage file, ROS 1 bag) by its magic bytes,
streams the wanted topics' messages through the batch decoder and returns one
:class:`~hgcli.signals.TopicSamples` per topic, in the order the file holds
them (sorting, de-duplication and gaps are :mod:`hgcli.logs.align`'s job), with
the container's :class:`~hgcli.logs.container.Scan` (data loss, notes).
"""

from __future__ import annotations

import sqlite3
import struct
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hgcli.errors import DamagedLogError, LogError, MissingTopicError
from hgcli.logs.container import Connection, Scan
from hgcli.logs.contract import TimeSource
from hgcli.logs.definitions import Decoder, decoder_for, is_joint_state
from hgcli.logs.jointstate import JointStateBlock, MalformedMessageError, RawBatch
from hgcli.signals import FloatArray, IntArray, TopicSamples

ProgressFn = Callable[[int, int], None]  # (bytes read, bytes in total)

_MCAP_MAGIC = b"\x89MCAP0\r\n"
_ROS1_MAGIC = b"#ROSBAG V2.0\n"
_SQLITE_MAGIC = b"SQLite format 3\x00"


@dataclass(frozen=True)
class LogRead:
    """JointState topics of one log, and what reading it found."""

    topics: dict[str, TopicSamples]
    scan: Scan


def open_log(
    path: Path, scan: Scan, want: Callable[[Connection], bool]
) -> Iterator[tuple[Connection, RawBatch]]:
    """Batches of the wanted connections' messages from whatever container ``path`` is.

    Damage a reader did not anticipate (an exception from parsing hostile bytes)
    still ends as one :class:`~hgcli.errors.LogError` naming the file.
    """
    batches = _container(path, scan, want)
    try:
        yield from batches
    except (ValueError, IndexError, KeyError, OverflowError, MemoryError, OSError, EOFError,
            UnicodeError, sqlite3.Error, struct.error) as err:  # fmt: skip
        hint = f"; {scan.remedy}" if scan.remedy else ""
        raise LogError(path, f"cannot read ({type(err).__name__}: {err}){hint}") from err


def _container(
    path: Path, scan: Scan, want: Callable[[Connection], bool]
) -> Iterator[tuple[Connection, RawBatch]]:
    from hgcli.logs import mcap_file, ros1_bag, ros2_bag

    if path.is_dir():
        return ros2_bag.read_directory(path, scan, want)
    if not path.exists():
        raise LogError(path, "no such file or directory")
    try:
        with open(path, "rb") as stream:
            head = stream.read(16)
    except OSError as err:
        raise LogError(path, f"cannot open: {err.strerror or err}") from err
    if not head:
        raise LogError(path, "is empty (0 bytes); not a log")
    if head.startswith(_MCAP_MAGIC):
        return ros2_bag.read_storage_file(path, scan, want, mcap_file.read)
    if head.startswith(_ROS1_MAGIC):
        return ros1_bag.read(path, scan, want)
    if head.startswith(_SQLITE_MAGIC):
        return ros2_bag.read_storage_file(path, scan, want, ros2_bag.read_sqlite)
    if head.startswith(_MCAP_MAGIC[:5]) or head.startswith(b"#ROSBAG"):
        raise LogError(path, f"unsupported format version {head[:13]!r}")
    raise LogError(
        path,
        "not a log hgobs can read: no MCAP, ROS 1 bag or ROS 2 sqlite3 magic bytes"
        " (random bytes or a different file type)",
    )


class _Accumulator:
    """One topic's decoded blocks in file order; joint columns are the union of names."""

    def __init__(self, topic: str, time_source: TimeSource) -> None:
        self.topic = topic
        self.time_source = time_source
        self.names: list[str] = []
        self.parts: list[tuple[IntArray, list[int], FloatArray, FloatArray | None]] = []
        self.malformed = 0
        # Preallocated output while every block has the first block's names (its size is
        # the container's message count; see _fill): one copy from the batch, none after.
        self.expected = 0
        self.filled: tuple[IntArray, FloatArray, FloatArray | None] | None = None
        self.count = 0

    def add(self, batch: RawBatch, blocks: list[JointStateBlock]) -> None:
        for block in blocks:  # keep file order within each block
            rows = block.rows
            ordered = rows.size < 2 or bool(np.all(rows[1:] > rows[:-1]))
            self._add_block(batch, block, None if ordered else np.argsort(rows, kind="stable"))

    def _add_block(self, batch: RawBatch, block: JointStateBlock, order: IntArray | None) -> None:
        for name in block.names:
            if name not in self.names:
                self.names.append(name)
        columns = [self.names.index(n) for n in block.names]
        if self.time_source is TimeSource.HEADER:
            stamps = block.header_ns
        else:
            stamps = batch.log_time_ns[block.rows]
        position, effort = block.position, block.effort
        if order is not None:
            stamps, position = stamps[order], position[order]
            effort = None if effort is None else effort[order]
        if self._fill(block.names, stamps, position, effort):
            return
        position = np.asarray(position, dtype=np.float64)
        effort = None if effort is None else np.asarray(effort, dtype=np.float64)
        self.parts.append(
            (stamps, columns, position.copy(), None if effort is None else effort.copy())
        )

    def _fill(self, names: tuple[str, ...], stamps: IntArray, position: FloatArray,
              effort: FloatArray | None) -> bool:  # fmt: skip
        """Copy a block into the preallocated arrays; False (and spill them) when it cannot."""
        n = stamps.size
        if not self.expected or self.parts:
            return False
        if self.filled is None:
            width = len(names)
            has_effort = np.full((self.expected, width), np.nan) if effort is not None else None
            self.filled = (np.empty(self.expected, np.int64), np.empty((self.expected, width)),
                           has_effort)  # fmt: skip
        out_stamps, out_position, out_effort = self.filled
        if (
            list(names) != self.names
            or self.count + n > self.expected
            or (effort is not None and out_effort is None)
        ):
            self._spill()
            return False
        rows = slice(self.count, self.count + n)
        out_stamps[rows], out_position[rows] = stamps, position
        if out_effort is not None and effort is not None:
            out_effort[rows] = effort
        self.count += n
        return True

    def _spill(self) -> None:
        """Turn what is preallocated into an ordinary part (names changed or count was off)."""
        if self.filled is not None and self.count:
            s, p, e = self.filled
            k = self.count
            whole = list(range(p.shape[1]))
            self.parts.append(
                (s[:k].copy(), whole, p[:k].copy(), None if e is None else e[:k].copy())
            )
        self.filled, self.expected, self.count = None, 0, 0

    def samples(self) -> TopicSamples:
        """One array per field; a single concatenation when every part has every column."""
        if self.filled is not None and not self.parts:
            stamps_all, position_all, effort_all = self.filled
            k = self.count
            position = position_all[:k]
            effort = np.full(position.shape, np.nan) if effort_all is None else effort_all[:k]
            return TopicSamples(self.topic, tuple(self.names), stamps_all[:k], position, effort)
        width = len(self.names)
        stamps = np.concatenate([p[0] for p in self.parts])
        whole = list(range(width))
        uniform = all(p[1] == whole for p in self.parts)
        if uniform:
            position = np.concatenate([p[2] for p in self.parts])
        else:
            position = self._scatter(width, [(p[1], p[2]) for p in self.parts])
        if uniform and all(p[3] is not None for p in self.parts):
            effort = np.concatenate([p[3] for p in self.parts if p[3] is not None])
        else:
            effort = self._scatter(width, [(p[1], p[3]) for p in self.parts])
        return TopicSamples(self.topic, tuple(self.names), stamps, position, effort)

    def _scatter(self, width: int, parts: list[tuple[list[int], FloatArray | None]]) -> FloatArray:
        """NaN-filled (T, width) with each part's columns written into its rows."""
        sizes = [p[0].size for p in self.parts]
        out = np.full((sum(sizes), width), np.nan)
        row = 0
        for (columns, values), n in zip(parts, sizes, strict=True):
            if values is not None:
                out[row : row + n, columns] = values
            row += n
        return out


def _decode_isolating(decoder: Decoder, batch: RawBatch) -> tuple[list[JointStateBlock], int]:
    """Decode a batch; on a malformed message decode one by one and drop the bad ones."""
    try:
        return decoder.decode(batch), 0
    except MalformedMessageError:
        pass
    blocks: list[JointStateBlock] = []
    bad = 0
    for i in range(batch.count):
        one = RawBatch(batch.data, batch.offsets[i : i + 1], batch.lengths[i : i + 1],
                       batch.log_time_ns[i : i + 1])  # fmt: skip
        try:
            for block in decoder.decode(one):
                blocks.append(
                    JointStateBlock(
                        block.names, np.array([i]), block.header_ns, block.position, block.effort
                    )
                )
        except MalformedMessageError:
            bad += 1
    return blocks, bad


def read_joint_states(
    path: Path,
    topics: Sequence[str],
    time_source: TimeSource = TimeSource.HEADER,
    progress: ProgressFn | None = None,
) -> LogRead:
    """Every message of the JointState ``topics`` in the log at ``path``."""
    scan = Scan(path, "")
    wanted = set(topics)
    accumulators = {t: _Accumulator(t, time_source) for t in topics}
    decoders: dict[str, Decoder] = {}
    for conn, batch in open_log(path, scan, lambda c: c.topic in wanted):
        accumulator = accumulators[conn.topic]
        if not accumulator.parts and accumulator.filled is None:
            accumulator.expected = scan.expected.get(conn.topic, 0)
        decoder = decoders.get(conn.key)
        if decoder is None:
            decoder = decoders[conn.key] = _decoder(path, conn, scan)
        blocks, bad = _decode_isolating(decoder, batch)
        accumulators[conn.topic].add(batch, blocks)
        accumulators[conn.topic].malformed += bad
        if progress is not None:
            progress(scan.bytes_done, scan.bytes_total)
    for acc in accumulators.values():
        if acc.malformed:
            scan.lose(f"{acc.malformed} malformed messages on {acc.topic} dropped")
    present = sorted({c.topic for c in scan.connections.values()})
    missing = [t for t in topics if t not in present]
    empty = [t for t, acc in accumulators.items() if not acc.parts and not acc.count
             and t not in missing]  # fmt: skip
    if missing or empty:
        problem = _missing_message(missing, present) if missing else ""
        if empty:
            problem = _missing_message(empty, present, "no readable messages on")
        if scan.losses:
            lost = "; ".join(loss.problem for loss in scan.losses[:3])
            problem += f" after data loss: {lost}; {scan.remedy}"
            raise DamagedLogError(path, problem)
        raise MissingTopicError(path, problem)
    return LogRead({t: acc.samples() for t, acc in accumulators.items()}, scan)


def _decoder(path: Path, conn: Connection, scan: Scan) -> Decoder:
    if not conn.msgtype and conn.encoding != "json":
        raise LogError(
            path,
            f"topic {conn.topic} has no schema, so its message type is unknown;"
            " record it with a schema (sensor_msgs/msg/JointState)",
        )
    if conn.msgtype and not is_joint_state(conn):
        raise LogError(
            path, f"topic {conn.topic} has type {conn.msgtype}, not sensor_msgs/msg/JointState"
        )
    try:
        decoder = decoder_for(conn)
    except MalformedMessageError as err:
        raise LogError(path, f"topic {conn.topic}: {err}") from err
    if decoder.note:
        scan.notes.append(decoder.note)
    return decoder


def _missing_message(missing: Sequence[str], present: Sequence[str], what: str = "no topic") -> str:
    listed = ", ".join(present) if present else "none"
    return f"{what} {', '.join(missing)} (topics in the log: {listed})"
