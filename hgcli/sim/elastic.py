"""The reduced (Spong) elastic-joint model of docs/math.md §1, for simulation.

With motor angles θ = q_r and link angles q = q_l (both link side [rad]),
deflection q_e = q - θ, rotor inertias J [kg·m²], stiffnesses E [N·m/rad],
motor viscous friction b [N·m·s/rad] and Coulomb friction f [N·m]:

    J θ̈ + b θ̇ + f tanh(θ̇ / v_s) = u + D(E) q_e      (motor side, paper (2a))
    M(q) q̈ + c(q, q̇) + g(q)     = -D(E) q_e         (link side, paper (2b))

A stiffening spring replaces D(E) q_e by D(E) q_e + D(k3) q_e³ (``cubic_stiffness``), a
harmonic drive's by its catalog's three segments and internal friction, τ_K(q_e) +
Fh tanh(q̇_e / v_h) with K3 = E (``catalog``, :mod:`hgcli.sim.spring`).

The Coulomb term is regularised with a velocity scale v_s [rad/s] so the ODE stays
smooth enough for a fixed-step integrator; identification models it as
``f sgn(θ̇)``, a small, documented mismatch.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hgcli.signals import FloatArray
from hgcli.sim.planar import PlanarArm, PlanarDynamics
from hgcli.sim.spring import CatalogSpring, SegmentLaw

DAMPER_STEP_SHARE = 0.1  # a decaying mode's rate counts this much in fastest_rate


@dataclass(frozen=True)
class ElasticArm:
    """A planar arm with elastic joints and motor friction (all per joint, link side)."""

    arm: PlanarArm
    rotor_inertia: tuple[float, ...]  # J [kg·m²]
    stiffness: tuple[float, ...]  # E [N·m/rad]
    viscous_friction: tuple[float, ...]  # b [N·m·s/rad]
    coulomb_friction: tuple[float, ...]  # f [N·m]
    coulomb_velocity_scale: float = 0.01  # v_s [rad/s]
    cubic_stiffness: tuple[float, ...] | None = None  # k3 of τ = E q_e + k3 q_e³ [N·m/rad³]
    catalog: CatalogSpring | None = None  # a harmonic drive's spring (K3 = stiffness)

    def __post_init__(self) -> None:
        n = self.arm.dof
        for name in ("rotor_inertia", "stiffness", "viscous_friction", "coulomb_friction"):
            values = getattr(self, name)
            if len(values) != n:
                raise ValueError(f"{name} has {len(values)} values for {n} joints")
        if min(self.rotor_inertia) <= 0 or min(self.stiffness) <= 0:
            raise ValueError("rotor inertias and stiffnesses must be positive")
        if min(self.viscous_friction) < 0 or min(self.coulomb_friction) < 0:
            raise ValueError("friction coefficients must not be negative")
        if self.cubic_stiffness is not None and len(self.cubic_stiffness) != n:
            count = len(self.cubic_stiffness)
            raise ValueError(f"cubic_stiffness has {count} values for {n} joints")
        if self.coulomb_velocity_scale <= 0:
            raise ValueError("coulomb_velocity_scale must be positive")
        if self.catalog is not None:
            if self.cubic_stiffness is not None and any(self.cubic_stiffness):
                raise ValueError("a catalog spring has no cubic term")
            self.catalog.check(self.stiffness)

    @property
    def dof(self) -> int:
        return self.arm.dof


@dataclass(frozen=True)
class ElasticDynamics:
    """Arrays of :class:`ElasticArm` for fast batched evaluation."""

    links: PlanarDynamics
    J: FloatArray
    E: FloatArray
    b: FloatArray
    f: FloatArray
    v_s: float
    k3: FloatArray  # cubic spring coefficients [N·m/rad³], zeros for linear springs
    catalog: SegmentLaw | None = None  # a harmonic drive's spring instead

    @classmethod
    def of(cls, model: ElasticArm) -> ElasticDynamics:
        return cls(
            PlanarDynamics.of(model.arm),
            np.asarray(model.rotor_inertia, dtype=float),
            np.asarray(model.stiffness, dtype=float),
            np.asarray(model.viscous_friction, dtype=float),
            np.asarray(model.coulomb_friction, dtype=float),
            model.coulomb_velocity_scale,
            np.asarray(model.cubic_stiffness or np.zeros(model.dof), dtype=float),
            None if model.catalog is None else SegmentLaw.of(model.catalog, model.stiffness),
        )

    def spring(self, q_e: FloatArray, dq_e: FloatArray) -> FloatArray:
        """The torque the spring applies to the motor [N·m] (D(E) q_e (+ k3 q_e³), or the
        catalog's), at deflection ``q_e`` [rad] and its rate ``dq_e`` [rad/s]."""
        if self.catalog is not None:
            return self.catalog.torque(q_e, dq_e)
        return np.asarray(self.E * q_e + self.k3 * q_e**3)

    def rest_deflection(self, load_nm: FloatArray) -> FloatArray:
        """The deflection [rad] at which the spring holds ``load_nm`` at rest (its k3 left
        out: the controller's reference only)."""
        if self.catalog is not None:
            return self.catalog.deflection(load_nm)
        return np.asarray(load_nm / self.E)

    def derivative(self, state: FloatArray, u: FloatArray) -> FloatArray:
        """d/dt of ``state = [θ, q, θ̇, q̇]`` (shape ``(batch, 4N)``) under torque u [N·m]."""
        n = self.links.dof
        theta, q = state[..., :n], state[..., n : 2 * n]
        dtheta, dq = state[..., 2 * n : 3 * n], state[..., 3 * n :]
        spring = self.spring(q - theta, dq - dtheta)
        friction = self.b * dtheta + self.f * np.tanh(dtheta / self.v_s)
        out = np.empty_like(state)
        out[..., : 2 * n] = state[..., 2 * n :]  # [θ̇, q̇]
        out[..., 2 * n : 3 * n] = (u + spring - friction) / self.J
        out[..., 3 * n :] = self.links.link_acceleration(q, dq, -spring)
        return out

    def energy(self, state: FloatArray) -> FloatArray:
        """Total mechanical energy [J]: kinetic (rotors, links) + gravity + springs."""
        n = self.links.dof
        theta, q, dtheta, dq = (state[..., i * n : (i + 1) * n] for i in range(4))
        rotor = 0.5 * np.sum(self.J * dtheta**2, axis=-1)
        q_e = q - theta
        if self.catalog is not None:
            springs = np.sum(self.catalog.energy(q_e), axis=-1)
        else:
            springs = np.sum(0.5 * self.E * q_e**2 + 0.25 * self.k3 * q_e**4, axis=-1)
        links = self.links.kinetic_energy(q, dq) + self.links.potential_energy(q)
        return np.asarray(rotor + springs + links)

    def fastest_rate(self, q: FloatArray) -> float:
        """A bound [rad/s] on the fastest mode near ``q``, to size integrator steps."""
        lowest_link_inertia = float(np.linalg.eigvalsh(self.links.mass_matrix(q)).min())
        inverse_inertia = 1.0 / self.J + 1.0 / lowest_link_inertia
        spring = np.sqrt(self.E * inverse_inertia)
        friction = (self.b + self.f / self.v_s) / self.J
        if self.catalog is not None:
            lower = np.maximum(self.catalog.k1, self.catalog.k2)  # K3 is E, above
            spring = np.maximum(spring, np.sqrt(lower * inverse_inertia))
            # Its internal friction is a damper Fh / v_h near q̇_e = 0, a mode that only
            # decays: RK4 is stable to rate·h ≈ 2.8 and follows a decay well at 1, where an
            # oscillation's phase needs the 0.1 callers step by (SimConfig.max_step_rate).
            # Counted in full, v_h = 1e-3 rad/s took 118 substeps at 1 kHz (9 min for 6 s).
            damper = self.catalog.friction / self.catalog.velocity
            rate = damper * inverse_inertia
            friction = np.maximum(friction, DAMPER_STEP_SHARE * rate)
        return float(max(spring.max(), friction.max()))
