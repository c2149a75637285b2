"""The paper's pointwise estimate: inverse of the state immersion (paper §4).

The immersion (22) makes the elastic acceleration a state of a third-order chain
(24)-(25); its inverse gives E pointwise. The motor-side variant (math note §3)
applies the same construction to (2a), which needs only J and u:

    Ê(t) = D⁻¹(q̂_e) (J q̂̈_r - u),

with ``q̂̈_r`` the top state of a third-order chain on the motor angle q_r and
``q̂_e`` the first state of a third-order chain on the deflection (25c). Ê(t) is
singular where a deflection crosses zero, so it is aggregated robustly: the
median over the samples whose ``|q̂_e|`` is at least a share of its 95th
percentile. Its σ comes from the spread of medians over contiguous blocks.

The paper's model has no friction; with friction in the log this estimate is
biased, which the regression method is not.

With a zero-order-held torque and the forward-backward (zero-phase) observer,
``q̂̈_r`` at sample k averages the motor acceleration just before and just after
the torque step there, so u is taken as ``(u[k-1] + u[k]) / 2``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np
from scipy import stats

from hgcli.identify.result import Excitation, JointEstimate
from hgcli.identify.settings import ExcitationLimits, Method
from hgcli.observer.chain import Chain, Hold, Passes, Realization
from hgcli.signals import FloatArray, JointSignals

BLOCKS = 20


def pointwise_stiffness(
    signals: JointSignals,
    rotor_inertia: FloatArray,
    chain: Chain,
    torque_hold: Hold,
    motor_estimates: FloatArray | None = None,
    link_estimates: FloatArray | None = None,
) -> tuple[FloatArray, FloatArray]:
    """``(Ê(t) [N·m/rad], q̂_e(t) [rad])``, both (T, N).

    ``motor_estimates``, ``link_estimates``: the observer's outputs on the motor and link
    angles, if already computed; the chain is linear, so then q̂_e = q̂ − θ̂.
    """
    observer = replace(chain, hold=Hold.FOH, realization=Realization.OBSERVER)
    motor = observer(signals.motor_rad) if motor_estimates is None else motor_estimates
    acceleration = motor[2]
    if link_estimates is not None:
        deflection = np.asarray(link_estimates[0] - motor[0])
    else:
        deflection = observer(signals.deflection_rad)[0]
    torque = signals.torque_nm
    if torque_hold is Hold.ZOH and chain.passes is Passes.FORWARD_BACKWARD:
        torque = np.concatenate([torque[:1], 0.5 * (torque[1:] + torque[:-1])])
    with np.errstate(divide="ignore", invalid="ignore"):
        stiffness = (rotor_inertia * acceleration - torque) / deflection
    return np.asarray(stiffness), deflection


def aggregate(
    segments: Sequence[JointSignals],
    rotor_inertia: Sequence[float | None],
    chain: Chain,
    torque_hold: Hold,
    trim: int,
    deflection_noise: FloatArray,
    limits: ExcitationLimits,
) -> tuple[JointEstimate, ...]:
    """Robust aggregate of Ê(t) per joint; joints without J get no estimate."""
    inertia = np.array([np.nan if j is None else j for j in rotor_inertia])
    parts = [pointwise_stiffness(s, inertia, chain, torque_hold) for s in segments]
    keeps = [slice(trim, s.samples - trim) for s in segments]
    pointwise = np.concatenate([p[0][k] for p, k in zip(parts, keeps, strict=True)])
    deflection = np.concatenate([p[1][k] for p, k in zip(parts, keeps, strict=True)])
    estimates = []
    for i, name in enumerate(segments[0].names):
        e_t, q_e = pointwise[:, i], deflection[:, i]
        threshold = limits.paper_informative_fraction * float(np.percentile(np.abs(q_e), 95))
        informative = (np.abs(q_e) >= threshold) & np.isfinite(e_t)
        excitation = Excitation.of(
            q_e, float(deflection_noise[i]), informative_fraction=float(informative.mean())
        )
        reason = None
        if rotor_inertia[i] is None:
            reason = "the paper method needs the rotor inertia J (rotor_inertia in the robot file)"
        elif excitation.snr < limits.min_deflection_snr:
            reason = (
                f"too little excitation: deflection varies only {excitation.snr:.1f}x"
                " its noise floor"
            )
        elif informative.sum() < limits.paper_min_samples:
            reason = f"only {int(informative.sum())} samples with a usable deflection"
        if reason is not None:
            refusal = JointEstimate.refused(
                name, Method.PAPER, excitation, reason, rotor_inertia[i]
            )
            estimates.append(refusal)
            continue
        stiffness, std = _robust_median(e_t[informative])
        half = float(stats.t.ppf(0.975, BLOCKS - 1)) * std
        # The relation's residual J q̂̈_r - u - Ê q̂_e [N·m] over the used samples.
        misfit = (e_t[informative] - stiffness) * q_e[informative]
        estimates.append(
            JointEstimate.stiffness_only(
                name, Method.PAPER, stiffness, std, half, rotor_inertia[i],
                float(np.sqrt(np.mean(misfit**2))), float("nan"), excitation,
            )
        )  # fmt: skip
    return tuple(estimates)


def _robust_median(values: FloatArray) -> tuple[float, float]:
    """Median and its σ from the medians of contiguous blocks (values are correlated)."""
    blocks = np.array_split(values, BLOCKS)
    block_medians = np.array([np.median(b) for b in blocks if b.size])
    std = float(np.std(block_medians, ddof=1) / np.sqrt(block_medians.size))
    return float(np.median(values)), std
