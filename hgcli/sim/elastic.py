"""The reduced (Spong) elastic-joint model of docs/math.md §1, for simulation.

With motor angles θ = q_r and link angles q = q_l (both link side [rad]),
deflection q_e = q - θ, rotor inertias J [kg·m²], stiffnesses E [N·m/rad],
motor viscous friction b [N·m·s/rad] and Coulomb friction f [N·m]:

    J θ̈ + b θ̇ + f tanh(θ̇ / v_s) = u + D(E) q_e      (motor side, paper (2a))
    M(q) q̈ + c(q, q̇) + g(q)     = -D(E) q_e         (link side, paper (2b))

A stiffening spring replaces D(E) q_e by D(E) q_e + D(k3) q_e³ (``cubic_stiffness``).

The Coulomb term is regularised with a velocity scale v_s [rad/s] so the ODE stays
smooth enough for a fixed-step integrator; identification models it as
``f sgn(θ̇)``, a small, documented mismatch.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hgcli.signals import FloatArray
from hgcli.sim.planar import PlanarArm, PlanarDynamics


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
        )

    def derivative(self, state: FloatArray, u: FloatArray) -> FloatArray:
        """d/dt of ``state = [θ, q, θ̇, q̇]`` (shape ``(batch, 4N)``) under torque u [N·m]."""
        n = self.links.dof
        theta, q, dtheta, dq = (state[..., i * n : (i + 1) * n] for i in range(4))
        q_e = q - theta
        spring = self.E * q_e + self.k3 * q_e**3  # D(E) q_e (+ k3 q_e³) [N·m]
        friction = self.b * dtheta + self.f * np.tanh(dtheta / self.v_s)
        ddtheta = (u + spring - friction) / self.J
        ddq = self.links.link_acceleration(q, dq, -spring)
        return np.concatenate([dtheta, dq, ddtheta, ddq], axis=-1)

    def energy(self, state: FloatArray) -> FloatArray:
        """Total mechanical energy [J]: kinetic (rotors, links) + gravity + springs."""
        n = self.links.dof
        theta, q, dtheta, dq = (state[..., i * n : (i + 1) * n] for i in range(4))
        rotor = 0.5 * np.sum(self.J * dtheta**2, axis=-1)
        q_e = q - theta
        springs = np.sum(0.5 * self.E * q_e**2 + 0.25 * self.k3 * q_e**4, axis=-1)
        links = self.links.kinetic_energy(q, dq) + self.links.potential_energy(q)
        return np.asarray(rotor + springs + links)

    def fastest_rate(self, q: FloatArray) -> float:
        """A bound [rad/s] on the fastest mode near ``q``, to size integrator steps."""
        lowest_link_inertia = float(np.linalg.eigvalsh(self.links.mass_matrix(q)).min())
        spring = np.sqrt(self.E * (1.0 / self.J + 1.0 / lowest_link_inertia))
        friction = (self.b + self.f / self.v_s) / self.J
        return float(max(spring.max(), friction.max()))
