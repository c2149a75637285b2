"""The keys of every estimator's regressor columns: the unknown each column estimates.

A column whose coefficient gives one unknown of the registry (:mod:`hgcli.identify.
unknowns`) is keyed by that :class:`~hgcli.identify.unknowns.Unknown`, though the
coefficient may be a multiple of it (the constant's is E c for the deflection offset c,
the clock's E δ; on the motor side the friction's b' = b − E δ). The catalog spring's
shape columns give K1, K2, T1, T2 and the zero only together
(:func:`hgcli.identify.catalog.catalog_unknowns`) and are keyed by :class:`Shape`.
"""

from __future__ import annotations

from enum import Enum

from hgcli.identify.unknowns import Unknown


class Shape(Enum):
    """A catalog spring's column that is no unknown of its own (its coefficient)."""

    SEGMENT1 = "segment1"  # K1 − K3 [N·m/rad]
    SEGMENT2 = "segment2"  # K2 − K3 [N·m/rad]
    CORNER1 = "corner1"  # the first corner's step [N·m/rad · rad]
    CORNER2 = "corner2"  # the second corner's step
    OFFSET_STEP = "offset_step"  # a step of the deflection's zero [rad]
    HYSTERESIS_STEP = "hysteresis_step"  # Fh Δ ln v_h [N·m]: the internal friction's rate


Key = Unknown | Shape  # a regressor column's key in every estimator
