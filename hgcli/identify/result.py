"""Values identification returns (pure data; exporters turn them into JSON/CSV)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from hgcli.identify.settings import Method


@dataclass(frozen=True)
class Excitation:
    """How much the log excites one joint."""

    deflection_rms_rad: float  # RMS of q_e
    deflection_std_rad: float  # standard deviation of q_e (its variation)
    deflection_noise_rad: float  # noise floor of q_e
    snr: float  # deflection_std_rad / deflection_noise_rad
    condition: float  # of the normalized regressor (regression), NaN for paper
    informative_fraction: float  # share of samples used (paper), 1 for regression

    @classmethod
    def of(
        cls,
        deflection_rad: NDArray[np.float64],
        noise_rad: float,
        condition: float = float("nan"),
        informative_fraction: float = 1.0,
    ) -> Excitation:
        """Measures of one joint's deflection signal against its noise floor."""
        std = float(np.std(deflection_rad))
        return cls(
            deflection_rms_rad=float(np.sqrt(np.mean(deflection_rad**2))),
            deflection_std_rad=std,
            deflection_noise_rad=noise_rad,
            snr=std / noise_rad if noise_rad > 0 else float("inf"),
            condition=condition,
            informative_fraction=informative_fraction,
        )


@dataclass(frozen=True)
class JointEstimate:
    """One method's estimate for one joint; ``stiffness`` is None when not identifiable."""

    name: str
    method: Method
    stiffness: float | None  # E [N·m/rad]
    stiffness_std: float | None  # 1σ [N·m/rad]
    viscous_friction: float | None  # b [N·m·s/rad]
    viscous_friction_std: float | None
    coulomb_friction: float | None  # f [N·m]
    coulomb_friction_std: float | None
    rotor_inertia: float | None  # J [kg·m²]
    rotor_inertia_std: float | None  # None when J came from the robot file
    residual_rms_nm: float  # of the (filtered) motor-side relation [N·m]
    r_squared: float
    excitation: Excitation
    stiffness_ci95: tuple[float, float] | None = None  # 95% interval [N·m/rad]
    stiffness_std_textbook: float | None = None  # σ²(XᵀX)⁻¹ (regression); not calibrated
    stiffness_dof: int | None = None  # degrees of freedom of stiffness_std (Student's t)
    torque_delay_s: float | None = None  # logged torque acts this much later [s] (regression)
    torque_delay_std_s: float | None = None
    link_clock_offset_s: float | None = None  # link stamps minus motor stamps of one instant [s]
    link_clock_offset_std_s: float | None = None
    torque_offset_nm: float | None = None  # logged torque minus scale × acting torque [N·m]
    torque_offset_std_nm: float | None = None
    torque_scale: float | None = None  # logged / acting torque (torque-constant error) (joint)
    torque_scale_std: float | None = None
    side_disagreement_sigma: float | None = None  # |scale − 1| / σ: motor vs link side (joint)
    sides_agree: bool | None = None  # joint: within uncertainty (else E from the link side)
    cubic_stiffness: float | None = None  # k3 of τ = E q_e + k3 q_e³ [N·m/rad³] (--spring cubic)
    cubic_stiffness_std: float | None = None
    warnings: tuple[str, ...] = ()

    @property
    def identified(self) -> bool:
        return self.stiffness is not None

    @classmethod
    def stiffness_only(
        cls,
        name: str,
        method: Method,
        stiffness: float,
        std: float,
        half_width_95: float,
        rotor_inertia: float | None,
        residual_rms_nm: float,
        r_squared: float,
        excitation: Excitation,
        std_textbook: float | None = None,
        dof: int | None = None,
    ) -> JointEstimate:
        """An estimate of E alone (no friction or J estimated): the paper and link-side methods."""
        return cls(
            name=name, method=method, stiffness=stiffness, stiffness_std=std,
            viscous_friction=None, viscous_friction_std=None, coulomb_friction=None,
            coulomb_friction_std=None, rotor_inertia=rotor_inertia, rotor_inertia_std=None,
            residual_rms_nm=residual_rms_nm, r_squared=r_squared, excitation=excitation,
            stiffness_ci95=(stiffness - half_width_95, stiffness + half_width_95),
            stiffness_std_textbook=std_textbook, stiffness_dof=dof,
        )  # fmt: skip

    @classmethod
    def refused(
        cls,
        name: str,
        method: Method,
        excitation: Excitation,
        reason: str,
        rotor_inertia: float | None,
    ) -> JointEstimate:
        """No number for this joint, and why."""
        nan = float("nan")
        return cls(
            name=name,
            method=method,
            stiffness=None,
            stiffness_std=None,
            viscous_friction=None,
            viscous_friction_std=None,
            coulomb_friction=None,
            coulomb_friction_std=None,
            rotor_inertia=rotor_inertia,
            rotor_inertia_std=None,
            residual_rms_nm=nan,
            r_squared=nan,
            excitation=excitation,
            warnings=(reason,),
        )


@dataclass(frozen=True)
class ObserverReport:
    """Observer settings actually used."""

    epsilon_s: float
    epsilon_auto: bool
    velocity_poles: tuple[complex, ...]  # normalized (× 1/ε)
    immersion_poles: tuple[complex, ...]
    passes: str
    torque_hold: str
    boundary_layer_s: float
    sample_step_s: float
    segments: int = 1  # gap-free stretches the observer ran over
    segments_used: int = 1  # long enough to outlast the boundary layer
    resampled: bool = False  # signals were brought onto a common grid (torque then FOH)


@dataclass(frozen=True)
class Identification:
    """Every method's estimates for every joint, and the settings used."""

    method: Method  # the headline method
    observer: ObserverReport
    estimates: dict[Method, tuple[JointEstimate, ...]] = field(default_factory=dict)

    @property
    def joints(self) -> tuple[JointEstimate, ...]:
        """The headline method's estimates, robot joint order."""
        return self.estimates[self.method]
