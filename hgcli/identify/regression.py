"""Whole-log least squares on the motor-side relation, consistently filtered.

Motor side of the reduced model (math note §1), per joint:

    J θ̈ + b θ̇ + f sgn(θ̇) = u + E q_e.

Every term goes through the same low-pass G(s) of the third-order chain (paper
§4 eq. (25); math note §4, "consistent filtering"): the acceleration as the
chain's top state ``s²G θ``, the velocity as ``s G θ``, and ``G u``, ``G q_e`` and
``G sgn(θ̂̇)``. Because G is linear and time-invariant the filtered relation

    J s²Gθ + b sGθ + f G sgn(θ̂̇) = G u + E G q_e

holds exactly (up to the friction nonlinearity), whatever ε; pairing the chain's
lagged, attenuated acceleration with raw u and q_e (the *naive* regression) does
not, and biases E by tens of percent at practical ε. Unknowns per joint are
``(E, b, f)`` and also J when the robot file leaves it out. The covariance is
autocorrelation-consistent (:mod:`hgcli.identify.covariance`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, fields, replace

import numpy as np

from hgcli.identify.covariance import Fit, fit
from hgcli.identify.result import Excitation, JointEstimate
from hgcli.identify.settings import ExcitationLimits, Method
from hgcli.observer.chain import Chain, Hold, Realization
from hgcli.observer.epsilon import noise_level
from hgcli.signals import FloatArray, JointSignals


@dataclass(frozen=True)
class MotorSideTerms:
    """The filtered terms of the motor-side relation, (T, N) each, boundary trimmed."""

    acceleration: FloatArray  # s²G θ [rad/s²]
    velocity: FloatArray  # sG θ [rad/s]
    coulomb_sign: FloatArray  # G sgn(θ̂̇)
    torque: FloatArray  # G u [N·m]
    deflection: FloatArray  # G q_e [rad]
    torque_rate: FloatArray  # sG u [N·m/s]: the delay's regressor
    deflection_rate: FloatArray  # sG q_e [rad/s]: the clock offset's regressor

    @staticmethod
    def concatenate(parts: Sequence[MotorSideTerms]) -> MotorSideTerms:
        """The terms of several segments, one after the other."""
        return MotorSideTerms(
            *(np.concatenate([getattr(p, f.name) for p in parts]) for f in fields(MotorSideTerms))
        )


def filtered_terms(
    signals: JointSignals, chain: Chain, torque_hold: Hold, trim: int
) -> MotorSideTerms:
    """Pass every signal of the relation through the same filter bank ``s^j G``."""
    bank = replace(chain, hold=Hold.FOH, realization=Realization.FILTER)
    torque_bank = replace(chain, hold=torque_hold, realization=Realization.FILTER)
    motor = bank(signals.motor_rad)
    sign = np.sign(motor[1])
    keep = slice(trim, signals.samples - trim)
    torque = torque_bank(signals.torque_nm)
    deflection = bank(signals.deflection_rad)
    return MotorSideTerms(
        acceleration=motor[2][keep],
        velocity=motor[1][keep],
        coulomb_sign=bank(sign)[0][keep],
        torque=_torque(torque, chain.step_s, torque_hold)[keep],
        deflection=deflection[0][keep],
        torque_rate=torque[1][keep],
        deflection_rate=deflection[1][keep],
    )


def _torque(out: FloatArray, step_s: float, hold: Hold) -> FloatArray:
    """``G u``, matched to the hold of the position signals.

    Linear interpolation (first-order hold) of a smooth signal overshoots it by
    ``h² ÿ / 12`` on average over a step, so the first-order-hold filter computes
    ``G (1 + h² s² / 12)`` of the positions, while the zero-order-hold filter of u is
    exact. Adding ``(h²/12) s²G u`` gives u the same factor.
    """
    if hold is Hold.ZOH:
        return np.asarray(out[0] + step_s**2 / 12.0 * out[2])
    return np.asarray(out[0])


def naive_terms(signals: JointSignals, chain: Chain, trim: int) -> MotorSideTerms:
    """The biased pairing: observer derivatives with raw u and q_e (for comparison)."""
    observer = replace(chain, hold=Hold.FOH, realization=Realization.OBSERVER)
    motor = observer(signals.motor_rad)
    keep = slice(trim, signals.samples - trim)
    return MotorSideTerms(
        acceleration=motor[2][keep],
        velocity=motor[1][keep],
        coulomb_sign=np.sign(motor[1][keep]),
        torque=signals.torque_nm[keep],
        deflection=signals.deflection_rad[keep],
        torque_rate=observer(signals.torque_nm)[1][keep],
        deflection_rate=observer(signals.deflection_rad)[1][keep],
    )


def _refusal(
    excitation: Excitation, fitted: Fit | None, limits: ExcitationLimits, estimate: float
) -> str | None:
    """Why this joint gets no number, or None."""
    if excitation.snr < limits.min_deflection_snr:
        return (
            f"too little excitation: deflection varies by {excitation.deflection_std_rad:.2e} rad,"
            f" only {excitation.snr:.1f}x its noise floor (need {limits.min_deflection_snr:g}x)"
        )
    if (
        fitted is None
        or not np.isfinite(fitted.condition)
        or fitted.condition > limits.max_condition
    ):
        cond = float("inf") if fitted is None else fitted.condition
        return (
            f"regression is singular (condition number {cond:.2e}): excitation is not varied enough"
        )
    std = float(fitted.std[0])
    if not estimate > limits.min_significance * std:
        return (
            f"stiffness {estimate:.4g} ± {std:.2g} N·m/rad is not significantly positive:"
            " too little excitation"
        )
    return None


def regress(
    terms: MotorSideTerms,
    names: Sequence[str],
    rotor_inertia: Sequence[float | None],
    deflection_noise: FloatArray,
    limits: ExcitationLimits,
    step_s: float,
) -> tuple[JointEstimate, ...]:
    """Per joint least squares of the filtered relation; columns (E, b', f[, J], τ_d, c).

    The torque delay τ_d enters linearly to first order, u(t − τ_d) ≈ u − τ_d u̇, so its
    regressor is −sG u; the fit is then repeated with G u shifted by the estimate, which
    removes the second-order term (two passes reach 1e-6 s on simulated delays).

    A clock offset δ of the link topic (its stamps minus the motor topic's for one
    instant) makes the measured deflection q_e − δ q̇ = q_e − δ (θ̇ + q̇_e); the relation
    then reads ... = u + E q_e,m + Eδ θ̇ + Eδ q̇_e,m, so the column sG q_e carries
    c = Eδ (δ = c/E, first order; the second-order term is below 1e-3 of E at 1.5 ms)
    and the viscous column b' = b − Eδ, corrected back after the fit. The offset is
    applied only when c is 3σ from zero; otherwise the joint is refitted without its
    column (b and δ share the θ̇ direction, so a free δ costs b its precision) and δ is
    reported with its σ as not detected.
    """
    estimates = []
    for i, name in enumerate(names):
        known_j = rotor_inertia[i]
        fitted, delay, target = _fit_joint(terms, i, known_j, step_s, with_offset=True)
        offset_fit = fitted
        if fitted is not None and not (
            abs(fitted.coef[OFFSET]) >= OFFSET_SIGNIFICANCE * fitted.std[OFFSET]
        ):
            # No clock offset to speak of: fit without its column, which otherwise costs
            # the viscous friction its precision (b and δ share the θ̇ direction).
            fitted, delay, target = _fit_joint(terms, i, known_j, step_s, with_offset=False)
        condition = fitted.condition if fitted is not None else float("inf")
        excitation = Excitation.of(terms.deflection[:, i], float(deflection_noise[i]), condition)
        e_hat = float(fitted.coef[0]) if fitted is not None else float("nan")
        reason = _refusal(excitation, fitted, limits, e_hat)
        estimate = _estimate(name, fitted, excitation, target, known_j, reason)
        if fitted is not None and offset_fit is not None:
            estimate = _with_timing(estimate, fitted, offset_fit, delay)
        estimates.append(estimate)
    return tuple(estimates)


def _fit_joint(
    terms: MotorSideTerms, i: int, known_j: float | None, step_s: float, with_offset: bool
) -> tuple[Fit | None, float, FloatArray]:
    """(fit, torque delay [s], target) of joint ``i``, delay refined over DELAY_PASSES."""
    delay = 0.0
    fitted: Fit | None = None
    target = terms.torque[:, i]
    delay_column = -1 - int(with_offset)
    for _ in range(DELAY_PASSES):
        torque = _shifted(terms.torque[:, i], delay, step_s)
        rate = _shifted(terms.torque_rate[:, i], delay, step_s)
        target = (known_j or 0.0) * terms.acceleration[:, i] - torque
        columns = [terms.deflection[:, i], -terms.velocity[:, i], -terms.coulomb_sign[:, i]]
        if known_j is None:
            columns.append(-terms.acceleration[:, i])
        columns.append(-rate)
        if with_offset:
            columns.append(terms.deflection_rate[:, i])
        x = np.column_stack(columns)
        fitted = fit(x, target, step_s) if np.all(np.isfinite(x)) else None
        if fitted is None or not np.isfinite(fitted.coef[delay_column]):
            break
        delay += float(fitted.coef[delay_column])
    return fitted, delay, target


OFFSET_SIGNIFICANCE = 3.0  # |Eδ| / σ above which the clock offset is applied


DELAY_PASSES = 2
OFFSET = -1  # column of the clock offset's c = Eδ (last, when fitted)


def _with_timing(
    estimate: JointEstimate, fitted: Fit, offset_fit: Fit, delay: float
) -> JointEstimate:
    """Delay and clock offset estimates; b corrected for the offset's share when applied."""
    c, c_std = float(offset_fit.coef[OFFSET]), float(offset_fit.std[OFFSET])
    e = float(offset_fit.coef[0])
    offset = c / e if e else float("nan")
    offset_std = float(np.hypot(c_std / e, offset * offset_fit.std[0] / e)) if e else float("nan")
    applied = fitted is offset_fit
    viscous = estimate.viscous_friction
    if applied and viscous is not None:
        viscous += c
    delay_column = -2 if applied else -1
    return replace(
        estimate,
        torque_delay_s=delay,
        torque_delay_std_s=float(fitted.std[delay_column]),
        link_clock_offset_s=offset,
        link_clock_offset_std_s=offset_std,
        viscous_friction=viscous,
    )


def _shifted(values: FloatArray, delay_s: float, step_s: float) -> FloatArray:
    """``values`` (smooth: after G) delayed by ``delay_s``: v(t − τ), by linear interpolation
    of the filtered signal (its curvature error is far below the noise); ends held."""
    if delay_s == 0.0:
        return values
    t = np.arange(values.size) * step_s
    return np.asarray(np.interp(t - delay_s, t, values))


def _estimate(
    name: str,
    fitted: Fit | None,
    excitation: Excitation,
    target: FloatArray,
    known_j: float | None,
    reason: str | None,
) -> JointEstimate:
    if fitted is None:
        return JointEstimate.refused(
            name, Method.REGRESSION, excitation, reason or "no finite data", known_j
        )
    std = fitted.std
    residual_rms = float(np.sqrt(np.mean(fitted.residual**2)))
    centred = target - target.mean()
    r2 = 1.0 - float(fitted.residual @ fitted.residual) / max(float(centred @ centred), 1e-300)
    ok = reason is None
    half = float(fitted.half_width(0.95)[0])
    e_hat = float(fitted.coef[0])
    j_est = known_j if known_j is not None else float(fitted.coef[3])
    j_std = None if known_j is not None else float(std[3])
    return JointEstimate(
        name=name,
        method=Method.REGRESSION,
        stiffness=e_hat if ok else None,
        stiffness_std=float(std[0]) if ok else None,
        viscous_friction=float(fitted.coef[1]),
        viscous_friction_std=float(std[1]),
        coulomb_friction=float(fitted.coef[2]),
        coulomb_friction_std=float(std[2]),
        rotor_inertia=j_est,
        rotor_inertia_std=j_std,
        residual_rms_nm=residual_rms,
        r_squared=r2,
        excitation=excitation,
        stiffness_ci95=(e_hat - half, e_hat + half) if ok else None,
        stiffness_std_textbook=float(np.sqrt(fitted.cov_textbook[0, 0])) if ok else None,
        warnings=() if ok else (str(reason),),
    )


def deflection_noise(signals: JointSignals) -> FloatArray:
    """Noise floor of q_e per joint [rad]."""
    q_e = signals.deflection_rad
    # No sensor resolves 1e-9 of its range: a floor that keeps round-off from
    # passing for excitation in noise-free data.
    floor = np.maximum(1e-9 * np.max(np.abs(q_e), axis=0), 1e-12)
    return np.asarray(np.maximum(noise_level(q_e), floor))
