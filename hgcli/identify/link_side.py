"""Whole-log least squares on the link-side relation, which needs no torque at all.

Link side of the reduced model (paper eq. (2b); math note §1), per joint i:

    [M(q) q̈ + c(q, q̇) + g(q)]_i = −E_i q_e,i.

Consistent filtering, as for the motor side (paper §4 eq. (25); math note §4): every
term passes through the same low-pass G of the chain (filter realization). The
deflection as G q_e; gravity exactly as G g(q), g evaluated on the measured angles;
the inertial and velocity terms as M(Gq) s²Gq + c(Gq, sGq), which equals
G[M(q) q̈ + c(q, q̇)] up to the variation of M and c over the chain's pass band.
(The observer's own estimates would not do: the high-gain chain attenuates its
acceleration state differently from its position state, which biased E by −1.7% at
ε = 4 ms and −6.8% at 8 ms on noise-free logs.)

That remaining error grows as ε² (measured: −1.6e-4, −6.2e-4, −2.5e-3 of E at 4, 8
and 16 ms), so E is fitted at ε and at 2ε on the same samples and extrapolated to
ε → 0 (Richardson): E = E_ε + (E_ε − E_2ε)/3. Its σ adds the size of that correction
in quadrature to the autocorrelation-consistent σ of the fit at ε
(:mod:`hgcli.identify.covariance`), so the interval covers what the extrapolation
may leave.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from hgcli.identify.covariance import fit
from hgcli.identify.result import Excitation, JointEstimate
from hgcli.identify.settings import ExcitationLimits, Method
from hgcli.model.dynamics import LinkDynamics
from hgcli.observer.chain import Chain, Hold, Realization
from hgcli.signals import FloatArray, JointSignals


def stride(chain: Chain) -> int:
    """Every how many samples the filtered relation is evaluated.

    After G (bandwidth about 1/ε) the terms vary on the scale of ε, so rows ε/2
    apart carry nearly all the information; the model is evaluated there only
    (pinocchio's RNEA is a Python-level call per row, about 10 µs).
    """
    return max(1, int(chain.epsilon_s / (2.0 * chain.step_s)))


def terms(
    segments: Sequence[JointSignals],
    dynamics: LinkDynamics,
    chain: Chain,
    trim: int,
    every: int,
    gravity: Sequence[FloatArray],
) -> tuple[FloatArray, FloatArray]:
    """(G τ_link [N·m], G q_e [rad]) on every ``every``-th row, trimmed, segments stacked.

    ``gravity``: g(q) of each segment's measured link angles, (T, N).
    """
    bank = replace(chain, hold=Hold.FOH, realization=Realization.FILTER)
    torques, deflections = [], []
    for segment, g in zip(segments, gravity, strict=True):
        keep = slice(trim, segment.samples - trim, every)
        q, dq, ddq = (x[keep] for x in bank(segment.link_rad))
        torques.append(dynamics.inertial_torque(q, dq, ddq) + bank(g)[0][keep])
        deflections.append(bank(segment.deflection_rad)[0][keep])
    return np.concatenate(torques), np.concatenate(deflections)


def regress(
    segments: Sequence[JointSignals],
    dynamics: LinkDynamics,
    chain: Chain,
    trim: int,
    rotor_inertia: Sequence[float | None],
    deflection_noise: FloatArray,
    limits: ExcitationLimits,
) -> tuple[JointEstimate, ...]:
    """Per joint E from G τ_link,i = −E_i G q_e,i, extrapolated to ε → 0."""
    coarse = replace(chain, epsilon_s=2 * chain.epsilon_s)
    trim = 2 * trim  # the samples the 2ε chain has settled on, for both fits
    usable = [s for s in segments if s.samples > 2 * trim]
    every = stride(chain)
    gravity = [dynamics.gravity_torque(s.link_rad) for s in usable]
    torque, deflection = terms(usable, dynamics, chain, trim, every, gravity)
    torque_2, deflection_2 = terms(usable, dynamics, coarse, trim, every, gravity)
    step = every * chain.step_s
    estimates = []
    for i, name in enumerate(dynamics.joints):
        fitted = fit(-deflection[:, i : i + 1], torque[:, i], step)
        fitted_2 = fit(-deflection_2[:, i : i + 1], torque_2[:, i], step)
        excitation = Excitation.of(deflection[:, i], float(deflection_noise[i]), fitted.condition)
        fine, rough = float(fitted.coef[0]), float(fitted_2.coef[0])
        correction = (fine - rough) / 3.0
        e_hat = fine + correction
        std = float(np.hypot(fitted.std[0], correction))
        reason = None
        if excitation.snr < limits.min_deflection_snr:
            reason = f"too little excitation: deflection only {excitation.snr:.1f}x its noise"
        elif not e_hat > limits.min_significance * std:
            reason = f"stiffness {e_hat:.4g} ± {std:.2g} N·m/rad is not significantly positive"
        if reason is not None:
            estimates.append(
                JointEstimate.refused(name, Method.LINK, excitation, reason, rotor_inertia[i])
            )
            continue
        half = float(fitted.half_width(0.95)[0] / fitted.std[0]) * std
        residual_rms = float(np.sqrt(np.mean(fitted.residual**2)))
        centred = torque[:, i] - torque[:, i].mean()
        r2 = 1.0 - float(fitted.residual @ fitted.residual) / max(float(centred @ centred), 1e-300)
        estimates.append(
            JointEstimate.stiffness_only(
                name, Method.LINK, e_hat, std, half, rotor_inertia[i], residual_rms, r2,
                excitation, float(np.sqrt(fitted.cov_textbook[0, 0])),
            )
        )  # fmt: skip
    return tuple(estimates)
