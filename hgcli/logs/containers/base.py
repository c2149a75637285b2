"""The contract of every container reader (MCAP, ROS 2 bag, ROS 1 bag).

A reader (:class:`ContainerReader`) is a generator of ``(Connection, RawBatch)``
pairs for the connections ``want`` accepts; while it runs it fills a :class:`Scan`
with the connections it found, every loss of data (with the time range lost where
known) and notes for the user. Readers never raise for damage they can step over;
they raise :class:`~hgcli.errors.LogError` for files they cannot read at all.
:func:`hgcli.logs.reader.open_log` is the one front door that picks the reader.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from hgcli.errors import LogError
from hgcli.signals import IntArray, UInt8Array

MAX_RECORD_BYTES = 1 << 30  # refuse to allocate more than this for one record [bytes]
# A chunk that decompresses to more is skipped as data loss before it is decompressed: a
# decompression bomb (16 KB of zstd claiming 512 MiB) must not cost the memory it claims.
# Writers' defaults are far below (rosbag2 768 KiB, the mcap CLI 4 MiB, rosbag 768 KiB);
# with the loader's two buffers a read stays under 300 MB for any such input.
MAX_CHUNK_BYTES = 64 << 20


@dataclass(frozen=True)
class Connection:
    """One topic of a container as its reader sees it."""

    key: str  # unique within the container (topics may repeat with other types)
    topic: str
    msgtype: str  # e.g. sensor_msgs/msg/JointState ("" if the file does not say)
    encoding: str  # message encoding: cdr, ros1, json, ...
    definition: str = ""  # message definition stored in the file, "" if none
    definition_format: str = ""  # ros2msg, ros1msg, ros2idl, jsonschema, ...
    md5: str = ""  # ROS 1: the connection's md5sum of its type ("" if not given)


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


Wanted = Callable[[Connection], bool]  # whether a reader yields a connection's messages


class ContainerReader(Protocol):
    """Batches of the wanted connections' messages of the log at ``path``, in file order
    (module docs); ``scan`` is filled while the generator is consumed."""

    def __call__(
        self, path: Path, scan: Scan, want: Wanted, /
    ) -> Iterator[tuple[Connection, RawBatch]]: ...


@dataclass(frozen=True)
class DataLoss:
    """Data a reader had to skip: what and, where known, the log-time range [ns]."""

    problem: str
    start_ns: int | None = None
    end_ns: int | None = None

    def describe(self, origin_ns: int | None = None) -> str:
        if self.start_ns is None or self.end_ns is None:
            return self.problem
        if origin_ns is None:
            return f"{self.problem} (log time {self.start_ns} to {self.end_ns} ns)"
        t0, t1 = (self.start_ns - origin_ns) * 1e-9, (self.end_ns - origin_ns) * 1e-9
        return f"{self.problem} (t = {t0:.3f} s to {t1:.3f} s lost)"


@dataclass
class Scan:
    """Findings of one reader run (filled while its generator is consumed)."""

    path: Path
    container: str
    connections: dict[str, Connection] = field(default_factory=dict)
    losses: list[DataLoss] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    remedy: str = ""  # the tool that repairs this kind of file
    expected: dict[str, int] = field(default_factory=dict)  # messages per topic, if known
    bytes_done: int = 0  # progress of the read [bytes]
    bytes_total: int = 0

    def start(self, container: str, remedy: str, path: Path) -> tuple[int, int]:
        """Begin one file: (its size [bytes], the progress count before it [bytes])."""
        self.container, self.remedy = container, remedy
        size, base = path.stat().st_size, self.bytes_done
        self.bytes_total += size
        return size, base

    def register(self, conn: Connection, want: Callable[[Connection], bool]) -> bool:
        """Record a connection; True if the caller wants its messages."""
        self.connections[conn.key] = conn
        return want(conn)

    def lose(self, problem: str, start_ns: int | None = None, end_ns: int | None = None) -> None:
        self.losses.append(DataLoss(problem, start_ns, end_ns))

    def fail(self, problem: str) -> LogError:
        """An error for a file that cannot be read at all, with the remedy."""
        hint = f"; {self.remedy}" if self.remedy else ""
        return LogError(self.path, problem + hint)


def gather_u64(data: NDArray[np.uint8], at: NDArray[np.int64]) -> NDArray[np.uint64]:
    """Little-endian uint64 at each byte offset ``at`` of the uint8 array ``data``."""
    if at.size > 1:
        step = int(at[1] - at[0])
        if step > 0 and np.all(np.diff(at) == step):  # regular: a strided view, no gather
            view: NDArray[np.uint64] = np.ndarray(
                (at.size,), "<u8", buffer=data, offset=int(at[0]), strides=(step,)
            )
            copied: NDArray[np.uint64] = view.copy()
            return copied
    windows = np.lib.stride_tricks.sliding_window_view(data, 8)
    gathered: NDArray[np.uint64] = np.ascontiguousarray(windows[at]).view("<u8")[:, 0]
    return gathered
