"""Payloads of equal length as a 2-D byte table, read as strided columns.

Shared by the JointState decoder (:mod:`hgcli.logs.decode.jointstate`) and the decoder
of any message type (:mod:`hgcli.logs.decode.messages`): messages of one topic and one
byte length almost always share a layout, so their fields are columns.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from hgcli.signals import BoolArray, IntArray, UInt8Array


@dataclass(frozen=True)
class Rows:
    """``n`` payloads of equal length laid out at a fixed stride in ``buffer``.

    Either a view into the batch's data (messages at a regular stride, as in an
    MCAP chunk holding two topics in turn: no copy at all) or a gathered copy.
    """

    buffer: UInt8Array
    base: int  # byte offset of the first payload in buffer
    stride: int
    n: int
    length: int

    @property
    def bytes2d(self) -> UInt8Array:
        view = self.buffer[self.base :]
        return np.lib.stride_tricks.as_strided(
            view, shape=(self.n, self.length), strides=(self.stride, 1), writeable=False
        )

    def field(self, at: int, dtype: str, count: int = 1) -> NDArray[np.generic]:
        """Column(s) of ``dtype`` at byte ``at`` of every payload, as a strided view."""
        itemsize = np.dtype(dtype).itemsize
        view: NDArray[np.generic] = np.ndarray(
            shape=(self.n, count), dtype=dtype, buffer=self.buffer,
            offset=self.base + at, strides=(self.stride, itemsize),
        )  # fmt: skip
        return view

    def select(self, which: BoolArray) -> Rows:
        if which.all():
            return self
        gathered = np.ascontiguousarray(self.bytes2d[which]).reshape(-1)
        return Rows(gathered, 0, self.length, int(which.sum()), self.length)


def rows_of(data: UInt8Array, offsets: IntArray, length: int) -> Rows:
    n = int(offsets.size)
    steps = np.diff(offsets)
    if n > 1 and steps[0] >= length and np.all(steps == steps[0]):
        return Rows(data, int(offsets[0]), int(steps[0]), n, length)
    if n == 1:
        return Rows(data, int(offsets[0]), length, 1, length)
    windows = np.lib.stride_tricks.sliding_window_view(data, length)
    gathered = np.ascontiguousarray(windows[offsets]).reshape(-1)
    return Rows(gathered, 0, length, n, length)


def matches(rows: Rows, template: UInt8Array, ranges: list[tuple[int, int]]) -> BoolArray:
    """Rows equal to ``template`` on ``ranges``, compared as 8/4/2/1-byte integers."""
    same = np.ones(rows.n, dtype=bool)
    for start, stop in ranges:
        at = start
        for size, code in ((8, "<u8"), (4, "<u4"), (2, "<u2"), (1, "u1")):
            count = (stop - at) // size
            if not count:
                continue
            got = rows.field(at, code, count)
            want = template[at : at + size * count].copy().view(code)
            equal = got == want
            if not equal.all():  # the usual case skips the slower per-row reduction
                same &= equal.all(axis=1)
            at += size * count
    return same
