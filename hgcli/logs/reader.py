"""The one reader interface: any log in, signals out as arrays.

:func:`read_signals` recognises the container (MCAP file, ROS 2 bag directory or
its sqlite3 / MCAP storage file, ROS 1 bag) by its magic bytes, streams the
wanted topics' messages through a batch decoder (the JointState one of
:mod:`hgcli.logs.decode.jointstate` for JointState position and effort, the decoder of
any type of :mod:`hgcli.logs.decode.messages` for the rest) and returns one
:class:`~hgcli.signals.SignalSamples` per signal, in the order the file holds
them (sorting, de-duplication and gaps are :mod:`hgcli.logs.align`'s job), with
the container's :class:`~hgcli.logs.containers.base.Scan` (data loss, notes).
:func:`read_joint_states` reads whole JointState topics (``hgobs inspect``).
"""

from __future__ import annotations

import sqlite3
import struct
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from hgcli.errors import DamagedLogError, LogError, MissingTopicError
from hgcli.logs.containers.base import Connection, RawBatch, Scan
from hgcli.logs.contract import Signal, Source, TimeSource
from hgcli.logs.decode.definitions import Decoder, decoder_for, is_joint_state
from hgcli.logs.decode.jointstate import JointStateBlock, MalformedMessageError
from hgcli.signals import FloatArray, IntArray, SignalSamples, TopicSamples

if TYPE_CHECKING:  # the decoder of any type is imported where used: `inspect` needs none
    from hgcli.logs.decode.messages import FieldBlock, MessageDecoder, Pick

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
    from hgcli.logs.containers import ros2  # the others when the magic bytes ask for them

    if path.is_dir():
        return ros2.read_directory(path, scan, want)
    if not path.exists():
        raise LogError(path, "no such file or directory")
    if not path.is_file():  # a FIFO or a device (/dev/zero) would block or never end
        raise LogError(path, "is not a regular file (a FIFO or a device?); hgobs reads log files")
    try:
        with open(path, "rb") as stream:
            head = stream.read(16)
    except OSError as err:
        raise LogError(path, f"cannot open: {err.strerror or err}") from err
    if not head:
        raise LogError(path, "is empty (0 bytes); not a log")
    if head.startswith(_MCAP_MAGIC):
        from hgcli.logs.containers import mcap

        return ros2.read_storage_file(path, scan, want, mcap.read)
    if head.startswith(_ROS1_MAGIC):
        from hgcli.logs.containers import ros1

        return ros1.read(path, scan, want)
    if head.startswith(_SQLITE_MAGIC):
        return ros2.read_storage_file(path, scan, want, ros2.read_sqlite)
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
        # joint name -> its column, in order of appearance (a list searched per name made a
        # message of 100 000 names cost minutes)
        self.column: dict[str, int] = {}
        self.parts: list[tuple[IntArray, list[int], FloatArray, FloatArray | None]] = []
        self.malformed = 0
        self.why = ""  # the first malformed message's problem
        # Preallocated output while every block has the first block's names (its size is
        # the container's message count; see _fill): one copy from the batch, none after.
        self.expected = 0
        self.filled: tuple[IntArray, FloatArray, FloatArray | None] | None = None
        self.count = 0

    def take(self, batch: RawBatch, decoder: Decoder, scan: Scan) -> None:
        """Decode ``batch`` into this topic, malformed messages dropped and counted."""
        if not self.parts and self.filled is None:
            self.expected = scan.expected.get(self.topic, 0)
        blocks, bad, why = _decode_isolating(decoder, batch)
        self.add(batch, blocks)
        self.malformed += bad
        self.why = self.why or why

    def add(self, batch: RawBatch, blocks: list[JointStateBlock]) -> None:
        for block in blocks:  # keep file order within each block
            rows = block.rows
            ordered = rows.size < 2 or bool(np.all(rows[1:] > rows[:-1]))
            self._add_block(batch, block, None if ordered else np.argsort(rows, kind="stable"))

    def _add_block(self, batch: RawBatch, block: JointStateBlock, order: IntArray | None) -> None:
        for name in block.names:
            self.column.setdefault(name, len(self.column))
        columns = [self.column[n] for n in block.names]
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
            names != tuple(self.column)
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
            return TopicSamples(self.topic, tuple(self.column), stamps_all[:k], position, effort)
        width = len(self.column)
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
        return TopicSamples(self.topic, tuple(self.column), stamps, position, effort)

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


def _decode_isolating(decoder: Decoder, batch: RawBatch) -> tuple[list[JointStateBlock], int, str]:
    """Decode a JointState batch, dropping malformed messages (:func:`_isolating`)."""

    def one_row(block: JointStateBlock, i: int) -> JointStateBlock:
        return JointStateBlock(block.names, np.array([i]), block.header_ns, block.position,
                               block.effort)  # fmt: skip

    return _isolating(decoder.decode, batch, one_row)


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
        decoder = decoders.get(conn.key)
        if decoder is None:
            decoder = decoders[conn.key] = _decoder(path, conn, scan)
        accumulators[conn.topic].take(batch, decoder, scan)
        if progress is not None:
            progress(scan.bytes_done, scan.bytes_total)
    for acc in accumulators.values():
        if acc.malformed:
            scan.lose(_dropped(acc.malformed, acc.topic, acc.why))
    readable = [t for t, acc in accumulators.items() if acc.parts or acc.count]
    _check_present(path, scan, topics, readable)
    return LogRead({t: acc.samples() for t, acc in accumulators.items()}, scan)


@dataclass(frozen=True)
class SignalRead:
    """The signals of one log that it holds, and what reading it found."""

    signals: dict[Signal, SignalSamples]
    scan: Scan


class _Fields:
    """One topic's picks, decoded by the decoder of any type, in file order."""

    def __init__(self, topic: str, picks: list[Pick], time_source: TimeSource) -> None:
        self.topic, self.picks, self.time_source = topic, picks, time_source
        self.parts: list[tuple[IntArray, tuple[tuple[tuple[str, ...] | None, FloatArray], ...]]]
        self.parts = []
        self.malformed = 0
        self.why = ""
        self.unstamped = False  # a type without a header, stamped with the log time

    def add(self, batch: RawBatch, blocks: list[FieldBlock]) -> None:
        for block in sorted(blocks, key=lambda b: int(b.rows[0])):
            if self.time_source is TimeSource.HEADER and block.header_ns is not None:
                stamps = block.header_ns
            else:
                stamps = batch.log_time_ns[block.rows]
                self.unstamped |= self.time_source is TimeSource.HEADER
            picks = tuple((names, np.array(values, copy=True)) for names, values in block.picks)
            self.parts.append((np.array(stamps, dtype=np.int64), picks))

    def samples(self, k: int) -> tuple[IntArray, tuple[str, ...] | None, FloatArray]:
        """Stamps, entry names (the union over messages) and values of pick ``k``."""
        stamps = np.concatenate([p[0] for p in self.parts])
        named = [p[1][k][0] for p in self.parts]
        widths = sorted({p[1][k][1].shape[1] for p in self.parts})
        if any(n is None for n in named) and len(widths) > 1:
            raise MalformedMessageError(
                f"{self.picks[k].field} has {widths} values in different messages"
                " and no names to match them by"
            )
        if all(n == named[0] for n in named):
            return stamps, named[0], np.concatenate([p[1][k][1] for p in self.parts])
        column: dict[str, int] = {}  # the union of names, in order of appearance
        for names in named:
            for n in names or ():
                column.setdefault(n, len(column))
        union = list(column)
        out = np.full((stamps.size, len(union)), np.nan)
        row = 0
        for names, part in zip(named, self.parts, strict=True):
            values = part[1][k][1]
            out[row : row + values.shape[0], [column[n] for n in names or ()]] = values
            row += values.shape[0]
        return stamps, tuple(union), out


def _isolating(
    decode: Callable[[RawBatch], list[Any]], batch: RawBatch, one_row: Callable[[Any, int], Any]
) -> tuple[list[Any], int, str]:
    """Decode a batch; on a malformed message decode one by one and drop the bad ones:
    (blocks, how many were dropped, the first one's problem)."""
    try:
        return decode(batch), 0, ""
    except MalformedMessageError:
        pass
    blocks: list[Any] = []
    bad, why = 0, ""
    for i in range(batch.count):
        one = RawBatch(batch.data, batch.offsets[i : i + 1], batch.lengths[i : i + 1],
                       batch.log_time_ns[i : i + 1])  # fmt: skip
        try:
            blocks += [one_row(block, i) for block in decode(one)]
        except MalformedMessageError as err:
            bad += 1
            why = why or str(err)
    return blocks, bad, why


def _dropped(count: int, topic: str, why: str) -> str:
    """The data-loss line for malformed messages, with the first one's problem: where every
    message is dropped, that problem is the stored definition's disagreement with them."""
    return f"{count} malformed messages on {topic} dropped (the first: {why})"


def _joint_state_picks(conn: Connection, picks: Sequence[Pick]) -> bool:
    """Whether the JointState decoder serves ``picks`` (its position and effort)."""
    return is_joint_state(conn) and all(
        p.field in ("position", "effort") and p.names is None for p in picks
    )


def read_signals(
    path: Path,
    sources: dict[Signal, Source],
    time_source: TimeSource = TimeSource.HEADER,
    progress: ProgressFn | None = None,
    optional: frozenset[Signal] = frozenset(),
) -> SignalRead:
    """Every sample of each signal's source in the log at ``path``; an ``optional``
    signal whose topic is not in the log is left out."""
    from hgcli.logs.decode.messages import Pick, PickError

    scan = Scan(path, "")
    picks: dict[str, list[Pick]] = {}
    for source in sources.values():
        pick = Pick(source.field, source.names)
        if pick not in picks.setdefault(source.topic, []):
            picks[source.topic].append(pick)
    joint_states: dict[str, _Accumulator] = {}
    fields: dict[str, _Fields] = {}
    decoders: dict[str, Decoder | MessageDecoder] = {}
    for conn, batch in open_log(path, scan, lambda c: c.topic in picks):
        topic = conn.topic
        found = decoders.get(conn.key)
        if found is None:
            found = decoders[conn.key] = _signal_decoder(path, conn, scan, picks[topic], sources)
        if isinstance(found, Decoder):
            joint_states.setdefault(topic, _Accumulator(topic, time_source)).take(
                batch, found, scan
            )
        else:
            fa = fields.setdefault(topic, _Fields(topic, picks[topic], time_source))
            try:
                field_blocks, bad, why = _isolating(found.decode, batch, _one_field_row)
            except PickError as err:  # found in the messages, not the type (an interface)
                raise LogError(path, f"topic {topic}: {err}") from err
            fa.add(batch, field_blocks)
            fa.malformed += bad
            fa.why = fa.why or why
        if progress is not None:
            progress(scan.bytes_done, scan.bytes_total)
    if set(joint_states) & set(fields):
        mixed = sorted(set(joint_states) & set(fields))
        raise LogError(path, f"topic {mixed[0]} holds messages of more than one type")
    malformed = [(a.topic, a.malformed, a.why) for a in joint_states.values()]
    malformed += [(f.topic, f.malformed, f.why) for f in fields.values()]
    for topic, bad, why in malformed:
        if bad:
            scan.lose(_dropped(bad, topic, why))
    for fa in fields.values():
        if fa.unstamped:
            scan.notes.append(f"topic {fa.topic}: its type has no header; samples are stamped"
                              " with the log's receive time")  # fmt: skip
    read: dict[str, int] = {t: a.count or sum(p[0].size for p in a.parts)
                            for t, a in joint_states.items()}  # fmt: skip
    read.update({t: sum(p[0].size for p in f.parts) for t, f in fields.items()})
    needed = [s.topic for signal, s in sources.items() if signal not in optional]
    _check_present(path, scan, needed, [t for t in picks if read.get(t)])
    topics = {t: a.samples() for t, a in joint_states.items() if read.get(t)}
    out: dict[Signal, SignalSamples] = {}
    for signal, source in sources.items():
        if source.topic in topics:
            out[signal] = topics[source.topic].signal(source.field)
        elif read.get(source.topic):
            fa = fields[source.topic]
            try:
                stamps, names, values = fa.samples(fa.picks.index(Pick(source.field, source.names)))
            except MalformedMessageError as err:
                raise LogError(path, f"topic {source.topic}: {err}") from err
            out[signal] = SignalSamples(source.describe(), source.topic, names, stamps, values)
    return SignalRead(out, scan)


def _one_field_row(block: FieldBlock, i: int) -> FieldBlock:
    from hgcli.logs.decode.messages import FieldBlock

    return FieldBlock(np.array([i]), block.header_ns, block.picks)


def _check_present(path: Path, scan: Scan, needed: Sequence[str], readable: Sequence[str]) -> None:
    """Raise for needed topics that are not in the log or hold no readable message."""
    present = sorted({c.topic for c in scan.connections.values()})
    missing = [t for t in dict.fromkeys(needed) if t not in present]
    empty = [t for t in dict.fromkeys(needed) if t in present and t not in readable]
    if not missing and not empty:
        return
    listed = _listing(scan)
    problem = f"no topic {', '.join(missing)} (topics in the log: {listed})" if missing else ""
    if empty:
        problem = f"no readable messages on {', '.join(empty)} (topics in the log: {listed})"
    if scan.losses:
        lost = "; ".join(loss.problem for loss in scan.losses[:3])
        raise DamagedLogError(path, f"{problem} after data loss: {lost}; {scan.remedy}")
    raise MissingTopicError(path, problem)


def _listing(scan: Scan) -> str:
    """'/a [type], /b [type]' for every topic of the log, or 'none'."""
    types: dict[str, list[str]] = {}
    for c in scan.connections.values():
        kinds = types.setdefault(c.topic, [])
        if c.msgtype and c.msgtype not in kinds:
            kinds.append(c.msgtype)
    shown = [f"{t} [{', '.join(k) or 'no type'}]" for t, k in sorted(types.items())]
    return ", ".join(shown) or "none"


def _signal_decoder(
    path: Path, conn: Connection, scan: Scan, picks: list[Pick], sources: dict[Signal, Source]
) -> Decoder | MessageDecoder:
    """The JointState decoder where it serves, else the decoder of the connection's type."""
    from hgcli.logs.decode.messages import PickError, check, decoder
    from hgcli.logs.decode.msgtypes import MessageTypeError, message_type

    if conn.encoding == "json" and not all(
        p.field in ("position", "effort") and p.names is None for p in picks
    ):
        fields = ", ".join(p.field for p in picks)
        raise LogError(path, f"topic {conn.topic} is JSON: read as JointState position and"
                             f" effort only, not {fields}")  # fmt: skip
    if _joint_state_picks(conn, picks) or conn.encoding == "json":
        return _decoder(path, conn, scan)
    try:
        mtype = message_type(conn)
    except MessageTypeError as err:
        raise LogError(path, f"topic {conn.topic}: {err}") from err
    for pick in picks:
        try:
            check(mtype, pick)
        except PickError as err:
            used = [s.value for s, src in sources.items()
                    if src.topic == conn.topic and src.field == pick.field]  # fmt: skip
            raise LogError(path, f"[signals] {', '.join(used) or pick.field}: topic"
                                 f" {conn.topic}: {err}") from err  # fmt: skip
    return decoder(mtype, picks, conn.encoding)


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
