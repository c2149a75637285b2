"""What ``hgobs simulate`` writes: the container and encoding, the stack's message layout,
the spring law. Pure Python (no NumPy), so ``hgobs --help`` offers them at no cost."""

from __future__ import annotations

from enum import Enum
from typing import TYPE_CHECKING

from hgcli.errors import UsageError

if TYPE_CHECKING:
    from hgcli.sim.timing import LogTiming


class LogFormat(Enum):
    """Container and message encoding of a written log."""

    MCAP = "mcap"  # bare MCAP, cdr (what ros2 bag record writes)
    MCAP_JSON = "mcap-json"
    MCAP_ROS1 = "mcap-ros1"
    ROS2_SQLITE = "ros2-sqlite3"  # rosbag2 directory, sqlite3 storage
    ROS2_MCAP = "ros2-mcap"  # rosbag2 directory, MCAP storage
    ROS1 = "ros1"  # ROS 1 bag, uncompressed chunks
    ROS1_BZ2 = "ros1-bz2"
    ROS1_LZ4 = "ros1-lz4"

    @property
    def is_directory(self) -> bool:
        return self in (LogFormat.ROS2_SQLITE, LogFormat.ROS2_MCAP)

    @property
    def suffix(self) -> str:
        if self.is_directory:
            return ""
        return ".bag" if self.value.startswith("ros1") else ".mcap"


class Layout(Enum):
    """How the simulated robot's stack logs its signals."""

    JOINT_STATES = "joint-states"  # the JointState contract: everything on the link side
    ROTOR_UNITS = "rotor-units"  # the motors' own JointState: rotor angles, currents [A]
    VENDOR_STATE = "vendor-state"  # one state message per sample with unnamed arrays
    DYNAMIC_JOINT_STATES = "dynamic-joint-states"  # ros2_control's DynamicJointState

    @property
    def one_message(self) -> bool:
        """Every signal in one message per sample (hgcli.sim.vendor_messages)."""
        return self in (Layout.VENDOR_STATE, Layout.DYNAMIC_JOINT_STATES)

    def check(self, fmt: LogFormat, timing: LogTiming | None, clock_offset_s: float) -> None:
        """Refuse what this layout cannot be written as (UsageError)."""
        if not self.one_message:
            return
        if timing is not None or clock_offset_s:
            raise UsageError(
                None,
                f"--layout {self.value} logs every signal in one message per sample:"
                " no separate rates, jitter or clock offset",
            )
        if fmt is LogFormat.MCAP_JSON:
            raise UsageError(None, f"--layout {self.value} is written in CDR or ROS 1, not JSON")
        ros1 = fmt.value.startswith("ros1") or fmt is LogFormat.MCAP_ROS1
        if self is Layout.DYNAMIC_JOINT_STATES and ros1:
            raise UsageError(None, "DynamicJointState is a ROS 2 (ros2_control) message;"
                                   f" --format {fmt.value} is ROS 1")  # fmt: skip


class SpringLaw(Enum):
    """The simulated joints' spring: linear (stiffening with ``--cubic-stiffness``) or a
    harmonic drive's catalog spring (``--catalog-*``, docs/harmonic-drives.md)."""

    LINEAR = "linear"
    CATALOG = "catalog"
