"""Read the messages of an MCAP file chunk by chunk, fast, and survive damage.

The mcap library's readers decode record by record in Python and trust the
sizes a file claims; here the heavy path is hand-written for speed (measured in
benchmarks/ingest.py) and for hostile input:

* every claimed size is checked against the bytes left in the file and a
  memory cap before anything is allocated, and chunks are decompressed into a
  buffer bounded by their claimed uncompressed size (decompression bombs);
* every chunk's CRC-32 is verified; a chunk that fails it, or uses an unknown
  compression, is skipped and reported as data loss with its time range;
* message offsets come from the chunk's MessageIndex records and are verified
  vectorized (opcode, channel, record bounds tile the chunk); when they are
  missing or inconsistent the chunk's records are walked one by one;
* with an intact footer and summary (CRC checked) only the chunks holding the
  wanted channels are read; otherwise, and for truncated files, the file is
  scanned linearly from the start and the readable prefix recovered.
"""

from __future__ import annotations

import io
import os
import struct
import zlib
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import BinaryIO

import numpy as np

from hgcli.logs.container import MAX_RECORD_BYTES, Connection, Scan, gather_u64
from hgcli.logs.jointstate import RawBatch, UInt8Array
from hgcli.signals import IntArray

MAGIC = b"\x89MCAP0\r\n"
REMEDY = "`mcap recover FILE -o OUT.mcap` (mcap CLI) rewrites what is readable"

OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = 1, 2, 3, 4, 5, 6
OP_MESSAGE_INDEX, OP_CHUNK_INDEX, OP_STATISTICS, OP_DATA_END = 7, 8, 0x0B, 0x0F
_NAMES = {1: "header", 2: "footer", 3: "schema", 4: "channel", 5: "message", 6: "chunk",
          7: "message index", 8: "chunk index", 9: "attachment", 0x0F: "data end"}  # fmt: skip
_RECORD = struct.Struct("<BQ")
_MESSAGE_HEAD = 22  # channel u16, sequence u32, log_time u64, publish_time u64

Wanted = Callable[[Connection], bool]


class _MalformedRecordError(ValueError):
    """A record whose fields run past its end."""


class _Fields:
    """Bounds-checked little-endian field reader over one record's content."""

    def __init__(self, data: bytes, start: int = 0, end: int | None = None) -> None:
        self.data, self.pos, self.end = data, start, len(data) if end is None else end

    def _take(self, size: int) -> int:
        at = self.pos
        if size < 0 or at + size > self.end:
            raise _MalformedRecordError(f"field of {size} bytes runs past the record end")
        self.pos += size
        return at

    def u16(self) -> int:
        return int(struct.unpack_from("<H", self.data, self._take(2))[0])

    def u32(self) -> int:
        return int(struct.unpack_from("<I", self.data, self._take(4))[0])

    def u64(self) -> int:
        return int(struct.unpack_from("<Q", self.data, self._take(8))[0])

    def raw(self, size: int) -> bytes:
        at = self._take(size)
        return self.data[at : at + size]

    def string(self) -> str:
        return self.raw(self.u32()).decode("utf-8", errors="replace")

    def map_u16_u64(self) -> dict[int, int]:
        stop = self.pos + self.u32()
        out: dict[int, int] = {}
        while self.pos < stop:
            key = self.u16()
            out[key] = self.u64()
        return out


@dataclass(frozen=True)
class _ChunkIndex:
    start_ns: int
    end_ns: int
    offset: int
    length: int
    channels: frozenset[int]
    index_length: int


@dataclass
class _State:
    """Schemas and channels seen so far; channel id → Connection."""

    scan: Scan
    want: Wanted
    schemas: dict[int, tuple[str, str, str]] = field(default_factory=dict)  # name, enc, text
    channels: dict[int, Connection] = field(default_factory=dict)
    wanted_ids: set[int] = field(default_factory=set)

    def schema(self, content: bytes) -> None:
        f = _Fields(content)
        sid, name, encoding = f.u16(), f.string(), f.string()
        data = f.raw(f.u32())
        self.schemas[sid] = (name, encoding, data.decode("utf-8", errors="replace"))

    def channel(self, content: bytes) -> None:
        f = _Fields(content)
        cid, sid, topic, encoding = f.u16(), f.u16(), f.string(), f.string()
        if cid in self.channels:
            return
        name, fmt, text = self.schemas.get(sid, ("", "", ""))
        conn = Connection(f"{cid}", topic, name, encoding, text, fmt)
        self.channels[cid] = conn
        self.scan.connections[conn.key] = conn
        if self.want(conn):
            self.wanted_ids.add(cid)


def read(path: Path, scan: Scan, want: Wanted) -> Iterator[tuple[Connection, RawBatch]]:
    """Batches of the wanted channels' messages, in file order."""
    scan.container = "MCAP"
    scan.remedy = REMEDY
    size = os.path.getsize(path)
    scan.bytes_total += size
    base = scan.bytes_done
    with open(path, "rb") as stream:
        head = stream.read(len(MAGIC))
        if head != MAGIC:
            raise scan.fail("not an MCAP file (wrong magic bytes)")
        state = _State(scan, want)
        indexes = _summary(stream, size, state)
        if indexes is None:
            yield from _linear(stream, size, state, base)
        else:
            yield from _indexed(stream, size, state, indexes, base)
    scan.bytes_done = base + size


def _record_at(stream: BinaryIO, pos: int, size: int) -> tuple[int, int] | None:
    """(opcode, content length) of the record at ``pos`` if it fits in the file."""
    stream.seek(pos)
    head = stream.read(9)
    if len(head) < 9:
        return None
    op, length = _RECORD.unpack(head)
    if pos + 9 + length > size:
        return None
    return int(op), int(length)


def _summary(stream: BinaryIO, size: int, state: _State) -> list[_ChunkIndex] | None:
    """The chunk indexes from an intact summary, or None to scan linearly."""
    footer_at = size - len(MAGIC) - 29
    if footer_at < len(MAGIC):
        return None
    stream.seek(footer_at)
    tail = stream.read(29 + len(MAGIC))
    if tail[-len(MAGIC) :] != MAGIC or tail[0] != OP_FOOTER:
        return None
    summary_start, _offsets, crc = struct.unpack_from("<QQI", tail, 9)
    if summary_start == 0 or not len(MAGIC) <= summary_start < footer_at:
        return None
    stream.seek(summary_start)
    section = stream.read(footer_at - summary_start)
    if crc and zlib.crc32(tail[:25], zlib.crc32(section)) != crc:
        state.scan.notes.append("summary section fails its CRC; scanned the file instead")
        return None
    indexes: list[_ChunkIndex] = []
    chunk_count: int | None = None
    try:
        pos = 0
        while pos < len(section):
            op, length = _RECORD.unpack_from(section, pos)
            content = section[pos + 9 : pos + 9 + length]
            if len(content) < length:
                raise _MalformedRecordError("summary record runs past the footer")
            if op == OP_SCHEMA:
                state.schema(content)
            elif op == OP_CHANNEL:
                state.channel(content)
            elif op == OP_CHUNK_INDEX:
                f = _Fields(content)
                start, end, offset, length_ = f.u64(), f.u64(), f.u64(), f.u64()
                channels = frozenset(f.map_u16_u64())
                indexes.append(_ChunkIndex(start, end, offset, length_, channels, f.u64()))
            elif op == OP_STATISTICS:
                f = _Fields(content)
                f.u64(), f.u16(), f.u32(), f.u32(), f.u32()
                chunk_count = f.u32()
            pos += 9 + length
    except (_MalformedRecordError, struct.error):
        state.scan.notes.append("summary section is malformed; scanned the file instead")
        return None
    if not indexes or (chunk_count is not None and chunk_count != len(indexes)):
        return None  # messages outside chunks, or an incomplete index: scan
    return sorted(indexes, key=lambda c: c.offset)


def _indexed(
    stream: BinaryIO, size: int, state: _State, indexes: list[_ChunkIndex], base: int
) -> Iterator[tuple[Connection, RawBatch]]:
    for index in indexes:
        if index.channels and not index.channels & state.wanted_ids:
            continue
        where = f"chunk at byte {index.offset}"
        record = _record_at(stream, index.offset, size)
        if record is None or record[0] != OP_CHUNK or 9 + record[1] != index.length:
            state.scan.lose(f"{where} is not where the index says", index.start_ns, index.end_ns)
            continue
        content = _read_content(stream, index.offset, record[1], state, where)
        if content is None:
            continue
        stream.seek(index.offset + index.length)
        limit = min(index.index_length, size - index.offset - index.length, MAX_RECORD_BYTES)
        message_index = _message_indexes(stream.read(limit))
        state.scan.bytes_done = base + index.offset + index.length
        yield from _chunk(content, message_index, state, where)


def _linear(
    stream: BinaryIO, size: int, state: _State, base: int
) -> Iterator[tuple[Connection, RawBatch]]:
    pos = len(MAGIC)
    pending: tuple[bytes, str] | None = None
    pending_index: dict[int, tuple[IntArray, IntArray]] = {}
    loose: list[tuple[int, bytes]] = []  # top-level message records: (channel, content)
    ended = False
    while pos < size:
        record = _record_at(stream, pos, size)
        if record is None:
            stream.seek(pos)
            head = stream.read(9)
            if len(head) == 9:
                claimed = _RECORD.unpack(head)[1]
                state.scan.lose(
                    f"record at byte {pos} claims {claimed} bytes but only {size - pos - 9}"
                    " remain (truncated or corrupt); the rest of the file is unreadable"
                )
            break
        op, length = record
        if op == OP_MESSAGE_INDEX:
            if pending is not None:
                pending_index.update(_message_indexes(_read(stream, pos, length)))
            pos += 9 + length
            continue
        if pending is not None:
            state.scan.bytes_done = base + pos
            yield from _chunk(pending[0], pending_index, state, pending[1])
            pending, pending_index = None, {}
        if op == OP_CHUNK:
            where = f"chunk at byte {pos}"
            content = _read_content(stream, pos, length, state, where)
            pending = None if content is None else (content, where)
        elif op in (OP_SCHEMA, OP_CHANNEL, OP_MESSAGE) and length <= MAX_RECORD_BYTES:
            content = _read(stream, pos, length)[9:]
            try:
                if op == OP_SCHEMA:
                    state.schema(content)
                elif op == OP_CHANNEL:
                    state.channel(content)
                elif len(content) >= _MESSAGE_HEAD:
                    loose.append((content[0] | content[1] << 8, content))
            except _MalformedRecordError:
                state.scan.lose(f"malformed {_NAMES[op]} record at byte {pos} skipped")
        elif op == OP_FOOTER:
            ended = True
            break
        pos += 9 + length
    if pending is not None:
        yield from _chunk(pending[0], pending_index, state, pending[1])
    if not ended and not state.scan.losses:
        state.scan.lose(f"file is truncated at byte {size} (no footer); read what precedes it")
    state.scan.notes.append("no usable summary index: the whole file was scanned")
    yield from _loose_batches(loose, state)


def _read(stream: BinaryIO, pos: int, length: int) -> bytes:
    stream.seek(pos)
    return stream.read(9 + length)


def _read_content(
    stream: BinaryIO, pos: int, length: int, state: _State, where: str
) -> bytes | None:
    """The decompressed, CRC-checked records of the chunk at ``pos``, or None (data loss)."""
    if length > MAX_RECORD_BYTES:
        state.scan.lose(f"{where} claims {length} bytes, over the {MAX_RECORD_BYTES} byte cap")
        return None
    record = _read(stream, pos, length)
    f = _Fields(record, 9)
    try:
        start, end, uncompressed, crc = f.u64(), f.u64(), f.u64(), f.u32()
        compression = f.string()
        data = f.raw(f.u64())
    except _MalformedRecordError:
        state.scan.lose(f"{where} is malformed")
        return None
    if uncompressed > MAX_RECORD_BYTES:
        state.scan.lose(
            f"{where} claims {uncompressed} uncompressed bytes, over the cap", start, end
        )
        return None
    try:
        content = _decompress(compression, data, uncompressed)
    except ValueError as err:
        state.scan.lose(f"{where}: {err}", start, end)
        return None
    if len(content) != uncompressed:
        state.scan.lose(
            f"{where} decompresses to {len(content)} bytes, not {uncompressed}", start, end
        )
        return None
    if crc and zlib.crc32(content) != crc:
        state.scan.lose(f"{where} fails its CRC", start, end)
        return None
    return content


def _decompress(compression: str, data: bytes, limit: int) -> bytes:
    """Decompress at most ``limit`` + 1 bytes (raises ValueError)."""
    if compression == "":
        return data
    if compression == "zstd":
        import zstandard

        try:
            with zstandard.ZstdDecompressor().stream_reader(io.BytesIO(data)) as reader:
                return bytes(reader.read(limit + 1))
        except zstandard.ZstdError as err:
            raise ValueError(f"zstd data is corrupt ({err})") from err
    if compression == "lz4":
        import lz4.frame

        try:
            return bytes(lz4.frame.LZ4FrameDecompressor().decompress(data, max_length=limit + 1))
        except RuntimeError as err:
            raise ValueError(f"lz4 data is corrupt ({err})") from err
    raise ValueError(f"unknown compression {compression!r}")


def _message_indexes(data: bytes) -> dict[int, tuple[IntArray, IntArray]]:
    """channel id → (log times, record offsets) from consecutive MessageIndex records."""
    out: dict[int, tuple[IntArray, IntArray]] = {}
    pos = 0
    while pos + 15 <= len(data) and data[pos] == OP_MESSAGE_INDEX:
        (length,) = struct.unpack_from("<Q", data, pos + 1)
        cid, nbytes = struct.unpack_from("<HI", data, pos + 9)
        if nbytes % 16 or 15 + nbytes > 9 + length or pos + 9 + length > len(data):
            break
        pairs = np.frombuffer(data, dtype="<u8", count=nbytes // 8, offset=pos + 15)
        out[int(cid)] = (pairs[0::2].astype(np.int64), pairs[1::2].astype(np.int64))
        pos += 9 + int(length)
    return out


def _chunk(
    content: bytes,
    message_index: dict[int, tuple[IntArray, IntArray]],
    state: _State,
    where: str,
) -> Iterator[tuple[Connection, RawBatch]]:
    data = np.frombuffer(content, dtype=np.uint8)
    located = _from_index(content, data, message_index, state)
    if located is None:
        located = _walk(content, state, where)
    offsets, channels = located
    for cid in sorted(state.wanted_ids & set(np.unique(channels).tolist())):
        at = offsets[channels == cid]
        lengths = gather_u64(data, at + 1).astype(np.int64) - _MESSAGE_HEAD
        log_time = gather_u64(data, at + 15).astype(np.int64)
        yield state.channels[cid], RawBatch(data, at + 9 + _MESSAGE_HEAD, lengths, log_time)


def _from_index(
    content: bytes,
    data: UInt8Array,
    message_index: dict[int, tuple[IntArray, IntArray]],
    state: _State,
) -> tuple[IntArray, IntArray] | None:
    """(record offsets, channel ids) of every message, from a consistent index only."""
    if not message_index:
        return None
    offsets = np.concatenate([o for _, o in message_index.values()])
    claimed = np.concatenate(
        [np.full(o.size, c, dtype=np.int64) for c, (_, o) in message_index.items()]
    )
    order = np.argsort(offsets, kind="stable")
    offsets, claimed = offsets[order], claimed[order]
    n = len(content)
    if offsets.size == 0 or offsets[0] < 0 or offsets[-1] + 9 + _MESSAGE_HEAD > n:
        return None
    ends = offsets + 9 + gather_u64(data, offsets + 1).astype(np.int64)
    channel = data[offsets + 9].astype(np.int64) | data[offsets + 10].astype(np.int64) << 8
    if (
        np.any(data[offsets] != OP_MESSAGE)
        or np.any(channel != claimed)
        or np.any(ends[:-1] > offsets[1:])
        or ends[-1] > n
    ):
        return None
    # Non-message records (schemas, channels) fill the gaps between messages.
    gap_starts = np.concatenate([[0], ends])
    gap_ends = np.concatenate([offsets, [n]])
    for lo, hi in zip(
        gap_starts[gap_starts < gap_ends].tolist(),
        gap_ends[gap_starts < gap_ends].tolist(),
        strict=True,
    ):
        pos = lo
        while pos < hi:
            if pos + 9 > hi:
                return None
            op, length = _RECORD.unpack_from(content, pos)
            if op == OP_MESSAGE or pos + 9 + length > hi:
                return None
            _register(op, content[pos + 9 : pos + 9 + length], state)
            pos += 9 + length
    if any(cid not in state.channels for cid in message_index):
        return None
    return offsets, channel


def _walk(content: bytes, state: _State, where: str) -> tuple[IntArray, IntArray]:
    """Record offsets and channel ids of every message, walking the chunk record by record."""
    offsets: list[int] = []
    channels: list[int] = []
    pos, n = 0, len(content)
    unpack = _RECORD.unpack_from
    while pos + 9 <= n:
        op, length = unpack(content, pos)
        body = pos + 9
        if body + length > n:
            state.scan.lose(f"{where}: a record runs past the chunk end; the rest is skipped")
            break
        if op == OP_MESSAGE:
            if length >= _MESSAGE_HEAD:
                offsets.append(pos)
                channels.append(content[body] | content[body + 1] << 8)
        else:
            _register(op, content[body : body + length], state)
        pos = body + length
    return np.asarray(offsets, dtype=np.int64), np.asarray(channels, dtype=np.int64)


def _register(op: int, content: bytes, state: _State) -> None:
    try:
        if op == OP_SCHEMA:
            state.schema(content)
        elif op == OP_CHANNEL:
            state.channel(content)
    except _MalformedRecordError:
        state.scan.lose(f"malformed {_NAMES[op]} record skipped")


def _loose_batches(
    loose: list[tuple[int, bytes]], state: _State
) -> Iterator[tuple[Connection, RawBatch]]:
    """Top-level (unchunked) messages, one batch per wanted channel."""
    for cid in sorted(state.wanted_ids & {c for c, _ in loose}):
        contents = [c for k, c in loose if k == cid]
        joined = b"".join(contents)
        lengths = np.array([len(c) - _MESSAGE_HEAD for c in contents], dtype=np.int64)
        starts = np.concatenate([[0], np.cumsum(lengths + _MESSAGE_HEAD)[:-1]]).astype(np.int64)
        data = np.frombuffer(joined, dtype=np.uint8)
        log_time = gather_u64(data, starts + 6).astype(np.int64) if contents else starts
        yield state.channels[cid], RawBatch(data, starts + _MESSAGE_HEAD, lengths, log_time)
