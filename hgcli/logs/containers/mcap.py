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

import struct
import zlib
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import BinaryIO

import numpy as np
from numpy.typing import NDArray

from hgcli.logs.containers.base import (
    MAX_CHUNK_BYTES,
    MAX_RECORD_BYTES,
    Connection,
    DataLoss,
    RawBatch,
    Scan,
    Wanted,
    gather_u64,
)
from hgcli.signals import IntArray, UInt8Array

MAGIC = b"\x89MCAP0\r\n"
REMEDY = "`mcap recover FILE -o OUT.mcap` (mcap CLI) rewrites what is readable"

OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = 1, 2, 3, 4, 5, 6
OP_MESSAGE_INDEX, OP_CHUNK_INDEX, OP_STATISTICS, OP_DATA_END = 7, 8, 0x0B, 0x0F
_NAMES = {1: "header", 2: "footer", 3: "schema", 4: "channel", 5: "message", 6: "chunk",
          7: "message index", 8: "chunk index", 9: "attachment", 0x0F: "data end"}  # fmt: skip
_RECORD = struct.Struct("<BQ")
_MESSAGE_HEAD = 22  # channel u16, sequence u32, log_time u64, publish_time u64
BATCH_BYTES = 8 << 20  # decompressed chunk bytes decoded together (bounds memory, amortizes)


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
    uncompressed: int


@dataclass
class _State:
    """Schemas and channels seen so far; channel id → Connection."""

    scan: Scan
    want: Wanted
    schemas: dict[int, tuple[str, str, str]] = field(default_factory=dict)  # name, enc, text
    channels: dict[int, Connection] = field(default_factory=dict)
    wanted_ids: set[int] = field(default_factory=set)
    # Message heads per channel of the chunks waiting to be decoded together.
    held: dict[int, list[_Heads]] = field(default_factory=dict)
    buffer: UInt8Array = field(default_factory=lambda: np.empty(0, dtype=np.uint8))
    used: int = 0

    def reserve(self, size: int) -> memoryview:
        """Room for ``size`` bytes after the held chunks, or a buffer of its own if full."""
        if self.used + size <= self.buffer.size:
            return self.buffer.data[self.used : self.used + size]
        if self.used == 0:
            self.buffer = np.empty(max(BATCH_BYTES, size), dtype=np.uint8)
            return self.buffer.data[:size]
        return np.empty(size, dtype=np.uint8).data

    def commit(self, content: memoryview) -> None:
        """Count ``content`` as held (its own buffer, if it got one, becomes the next one)."""
        if content.obj is self.buffer:  # type: ignore[comparison-overlap]
            self.used += len(content)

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
        if self.scan.register(conn, self.want):
            self.wanted_ids.add(cid)


def read(path: Path, scan: Scan, want: Wanted) -> Iterator[tuple[Connection, RawBatch]]:
    """Batches of the wanted channels' messages, in file order."""
    size, base = scan.start("MCAP", REMEDY, path)
    with open(path, "rb") as stream:
        head = stream.read(len(MAGIC))
        if head != MAGIC:
            raise scan.fail("not an MCAP file (wrong magic bytes)")
        state = _State(scan, want)
        indexes = _summary(stream, size, state)
        if indexes is None:
            yield from _linear(stream, size, state, base)
        else:
            yield from _indexed(path, size, state, indexes, base)
        yield from _flush(state)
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
    counts: dict[int, int] = {}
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
                index_length = f.u64()
                f.string(), f.u64()  # compression, compressed size
                indexes.append(
                    _ChunkIndex(start, end, offset, length_, channels, index_length, f.u64())
                )
            elif op == OP_STATISTICS:
                f = _Fields(content)
                f.u64(), f.u16(), f.u32(), f.u32(), f.u32()
                chunk_count = f.u32()
                f.u64(), f.u64()
                counts = f.map_u16_u64()
            pos += 9 + length
    except (_MalformedRecordError, struct.error):
        state.scan.notes.append("summary section is malformed; scanned the file instead")
        return None
    if not indexes or (chunk_count is not None and chunk_count != len(indexes)):
        return None  # messages outside chunks, or an incomplete index: scan
    for cid, count in counts.items():
        if cid in state.channels:
            topic = state.channels[cid].topic
            state.scan.expected[topic] = state.scan.expected.get(topic, 0) + count
    return sorted(indexes, key=lambda c: c.offset)


@dataclass(frozen=True)
class _Loaded:
    """Chunks decompressed into one batch buffer by the loader thread."""

    buffer: UInt8Array
    used: int
    chunks: list[tuple[int, int, dict[int, tuple[IntArray, IntArray]], str]]  # start, size, ...
    losses: list[DataLoss]
    done: int  # file offset read up to


class _Loader:
    """Reads, decompresses and CRC-checks the indexed chunks, a batch buffer at a time.

    Runs in a worker thread so that zstd and CRC-32 (which release the GIL) overlap
    with the NumPy decoding of the previous batch on the main thread; it opens its
    own file handle and touches nothing shared.
    """

    def __init__(self, path: Path, size: int, indexes: list[_ChunkIndex]) -> None:
        self.stream = open(path, "rb")  # noqa: SIM115 - closed by close()
        self.size = size
        self.indexes = indexes
        self.next_index = 0

    def close(self) -> None:
        self.stream.close()

    def load(self) -> _Loaded | None:
        if self.next_index >= len(self.indexes):
            return None
        buffer = np.empty(0, dtype=np.uint8)
        used = 0
        chunks: list[tuple[int, int, dict[int, tuple[IntArray, IntArray]], str]] = []
        losses: list[DataLoss] = []
        done = 0
        while self.next_index < len(self.indexes):
            index = self.indexes[self.next_index]
            need = min(index.uncompressed, MAX_CHUNK_BYTES)
            if used and used + need > buffer.size:
                break  # next batch
            if not used:
                buffer = np.empty(max(BATCH_BYTES, need), dtype=np.uint8)
            self.next_index += 1
            done = index.offset + index.length
            where = f"chunk at byte {index.offset}"
            record = _record_at(self.stream, index.offset, self.size)
            if record is None or record[0] != OP_CHUNK or 9 + record[1] != index.length:
                losses.append(
                    DataLoss(f"{where} is not where the index says", index.start_ns, index.end_ns)
                )
                continue
            at = used

            def reserve(n: int, at: int = at, buffer: UInt8Array = buffer) -> memoryview:
                if at + n > buffer.size:  # the record claims more than its index
                    return np.empty(n, dtype=np.uint8).data
                return buffer.data[at : at + n]

            content = _read_content(
                self.stream, index.offset, record[1], reserve, losses.append, where
            )
            if content is None:
                continue
            if content.obj is not buffer:  # type: ignore[comparison-overlap]
                losses.append(
                    DataLoss(f"{where} is larger than its index says", index.start_ns, index.end_ns)
                )
                continue
            self.stream.seek(index.offset + index.length)
            limit = min(
                index.index_length, self.size - index.offset - index.length, MAX_RECORD_BYTES
            )
            message_index = _message_indexes(self.stream.read(limit))
            chunks.append((at, len(content), message_index, where))
            used += len(content)
        return _Loaded(buffer, used, chunks, losses, done)


def _indexed(
    path: Path, size: int, state: _State, indexes: list[_ChunkIndex], base: int
) -> Iterator[tuple[Connection, RawBatch]]:
    from concurrent.futures import ThreadPoolExecutor

    wanted = [i for i in indexes if not i.channels or i.channels & state.wanted_ids]
    loader = _Loader(path, size, wanted)
    try:
        with ThreadPoolExecutor(max_workers=1, thread_name_prefix="hgobs-mcap") as pool:
            future = pool.submit(loader.load)
            while (loaded := future.result()) is not None:
                future = pool.submit(loader.load)  # the next batch loads while this decodes
                state.scan.losses.extend(loaded.losses)
                state.buffer, state.used = loaded.buffer, 0
                for start, length, message_index, where in loaded.chunks:
                    content = loaded.buffer.data[start : start + length]
                    data = np.frombuffer(content, dtype=np.uint8)
                    located = _from_index(content, data, message_index, state)
                    if located is None:
                        located = _walk(content, state, where)
                    _hold(located, start, state)
                state.used = loaded.used
                state.scan.bytes_done = base + loaded.done
                yield from _flush(state)
    finally:
        loader.close()


def _linear(
    stream: BinaryIO, size: int, state: _State, base: int
) -> Iterator[tuple[Connection, RawBatch]]:
    pos = len(MAGIC)
    pending: tuple[memoryview, str] | None = None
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
            content = _read_content(
                stream, pos, length, state.reserve, state.scan.losses.append, where
            )
            pending = None if content is None else (content, where)
        elif op in (OP_SCHEMA, OP_CHANNEL, OP_MESSAGE) and length <= MAX_RECORD_BYTES:
            body = _read(stream, pos, length)[9:]
            try:
                if op == OP_SCHEMA:
                    state.schema(body)
                elif op == OP_CHANNEL:
                    state.channel(body)
                elif len(body) >= _MESSAGE_HEAD:
                    loose.append((body[0] | body[1] << 8, body))
            except _MalformedRecordError:
                state.scan.lose(f"malformed {_NAMES[op]} record at byte {pos} skipped")
        elif op == OP_DATA_END and loose and length >= 4:
            (crc,) = struct.unpack("<I", _read(stream, pos, length)[9:13])
            if not crc:
                state.scan.notes.append(
                    f"{len(loose)} messages outside chunks carry no CRC (data section CRC"
                    " disabled by the writer); they could not be verified"
                )
            elif _crc_of(stream, pos) != crc:
                state.scan.lose(
                    f"the data section fails its CRC; its {len(loose)} messages outside"
                    " chunks are not used"
                )
                loose = []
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


def _crc_of(stream: BinaryIO, end: int) -> int:
    """CRC-32 of the file's first ``end`` bytes, read in bounded blocks."""
    crc, pos = 0, 0
    stream.seek(0)
    while pos < end:
        block = stream.read(min(8 << 20, end - pos))
        if not block:
            break
        crc = zlib.crc32(block, crc)
        pos += len(block)
    return crc


def _read(stream: BinaryIO, pos: int, length: int) -> bytes:
    stream.seek(pos)
    return stream.read(9 + length)


Lose = Callable[[DataLoss], None]


def _read_content(
    stream: BinaryIO,
    pos: int,
    length: int,
    reserve: Callable[[int], memoryview],
    lose: Lose,
    where: str,
) -> memoryview | None:
    """The decompressed, CRC-checked records of the chunk at ``pos``, or None (data loss).

    They are decompressed straight into a batch buffer (``reserve``), so batching
    chunks costs no extra copy. Touches no shared state (runs in the loader thread).
    """
    if length > MAX_RECORD_BYTES:
        lose(DataLoss(f"{where} claims {length} bytes, over the {MAX_RECORD_BYTES} byte cap"))
        return None
    record = _read(stream, pos, length)
    f = _Fields(record, 9)
    try:
        start, end, uncompressed, crc = f.u64(), f.u64(), f.u64(), f.u32()
        compression = f.string()
        size = f.u64()
        data = memoryview(record)[f.pos : f.pos + size]
        f.raw(size)
    except _MalformedRecordError:
        lose(DataLoss(f"{where} is malformed"))
        return None
    if uncompressed > MAX_CHUNK_BYTES:
        lose(DataLoss(f"{where} claims {uncompressed} uncompressed bytes, over hgobs' limit of"
                      f" {MAX_CHUNK_BYTES >> 20} MiB per chunk; skipped (a real log can be"
                      " rewritten with smaller chunks)", start, end))  # fmt: skip
        return None
    out = reserve(uncompressed)
    try:
        written = _decompress(compression, data, out)
    except ValueError as err:
        lose(DataLoss(f"{where}: {err}", start, end))
        return None
    if written != uncompressed:
        lose(DataLoss(f"{where} decompresses to {written} bytes, not {uncompressed}", start, end))
        return None
    if crc and zlib.crc32(out) != crc:
        lose(DataLoss(f"{where} fails its CRC", start, end))
        return None
    return out


def _decompress(compression: str, data: memoryview, out: memoryview) -> int:
    """Decompress into ``out``; returns the bytes written, ``len(out) + 1`` if there are more.

    Raises ValueError for corrupt data or an unknown compression.
    """
    limit = len(out)
    if compression == "":
        if len(data) > limit:
            return len(data)
        out[: len(data)] = data
        return len(data)
    if compression == "zstd":
        import zstandard

        try:
            with zstandard.ZstdDecompressor().stream_reader(data) as reader:
                written = 0
                while written < limit and (n := reader.readinto(out[written:])):
                    written += n
                return written + len(reader.read(1))
        except zstandard.ZstdError as err:
            raise ValueError(f"zstd data is corrupt ({err})") from err
    if compression == "lz4":
        import lz4.frame

        try:
            raw = lz4.frame.LZ4FrameDecompressor().decompress(bytes(data), max_length=limit + 1)
        except RuntimeError as err:
            raise ValueError(f"lz4 data is corrupt ({err})") from err
        out[: min(len(raw), limit)] = raw[:limit]
        return len(raw)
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
    content: memoryview,
    message_index: dict[int, tuple[IntArray, IntArray]],
    state: _State,
    where: str,
) -> Iterator[tuple[Connection, RawBatch]]:
    """Locate the chunk's messages; emit batches once ``BATCH_BYTES`` of chunks are held."""
    if content.obj is not state.buffer:  # type: ignore[comparison-overlap]  # held first
        yield from _flush(state)
        state.buffer = content.obj  # type: ignore[assignment]
    data = np.frombuffer(content, dtype=np.uint8)
    located = _from_index(content, data, message_index, state)
    if located is None:
        located = _walk(content, state, where)
    start = state.used
    state.commit(content)
    _hold(located, start, state)
    if state.used + len(content) > state.buffer.size:  # the next chunk would not fit
        yield from _flush(state)


def _hold(located: dict[int, _Heads], start: int, state: _State) -> None:
    """Keep the wanted channels' messages of a chunk that starts at ``start`` in the buffer."""
    for cid, heads in located.items():
        if cid in state.wanted_ids:
            state.held.setdefault(cid, []).append(heads.shifted(start))


def _flush(state: _State) -> Iterator[tuple[Connection, RawBatch]]:
    """One batch per wanted channel from the held chunks (no copy, then vectorized)."""
    held, used, buffer = state.held, state.used, state.buffer
    state.held, state.used = {}, 0
    state.buffer = np.empty(BATCH_BYTES, dtype=np.uint8)  # batches keep the old one
    data = buffer[:used]
    for cid in sorted(held):
        mine = _Heads.concatenate(held[cid])
        yield (
            state.channels[cid],
            RawBatch(
                data, mine.offsets + 9 + _MESSAGE_HEAD, mine.length - _MESSAGE_HEAD, mine.log_time
            ),
        )


def _from_index(
    content: bytes | memoryview,
    data: UInt8Array,
    message_index: dict[int, tuple[IntArray, IntArray]],
    state: _State,
) -> dict[int, _Heads] | None:
    """Each channel's message heads, from a consistent message index only.

    Checked: every indexed record is a message of its channel, the records do not
    overlap and fit the chunk, and the gaps between them hold only non-message
    records (which are registered).
    """
    if not message_index:
        return None
    n = len(content)
    heads: dict[int, _Heads] = {}
    for cid, (_, offsets) in message_index.items():
        if offsets.size == 0:
            continue
        if offsets.min() < 0 or offsets.max() + 9 + _MESSAGE_HEAD > n:
            return None
        order = np.argsort(offsets, kind="stable") if np.any(np.diff(offsets) < 0) else None
        head = _heads(data, offsets if order is None else offsets[order])
        if np.any(head.opcode != OP_MESSAGE) or np.any(head.channel != cid):
            return None
        heads[cid] = head
    if not heads:
        return None
    starts = np.concatenate([h.offsets for h in heads.values()])
    ends = np.concatenate([h.offsets + 9 + h.length for h in heads.values()])
    order = np.argsort(starts, kind="stable")
    starts, ends = starts[order], ends[order]
    if np.any(ends[:-1] > starts[1:]) or ends[-1] > n:
        return None
    # Non-message records (schemas, channels) fill the gaps between messages.
    gap_starts = np.concatenate([[0], ends])
    gap_ends = np.concatenate([starts, [n]])
    open_ = gap_starts < gap_ends
    for lo, hi in zip(gap_starts[open_].tolist(), gap_ends[open_].tolist(), strict=True):
        pos = lo
        while pos < hi:
            if pos + 9 > hi:
                return None
            op, length = _RECORD.unpack_from(content, pos)
            if op == OP_MESSAGE or pos + 9 + length > hi:
                return None
            _register(op, content[pos + 9 : pos + 9 + length], state)
            pos += 9 + length
    if any(cid not in state.channels for cid in heads):
        return None
    return heads


@dataclass(frozen=True)
class _Heads:
    """The fixed head of each message record of one channel, in record order."""

    offsets: IntArray  # of the record (its opcode byte)
    opcode: IntArray
    length: IntArray  # record content length
    channel: IntArray
    log_time: IntArray

    def where(self, which: NDArray[np.bool_]) -> _Heads:
        """The heads of the records ``which`` selects."""
        return _Heads(self.offsets[which], self.opcode[which], self.length[which],
                      self.channel[which], self.log_time[which])  # fmt: skip

    def shifted(self, by: int) -> _Heads:
        return replace(self, offsets=self.offsets + by)

    @staticmethod
    def concatenate(parts: list[_Heads]) -> _Heads:
        if len(parts) == 1:
            return parts[0]
        names = ("offsets", "opcode", "length", "channel", "log_time")
        return _Heads(*(np.concatenate([getattr(p, f) for p in parts]) for f in names))


def _heads(data: UInt8Array, offsets: IntArray) -> _Heads:
    """Opcode u8, length u64, channel u16, (sequence u32), log time u64 at each offset.

    Records of one channel usually lie at a regular stride (topics take turns), so
    the fields are read as strided views with no gather.
    """
    steps = np.diff(offsets)
    if offsets.size > 1 and steps[0] > 0 and np.all(steps == steps[0]):
        base, stride = int(offsets[0]), int(steps[0])

        def col(at: int, dtype: str) -> IntArray:
            view: IntArray = np.ndarray(
                (offsets.size,), dtype, buffer=data, offset=base + at, strides=(stride,)
            )
            return view

        # opcode and channel stay views (only compared); length and log time are kept.
        return _Heads(offsets, col(0, "u1"), col(1, "<u8").astype(np.int64), col(9, "<u2"),
                      col(15, "<u8").astype(np.int64))  # fmt: skip
    rows = np.ascontiguousarray(np.lib.stride_tricks.sliding_window_view(data, 23)[offsets])
    return _Heads(
        offsets=offsets,
        opcode=rows[:, 0].astype(np.int64),
        length=rows[:, 1:9].copy().view("<u8")[:, 0].astype(np.int64),
        channel=rows[:, 9:11].copy().view("<u2")[:, 0].astype(np.int64),
        log_time=rows[:, 15:23].copy().view("<u8")[:, 0].astype(np.int64),
    )


def _walk(content: bytes | memoryview, state: _State, where: str) -> dict[int, _Heads]:
    """Record offsets and channel ids of every message, walking the chunk record by record."""
    offsets: list[int] = []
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
        else:
            _register(op, content[body : body + length], state)
        pos = body + length
    every = _heads(np.frombuffer(content, dtype=np.uint8), np.asarray(offsets, dtype=np.int64))
    return {int(cid): every.where(every.channel == cid) for cid in np.unique(every.channel)}


def _register(op: int, content: bytes | memoryview, state: _State) -> None:
    content = bytes(content)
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
        log_time = gather_u64(data, starts + 6).astype(np.int64)
        yield state.channels[cid], RawBatch(data, starts + _MESSAGE_HEAD, lengths, log_time)
