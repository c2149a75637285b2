"""Decode chosen numeric fields of any ROS message type, whole batches at a time.

A robot's state message (a vendor's, ros2_control's DynamicJointState, a
JointState) is read for a few fields: a link angle array, a motor angle array,
a torque. :func:`walk` follows the encoding's rules over one payload using the
type's definition (:mod:`hgcli.logs.decode.msgtypes`) and finds the byte offset of
every field:

* CDR (XCDR1): after the 4-byte encapsulation header, every primitive aligned to
  its size relative to the end of that header; string and sequence lengths are
  4-byte counts (strings count their NUL); the elements of an empty sequence
  need no alignment;
* ROS 1: the same fields without alignment, strings without NUL.

Every message whose length fields (sequence counts, string lengths) and the
strings a pick depends on (name arrays, interface names) equal a template's has
its fields at the template's offsets: the batch is grouped by payload length,
each group compared with its template on those bytes only, and the picked fields
read as strided columns (:mod:`hgcli.logs.decode.rows`): the same hand-written path as
:mod:`hgcli.logs.decode.jointstate`, for the same measured reason (benchmarks/ingest.py).
Messages that match no template are walked one by one.

A pick is a dotted field path to a number or an array of numbers; its entries are
named by a string array (``names``, default: the type's own, JointState ``name``,
DynamicJointState ``joint_names``, or a JointState the field sits in), else they
are unnamed (the robot file's joint order). For DynamicJointState a field that is
not one of the type's own names an interface: per joint, the value whose
``interface_names`` entry it is.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from operator import attrgetter
from typing import Any

import numpy as np

from hgcli.logs.containers.base import RawBatch
from hgcli.logs.decode.jointstate import Cursor, MalformedMessageError, cdr_endian
from hgcli.logs.decode.msgtypes import (
    ARRAY,
    BASE,
    DYNAMIC_JOINT_STATE,
    JOINT_STATE,
    NAME,
    OWN_NAMES,
    PRIMITIVES,
    FieldDesc,
    MessageType,
    element_size,
    is_numeric,
    is_string_array,
    normalized,
)
from hgcli.logs.decode.rows import Rows, matches, rows_of
from hgcli.signals import FloatArray, IntArray
from hgcli.util.text import printable

Key = tuple[str | int, ...]  # a field's place: names of fields, indices of array elements
MAX_TEMPLATES = 8  # layouts tried per payload length before walking messages one by one


@dataclass(frozen=True)
class Pick:
    """One field to read: a dotted path, and the string array naming its entries."""

    field: str
    names: str | None = None  # dotted path; None: the type's own name array, if any


@dataclass
class Walk:
    """Where everything lies in one payload."""

    endian: str
    numbers: dict[Key, tuple[int, str, int]] = field(default_factory=dict)  # at, code, count
    strings: dict[Key, tuple[int, int, str]] = field(default_factory=dict)  # at, size, text
    counts: list[int] = field(default_factory=list)  # offsets of every 4-byte length field
    types: dict[Key, str] = field(default_factory=dict)  # nested message type at each key


class _Walker(Cursor):
    """The JointState decoder's cursor, walking a whole type and recording every field."""

    def __init__(self, payload: bytes, mtype: MessageType, ros1: bool) -> None:
        base, endian = (0, "<") if ros1 else (4, cdr_endian(payload))
        super().__init__(payload, base, endian, aligned=not ros1)
        self.mtype, self.ros1 = mtype, ros1
        self.out = Walk(endian, counts=self.counts)

    def message(self, typename: str, key: Key) -> None:
        self.out.types[key] = typename
        fields = self.mtype.fields[typename]
        if not fields and not self.ros1:  # CDR gives an empty type one uint8 (the ROS 2 IDL)
            self.take(1)
        for name, desc in fields:
            self.value(desc, (*key, name))

    def value(self, desc: FieldDesc, key: Key) -> None:
        kind, detail = desc
        if kind == BASE:
            self.base_value(detail[0], key)
        elif kind == NAME:
            self.message(normalized(detail), key)
        else:
            inner, size = detail
            # An array's count is bounded by the bytes left before anything is walked or
            # allocated: each element takes at least its type's smallest encoding.
            least = max(1, element_size(inner, self.mtype.sizes))
            left = len(self.payload) - self.pos
            n = size if kind == ARRAY else self.count(left // least)
            if n * least > left:
                raise MalformedMessageError(
                    f"payload of {len(self.payload)} bytes ends inside field {_dotted(key)}"
                    f" ({n} elements)"
                )
            if inner[0] == BASE and inner[1][0] in PRIMITIVES:
                code = PRIMITIVES[inner[1][0]]
                width = int(code[1])
                if n:
                    self.align(width)
                self.out.numbers[key] = (self.take(width * n), code, n)
            else:
                for i in range(n):
                    self.value(inner, (*key, i))

    def base_value(self, typename: str, key: Key) -> None:
        if typename == "string":
            size = self.count(len(self.payload))
            at = self.take(size)
            raw = self.payload[at : at + size]
            if not self.ros1 and raw.endswith(b"\0"):
                raw = raw[:-1]
            self.out.strings[key] = (at - 4, size + 4, raw.decode("utf-8", errors="replace"))
            return
        code = PRIMITIVES.get(typename)
        if code is None:
            raise MalformedMessageError(f"field type {typename} cannot be decoded")
        width = int(code[1])
        self.align(width)
        self.out.numbers[key] = (self.take(width), code, 1)  # a number: one entry


def walk(payload: bytes, mtype: MessageType, ros1: bool) -> Walk:
    """Offsets of every field of one payload (raises :class:`MalformedMessageError`, also
    for a payload the type does not consume exactly: a definition that disagrees with
    its messages would shift every later field)."""
    walker = _Walker(payload, mtype, ros1)
    walker.message(mtype.name, ())
    walker.finish()
    return walker.out


def _dotted(key: Key) -> str:
    return ".".join(map(str, key))


class PickError(ValueError):
    """A pick that does not fit the type or the messages (the message says why)."""


@dataclass(frozen=True)
class _Located:
    """One pick in one template: entry names and (byte offset, type code) per entry."""

    names: tuple[str, ...] | None
    columns: tuple[tuple[int, str], ...]
    depends: tuple[tuple[int, int], ...]  # (at, size) of the strings it was matched by


def _key(path: str) -> Key:
    return tuple(path.split("."))


def _string_array(w: Walk, key: Key) -> tuple[tuple[str, ...], list[tuple[int, int]]]:
    items = sorted((k[-1], v) for k, v in w.strings.items() if k[:-1] == key and len(k) > len(key))
    return tuple(v[2] for _, v in items), [(v[0], v[1]) for _, v in items]


def interface(mtype: MessageType, pick: Pick) -> bool:
    """True when ``pick`` names a DynamicJointState interface rather than a field."""
    return mtype.name == DYNAMIC_JOINT_STATE and mtype.resolve(pick.field) is None


def check(mtype: MessageType, pick: Pick) -> None:
    """Refuse a pick the type cannot have (raises :class:`PickError`, listing its fields)."""
    if interface(mtype, pick):
        if pick.names is not None:
            raise PickError(f"names = {pick.names!r} is not used with an interface field")
        return
    found = mtype.resolve(pick.field)
    if found is None:
        parent = pick.field.rpartition(".")[0]
        inside = mtype.resolve(parent) if parent else None
        where = inside[1][1] if inside is not None and inside[1][0] == NAME else None
        raise PickError(
            f"{mtype.name} has no field {pick.field} (its fields: {mtype.describe(where)})"
        )
    if not is_numeric(found[1]):
        raise PickError(f"field {pick.field} of {mtype.name} is not a number or an array of them")
    if pick.names is not None:
        names = mtype.resolve(pick.names)
        if names is None or not is_string_array(names[1]):
            raise PickError(f"names = {pick.names!r} is not a string array of {mtype.name}")


def _locate(w: Walk, mtype: MessageType, pick: Pick) -> _Located:
    if interface(mtype, pick):
        return _locate_interface(w, pick)
    at, code, n = w.numbers[_key(pick.field)]
    width = int(code[1])
    columns = tuple((at + width * i, code) for i in range(n))
    names_path = pick.names
    if names_path is None:
        parent = _key(pick.field)[:-1]
        own = OWN_NAMES.get(w.types.get(parent, ""))
        names_path = ".".join([*map(str, parent), own]) if own else None
    if names_path is None:
        return _Located(None, columns, ())
    names, depends = _string_array(w, _key(names_path))
    if len(names) != len(columns):
        raise PickError(
            f"{names_path} has {len(names)} names but {pick.field} has {len(columns)} values"
        )
    return _Located(names, columns, tuple(depends))


def _locate_interface(w: Walk, pick: Pick) -> _Located:
    joints, depends = _string_array(w, ("joint_names",))
    entries = sum(1 for k in w.types if len(k) == 2 and k[0] == "interface_values")
    if entries != len(joints):  # parallel arrays: the j-th entry is the j-th joint's
        raise MalformedMessageError(
            f"{len(joints)} joint_names but {entries} interface_values entries"
        )
    names: list[str] = []
    columns: list[tuple[int, str]] = []
    offered: set[str] = set()
    for j, joint in enumerate(joints):
        interfaces, used = _string_array(w, ("interface_values", j, "interface_names"))
        count = w.numbers[("interface_values", j, "values")][2]
        if count != len(interfaces):
            raise MalformedMessageError(
                f"joint {printable(joint)}: {len(interfaces)} interface_names but {count} values"
            )
        depends += used
        offered.update(interfaces)
        if pick.field in interfaces:
            at, code, _ = w.numbers[("interface_values", j, "values")]
            names.append(joint)
            columns.append((at + int(code[1]) * interfaces.index(pick.field), code))
    if not names:
        listed = ", ".join(sorted(offered)) or "none"
        raise PickError(f"no joint has interface {pick.field} (interfaces: {listed})")
    return _Located(tuple(names), tuple(columns), tuple(depends))


@dataclass(frozen=True)
class FieldBlock:
    """Messages of one batch whose picks share names: per pick, names and (n, K) values."""

    rows: IntArray  # indices into the batch
    header_ns: IntArray | None  # header.stamp [ns]; None: the type has no header
    picks: tuple[tuple[tuple[str, ...] | None, FloatArray], ...]


def _values(rows: Rows, endian: str, columns: tuple[tuple[int, str], ...]) -> FloatArray:
    if not columns:
        return np.empty((rows.n, 0))
    first, code = columns[0]
    width = int(code[1])
    regular = all(c == code and at == first + width * i for i, (at, c) in enumerate(columns))
    if regular:
        return np.asarray(rows.field(first, endian + code, len(columns)), dtype=np.float64)
    return np.column_stack(
        [np.asarray(rows.field(at, endian + c, 1)[:, 0], dtype=np.float64) for at, c in columns]
    )


@dataclass(frozen=True)
class MessageDecoder:
    """Decodes one connection's messages for ``picks``."""

    mtype: MessageType
    picks: tuple[Pick, ...]
    ros1: bool

    def decode(self, batch: RawBatch) -> list[FieldBlock]:
        """Every message of ``batch``; raises :class:`MalformedMessageError` for a payload
        that is not of the type, :class:`PickError` when a pick does not fit it."""
        if batch.count == 0:
            return []
        blocks: list[FieldBlock] = []
        rest: list[int] = []
        for found, idx, rows in self._groups(batch):
            if found is None:
                rest += idx.tolist()
            else:
                blocks.append(self._block(*found, idx, rows))
        if rest:
            blocks += _one_by_one(self, batch, rest)
        return blocks

    def _groups(
        self, batch: RawBatch
    ) -> Iterator[tuple[tuple[Walk, list[_Located]] | None, IntArray, Rows]]:
        """((template walk, its picks located), batch rows, their bytes) per layout; None
        for the rows left when a length holds more than MAX_TEMPLATES layouts."""
        lengths, inverse = np.unique(batch.lengths, return_inverse=True)
        for k, length in enumerate(lengths.tolist()):
            idx = np.flatnonzero(inverse == k).astype(np.int64)
            rows = rows_of(batch.data, batch.offsets[idx], length)
            table = rows.bytes2d
            pending = np.ones(idx.size, dtype=bool)
            templates = 0
            while pending.any():
                if templates == MAX_TEMPLATES:
                    yield None, idx[pending], rows.select(pending)
                    break
                first = int(np.flatnonzero(pending)[0])
                template = table[first]
                w = walk(template.tobytes(), self.mtype, self.ros1)
                located = [_locate(w, self.mtype, pick) for pick in self.picks]
                templates += 1
                same = pending & matches(rows, template, self._structure(w, located))
                pending &= ~same
                yield (w, located), idx[same], rows.select(same)

    def _structure(self, w: Walk, located: list[_Located]) -> list[tuple[int, int]]:
        """Byte ranges that fix every offset and every pick: length fields, used names."""
        spans = [(at, at + 4) for at in w.counts] + ([] if self.ros1 else [(0, 4)])
        for one in located:
            spans += [(at, at + size) for at, size in one.depends]
        merged: list[tuple[int, int]] = []
        for start, stop in sorted(spans):
            if merged and start <= merged[-1][1]:
                merged[-1] = (merged[-1][0], max(merged[-1][1], stop))
            else:
                merged.append((start, stop))
        return merged

    def _block(self, w: Walk, located: list[_Located], idx: IntArray, rows: Rows) -> FieldBlock:
        header = None
        if self.mtype.has_header():
            sec_at, sec_code, _ = w.numbers[("header", "stamp", "sec")]
            nsec_at, _, _ = w.numbers[("header", "stamp", "nanosec")]
            sec = rows.field(sec_at, w.endian + sec_code)[:, 0].astype(np.int64)
            nsec = rows.field(nsec_at, w.endian + "u4")[:, 0].astype(np.int64)
            header = sec * 1_000_000_000 + nsec
        picks = tuple((one.names, _values(rows, w.endian, one.columns)) for one in located)
        return FieldBlock(idx, header, picks)

    @cached_property
    def _deserializer(self) -> tuple[Callable[[Any, str], Any], list[Getter]]:
        """rosbags' deserializer for the type and the picks' getters, built once."""
        from rosbags.typesys import Stores, get_typestore

        store = get_typestore(Stores.EMPTY)
        store.register({name: ([], fields) for name, fields in self.mtype.fields.items()})
        read = store.deserialize_ros1 if self.ros1 else store.deserialize_cdr
        return read, [_getter(self.mtype, pick) for pick in self.picks]


def _one_by_one(dec: MessageDecoder, batch: RawBatch, which: list[int]) -> list[FieldBlock]:
    """Messages that share no layout, deserialized one by one by rosbags (faster than
    walking each: measured 7 µs against 17 µs per CDR message of a 7-joint state); the
    picks' getters are built once, so a message costs little more than rosbags' own
    deserializer (benchmarks/message_types.py)."""
    read, getters = dec._deserializer
    header = dec.mtype.has_header()
    groups: dict[tuple[tuple[str, ...] | None, ...], list[tuple[int, int, list[FloatArray]]]]
    groups = {}
    data = batch.data.data  # a memoryview: no copy per payload
    for i in which:
        start = int(batch.offsets[i])
        try:
            m: Any = read(data[start : start + int(batch.lengths[i])], dec.mtype.name)
        except Exception as err:  # rosbags raises assorted errors on bytes that do not fit
            raise MalformedMessageError(f"cannot deserialize as {dec.mtype.name}: {err}") from err
        stamp = int(m.header.stamp.sec) * 1_000_000_000 + int(m.header.stamp.nanosec) if (
            header) else 0  # fmt: skip
        picked = [get(m) for get in getters]
        names = tuple(p[0] for p in picked)
        groups.setdefault(names, []).append((i, stamp, [p[1] for p in picked]))
    blocks = []
    for names, members in groups.items():
        stamps = np.array([m[1] for m in members], dtype=np.int64) if header else None
        picks = tuple(
            (names[k], np.vstack([m[2][k] for m in members]).astype(np.float64, copy=False))
            for k in range(len(dec.picks))
        )
        blocks.append(FieldBlock(np.array([m[0] for m in members], np.int64), stamps, picks))
    return blocks


Getter = Callable[[Any], tuple[tuple[str, ...] | None, FloatArray]]


def _getter(mtype: MessageType, pick: Pick) -> Getter:
    """(names, values) of one pick from a deserialized message: the slow path's _locate."""
    if interface(mtype, pick):
        wanted = pick.field

        def interface_values(m: Any) -> tuple[tuple[str, ...] | None, FloatArray]:
            joints, found = [], []
            if len(m.joint_names) != len(m.interface_values):
                raise MalformedMessageError(
                    f"{len(m.joint_names)} joint_names but"
                    f" {len(m.interface_values)} interface_values"
                )
            for joint, entry in zip(m.joint_names, m.interface_values, strict=True):
                offered = list(entry.interface_names)
                if len(offered) != len(entry.values):
                    raise MalformedMessageError(f"{len(offered)} interface_names but"
                                                f" {len(entry.values)} values")  # fmt: skip
                if wanted in offered:
                    joints.append(str(joint))
                    found.append(float(entry.values[offered.index(wanted)]))
            return tuple(joints), np.array(found, dtype=np.float64)

        return interface_values
    values_of = attrgetter(pick.field)
    names_path = pick.names
    if names_path is None:
        parent = pick.field.rpartition(".")[0]
        inside = mtype.resolve(parent) if parent else None
        own = OWN_NAMES.get(mtype.name if inside is None else str(inside[1][1]))
        names_path = (f"{parent}.{own}" if parent else own) if own else None
    if names_path is None:
        return lambda m: (None, values_of(m))  # converted once per block (vstack)
    names_of = attrgetter(names_path)
    field, path = pick.field, names_path

    def named(m: Any) -> tuple[tuple[str, ...] | None, FloatArray]:
        values = values_of(m)
        names = tuple(str(n) for n in names_of(m))
        if len(names) != np.size(values):
            raise PickError(f"{path} has {len(names)} names but {field} has {np.size(values)}"
                            " values")  # fmt: skip
        return names, values

    return named


def decoder(mtype: MessageType, picks: Sequence[Pick], encoding: str) -> MessageDecoder:
    """A decoder of ``picks`` (each checked against the type: :class:`PickError`)."""
    for pick in picks:
        check(mtype, pick)
    return MessageDecoder(mtype, tuple(picks), encoding == "ros1")


__all__ = ["JOINT_STATE", "FieldBlock", "MessageDecoder", "Pick", "PickError", "decoder", "walk"]
