"""The paper's pointwise estimate: inverse of the state immersion (paper §4).

The immersion (22) makes the elastic acceleration a state of a third-order chain
(24)-(25); its inverse gives E pointwise. The motor-side variant (docs/math.md §3)
applies the same construction to (2a), which needs only J and u:

    Ê(t) = D⁻¹(q̂_e) (J q̂̈_r - u),

with ``q̂̈_r`` the top state of a third-order chain on the motor angle q_r and
``q̂_e`` the first state of a third-order chain on the deflection (25c). The full
variant (``paper-full``, needs a URDF) is the paper's own inverse of (22), with the
reduced-model blocks of docs/math.md §1:

    Ê(t) = D⁻¹(ξ̂21) H22⁻¹(ξ̂11) (φ2(ξ̂11, ξ̂12) + H21(ξ̂11) u − ξ̂23).

Ê(t) is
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

from dataclasses import replace

import numpy as np

from hgcli.identify.context import FitContext
from hgcli.identify.covariance import t_quantile
from hgcli.identify.methods import Needs
from hgcli.identify.result import Excitation, JointEstimate
from hgcli.identify.settings import Method
from hgcli.model.dynamics import LinkDynamics
from hgcli.observer.chain import Chain, Realization
from hgcli.observer.gains import ChainGains
from hgcli.observer.modes import Hold, Passes
from hgcli.signals import FloatArray, JointSignals

BLOCKS = 20


def _acting_torque(torque: FloatArray, chain: Chain, torque_hold: Hold) -> FloatArray:
    """u matched to the zero-phase observer's instants (module docstring)."""
    if torque_hold is Hold.ZOH and chain.passes is Passes.FORWARD_BACKWARD:
        return np.concatenate([torque[:1], 0.5 * (torque[1:] + torque[:-1])])
    return torque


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
        deflection = observer(signals.deflection_rad, 1)[0]
    torque = _acting_torque(signals.motor_torque(), chain, torque_hold)
    with np.errstate(divide="ignore", invalid="ignore"):
        stiffness = (rotor_inertia * acceleration - torque) / deflection
    return np.asarray(stiffness), deflection


def aggregate(context: FitContext) -> tuple[JointEstimate, ...]:
    """Robust aggregate of the motor-side Ê(t) per joint; joints without J get no estimate."""
    segments, rotor_inertia, chain, torque_hold, trim = (
        context.segments, context.rotor_inertia, context.chain, context.hold, context.trim
    )  # fmt: skip
    inertia = np.array([np.nan if j is None else j for j in rotor_inertia])
    parts = [pointwise_stiffness(s, inertia, chain, torque_hold) for s in segments]
    keeps = [slice(trim, s.samples - trim) for s in segments]
    pointwise = np.concatenate([p[0][k] for p, k in zip(parts, keeps, strict=True)])
    deflection = np.concatenate([p[1][k] for p, k in zip(parts, keeps, strict=True)])
    return _aggregate(Method.PAPER, context, pointwise, deflection)


def _aggregate(
    method: Method, context: FitContext, pointwise: FloatArray, deflection: FloatArray
) -> tuple[JointEstimate, ...]:
    """Per joint, the median of Ê(t) over the samples with an informative |q̂_e|."""
    limits, deflection_noise, rotor_inertia = (
        context.limits, context.deflection_noise, context.rotor_inertia
    )  # fmt: skip
    estimates = []
    for i, name in enumerate(context.names):
        e_t, q_e = pointwise[:, i], deflection[:, i]
        threshold = limits.paper_informative_fraction * float(np.percentile(np.abs(q_e), 95))
        informative = (np.abs(q_e) >= threshold) & np.isfinite(e_t)
        excitation = Excitation.of(
            q_e, float(deflection_noise[i]), informative_fraction=float(informative.mean())
        )
        reason = None
        if rotor_inertia[i] is None:
            reason = f"the {method.value} method needs {Needs.ROTOR_INERTIA.value}"
        elif excitation.snr < limits.min_deflection_snr:
            reason = (
                f"too little excitation: deflection varies only {excitation.snr:.1f}x"
                " its noise floor"
            )
        elif informative.sum() < limits.paper_min_samples:
            reason = f"only {int(informative.sum())} samples with a usable deflection"
        if reason is not None:
            estimates.append(
                JointEstimate.refused(name, method, excitation, reason, rotor_inertia[i])
            )
            continue
        stiffness, std = _robust_median(e_t[informative])
        half = t_quantile(0.975, BLOCKS - 1) * std
        # The relation's residual (Ê(t) − Ê) q̂_e [N·m] over the used samples.
        misfit = (e_t[informative] - stiffness) * q_e[informative]
        estimates.append(
            JointEstimate.stiffness_only(
                name, method, stiffness, std, half, rotor_inertia[i],
                float(np.sqrt(np.mean(misfit**2))), float("nan"), excitation, dof=BLOCKS - 1,
            )
        )  # fmt: skip
    return tuple(estimates)


MAX_FULL_ROWS = 50_000  # rows of the full-model inverse evaluated per log (see below)


def full_pointwise_stiffness(
    signals: JointSignals,
    rotor_inertia: FloatArray,
    dynamics: LinkDynamics,
    chain: Chain,
    velocity_gains: ChainGains,
    torque_hold: Hold,
    rows: slice,
) -> tuple[FloatArray, FloatArray]:
    """``(Ê(t) [N·m/rad], q̂_e(t) [rad])`` of the paper's §4 inverse, on ``rows``.

        Ê = D⁻¹(ξ̂21) H22⁻¹(ξ̂11) (φ2(ξ̂11, ξ̂12) + H21(ξ̂11) u − ξ̂23)

    with the reduced-model blocks (docs/math.md §1): φ2 = −M⁻¹(c + g), H21 = −J⁻¹,
    H22 = M⁻¹ + J⁻¹; ξ̂11, ξ̂12 from the second-order chain on q_l (25a-b) and
    ξ̂21..ξ̂23 from the third-order chain on q_e (25c-e).
    """
    observer = replace(chain, hold=Hold.FOH, realization=Realization.OBSERVER)
    link = replace(observer, gains=velocity_gains)(signals.link_rad)
    xi2 = observer(signals.deflection_rad)
    q, dq = link[0][rows], link[1][rows]
    q_e, ddq_e = xi2[0][rows], xi2[2][rows]
    torque = _acting_torque(signals.motor_torque(), chain, torque_hold)[rows]
    bias = dynamics.inverse_dynamics(q, dq, np.zeros_like(q))  # c + g [N·m]
    mass = dynamics.mass_matrix(q)
    inverse_mass = np.linalg.inv(mass)
    inverse_j = 1.0 / rotor_inertia
    # w = φ2 + H21 u − ξ̂23
    w = -np.einsum("tij,tj->ti", inverse_mass, bias) - inverse_j * torque - ddq_e
    h22 = inverse_mass + inverse_j[:, None] * np.eye(len(rotor_inertia))
    with np.errstate(divide="ignore", invalid="ignore"):
        stiffness = np.linalg.solve(h22, w[..., None])[..., 0] / q_e
    return np.asarray(stiffness), np.asarray(q_e)


def aggregate_full(
    context: FitContext, dynamics: LinkDynamics, velocity_gains: ChainGains
) -> tuple[JointEstimate, ...]:
    """Robust aggregate of the full-model Ê(t) (``paper-full``); needs every joint's J.

    M(q) and c + g are pinocchio calls per row (about 30 µs together), so on long
    logs the inverse is evaluated on at most MAX_FULL_ROWS evenly spaced rows: the
    median over 50 000 correlated samples is as good as over all of them.
    """
    segments, rotor_inertia, chain, torque_hold, trim = (
        context.segments, context.rotor_inertia, context.chain, context.hold, context.trim
    )  # fmt: skip
    if any(j is None for j in rotor_inertia):
        nan = np.full((1, len(context.names)), np.nan)
        return _aggregate(Method.PAPER_FULL, context, nan, nan)
    inertia = np.array(rotor_inertia, dtype=float)
    total = sum(s.samples - 2 * trim for s in segments)
    every = max(1, -(-total // MAX_FULL_ROWS))
    parts = [
        full_pointwise_stiffness(s, inertia, dynamics, chain, velocity_gains, torque_hold,
                                 slice(trim, s.samples - trim, every))
        for s in segments
    ]  # fmt: skip
    pointwise = np.concatenate([p[0] for p in parts])
    deflection = np.concatenate([p[1] for p in parts])
    return _aggregate(Method.PAPER_FULL, context, pointwise, deflection)


def _robust_median(values: FloatArray) -> tuple[float, float]:
    """Median and its σ from the medians of contiguous blocks (values are correlated)."""
    blocks = np.array_split(values, BLOCKS)
    block_medians = np.array([np.median(b) for b in blocks if b.size])
    std = float(np.std(block_medians, ddof=1) / np.sqrt(block_medians.size))
    return float(np.median(values)), std
