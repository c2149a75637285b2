"""Settings of an identification run: passed explicitly, picklable, immutable.

``Method`` (:mod:`hgcli.identify.methods`, its registry), ``Spring`` and ``TorqueHold``
(:mod:`hgcli.identify.choices`) are defined where ``hgobs --help`` imports them cheaply,
and re-exported.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from hgcli.identify.choices import Spring, TorqueHold
from hgcli.identify.methods import Method
from hgcli.observer.gains import ChainGains, default_gains
from hgcli.observer.modes import Passes


@dataclass(frozen=True)
class ObserverSettings:
    """High-gain observer design: ε [s] (None: chosen from the data), gains, passes."""

    epsilon_s: float | None = None
    velocity_gains: ChainGains = field(default_factory=lambda: default_gains(2))
    immersion_gains: ChainGains = field(default_factory=lambda: default_gains(3))
    passes: Passes = Passes.FORWARD_BACKWARD
    torque_hold: TorqueHold = TorqueHold.AUTO  # how the logged torque acted between samples


@dataclass(frozen=True)
class ExcitationLimits:
    """When a joint's data cannot support a stiffness number."""

    min_deflection_snr: float = 20.0  # std of q_e over its noise floor
    max_condition: float = 1e6  # of the column-normalized regressor
    min_significance: float = 3.0  # stiffness / stiffness_std
    paper_informative_fraction: float = 0.3  # |q̂_e| above this share of its 95th pct.
    paper_min_samples: int = 200


@dataclass(frozen=True)
class IdentifySettings:
    """Everything identification depends on besides the data and the robot."""

    method: Method = Method.JOINT
    spring: Spring = Spring.LINEAR
    observer: ObserverSettings = field(default_factory=ObserverSettings)
    limits: ExcitationLimits = field(default_factory=ExcitationLimits)


__all__ = [
    "ExcitationLimits",
    "IdentifySettings",
    "Method",
    "ObserverSettings",
    "Spring",
    "TorqueHold",
]
