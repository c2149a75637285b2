"""Arrays that cross module boundaries: what readers return and estimators take."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]
UInt8Array = NDArray[np.uint8]  # bytes as NumPy sees them

ARCMIN_PER_RAD = 180.0 * 60.0 / np.pi  # a catalog's hysteresis loss is in arcmin
UNIFORM_STEP_TOLERANCE = 0.01  # largest relative deviation of a step from the median step


def covered(size: int, starts: IntArray, stops: IntArray) -> BoolArray:
    """Which of ``size`` rows lie in any of the ranges [start, stop) (clipped to the rows),
    in one pass: +1 at each start, −1 at each stop, a running sum."""
    edges = np.zeros(size + 1, dtype=int)
    np.add.at(edges, np.clip(starts, 0, size), 1)
    np.add.at(edges, np.clip(stops, 0, size), -1)
    return np.asarray(np.cumsum(edges[:-1]) > 0)


@dataclass(frozen=True)
class TopicSamples:
    """One JointState topic: stamps [ns] and one column per joint, in ``names`` order."""

    topic: str
    names: tuple[str, ...]
    stamps_ns: IntArray  # (T,), int64 nanoseconds
    position: FloatArray  # (T, N) [rad]
    effort: FloatArray  # (T, N) [N·m]; NaN where the messages carry none

    @property
    def count(self) -> int:
        return int(self.stamps_ns.shape[0])

    def signal(self, field: str) -> SignalSamples:
        """The ``position`` or ``effort`` column set as one signal."""
        values = self.position if field == "position" else self.effort
        return SignalSamples(f"{self.topic} {field}", self.topic, self.names, self.stamps_ns,
                             values)  # fmt: skip


@dataclass(frozen=True)
class Window:
    """The part of a log to use [s from the log's first stamp]; None: from the start / to
    the end."""

    start_s: float | None = None
    end_s: float | None = None

    @property
    def whole(self) -> bool:
        return self.start_s is None and self.end_s is None


@dataclass(frozen=True)
class JointSignals:
    """Link angles, motor angles and torques on one time grid, robot joint order."""

    names: tuple[str, ...]
    stamps_ns: IntArray  # (T,)
    link_rad: FloatArray  # (T, N) q, link side
    motor_rad: FloatArray  # (T, N) θ, reflected to the link side
    torque_nm: FloatArray | None  # (T, N) u, motor torque on the link side; None: not logged
    spring_nm: FloatArray | None = None  # (T, N) joint torque sensors: the joint on the link

    def motor_torque(self) -> FloatArray:
        """u [N·m]; the caller has checked that the log carries it."""
        if self.torque_nm is None:
            raise ValueError("no motor torque in these signals")
        return self.torque_nm

    def column(self, i: int) -> JointSignals:
        """Joint ``i``'s signals alone, (T, 1) each."""
        pick = slice(i, i + 1)
        return JointSignals(
            (self.names[i],), self.stamps_ns, self.link_rad[:, pick], self.motor_rad[:, pick],
            None if self.torque_nm is None else self.torque_nm[:, pick],
            None if self.spring_nm is None else self.spring_nm[:, pick],
        )  # fmt: skip

    def deflection_corrected(self, offset_rad: FloatArray) -> JointSignals:
        """The signals with q_e − ``offset_rad``: θ + c, so q − θ is the true deflection."""
        return replace(self, motor_rad=self.motor_rad + offset_rad)

    @property
    def samples(self) -> int:
        return int(self.stamps_ns.shape[0])

    @property
    def step_s(self) -> float:
        """Median sample step [s]."""
        return float(np.median(np.diff(self.stamps_ns))) * 1e-9

    @property
    def duration_s(self) -> float:
        return float(self.stamps_ns[-1] - self.stamps_ns[0]) * 1e-9

    @property
    def deflection_rad(self) -> FloatArray:
        """q_e = q_l - q_r (docs/math.md §1)."""
        return np.asarray(self.link_rad - self.motor_rad)


@dataclass(frozen=True)
class SignalSamples:
    """One signal as logged: stamps [ns] and one column per entry, in ``names`` order
    (None: the message does not name its entries; they are in the robot file's order)."""

    label: str  # where it was read, e.g. "/robot_state q"
    topic: str
    names: tuple[str, ...] | None
    stamps_ns: IntArray  # (T,), int64 nanoseconds
    values: FloatArray  # (T, K)

    @property
    def count(self) -> int:
        return int(self.stamps_ns.shape[0])

    def between(self, start_ns: int, end_ns: int) -> SignalSamples:
        """The samples stamped in [start_ns, end_ns]."""
        keep = (self.stamps_ns >= start_ns) & (self.stamps_ns <= end_ns)
        return replace(self, stamps_ns=self.stamps_ns[keep], values=self.values[keep])
