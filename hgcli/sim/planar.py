"""Rigid-body dynamics of an N-link planar arm in a vertical plane.

Links are uniform rods (mass ``m_k`` [kg], length ``l_k`` [m], centre of mass at
``l_k / 2``, inertia ``m_k l_k² / 12`` about it) joined by revolute joints; ``q`` are
the relative link angles [rad], ``φ = S q`` the absolute ones (``S`` lower-triangular
ones), measured from the horizontal +x axis, gravity along -z.

With ``L_ka = l_a`` for ``a < k`` and ``l_k / 2`` for ``a = k`` the kinetic energy is
``T = ½ Σ_ab W_ab cos(φ_a - φ_b) φ̇_a φ̇_b`` with the constant matrix

    W_ab = Σ_{k ≥ max(a,b)} m_k L_ka L_kb + δ_ab m_a l_a² / 12,

and the potential ``U = g Σ_a G_a sin φ_a`` with ``G_a = Σ_{k ≥ a} m_k L_ka``.
Lagrange's equations in absolute angles are then

    Σ_b W_ab cos(φ_a - φ_b) φ̈_b + Σ_b W_ab sin(φ_a - φ_b) φ̇_b² + g G_a cos φ_a = τφ_a,

and in joint angles ``M(q) = Sᵀ Mφ S``, ``c + g(q) = Sᵀ (...)`` with
``τ = Sᵀ τφ``. This is the link side of the reduced model of docs/math.md §1,
``M(q) q̈ + c(q, q̇) + g(q) = -D(E) q_e``. Every function is vectorized over a
leading batch axis.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hgcli.signals import FloatArray

GRAVITY_MPS2 = 9.81


MAX_LINKS = 14  # hgobs simulate offers 7 (its defaults); benchmarks use up to 14


@dataclass(frozen=True)
class PlanarArm:
    """Geometry and mass of the links of a planar arm."""

    link_mass_kg: tuple[float, ...]
    link_length_m: tuple[float, ...]
    gravity_mps2: float = GRAVITY_MPS2

    def __post_init__(self) -> None:
        if len(self.link_mass_kg) != len(self.link_length_m):
            raise ValueError(
                f"{len(self.link_mass_kg)} link masses but {len(self.link_length_m)} lengths"
            )
        if not 1 <= len(self.link_mass_kg) <= MAX_LINKS:
            raise ValueError(
                f"the arm must have 1 to {MAX_LINKS} links, not {len(self.link_mass_kg)}"
            )
        if min(self.link_mass_kg) <= 0 or min(self.link_length_m) <= 0:
            raise ValueError("link masses and lengths must be positive")

    @property
    def dof(self) -> int:
        return len(self.link_mass_kg)

    def lever_arms(self) -> FloatArray:
        """``L[k, a]`` [m]: how far link k's centre of mass moves per unit of φ_a."""
        n = self.dof
        length = np.asarray(self.link_length_m)
        lever = np.tril(np.broadcast_to(length, (n, n)), k=-1).copy()
        lever[np.arange(n), np.arange(n)] = length / 2.0
        return np.asarray(lever, dtype=float)

    def inertia_weights(self) -> FloatArray:
        """The constant matrix ``W`` [kg·m²] of the kinetic energy."""
        mass = np.asarray(self.link_mass_kg)
        length = np.asarray(self.link_length_m)
        lever = self.lever_arms()
        weights = np.einsum("k,ka,kb->ab", mass, lever, lever)
        return np.asarray(weights + np.diag(mass * length**2 / 12.0))

    def gravity_weights(self) -> FloatArray:
        """``G_a = Σ_{k≥a} m_k L_ka`` [kg·m]."""
        return np.asarray(np.asarray(self.link_mass_kg) @ self.lever_arms())


@dataclass(frozen=True)
class PlanarDynamics:
    """Precomputed constants of :class:`PlanarArm` for fast batched evaluation."""

    weights: FloatArray
    gravity_torque_scale: FloatArray  # g·G_a [N·m]

    @classmethod
    def of(cls, arm: PlanarArm) -> PlanarDynamics:
        return cls(arm.inertia_weights(), arm.gravity_mps2 * arm.gravity_weights())

    @property
    def dof(self) -> int:
        return int(self.weights.shape[0])

    def link_acceleration(self, q: FloatArray, dq: FloatArray, tau: FloatArray) -> FloatArray:
        """``q̈`` [rad/s²] from ``M q̈ + c + g = τ``; arrays are ``(batch, N)``."""
        phi = q.cumsum(axis=-1)  # (the methods: np.cumsum's dispatch is a fifth of it)
        dphi = dq.cumsum(axis=-1)
        diff = phi[..., :, None] - phi[..., None, :]
        mass_phi = self.weights * np.cos(diff)
        bias = np.einsum("...ab,...b->...a", self.weights * np.sin(diff), dphi**2)
        bias += self.gravity_torque_scale * np.cos(phi)
        # The differences in place, not np.concatenate / np.diff(prepend=): the same
        # arithmetic (x − 0 = x at the ends), a third less of this call's time, which
        # the simulator makes four times per integrator step.
        tau_phi = np.array(tau, dtype=float)
        tau_phi[..., :-1] -= tau[..., 1:]
        ddphi = np.linalg.solve(mass_phi, (tau_phi - bias)[..., None])[..., 0]
        ddq = ddphi.copy()
        ddq[..., 1:] -= ddphi[..., :-1]
        return np.asarray(ddq)

    def mass_matrix(self, q: FloatArray) -> FloatArray:
        """``M(q)`` [kg·m²], shape ``(..., N, N)``."""
        phi = np.cumsum(q, axis=-1)
        mass_phi = self.weights * np.cos(phi[..., :, None] - phi[..., None, :])
        lower = np.tril(np.ones((self.dof, self.dof)))
        return np.asarray(lower.T @ mass_phi @ lower)

    def gravity_torque(self, q: FloatArray) -> FloatArray:
        """``g(q)`` [N·m]: the joint torques that hold the arm still at ``q``."""
        phi = np.cumsum(q, axis=-1)
        g_phi = self.gravity_torque_scale * np.cos(phi)
        return np.asarray(np.flip(np.cumsum(np.flip(g_phi, axis=-1), axis=-1), axis=-1))

    def kinetic_energy(self, q: FloatArray, dq: FloatArray) -> FloatArray:
        """``½ q̇ᵀ M(q) q̇`` [J]."""
        return np.asarray(0.5 * np.einsum("...a,...ab,...b->...", dq, self.mass_matrix(q), dq))

    def potential_energy(self, q: FloatArray) -> FloatArray:
        """Gravity potential [J], zero with every link horizontal."""
        return np.asarray(
            np.sum(self.gravity_torque_scale * np.sin(np.cumsum(q, axis=-1)), axis=-1)
        )
