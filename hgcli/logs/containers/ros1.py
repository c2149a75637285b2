"""ROS 1 bags (format 2.0): chunks of connection and message records, optionally compressed.

Hand-written for the same reason as :mod:`hgcli.logs.containers.mcap`: rosbags'
reader yields one message at a time. The file is scanned linearly (chunks are
large, so top-level records are few); each chunk is decompressed within its
claimed size and its messages located from the index-data records that follow
it, verified vectorized (every message header of a connection equals the
first one except the time field); without index data the chunk is walked
record by record. An unindexed bag (recording not closed) is read the same way
and noted; a truncated one yields what precedes the cut, reported as data loss.
"""

from __future__ import annotations

import bz2
import struct
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import BinaryIO

import numpy as np

from hgcli.logs.containers.base import (
    MAX_CHUNK_BYTES,
    MAX_RECORD_BYTES,
    Connection,
    RawBatch,
    Scan,
    Wanted,
)
from hgcli.signals import IntArray, UInt8Array

MAGIC = b"#ROSBAG V2.0\n"
REMEDY = "`rosbag reindex FILE` repairs a truncated or unindexed bag"
OP_MESSAGE, OP_BAG_HEADER, OP_INDEX, OP_CHUNK, OP_CHUNK_INFO, OP_CONNECTION = 2, 3, 4, 5, 6, 7


class _MalformedRecordError(ValueError):
    """A record header that does not parse."""


def _fields(header: bytes) -> dict[str, bytes]:
    """``name=value`` fields of a record header."""
    out: dict[str, bytes] = {}
    pos = 0
    while pos < len(header):
        if pos + 4 > len(header):
            raise _MalformedRecordError("record header ends inside a field length")
        (size,) = struct.unpack_from("<I", header, pos)
        field_ = header[pos + 4 : pos + 4 + size]
        if len(field_) < size or b"=" not in field_:
            raise _MalformedRecordError("malformed record header field")
        name, _, value = field_.partition(b"=")
        out[name.decode("ascii", errors="replace")] = value
        pos += 4 + size
    return out


def _u32(fields: dict[str, bytes], name: str) -> int:
    value = fields.get(name, b"")
    if len(value) != 4:
        raise _MalformedRecordError(f"record header lacks {name}")
    return int(struct.unpack("<I", value)[0])


@dataclass
class _State:
    scan: Scan
    want: Wanted
    connections: dict[int, Connection] = field(default_factory=dict)
    wanted_ids: set[int] = field(default_factory=set)

    def connection(self, fields: dict[str, bytes], data: bytes) -> None:
        cid = _u32(fields, "conn")
        if cid in self.connections:
            return
        info = _fields(data)
        # The record's own topic, as rosbag and rosbags use it (the connection header's may
        # differ: "rosout" against "/rosout").
        topic = fields.get("topic", info.get("topic", b"")).decode("utf-8", errors="replace")
        msgtype = info.get("type", b"").decode("utf-8", errors="replace")
        text = info.get("message_definition", b"").decode("utf-8", errors="replace")
        md5 = info.get("md5sum", b"").decode("ascii", errors="replace")
        conn = Connection(str(cid), topic, msgtype, "ros1", text, "ros1msg" if text else "", md5)
        self.connections[cid] = conn
        if self.scan.register(conn, self.want):
            self.wanted_ids.add(cid)


def read(path: Path, scan: Scan, want: Wanted) -> Iterator[tuple[Connection, RawBatch]]:
    """Batches of the wanted connections' messages, in file order."""
    size, base = scan.start("ROS 1 bag", REMEDY, path)
    state = _State(scan, want)
    with open(path, "rb") as stream:
        if stream.read(len(MAGIC)) != MAGIC:
            raise scan.fail("not a ROS 1 bag (wrong magic line)")
        yield from _scan(stream, size, state, base)
    scan.bytes_done = base + size


def _header_at(stream: BinaryIO, pos: int, size: int) -> dict[str, bytes] | None:
    """The header fields of the record at ``pos`` if its header lies inside the file."""
    stream.seek(pos)
    raw = stream.read(4)
    if len(raw) < 4:
        return None
    (header_len,) = struct.unpack("<I", raw)
    if pos + 8 + header_len > size or header_len > MAX_RECORD_BYTES:
        return None
    return _fields(stream.read(header_len))


def _record(stream: BinaryIO, pos: int, size: int) -> tuple[dict[str, bytes], int, int] | None:
    """(header fields, data offset, data length) of the record at ``pos`` if it is whole."""
    fields = _header_at(stream, pos, size)
    if fields is None:
        return None
    (data_len,) = struct.unpack("<I", stream.read(4))
    data_at = stream.tell()
    if data_at + data_len > size:
        return None
    return fields, data_at, data_len


def _scan(
    stream: BinaryIO, size: int, state: _State, base: int
) -> Iterator[tuple[Connection, RawBatch]]:
    scan = state.scan
    pos = len(MAGIC)
    pending: tuple[bytes, str, int, int] | None = None  # chunk records, where, start/end time
    index: dict[int, tuple[IntArray, IntArray]] = {}
    indexed = True
    index_pos = 0  # where the bag header says the index section starts (0: unknown)
    while pos < size:
        try:
            record = _record(stream, pos, size)
        except _MalformedRecordError as err:
            record = None
            if not pos < index_pos:
                scan.lose(f"record at byte {pos} is malformed ({err}); the rest of the file"
                          " is skipped")  # fmt: skip
                break
        if record is None and pos < index_pos:  # padding before the index: skip to it
            if pending is not None:
                yield from _chunk(pending[0], index, state, pending[1])
                pending, index = None, {}
            pos = index_pos
            continue
        if record is None:
            scan.lose(f"file is truncated: it ends inside the record at byte {pos}")
            partial = _partial_chunk(stream, pos, size, state)
            if partial is not None:
                if pending is not None:
                    yield from _chunk(pending[0], index, state, pending[1])
                    pending, index = None, {}
                yield from _chunk(partial, {}, state, f"truncated chunk at byte {pos}")
            break
        fields, data_at, data_len = record
        op = fields.get("op", b"\0")[0]
        if op == OP_INDEX and pending is not None:
            stream.seek(data_at)
            entries = np.frombuffer(stream.read(data_len), dtype=np.uint8)
            count = min(_u32(fields, "count"), entries.size // 12)
            rows = entries[: 12 * count].reshape(count, 12)
            offsets = np.ascontiguousarray(rows[:, 8:]).view("<u4")[:, 0].astype(np.int64)
            index[_u32(fields, "conn")] = (np.zeros(count, dtype=np.int64), offsets)
        else:
            if pending is not None:
                scan.bytes_done = base + pos
                yield from _chunk(pending[0], index, state, pending[1])
                pending, index = None, {}
            if op == OP_BAG_HEADER:
                claimed = int(struct.unpack("<Q", fields.get("index_pos", b"\0" * 8))[0])
                index_pos = claimed if _index_at(stream, claimed, size) else 0
                if claimed == 0:
                    indexed = False
                elif index_pos == 0:
                    where = "past the file's end" if claimed >= size else "at no index record"
                    scan.notes.append(
                        f"the bag header's index_pos ({claimed}) points {where}; the bag was"
                        " read by scanning it whole"
                    )
            elif op == OP_CHUNK:
                pending = _read_chunk(stream, pos, fields, data_at, data_len, state)
            elif op == OP_CONNECTION:
                stream.seek(data_at)
                state.connection(fields, stream.read(data_len))
        pos = data_at + data_len
    if pending is not None:
        yield from _chunk(pending[0], index, state, pending[1])
    if not indexed:
        scan.notes.append(f"the bag is unindexed (its recording was not closed); {REMEDY}")


def _index_at(stream: BinaryIO, pos: int, size: int) -> bool:
    """Whether an index record (connection or chunk info) starts at ``pos``."""
    if not 0 < pos < size:
        return False
    here = stream.tell()
    try:
        fields = _header_at(stream, pos, size)
    except _MalformedRecordError:
        fields = None
    finally:
        stream.seek(here)
    return fields is not None and fields.get("op", b"\0")[0] in (OP_CONNECTION, OP_CHUNK_INFO)


def _partial_chunk(stream: BinaryIO, pos: int, size: int, state: _State) -> bytes | None:
    """The whole records at the start of a chunk cut off by the end of the file.

    ROS 1 bags carry no checksums, so these records are as trustworthy as any
    other (this is what ``rosbag reindex`` recovers); the walk stops at the cut.
    """
    try:
        fields = _header_at(stream, pos, size)
    except _MalformedRecordError:
        return None
    if fields is None or fields.get("op", b"\0")[0] != OP_CHUNK:
        return None
    stream.read(4)
    data = stream.read(MAX_CHUNK_BYTES)
    compression = fields.get("compression", b"").decode("ascii", errors="replace")
    try:
        return _decompress(compression, data, min(_u32(fields, "size"), MAX_CHUNK_BYTES) - 1)
    except ValueError:
        return None


def _decompress(compression: str, data: bytes, limit: int) -> bytes:
    """At most ``limit`` + 1 bytes of a chunk's records (raises ValueError)."""
    try:
        if compression == "none":
            return data[: limit + 1]
        if compression == "bz2":
            return bytes(bz2.BZ2Decompressor().decompress(data, max_length=limit + 1))
        if compression == "lz4":
            import lz4.frame

            return bytes(lz4.frame.LZ4FrameDecompressor().decompress(data, max_length=limit + 1))
    except (OSError, RuntimeError, EOFError) as err:
        raise ValueError(f"holds corrupt {compression} data ({err})") from err
    raise ValueError(f"uses unknown compression {compression!r}")


def _read_chunk(
    stream: BinaryIO, pos: int, fields: dict[str, bytes], data_at: int, data_len: int, state: _State
) -> tuple[bytes, str, int, int] | None:
    where = f"chunk at byte {pos}"
    compression = fields.get("compression", b"").decode("ascii", errors="replace")
    claimed = _u32(fields, "size")
    if claimed > MAX_CHUNK_BYTES or data_len > MAX_CHUNK_BYTES:
        state.scan.lose(f"{where} claims {max(claimed, data_len)} bytes, over hgobs' limit of"
                        f" {MAX_CHUNK_BYTES >> 20} MiB per chunk; skipped")  # fmt: skip
        return None
    stream.seek(data_at)
    try:
        content = _decompress(compression, stream.read(data_len), claimed)
    except ValueError as err:
        state.scan.lose(f"{where} {err}")
        return None
    if len(content) != claimed:
        state.scan.lose(f"{where} decompresses to {len(content)} bytes, not {claimed}")
        return None
    return bytes(content), where, 0, 0


def _chunk(
    content: bytes, index: dict[int, tuple[IntArray, IntArray]], state: _State, where: str
) -> Iterator[tuple[Connection, RawBatch]]:
    data = np.frombuffer(content, dtype=np.uint8)
    located = _from_index(content, data, index, state)
    if located is None:
        located = _walk(content, 0, len(content), state, where)
    if located is None:
        return
    for cid, (payload_at, lengths, stamps) in located.items():
        if cid in state.wanted_ids and payload_at.size:
            yield state.connections[cid], RawBatch(data, payload_at, lengths, stamps)


Located = dict[int, tuple[IntArray, IntArray, IntArray]]  # conn → payload offsets, lengths, times


def _from_index(
    content: bytes, data: UInt8Array, index: dict[int, tuple[IntArray, IntArray]], state: _State
) -> Located | None:
    """Messages located from index data, or None when the index is absent or inconsistent."""
    if not index:
        return None
    n = len(content)
    out: Located = {}
    spans: list[tuple[IntArray, IntArray]] = []
    for cid, (_, offsets) in index.items():
        if offsets.size == 0:
            continue
        if offsets.min() < 0 or offsets.max() + 8 > n:
            return None
        header_len = _gather_u32(data, offsets)
        if np.any(header_len != header_len[0]) or offsets.max() + 8 + int(header_len[0]) > n:
            return None
        hl = int(header_len[0])
        rows = np.lib.stride_tricks.sliding_window_view(data, hl)[offsets + 4]
        try:
            fields = _fields(rows[0].tobytes())
            time_at = _value_at(rows[0].tobytes(), "time")
        except _MalformedRecordError:
            return None
        if fields.get("op", b"\0")[0] != OP_MESSAGE or _u32(fields, "conn") != cid:
            return None
        mask = np.ones(hl, dtype=bool)
        mask[time_at : time_at + 8] = False
        if not np.all(rows[:, mask] == rows[0, mask]):
            return None
        sec = np.ascontiguousarray(rows[:, time_at : time_at + 4]).view("<u4")[:, 0]
        nsec = np.ascontiguousarray(rows[:, time_at + 4 : time_at + 8]).view("<u4")[:, 0]
        data_len = _gather_u32(data, offsets + 4 + hl).astype(np.int64)
        payload_at = offsets + 8 + hl
        if np.any(payload_at + data_len > n):
            return None
        stamps = sec.astype(np.int64) * 1_000_000_000 + nsec.astype(np.int64)
        out[cid] = (payload_at, data_len, stamps)
        spans.append((offsets, payload_at + data_len))
    starts = np.concatenate([s for s, _ in spans])
    ends = np.concatenate([e for _, e in spans])
    order = np.argsort(starts)
    starts, ends = starts[order], ends[order]
    if np.any(ends[:-1] > starts[1:]):
        return None
    # Connection records fill the gaps between messages.
    for lo, hi in zip(
        np.concatenate([[0], ends]).tolist(), np.concatenate([starts, [n]]).tolist(), strict=True
    ):
        if lo < hi and _walk(content, lo, hi, state, "", strict=True) is None:
            return None
    if any(cid not in state.connections for cid in out):
        return None
    return out


def _value_at(header: bytes, name: str) -> int:
    """Offset of field ``name``'s value in a record header."""
    pos = 0
    key = name.encode() + b"="
    while pos + 4 <= len(header):
        (size,) = struct.unpack_from("<I", header, pos)
        if header[pos + 4 : pos + 4 + len(key)] == key and size == len(key) + 8:
            return pos + 4 + len(key)
        pos += 4 + size
    raise _MalformedRecordError(f"no {name} field")


def _gather_u32(data: UInt8Array, at: IntArray) -> IntArray:
    windows = np.lib.stride_tricks.sliding_window_view(data, 4)
    return np.ascontiguousarray(windows[at]).view("<u4")[:, 0].astype(np.int64)


def _walk(
    content: bytes, lo: int, hi: int, state: _State, where: str, strict: bool = False
) -> Located | None:
    """Walk records in ``content[lo:hi]``; with ``strict`` a message or overrun means None."""
    found: dict[int, tuple[list[int], list[int], list[int]]] = {}
    pos = lo
    while pos + 8 <= hi:
        (header_len,) = struct.unpack_from("<I", content, pos)
        data_len_at = pos + 4 + header_len
        if data_len_at + 4 > hi:
            break
        (data_len,) = struct.unpack_from("<I", content, data_len_at)
        data_at = data_len_at + 4
        if data_at + data_len > hi:
            break
        try:
            fields = _fields(content[pos + 4 : data_len_at])
            op = fields.get("op", b"\0")[0]
            if op == OP_CONNECTION:
                state.connection(fields, content[data_at : data_at + data_len])
            elif op == OP_MESSAGE:
                if strict:
                    return None
                sec, nsec = struct.unpack("<II", fields["time"])
                entry = found.setdefault(_u32(fields, "conn"), ([], [], []))
                entry[0].append(data_at)
                entry[1].append(data_len)
                entry[2].append(sec * 1_000_000_000 + nsec)
        except (_MalformedRecordError, KeyError, struct.error):
            if strict:
                return None
            state.scan.lose(f"{where}: malformed record at byte {pos} of the chunk skipped")
        pos = data_at + data_len
    if pos != hi:
        if strict:
            return None
        state.scan.lose(f"{where}: a record runs past the chunk end; the rest is skipped")
    return {
        cid: tuple(np.asarray(v, dtype=np.int64) for v in lists)  # type: ignore[misc]
        for cid, lists in found.items()
    }
