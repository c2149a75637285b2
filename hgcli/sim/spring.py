"""A strain-wave (harmonic) gear's spring as its catalog describes it, for simulation.

Catalogs give the torsional stiffness in three segments: K1 up to the torque T1, K2 from
T1 to T2, K3 above [N·m/rad, N·m]. The spring torque is then the continuous,
odd-symmetric, piecewise-linear function of the deflection q_e [rad]

    τ_K(q_e) = sgn(q_e) · { K1 |q_e|                       |q_e| ≤ φ1 = T1 / K1
                          { T1 + K2 (|q_e| − φ1)            φ1 < |q_e| ≤ φ2 = φ1 + (T2 − T1) / K2
                          { T2 + K3 (|q_e| − φ2)            |q_e| > φ2

plus the flexspline's internal friction, a torque against the deflection's rate,
Fh tanh(q̇_e / v_h): the same regularized Coulomb law the motor's friction follows, and
the one independent simulators of harmonic drives use, so that a fit of it is checked
against a known law (a Dahl-type state, whose loop also depends on the path, is a
possible refinement). Its loop at zero torque is 2 Fh / K1 wide in deflection: the
catalog's "hysteresis loss" [arcmin].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hgcli.signals import ARCMIN_PER_RAD, FloatArray

DEFAULT_HYSTERESIS_VELOCITY = 1e-3  # v_h [rad/s]: well below the deflection's rates


@dataclass(frozen=True)
class CatalogSpring:
    """The three-segment spring and internal friction of each joint; K3 is the joint's
    ``stiffness`` (the catalog's stiffness above T2), so it is not repeated here."""

    k1: tuple[float, ...]  # [N·m/rad] below t1_nm
    k2: tuple[float, ...]  # [N·m/rad] between t1_nm and t2_nm
    t1_nm: tuple[float, ...]  # [N·m]
    t2_nm: tuple[float, ...]  # [N·m]
    hysteresis_nm: tuple[float, ...]  # Fh [N·m]
    hysteresis_velocity: float = DEFAULT_HYSTERESIS_VELOCITY  # v_h [rad/s]

    def check(self, stiffness: tuple[float, ...]) -> None:
        """Raise ValueError where the spring is not a catalog's (per joint, K3 given)."""
        n = len(stiffness)
        for name in ("k1", "k2", "t1_nm", "t2_nm", "hysteresis_nm"):
            if len(getattr(self, name)) != n:
                raise ValueError(f"catalog {name} has {len(getattr(self, name))} values for {n}")
        for i in range(n):
            if not (self.k1[i] > 0 and self.k2[i] > 0):
                raise ValueError(f"joint {i + 1}: the catalog spring's K1 and K2 must be positive")
            if not 0 < self.t1_nm[i] < self.t2_nm[i]:
                raise ValueError(f"joint {i + 1}: the catalog spring's corners need 0 < T1 < T2")
            if self.hysteresis_nm[i] < 0:
                raise ValueError(f"joint {i + 1}: the internal friction must not be negative")
        if not self.hysteresis_velocity > 0:
            raise ValueError("the internal friction's velocity scale must be positive")

    def loss_arcmin(self) -> tuple[float, ...]:
        """The hysteresis loss: the loop's width at zero torque, 2 Fh / K1 [arcmin]."""
        pairs = zip(self.hysteresis_nm, self.k1, strict=True)
        return tuple(2.0 * f / k * ARCMIN_PER_RAD for f, k in pairs)


@dataclass(frozen=True)
class SegmentLaw:
    """:class:`CatalogSpring` as arrays, broadcast over joints (last axis)."""

    k1: FloatArray
    k2: FloatArray
    k3: FloatArray
    t1: FloatArray
    t2: FloatArray
    friction: FloatArray  # Fh [N·m]
    velocity: float  # v_h [rad/s]

    @classmethod
    def of(cls, spring: CatalogSpring, stiffness: tuple[float, ...]) -> SegmentLaw:
        spring.check(stiffness)

        def array(values: tuple[float, ...]) -> FloatArray:
            return np.asarray(values, dtype=float)

        return cls(array(spring.k1), array(spring.k2), array(stiffness), array(spring.t1_nm),
                   array(spring.t2_nm), array(spring.hysteresis_nm),
                   spring.hysteresis_velocity)  # fmt: skip

    @property
    def corners_rad(self) -> tuple[FloatArray, FloatArray]:
        """(φ1, φ2): the deflections [rad] at which the torque reaches T1 and T2."""
        phi1 = self.t1 / self.k1
        return phi1, phi1 + (self.t2 - self.t1) / self.k2

    def elastic(self, q_e: FloatArray) -> FloatArray:
        """τ_K(q_e) [N·m], the elastic part."""
        phi1, phi2 = self.corners_rad
        size = np.abs(q_e)
        magnitude = np.where(
            size <= phi1,
            self.k1 * size,
            np.where(size <= phi2, self.t1 + self.k2 * (size - phi1),
                     self.t2 + self.k3 * (size - phi2)),
        )  # fmt: skip
        return np.asarray(np.sign(q_e) * magnitude)

    def torque(self, q_e: FloatArray, dq_e: FloatArray) -> FloatArray:
        """τ_K(q_e) + Fh tanh(q̇_e / v_h) [N·m]."""
        return np.asarray(self.elastic(q_e) + self.friction * np.tanh(dq_e / self.velocity))

    def energy(self, q_e: FloatArray) -> FloatArray:
        """The elastic part's stored energy ∫τ_K dq_e [J], per joint."""
        phi1, phi2 = self.corners_rad
        size = np.abs(q_e)
        first = 0.5 * self.k1 * np.minimum(size, phi1) ** 2
        middle = np.clip(size - phi1, 0.0, phi2 - phi1)
        second = self.t1 * middle + 0.5 * self.k2 * middle**2
        last = np.maximum(size - phi2, 0.0)
        third = self.t2 * last + 0.5 * self.k3 * last**2
        return np.asarray(first + second + third)

    def deflection(self, torque_nm: FloatArray) -> FloatArray:
        """τ_K⁻¹: the deflection [rad] that holds ``torque_nm`` at rest."""
        phi1, phi2 = self.corners_rad
        size = np.abs(torque_nm)
        magnitude = np.where(
            size <= self.t1,
            size / self.k1,
            np.where(size <= self.t2, phi1 + (size - self.t1) / self.k2,
                     phi2 + (size - self.t2) / self.k3),
        )  # fmt: skip
        return np.asarray(np.sign(torque_nm) * magnitude)
