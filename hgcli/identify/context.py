"""What every estimator of one log fits on: the segments, the filter, the robot file's J.

The pipeline (:mod:`hgcli.identify.pipeline`) makes one :class:`FitContext` once the
observer is designed, updates it where the motor side learns something every later
relation must use (the deflection's zero offset, the torque's hold), and passes it to
each relation's estimator instead of the same eight arguments each.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hgcli.identify.offset import DeflectionOffsets
from hgcli.identify.result import Excitation, JointEstimate
from hgcli.identify.settings import ExcitationLimits, Method, Spring
from hgcli.observer.chain import Chain
from hgcli.observer.modes import Hold
from hgcli.signals import FloatArray, JointSignals


@dataclass(frozen=True)
class FitContext:
    """One log's joints as the estimators see them."""

    segments: tuple[JointSignals, ...]  # the gap-free stretches long enough to use
    chain: Chain  # the observer's filter at ε
    trim: int  # rows of the start-up transient left out at each end of a segment
    rotor_inertia: tuple[float | None, ...]  # the robot file's J [kg·m², link side]
    deflection_noise: FloatArray  # per joint, the deflection's noise floor [rad]
    limits: ExcitationLimits
    hold: Hold  # how the logged torque acted between samples
    spring: Spring = Spring.LINEAR
    offsets: DeflectionOffsets | None = None  # the deflection's zero, once the motor side
    # found it (the segments are then corrected by it)

    @property
    def names(self) -> tuple[str, ...]:
        return self.segments[0].names

    @property
    def cubic(self) -> bool:
        return self.spring is Spring.CUBIC

    @property
    def catalog(self) -> bool:
        return self.spring is Spring.CATALOG

    def found_offsets(self) -> DeflectionOffsets:
        """The deflection offsets the motor side found, or none detected."""
        return self.offsets or DeflectionOffsets.none(self.deflection_noise)

    def refused(self, method: Method, reason: str) -> tuple[JointEstimate, ...]:
        """Every joint refused by ``method`` for one ``reason``, its excitation measured."""
        deflection = np.concatenate([s.deflection_rad for s in self.segments])
        return tuple(
            JointEstimate.refused(name, method,
                                  Excitation.of(deflection[:, i], float(self.deflection_noise[i])),
                                  reason, j)
            for i, (name, j) in enumerate(zip(self.names, self.rotor_inertia, strict=True))
        )  # fmt: skip
