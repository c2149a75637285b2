"""The choices a user makes of an identification: the spring law, the torque's hold.

Pure Python (no NumPy), so ``hgobs --help`` offers them at no cost; the settings that use
them are :mod:`hgcli.identify.settings`.
"""

from __future__ import annotations

from enum import Enum

from hgcli.observer.modes import Hold


class TorqueHold(Enum):
    """How the logged torque is taken to act between samples."""

    AUTO = "auto"  # decided from the log (:mod:`hgcli.identify.hold`)
    ZOH = "zoh"  # held: a drive's command
    FOH = "foh"  # sampled: a measured current or torque sensor, linear between samples

    def fixed(self) -> Hold | None:
        """The filter's hold, None when the log decides."""
        return None if self is TorqueHold.AUTO else Hold(self.value)


class Spring(Enum):
    """The spring law fitted: τ = E q_e; τ = k1 q_e + k3 q_e³ (E = k1); or a harmonic
    drive's catalog spring, three segments K1, K2, K3 with corners T1 < T2 and internal
    friction (E = K3: docs/harmonic-drives.md)."""

    LINEAR = "linear"
    CUBIC = "cubic"
    CATALOG = "catalog"
