"""Decode whole batches of serialized sensor_msgs/JointState messages with NumPy.

Per-message Python deserializers (mcap-ros2-support, rosbags) manage 30-60 k
messages/s. Messages of one topic almost always have the same byte length and
layout (same joint names, same array sizes), so a batch of payloads of one
length is gathered into a 2-D ``(messages, bytes)`` array and the stamp and
float64 fields are read as strided columns. This module is hand-written rather
than a library call because of that measured speed difference (benchmarks/
ingest.py: ~20-40x over the per-message decoders).

The layout is taken from the first message of each length by a scalar parser
that follows the encoding's rules (CDR: alignment relative to the end of the
4-byte encapsulation header, 4 for counts and string lengths, 8 for float64
elements, no alignment for empty sequences; ROS 1: no alignment). Every other
message is checked byte for byte against the template on all bytes that are not
data (encapsulation, counts, string lengths, joint names and frame id); messages
that differ are parsed one by one with the same scalar parser. JSON payloads
are parsed by :mod:`json` in one call per batch.
"""

from __future__ import annotations

import json
import struct
from collections.abc import Iterator
from dataclasses import dataclass
from enum import Enum

import numpy as np

from hgcli.logs.containers.base import RawBatch
from hgcli.logs.decode.rows import Rows, matches, rows_of
from hgcli.signals import FloatArray, IntArray


class Encoding(Enum):
    """How a message is serialized."""

    CDR = "cdr"  # ROS 2 (XCDR1, little or big endian)
    ROS1 = "ros1"
    JSON = "json"


@dataclass(frozen=True)
class JointStateBlock:
    """Messages of one batch that share joint names, columns in ``names`` order."""

    names: tuple[str, ...]
    rows: IntArray  # indices into the batch
    header_ns: IntArray  # header.stamp [ns]
    position: FloatArray  # (n, len(names)); may be a view into the batch (copy to keep)
    effort: FloatArray | None  # likewise; None: no message carries effort


class MalformedMessageError(ValueError):
    """A payload that is not a valid JointState in its encoding."""


@dataclass(frozen=True)
class _Layout:
    """Where the fields of one JointState payload lie."""

    length: int
    endian: str  # "<" or ">"
    sec_at: int
    nsec_at: int
    sec_signed: bool
    names: tuple[str, ...]
    position_at: int
    position_count: int
    effort_at: int
    effort_count: int
    float_arrays: tuple[tuple[int, int], ...]  # (offset, count) of position, velocity, effort
    seq_at: int | None  # ROS 1 header.seq (varies per message)


class Cursor:
    """Scalar reader over one payload (bounds-checked, alignment per encoding)."""

    def __init__(self, payload: bytes, base: int, endian: str, aligned: bool) -> None:
        self.payload = payload
        self.pos = base
        self.base = base
        self.endian = endian
        self.aligned = aligned
        self.counts: list[int] = []  # offsets of every count read (hgcli.logs.decode.messages)

    def align(self, size: int) -> None:
        if self.aligned:
            self.pos = self.base + -(-(self.pos - self.base) // size) * size

    def take(self, size: int) -> int:
        at = self.pos
        if size < 0 or at + size > len(self.payload):
            raise MalformedMessageError(f"payload of {len(self.payload)} bytes ends inside a field")
        self.pos += size
        return at

    def count(self, limit: int) -> int:
        self.align(4)
        at = self.take(4)
        self.counts.append(at)
        (value,) = struct.unpack_from(self.endian + "I", self.payload, at)
        if value > limit:
            raise MalformedMessageError(
                f"claims {value} elements in a {len(self.payload)}-byte payload"
            )
        return int(value)

    def string(self, nul_terminated: bool) -> str:
        size = self.count(len(self.payload))
        at = self.take(size)
        raw = self.payload[at : at + size]
        if nul_terminated:
            raw = raw[:-1] if raw.endswith(b"\0") else raw
        return raw.decode("utf-8", errors="replace")

    def finish(self) -> None:
        """Refuse bytes after the last field: ROS 1 has none, CDR at most the 3 that pad
        a message to 4 bytes (rosbags' rule). A payload longer than its definition says
        is not that type, whatever its first fields look like."""
        left = len(self.payload) - self.pos
        if left > (3 if self.aligned else 0):
            raise MalformedMessageError(
                f"payload of {len(self.payload)} bytes has {left} bytes after its last field"
            )

    def float64s(self) -> tuple[int, int]:
        n = self.count(len(self.payload) // 8)
        if n:
            self.align(8)
        return self.take(8 * n), n


def cdr_endian(payload: bytes) -> str:
    """'<' or '>' from a CDR payload's 4-byte encapsulation header (else raises)."""
    if len(payload) < 4 or payload[0] != 0 or payload[1] not in (0, 1):
        raise MalformedMessageError("not a CDR payload (bad encapsulation header)")
    return "<" if payload[1] == 1 else ">"


def _layout(payload: bytes, encoding: Encoding) -> _Layout:
    """Parse one payload's layout (raises :class:`MalformedMessageError`)."""
    if encoding is Encoding.CDR:
        cur = Cursor(payload, 4, cdr_endian(payload), aligned=True)
        sec_at = cur.take(4)
        nsec_at = cur.take(4)
        signed, nul, seq_at = True, True, None
    else:
        cur = Cursor(payload, 0, "<", aligned=False)
        seq_at = cur.take(4)
        sec_at = cur.take(4)
        nsec_at = cur.take(4)
        signed, nul = False, False
    cur.string(nul)  # frame_id
    names = tuple(cur.string(nul) for _ in range(cur.count(len(payload) // 4)))
    position_at, position_count = cur.float64s()
    velocity_at, velocity_count = cur.float64s()
    effort_at, effort_count = cur.float64s()
    cur.finish()
    if position_count != len(names):
        raise MalformedMessageError(f"{len(names)} joint names but {position_count} positions")
    if effort_count not in (0, len(names)):
        raise MalformedMessageError(f"{len(names)} joint names but {effort_count} efforts")
    if velocity_count not in (0, len(names)):  # parallel arrays, or empty (the message's rule)
        raise MalformedMessageError(f"{len(names)} joint names but {velocity_count} velocities")
    return _Layout(
        length=len(payload), endian=cur.endian, sec_at=sec_at, nsec_at=nsec_at,
        sec_signed=signed, names=names, position_at=position_at,
        position_count=position_count, effort_at=effort_at, effort_count=effort_count,
        float_arrays=((position_at, position_count), (velocity_at, velocity_count),
                      (effort_at, effort_count)),
        seq_at=seq_at,
    )  # fmt: skip


def _decode_rows(rows: Rows, layout: _Layout) -> tuple[IntArray, FloatArray, FloatArray | None]:
    e = layout.endian
    sec = rows.field(layout.sec_at, e + ("i4" if layout.sec_signed else "u4"))[:, 0]
    nsec = rows.field(layout.nsec_at, e + "u4")[:, 0]
    stamps = sec.astype(np.int64) * 1_000_000_000 + nsec.astype(np.int64)
    # Views into the batch's data: the reader copies them once, where they belong.
    position = rows.field(layout.position_at, e + "f8", layout.position_count)
    effort = None
    if layout.effort_count:
        effort = rows.field(layout.effort_at, e + "f8", layout.effort_count)
    return stamps, position, effort  # type: ignore[return-value]


def _structure_ranges(layout: _Layout) -> list[tuple[int, int]]:
    """Byte ranges to compare with the template: all but the stamp and float64 data.

    Alignment padding inside a range is compared too (serializers write zeros);
    a message whose padding differs only takes the slower per-layout path.
    """
    data = [(layout.sec_at, layout.nsec_at + 4)]
    data += [(at, at + 8 * n) for at, n in layout.float_arrays]
    if layout.seq_at is not None:
        data.append((layout.seq_at, layout.seq_at + 4))
    ranges, pos = [], 0
    for start, stop in sorted(data):
        if start > pos:
            ranges.append((pos, start))
        pos = max(pos, stop)
    if pos < layout.length:
        ranges.append((pos, layout.length))
    return ranges


MAX_TEMPLATES = 8  # layouts tried per payload length before decoding one by one


def _binary_blocks(batch: RawBatch, encoding: Encoding) -> Iterator[tuple[_Layout, IntArray, Rows]]:
    """(layout, batch rows, their bytes) for every group of identically laid out messages."""
    if batch.lengths.min() == batch.lengths.max():
        lengths, inverse = batch.lengths[:1], np.zeros(batch.count, dtype=np.int64)
    else:
        lengths, inverse = np.unique(batch.lengths, return_inverse=True)
    for k, length in enumerate(lengths.tolist()):
        idx = np.flatnonzero(inverse == k).astype(np.int64) if lengths.size > 1 else (
            np.arange(batch.count, dtype=np.int64))  # fmt: skip
        rows = rows_of(batch.data, batch.offsets[idx], length)
        table = rows.bytes2d
        pending = np.ones(idx.size, dtype=bool)
        templates = 0
        while pending.any():
            first = int(np.flatnonzero(pending)[0])
            template = table[first]
            layout = _layout(template.tobytes(), encoding)
            templates += 1
            if templates > MAX_TEMPLATES:  # every message different: one by one
                same = np.zeros(idx.size, dtype=bool)
                same[first] = True
            else:
                same = pending & matches(rows, template, _structure_ranges(layout))
            pending &= ~same
            yield layout, idx[same], rows.select(same)


def _json_blocks(
    batch: RawBatch,
) -> Iterator[tuple[tuple[str, ...], IntArray, IntArray, FloatArray, FloatArray]]:
    text = b"[" + b",".join(batch.payload(i) for i in range(batch.count)) + b"]"
    try:
        messages = json.loads(text)
    except (ValueError, UnicodeDecodeError) as err:
        raise MalformedMessageError(f"not JSON: {err}") from err
    groups: dict[tuple[str, ...], list[int]] = {}
    for i, m in enumerate(messages):
        try:
            names = tuple(str(n) for n in m["name"])
        except (KeyError, TypeError) as err:
            raise MalformedMessageError(f"JSON message without a 'name' list: {err}") from err
        groups.setdefault(names, []).append(i)
    for names, members in groups.items():
        n = len(names)
        stamps = np.empty(len(members), dtype=np.int64)
        position = np.empty((len(members), n))
        effort = np.full((len(members), n), np.nan)
        for r, i in enumerate(members):
            m = messages[i]
            try:
                stamp = m["header"]["stamp"]
                stamps[r] = int(stamp["sec"]) * 1_000_000_000 + int(stamp["nanosec"])
                position[r] = [float("nan") if v is None else v for v in m["position"]]
                eff = m.get("effort") or []
                if len(eff) == n:
                    effort[r] = [float("nan") if v is None else v for v in eff]
                elif eff:
                    raise MalformedMessageError(f"{n} joint names but {len(eff)} efforts")
            except (KeyError, TypeError, ValueError) as err:
                raise MalformedMessageError(f"JSON JointState lacks a field: {err}") from err
        yield names, np.asarray(members, dtype=np.int64), stamps, position, effort


def decode(batch: RawBatch, encoding: Encoding) -> list[JointStateBlock]:
    """Every message of ``batch``, grouped by joint names.

    Raises :class:`MalformedMessageError` when a payload is not a JointState.
    """
    if batch.count == 0:
        return []
    if encoding is Encoding.JSON:
        return [JointStateBlock(n, r, s, p, e) for n, r, s, p, e in _json_blocks(batch)]
    by_names: dict[tuple[str, ...], list[tuple[IntArray, IntArray, FloatArray, FloatArray | None]]]
    by_names = {}
    for layout, idx, rows in _binary_blocks(batch, encoding):
        by_names.setdefault(layout.names, []).append((idx, *_decode_rows(rows, layout)))
    blocks = []
    for names, parts in by_names.items():
        if len(parts) == 1:  # the usual case: no copies
            which, stamps, position, effort = parts[0]
            blocks.append(JointStateBlock(names, which, stamps, position, effort))
            continue
        efforts = [p[3] for p in parts]
        if all(e is None for e in efforts):
            effort = None
        else:
            effort = np.concatenate(
                [np.full(p[2].shape, np.nan) if e is None else e
                 for p, e in zip(parts, efforts, strict=True)]
            )  # fmt: skip
        blocks.append(
            JointStateBlock(
                names=names,
                rows=np.concatenate([p[0] for p in parts]),
                header_ns=np.concatenate([p[1] for p in parts]),
                position=np.concatenate([p[2] for p in parts]),
                effort=effort,
            )
        )
    return blocks


def joint_names(payload: bytes, encoding: Encoding) -> tuple[str, ...]:
    """The joint names of one message (for ``hgobs inspect``)."""
    if encoding is Encoding.JSON:
        try:
            return tuple(str(n) for n in json.loads(payload)["name"])
        except (ValueError, KeyError, TypeError) as err:
            raise MalformedMessageError(f"not a JSON JointState: {err}") from err
    return _layout(payload, encoding).names
