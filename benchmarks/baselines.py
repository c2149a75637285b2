"""Baselines a practitioner would use, for comparison with hgobs (not part of hgobs).

Both estimate the motor-side relation ``J θ̈ + b θ̇ + f sgn(θ̇) = u + E q_e`` per joint
with J known, like the ``regression`` method.

- Savitzky–Golay + least squares: SG derivatives of θ; the same SG window also
  smooths u and q_e (it is one linear zero-phase FIR, so the relation stays
  consistent); σ from the textbook ``σ² (XᵀX)⁻¹``.
- Augmented-state EKF: state ``(θ, θ̇, E, b, f)`` per joint, Euler prediction
  driven by the measured u and q_e, θ measured; σ from the final covariance.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import signal

from hgcli.signals import FloatArray, JointSignals


@dataclass(frozen=True)
class BaselineEstimate:
    stiffness: FloatArray  # (N,) N·m/rad
    stiffness_std: FloatArray  # (N,) the method's own 1σ


def savitzky_golay(signals: JointSignals, rotor_inertia: FloatArray, window_s: float = 0.03,
                   order: int = 3) -> BaselineEstimate:  # fmt: skip
    h = signals.step_s
    window = round(window_s / h) | 1

    def sg(y: FloatArray, deriv: int) -> FloatArray:
        return np.asarray(signal.savgol_filter(y, window, order, deriv=deriv, delta=h, axis=0))

    acc, vel = sg(signals.motor_rad, 2), sg(signals.motor_rad, 1)
    torque, deflection = sg(signals.torque_nm, 0), sg(signals.deflection_rad, 0)
    keep = slice(window, signals.samples - window)
    e_hat, e_std = [], []
    for i in range(len(signals.names)):
        x = np.column_stack([deflection[keep, i], -vel[keep, i], -np.sign(vel[keep, i])])
        y = rotor_inertia[i] * acc[keep, i] - torque[keep, i]
        coef, *_ = np.linalg.lstsq(x, y, rcond=None)
        resid = y - x @ coef
        cov = np.linalg.inv(x.T @ x) * (resid @ resid) / (x.shape[0] - x.shape[1])
        e_hat.append(coef[0])
        e_std.append(np.sqrt(cov[0, 0]))
    return BaselineEstimate(np.array(e_hat), np.array(e_std))


def augmented_ekf(signals: JointSignals, rotor_inertia: FloatArray, initial_stiffness: FloatArray,
                  angle_noise_rad: float, torque_noise_nm: float) -> BaselineEstimate:  # fmt: skip
    """EKF over all joints at once (one independent 5-state filter per joint)."""
    h, n = signals.step_s, len(signals.names)
    J = np.asarray(rotor_inertia, dtype=float)
    theta, u, q_e = signals.motor_rad, signals.torque_nm, signals.deflection_rad
    x = np.zeros((n, 5))
    x[:, 0], x[:, 2] = theta[0], initial_stiffness
    p = np.zeros((n, 5, 5))
    p[:, 0, 0] = angle_noise_rad**2 + 1e-12
    p[:, 1, 1] = 1.0
    p[:, 2, 2] = initial_stiffness**2
    p[:, 3, 3] = p[:, 4, 4] = 1.0
    q = np.zeros((n, 5, 5))
    q[:, 1, 1] = (torque_noise_nm / J) ** 2 * h + 1e-10
    q[:, 2, 2] = (1e-6 * initial_stiffness) ** 2 * h
    q[:, 3, 3] = q[:, 4, 4] = 1e-12 * h
    r = angle_noise_rad**2 + 1e-14
    eye = np.eye(5)
    for k in range(1, signals.samples):
        v, e, b, f = x[:, 1], x[:, 2], x[:, 3], x[:, 4]
        s = np.sign(v)
        acc = (u[k - 1] + e * q_e[k - 1] - b * v - f * s) / J
        jac = np.broadcast_to(eye, (n, 5, 5)).copy()
        jac[:, 0, 1] = h
        jac[:, 1, 1] += -h * b / J
        jac[:, 1, 2] = h * q_e[k - 1] / J
        jac[:, 1, 3] = -h * v / J
        jac[:, 1, 4] = -h * s / J
        x = x.copy()
        x[:, 0] += h * v
        x[:, 1] += h * acc
        p = jac @ p @ jac.transpose(0, 2, 1) + q
        innovation = theta[k] - x[:, 0]
        gain = p[:, :, 0] / (p[:, 0, 0] + r)[:, None]
        x += gain * innovation[:, None]
        p = p - gain[:, :, None] * p[:, 0, None, :]
    return BaselineEstimate(x[:, 2].copy(), np.sqrt(p[:, 2, 2]))
