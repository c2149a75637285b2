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
from numpy.typing import NDArray

from hgcli.signals import FloatArray, IntArray

UInt8Array = NDArray[np.uint8]
BoolArray = NDArray[np.bool_]


class Encoding(Enum):
    """How a message is serialized."""

    CDR = "cdr"  # ROS 2 (XCDR1, little or big endian)
    ROS1 = "ros1"
    JSON = "json"


@dataclass(frozen=True)
class RawBatch:
    """Serialized messages of one topic: message i is
    ``data[offsets[i] : offsets[i] + lengths[i]]``; ``log_time_ns`` is the container's
    receive time of each."""

    data: UInt8Array
    offsets: IntArray
    lengths: IntArray
    log_time_ns: IntArray

    @property
    def count(self) -> int:
        return int(self.offsets.shape[0])

    def payload(self, i: int) -> bytes:
        start = int(self.offsets[i])
        return self.data[start : start + int(self.lengths[i])].tobytes()


@dataclass(frozen=True)
class JointStateBlock:
    """Messages of one batch that share joint names, columns in ``names`` order."""

    names: tuple[str, ...]
    rows: IntArray  # indices into the batch
    header_ns: IntArray  # header.stamp [ns]
    position: FloatArray  # (n, len(names))
    effort: FloatArray  # (n, len(names)); NaN where a message carries no effort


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
    structure: tuple[tuple[int, int], ...]  # byte ranges that must equal the template's


class _Cursor:
    """Scalar reader over one payload; records the non-data byte ranges it reads."""

    def __init__(self, payload: bytes, base: int, endian: str, aligned: bool) -> None:
        self.payload = payload
        self.pos = base
        self.base = base
        self.endian = endian
        self.aligned = aligned
        self.structure: list[tuple[int, int]] = []

    def align(self, size: int) -> None:
        if self.aligned:
            self.pos = self.base + -(-(self.pos - self.base) // size) * size

    def take(self, size: int) -> int:
        at = self.pos
        if at + size > len(self.payload):
            raise MalformedMessageError(f"payload of {len(self.payload)} bytes ends inside a field")
        self.pos += size
        return at

    def count(self, limit: int) -> int:
        self.align(4)
        at = self.take(4)
        self.structure.append((at, at + 4))
        (value,) = struct.unpack_from(self.endian + "I", self.payload, at)
        if value > limit:
            raise MalformedMessageError(
                f"claims {value} elements in a {len(self.payload)}-byte payload"
            )
        return int(value)

    def string(self, nul_terminated: bool) -> str:
        size = self.count(len(self.payload))
        at = self.take(size)
        self.structure.append((at, at + size))
        raw = self.payload[at : at + size]
        if nul_terminated:
            raw = raw[:-1] if raw.endswith(b"\0") else raw
        return raw.decode("utf-8", errors="replace")

    def float64s(self) -> tuple[int, int]:
        n = self.count(len(self.payload) // 8)
        if n:
            self.align(8)
        return self.take(8 * n), n


def _layout(payload: bytes, encoding: Encoding) -> _Layout:
    """Parse one payload's layout (raises :class:`MalformedMessageError`)."""
    if encoding is Encoding.CDR:
        if len(payload) < 4 or payload[0] != 0 or payload[1] not in (0, 1):
            raise MalformedMessageError("not a CDR payload (bad encapsulation header)")
        endian = "<" if payload[1] == 1 else ">"
        cur = _Cursor(payload, 4, endian, aligned=True)
        cur.structure.append((0, 2))
        sec_at = cur.take(4)
        nsec_at = cur.take(4)
        signed, nul = True, True
    else:
        cur = _Cursor(payload, 0, "<", aligned=False)
        cur.take(4)  # seq
        sec_at = cur.take(4)
        nsec_at = cur.take(4)
        signed, nul = False, False
    cur.string(nul)  # frame_id
    names = tuple(cur.string(nul) for _ in range(cur.count(len(payload) // 4)))
    position_at, position_count = cur.float64s()
    cur.float64s()  # velocity
    effort_at, effort_count = cur.float64s()
    if position_count != len(names):
        raise MalformedMessageError(f"{len(names)} joint names but {position_count} positions")
    if effort_count not in (0, len(names)):
        raise MalformedMessageError(f"{len(names)} joint names but {effort_count} efforts")
    return _Layout(
        length=len(payload), endian=cur.endian, sec_at=sec_at, nsec_at=nsec_at,
        sec_signed=signed, names=names, position_at=position_at,
        position_count=position_count, effort_at=effort_at, effort_count=effort_count,
        structure=tuple(cur.structure),
    )  # fmt: skip


def _column(rows: UInt8Array, at: int, dtype: str) -> NDArray[np.generic]:
    size = np.dtype(dtype).itemsize
    return np.ascontiguousarray(rows[:, at : at + size]).view(dtype)[:, 0]


def _matrix(rows: UInt8Array, at: int, count: int, dtype: str) -> FloatArray:
    block = np.ascontiguousarray(rows[:, at : at + 8 * count]).view(dtype)
    return np.asarray(block, dtype=np.float64)


def _decode_rows(rows: UInt8Array, layout: _Layout) -> tuple[IntArray, FloatArray, FloatArray]:
    e = layout.endian
    sec = _column(rows, layout.sec_at, e + ("i4" if layout.sec_signed else "u4"))
    nsec = _column(rows, layout.nsec_at, e + "u4")
    stamps = sec.astype(np.int64) * 1_000_000_000 + nsec.astype(np.int64)
    position = _matrix(rows, layout.position_at, layout.position_count, e + "f8")
    if layout.effort_count:
        effort = _matrix(rows, layout.effort_at, layout.effort_count, e + "f8")
    else:
        effort = np.full(position.shape, np.nan)
    return stamps, position, effort


def _structure_mask(layout: _Layout) -> BoolArray:
    mask = np.zeros(layout.length, dtype=bool)
    for start, stop in layout.structure:
        mask[start:stop] = True
    return mask


def _binary_blocks(
    batch: RawBatch, encoding: Encoding
) -> Iterator[tuple[_Layout, IntArray, UInt8Array]]:
    """(layout, batch rows, their bytes) for every group of identically laid out messages."""
    lengths, inverse = np.unique(batch.lengths, return_inverse=True)
    for k, length in enumerate(lengths.tolist()):
        idx = np.flatnonzero(inverse == k).astype(np.int64)
        rows = batch.data[batch.offsets[idx, None] + np.arange(length, dtype=np.int64)]
        pending = np.ones(idx.size, dtype=bool)
        while pending.any():
            first = int(np.flatnonzero(pending)[0])
            layout = _layout(rows[first].tobytes(), encoding)
            mask = _structure_mask(layout)
            same = pending & np.all(rows[:, mask] == rows[first, mask], axis=1)
            pending &= ~same
            yield layout, idx[same], rows[same]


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
    """Every message of ``batch``, grouped by joint names (raises :class:`MalformedMessageError`)."""
    if batch.count == 0:
        return []
    if encoding is Encoding.JSON:
        return [JointStateBlock(n, r, s, p, e) for n, r, s, p, e in _json_blocks(batch)]
    by_names: dict[tuple[str, ...], list[tuple[IntArray, IntArray, FloatArray, FloatArray]]] = {}
    for layout, idx, rows in _binary_blocks(batch, encoding):
        by_names.setdefault(layout.names, []).append((idx, *_decode_rows(rows, layout)))
    blocks = []
    for names, parts in by_names.items():
        blocks.append(
            JointStateBlock(
                names=names,
                rows=np.concatenate([p[0] for p in parts]),
                header_ns=np.concatenate([p[1] for p in parts]),
                position=np.concatenate([p[2] for p in parts]),
                effort=np.concatenate([p[3] for p in parts]),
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
