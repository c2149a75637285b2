"""The default method: the motor-side and link-side relations solved together.

With a URDF both relations of the reduced model (math note §1; paper (2a), (2b)) hold:

    s (J θ̈ + b θ̇ + f sgn θ̇ − E q_e) + o = u_m      motor side, logged torque u_m
    M(q) q̈ + c + g = −E q_e                        link side, no torque

where the logged torque u_m is the acting torque times a scale s (a torque-constant
error) plus an offset o [N·m] (a current-sensor offset). The motor side alone fixes
only sE, sJ, sb, sf and o; the link side fixes E. Together they give every unknown:

    s = (sE)_motor / E_link,    J, b, f = (sJ, sb, sf) / s.

Per joint the sides *disagree* when s differs from 1 both significantly (beyond the
99.73% two-sided quantile of Student's t with the σ's degrees of freedom: "3σ" made
honest for σs estimated from few low-frequency periodogram bins) and by more than
``MIN_SCALE_ERROR`` (torque constants are rarely known better; on clean simulated
logs model mismatch alone moves s by up to 0.1%). Otherwise s = 1 is taken as known
and E is the inverse-variance combination of the motor side's E (fitted with the
robot file's J and the offset o) and the link side's — the joint
least-squares solution of both relations, their errors being independent (torque
noise vs. the model's). When they disagree, the disagreement is reported, not
averaged away: E is the link side's, friction and J are rescaled by s, and a warning
names the scale (it points at a torque-constant error, a wrong URDF or a wrong J).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
from scipy import stats

from hgcli.identify.result import JointEstimate
from hgcli.identify.settings import Method
from hgcli.identify.unknowns import Quantity, Unknown

AGREEMENT_LEVEL = 0.9973  # two-sided, the "3σ" of a normal
MIN_SCALE_ERROR = 0.005  # |s − 1| below this is not called a disagreement
SCALED = (  # motor-side coefficients that carry the torque scale s
    Unknown.VISCOUS_FRICTION, Unknown.COULOMB_FRICTION, Unknown.ROTOR_INERTIA,
    Unknown.CUBIC_STIFFNESS,
)  # fmt: skip


def combine(
    anchored: tuple[JointEstimate, ...],
    scaled: tuple[JointEstimate, ...],
    link: tuple[JointEstimate, ...],
) -> tuple[JointEstimate, ...]:
    """Per joint, the joint solution (module docstring).

    ``anchored``: motor-side fits with the robot file's J and a torque offset (s = 1);
    ``scaled``: the same with J free, whose coefficients are s times the true ones;
    ``link``: the link-side estimates.
    """
    return tuple(_combine(a, s, k) for a, s, k in zip(anchored, scaled, link, strict=True))


def _combine(anchored: JointEstimate, scaled: JointEstimate, link: JointEstimate) -> JointEstimate:
    if not (anchored.identified or link.identified):  # neither side: the motor side's reasons
        return replace(anchored, method=Method.JOINT)
    if not link.identified:
        return _alone(anchored, link)
    if not (anchored.identified or scaled.identified):
        return _alone(link, anchored)
    if not scaled.identified:  # both sides, but no scale: pooled as if s = 1
        pooled = _pooled(anchored, link)
        why = "; ".join(scaled.warnings) or "no estimate"
        note = f"torque scale not estimated (the motor side with J free: {why})"
        return replace(pooled, warnings=(*pooled.warnings, note))
    (motor_e, motor_std), (link_e, link_std) = _stiffness(scaled), _stiffness(link)
    scale = motor_e / link_e
    scale_std = abs(scale) * math.hypot(motor_std / motor_e, link_std / link_e)
    sigmas = abs(scale - 1.0) / scale_std
    dofs = [e.stiffness_dof for e in (scaled, link) if e.stiffness_dof is not None]
    limit = float(stats.t.ppf(0.5 + AGREEMENT_LEVEL / 2.0, min(dofs))) if dofs else 3.0
    agree = sigmas <= limit or abs(scale - 1.0) <= MIN_SCALE_ERROR
    scale_q = Quantity(scale, scale_std)
    if agree and anchored.identified:
        pooled = _pooled(anchored, link).updated({Unknown.TORQUE_SCALE: scale_q})
        return replace(pooled, side_disagreement_sigma=sigmas, sides_agree=True)
    note = (
        f"the motor and link sides disagree by {sigmas:.1f}σ: the logged torque is"
        f" {scale:.4f} ± {scale_std:.2g} times the acting torque (a torque-constant error,"
        " or a wrong URDF or rotor inertia); stiffness from the link side, friction and"
        " J rescaled"
        if not agree
        else "the motor side with the robot file's J gave no estimate"
        f" ({'; '.join(anchored.warnings)}); stiffness from the link side"
    )
    rescaled = {u: _over(scaled.get(u), scale) for u in SCALED}
    return replace(
        scaled.updated({**rescaled, Unknown.TORQUE_SCALE: scale_q,
                        Unknown.STIFFNESS: link.get(Unknown.STIFFNESS)}),
        method=Method.JOINT,
        side_disagreement_sigma=sigmas,
        sides_agree=agree,
        stiffness_ci95=link.stiffness_ci95,
        stiffness_std_textbook=link.stiffness_std_textbook,
        stiffness_dof=link.stiffness_dof,
        warnings=(*scaled.warnings, note),
    )  # fmt: skip


def _alone(source: JointEstimate, missing: JointEstimate) -> JointEstimate:
    """One side only; the other's reasons in a warning."""
    why = "; ".join(missing.warnings) or "no estimate"
    note = f"only the {source.method.value} relation is usable ({missing.method.value}: {why})"
    return replace(source, method=Method.JOINT, warnings=(*source.warnings, note))


def _pooled(anchored: JointEstimate, link: JointEstimate) -> JointEstimate:
    """Inverse-variance combination of the two sides' E (the sides agree)."""
    values, stds = np.array([_stiffness(anchored), _stiffness(link)]).T
    weights = stds**-2.0
    stiffness = float(weights @ values / weights.sum())
    std = float(weights.sum() ** -0.5)
    ratios = [_ci_ratio(e) for e in (anchored, link)]
    half = max(r for r in ratios if r is not None) * std if any(ratios) else 1.96 * std
    return replace(
        anchored.updated({Unknown.STIFFNESS: Quantity(stiffness, std)}),
        method=Method.JOINT,
        stiffness_ci95=(stiffness - half, stiffness + half),
        stiffness_std_textbook=None,
        stiffness_dof=min(e.stiffness_dof or 1 for e in (anchored, link)),
    )


def _stiffness(estimate: JointEstimate) -> tuple[float, float]:
    """(E, σ) of an identified estimate [N·m/rad]."""
    if estimate.stiffness is None or estimate.stiffness_std is None:
        raise ValueError(f"{estimate.name}: no stiffness")
    return estimate.stiffness, estimate.stiffness_std


def _ci_ratio(estimate: JointEstimate) -> float | None:
    """Half-width of the 95% interval over σ (Student's t of its degrees of freedom)."""
    if estimate.stiffness_ci95 is None or not estimate.stiffness_std:
        return None
    low, high = estimate.stiffness_ci95
    return (high - low) / 2.0 / estimate.stiffness_std


def _over(quantity: Quantity | None, scale: float) -> Quantity | None:
    if quantity is None:
        return None
    return Quantity(quantity.value / scale, None if quantity.std is None else quantity.std / scale)
