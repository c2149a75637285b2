"""The default method: every relation the log and robot file allow, solved together,
each side trusted by its own evidence.

The relations of the reduced model (paper (2a), (2b); docs/nuisances.md), per joint:

    s (J θ̈ + b θ̇ + f sgn θ̇ − E (q_e − c)) + o = u_m    motor side, logged torque u_m
    M(q) q̈ + c(q, q̇) + g(q) = −E (q_e − c)                link side (URDF), no torque
    τ_s = −E (q_e − c) − d q̇_e                             joint torque sensors

with the logged torque the acting one times a scale s (a torque-constant error) plus
an offset o [N·m], and c the deflection zero offset [rad]. The motor side alone fixes
only sE, sJ, sb, sf and the constant sEc + o; the link side fixes E and c; together
s = (sE)_motor / E_link, J, b, f = (sJ, sb, sf) / s and o = (sE)(c_motor − c_link).

Which relations to believe is decided per joint from the evidence each carries:

1. **Its own fit.** A relation whose residual is over a quarter of the spring torque it
   identifies, or over 5% and following the motion (correlated at 20ε, where filtered
   noise is not), is ruled out (:class:`~hgcli.identify.result.Evidence`); a warning
   names the suspect (the URDF, gravity or inertias; the torque signal; the sensor).
2. **Agreement.** Two relations agree when their E differ by no more than the 99.73%
   two-sided Student-t quantile of the ratio's σ, or by less than ``MIN_SCALE_ERROR``
   (torque constants are rarely known better). The largest set of relations that
   agree pairwise is trusted.
3. **The rotor inertia.** When two sets tie (the motor side against the link side, say),
   the robot file's J decides: the motor side fitted with J free gives sJ, so
   s_J = sJ / J_file. A torque-scale error scales J as it scales E (s_J = s_E): the
   torque is suspect and the other side trusted. A wrong URDF does not touch the motor
   side (s_J = 1): the URDF is suspect and the motor side trusted.
4. **Small disagreements.** Where nothing resolves which side is right and their E
   differ by under 2% (or by less than J resolves), both are kept and σ widened to span
   them: the headline interval covers either story.
5. **Otherwise none.** Without J in the robot file a torque-scale error and a wrong URDF
   look alike (both fits are perfect, only their E differ): the joint gets no headline
   number, and the reason says what would tell them apart. A scale outside [1/2, 2] is
   called out as more than a torque-constant error (a drive does not log 18 times its
   torque: current or rotor-side units are likelier).

The trusted relations' E are pooled by inverse variance (their noise is independent:
torque noise, the model's, the sensor's). What each relation's ε check reads as its
discretization error (:attr:`~hgcli.identify.result.EpsilonCheck.error`) is carried
into the pooled σ with its sign, Σ wᵢ eᵢ / Σ wᵢ, and a tenth of each in quadrature (the
check's own error: 1-10 % on the relations measured, 50 % on one): on noise-free logs
the motor side errs one way and the link side the other (+1σ and −1σ on every 1- and
2-link seed), so the pooled E's error is their weighted difference, and its σ, pooled in
quadrature, was twice that (RMS z 0.44 and 0.65; now 0.99 and 0.98). Under noise the
signs are random and the two rules agree on average. Where the relations, each corrected
by its check's reading, differ by more than their σ allow (χ² of the pooled mean over
N − 1 above 1, yet within the agreement of point 2), their σ cannot all be right, and the
pooled σ is scaled by S = √(χ²/(N − 1)), the Particle Data Group's rule for averaging
inconsistent measurements, over the relations whose σ is below 3√N times the pooled σ
(the rest barely weigh in the mean, and their scatter is theirs: a motor side 30 times
less precise than the link side, 1.4σ from it, made S 1.4 and the pooled RMS z 0.75 on
3-link logs). ``trusted_side`` names them (``motor``, ``link``, ``spring``, ``both`` for
motor + link, ``motor+spring``, ...; ``none``).

A catalog spring (``--spring catalog``) is decided the same way on K1, K2 and K3 each,
and not pooled: the headline reports one trusted relation's spring whole (its corners
are placed about its own zero), the first of :data:`PREFERENCE` (docs/harmonic-drives.md).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace

import numpy as np

from hgcli.identify.covariance import t_quantile
from hgcli.identify.regression import NONLINEAR_SPRING
from hgcli.identify.result import CHECK_ACCURACY, JointEstimate, Relation, side_name
from hgcli.identify.settings import Method
from hgcli.identify.unknowns import Quantity, Unknown

AGREEMENT_LEVEL = 0.9973  # two-sided, the "3σ" of a normal
MIN_SCALE_ERROR = 0.005  # |s − 1| below this is not called a disagreement
INERTIA_TOLERANCE = 0.02  # s_J within this of a hypothesis' scale is consistent with it
SMALL_DISAGREEMENT = 0.02  # unresolved, sides this close are both kept (σ widened)
PDG_INCLUDED = 3.0  # relations with σ above this × √N × the pooled σ do not enter S
PLAUSIBLE_SCALE = (0.5, 2.0)  # torque scales a torque-constant error can explain
# A catalog spring (--spring catalog) is compared by its three stiffnesses, and the joint
# solution reports one relation's shape whole: the corners are placed about its zero.
CATALOG_COMPARED = (Unknown.CATALOG_K1, Unknown.CATALOG_K2, Unknown.STIFFNESS)
CATALOG_SHAPE = (Unknown.STIFFNESS, Unknown.CATALOG_K1, Unknown.CATALOG_K2, Unknown.CATALOG_K3,
                 Unknown.CATALOG_T1, Unknown.CATALOG_T2, Unknown.HYSTERESIS_TORQUE,
                 Unknown.HYSTERESIS_LOSS, Unknown.HYSTERESIS_VELOCITY)  # fmt: skip
SCALED = (  # motor-side coefficients that carry the torque scale s
    Unknown.VISCOUS_FRICTION, Unknown.COULOMB_FRICTION, Unknown.ROTOR_INERTIA,
    Unknown.CUBIC_STIFFNESS,
)  # fmt: skip


# Whose catalog spring the joint solution reports: the motor side's (its σ calibrated,
# RMS z 0.95 on 1-link logs), the sensors', the link side's (K 0.1 % low at its σ: docs).
PREFERENCE = (Relation.MOTOR, Relation.SPRING, Relation.LINK)

SUSPECT = {  # what a relation's failure points at
    Relation.MOTOR: "the torque signal, its constant or the rotor inertia",
    Relation.LINK: "the URDF (masses, inertias) or the robot file's gravity",
    Relation.SPRING: "the joint torque sensors' signal or calibration",
}


@dataclass(frozen=True)
class MotorSide:
    """One joint's motor-side fits: ``anchored`` with the robot file's J (s = 1),
    ``scaled`` with J free (coefficients s times the true ones; the same fit when the
    robot file gives no J)."""

    anchored: JointEstimate
    scaled: JointEstimate

    @property
    def inertia_scale(self) -> tuple[float, float] | None:
        """s_J = (sJ)_free / J_file and its σ, when the robot file gives J."""
        given, free = (
            self.anchored.get(Unknown.ROTOR_INERTIA),
            self.scaled.get(Unknown.ROTOR_INERTIA),
        )
        if given is None or free is None or given.std is not None or free.std is None:
            return None
        return free.value / given.value, free.std / given.value


SCALED_TORQUE = "logged torque is scaled"  # how every warning of a scaled torque says it


def combine(
    motor: Sequence[MotorSide] | None,
    references: Mapping[Relation, Sequence[JointEstimate]],
    catalog: bool = False,
) -> tuple[JointEstimate, ...]:
    """Per joint, the joint solution (module docstring); ``references``: the link-side
    and joint-torque-sensor estimates, where the log and robot file allow them; with
    ``catalog`` the relations' catalog springs (compared, not pooled)."""
    count = len(motor) if motor is not None else len(next(iter(references.values())))
    return tuple(
        _nonlinearity_said(
            _combine(None if motor is None else motor[i], {r: e[i] for r, e in references.items()},
                     catalog),
            None if motor is None else motor[i],
        )
        for i in range(count)
    )  # fmt: skip


def _nonlinearity_said(solution: JointEstimate, motor: MotorSide | None) -> JointEstimate:
    """The solution with the motor side's nonlinear-spring warning, whichever relation it
    trusts: a stiffening spring is evidence about the joint, and is also why the sides'
    linear fits can disagree."""
    if motor is None or any(w.startswith(NONLINEAR_SPRING) for w in solution.warnings):
        return solution
    said = [w for e in (motor.scaled, motor.anchored) for w in e.warnings
            if w.startswith(NONLINEAR_SPRING)]  # fmt: skip
    return replace(solution, warnings=(*said[:1], *solution.warnings)) if said else solution


def _relation_estimate(
    relation: Relation, motor: MotorSide | None, references: Mapping[Relation, JointEstimate]
) -> JointEstimate | None:
    if relation is Relation.MOTOR:
        if motor is None:
            return None
        return motor.scaled if motor.scaled.identified else motor.anchored
    return references.get(relation)


def _combine(
    motor: MotorSide | None, references: Mapping[Relation, JointEstimate], catalog: bool
) -> JointEstimate:
    relations = ([Relation.MOTOR] if motor is not None else []) + list(references)
    estimates = {r: _relation_estimate(r, motor, references) for r in relations}
    notes: list[str] = []
    candidates: dict[Relation, JointEstimate] = {}
    for relation, estimate in estimates.items():
        if estimate is None:
            continue
        if not estimate.identified:
            why = "; ".join(estimate.warnings) or "no estimate"
            notes.append(f"the {relation.value} side gives no number ({why})")
            continue
        if estimate.evidence is not None and estimate.evidence.poor():
            notes.append(
                f"the {relation.value} side's model does not fit its signal"
                f" ({estimate.evidence.describe()}): suspect {SUSPECT[relation]}"
            )
            continue
        candidates[relation] = estimate
    template = next((e for e in estimates.values() if e is not None), None)
    assert template is not None
    if not candidates:
        reason = "no relation is usable: " + "; ".join(notes)
        return _none(template, motor, reason, notes, sides_agree=None)
    trusted, reason, widen = _choose(candidates, motor, catalog)
    if trusted is None:
        return _none(template, motor, reason, notes, sides_agree=False)
    for relation in candidates:
        if relation not in trusted:
            notes.append(
                f"the {relation.value} side disagrees with the trusted {side_name(trusted)} side"
                f" ({reason}): suspect {SUSPECT[relation]}"
            )
    return _solution(candidates, trusted, motor, relations, reason, notes, widen, catalog)


def _agree(a: JointEstimate, b: JointEstimate, catalog: bool) -> bool:
    """Whether two relations' E agree (with ``catalog``: each of K1, K2, K3)."""
    dofs = [e.stiffness_dof for e in (a, b) if e.stiffness_dof is not None]
    limit = t_quantile(0.5 + AGREEMENT_LEVEL / 2.0, min(dofs)) if dofs else 3.0
    for unknown in CATALOG_COMPARED if catalog else (Unknown.STIFFNESS,):
        ratio, ratio_std = _ratio(a, b, unknown)
        sigmas = abs(ratio - 1.0) / ratio_std if ratio_std > 0 else math.inf
        if sigmas > limit and abs(ratio - 1.0) > MIN_SCALE_ERROR:
            return False
    return True


def _ratio(
    a: JointEstimate, b: JointEstimate, unknown: Unknown = Unknown.STIFFNESS
) -> tuple[float, float]:
    """E_a / E_b (or another stiffness' ratio) and its σ."""
    (ea, sa), (eb, sb) = _stiffness(a, unknown), _stiffness(b, unknown)
    ratio = ea / eb
    return ratio, abs(ratio) * math.hypot(sa / ea, sb / eb)


def _reference(estimates: Mapping[Relation, JointEstimate], catalog: bool) -> JointEstimate:
    """The relations' E as one: pooled, or with ``catalog`` the preferred relation's
    (catalog springs are compared, not pooled: module docstring)."""
    if catalog:
        return estimates[next(r for r in PREFERENCE if r in estimates)]
    return _pool(list(estimates.values()))[0]


def _choose(
    candidates: Mapping[Relation, JointEstimate], motor: MotorSide | None, catalog: bool
) -> tuple[frozenset[Relation] | None, str, bool]:
    """The trusted relations (or None), why, and whether they disagree (σ then widened)."""
    names = list(candidates)
    if len(names) == 1:
        return frozenset(names), f"the only usable relation is the {names[0].value} side", False
    for size in range(len(names), 0, -1):
        groups = [
            frozenset(g)
            for g in itertools.combinations(names, size)
            if all(
                _agree(candidates[a], candidates[b], catalog)
                for a, b in itertools.combinations(g, 2)
            )
        ]
        if len(groups) == 1 and size > 1:
            agreeing = " and ".join(r.value for r in sorted(groups[0], key=names.index))
            return groups[0], f"the {agreeing} sides agree", False
        if groups:
            return _tie(groups, candidates, motor, catalog)
    raise AssertionError("a single relation always agrees with itself")


def _tie(
    groups: Sequence[frozenset[Relation]],
    candidates: Mapping[Relation, JointEstimate],
    motor: MotorSide | None,
    catalog: bool,
) -> tuple[frozenset[Relation] | None, str, bool]:
    """Decide between equally large sets of agreeing relations (module docstring, 3-4)."""
    with_motor = [g for g in groups if Relation.MOTOR in g]
    without = [g for g in groups if Relation.MOTOR not in g]
    if motor is None or len(with_motor) != 1 or not without:
        listed = " / ".join(side_name(g) for g in groups)
        return None, f"the {listed} sides disagree and nothing tells which is right", False
    scaled = candidates[Relation.MOTOR]
    inertia = motor.inertia_scale
    scales = {g: _ratio(scaled, _reference({r: candidates[r] for r in g}, catalog))
              for g in without}  # fmt: skip
    if inertia is not None:
        s_j, s_j_std = inertia
        consistent = [g for g in without if _consistent(s_j, s_j_std, *scales[g])]
        motor_ok = _consistent(s_j, s_j_std, 1.0, 0.0)
        if motor_ok and consistent:  # the disagreement is below what J resolves
            g = consistent[0]
            scale = scales[g][0]
            return (
                with_motor[0] | g,
                (
                    f"the motor side's stiffness is {scale:.4f} times the {side_name(g)} side's,"
                    " beyond"
                    f" their σ but within what the rotor inertia resolves (s_J = {s_j:.3f} ±"
                    f" {s_j_std:.2g}): both kept, σ widened to span them"
                ),
                True,
            )
        if motor_ok and not consistent:
            return (
                with_motor[0],
                (
                    f"the rotor inertia fitted on the motor side is the robot file's"
                    f" (s_J = {s_j:.3f} ± {s_j_std:.2g}): the torque is right, the other side's"
                    " model is not"
                ),
                False,
            )
        if len(consistent) == 1 and not motor_ok:
            g = consistent[0]
            return (
                g,
                (
                    f"the rotor inertia fitted on the motor side is {s_j:.3f} ± {s_j_std:.2g}"
                    f" times the robot file's, as the stiffness is {scales[g][0]:.3f} times the"
                    f" {side_name(g)} side's: the {SCALED_TORQUE}"
                ),
                False,
            )
        return (
            None,
            (
                "the motor side disagrees with the"
                f" {' / '.join(side_name(g) for g in without)} side"
                f" and its rotor inertia (s_J = {s_j:.3f} ± {s_j_std:.2g}) sides with neither"
            ),
            False,
        )
    listed = " / ".join(side_name(g) for g in without)
    scale = scales[without[0]][0]
    if len(without) == 1 and abs(scale - 1.0) <= SMALL_DISAGREEMENT:
        return (
            with_motor[0] | without[0],
            (
                f"the motor side's stiffness is {scale:.4f} times the {listed} side's, beyond"
                " their σ but by less than nothing else resolves: both kept, σ widened to span them"
            ),
            True,
        )
    low, high = PLAUSIBLE_SCALE
    story = (
        "a torque-constant error or a wrong URDF"
        if low <= scale <= high
        else "more than a torque-constant error explains (torque in other units?) or a wrong URDF"
    )
    return (
        None,
        (
            f"the motor side's stiffness is {scale:.4g} times the {listed} side's: {story};"
            " the robot file gives no rotor inertia to tell which (add rotor_inertia)"
        ),
        False,
    )


def inertia_checked(motor: MotorSide) -> JointEstimate:
    """The motor side alone (no URDF, no sensors), checked by the robot file's J: the fit
    with J free gives s_J = sJ / J_file, reported as its torque scale. Where s_J is not 1
    (beyond 3σ and ``INERTIA_TOLERANCE``) the torque is scaled by s_J or the file's J is
    off, and nothing without a second relation tells which: the joint gets no number
    (a torque logged at 0.90 or 1.08 of the acting one moved E by −9.5 % / +8 % at
    25σ / 100σ with nothing said). J resolves a scale only to ``INERTIA_TOLERANCE``
    (J's own accuracy), so the number still rests on the torque scale (``unchecked``)."""
    estimate, inertia = motor.anchored, motor.inertia_scale
    if inertia is None or not estimate.identified:
        return estimate
    s_j, s_j_std = inertia
    checked = estimate.updated({Unknown.TORQUE_SCALE: Quantity(s_j, s_j_std)})
    if _consistent(s_j, s_j_std, 1.0, 0.0):
        if abs(s_j - 1.0) <= 3.0 * s_j_std:
            return checked
        note = (
            f"the motor side's rotor inertia is {s_j:.4f} ± {s_j_std:.2g} times the robot"
            f" file's: within what a file's J is known to ({INERTIA_TOLERANCE:.0%}), but if the"
            f" {SCALED_TORQUE} by that much, so is E"
        )
        return replace(checked, warnings=(*checked.warnings, note))
    reason = (
        f"the motor side's rotor inertia is {s_j:.3f} ± {s_j_std:.2g} times the robot file's:"
        f" the {SCALED_TORQUE} by {s_j:.3f} (E with it) or the file's rotor_inertia is"
        " off, and nothing tells which without a URDF (the link side) or joint torque sensors;"
        " give one, or correct rotor_inertia"
    )
    return replace(estimate.withheld(), warnings=(reason, *estimate.warnings))


def _consistent(value: float, std: float, expected: float, expected_std: float) -> bool:
    spread = math.hypot(std, expected_std)
    return abs(value - expected) <= max(3.0 * spread, INERTIA_TOLERANCE * abs(expected))


def _solution(
    candidates: Mapping[Relation, JointEstimate],
    trusted: frozenset[Relation],
    motor: MotorSide | None,
    available: Sequence[Relation],
    reason: str,
    notes: list[str],
    widen: bool = False,
    catalog: bool = False,
) -> JointEstimate:
    """The headline estimate from the trusted relations (of the ``available`` ones); with
    ``widen`` (they disagree, beyond their σ but within what the evidence resolves) σ
    spans their E; with ``catalog`` the preferred relation's catalog spring, the others
    its checks."""
    use_motor = Relation.MOTOR in trusted
    parts = dict(candidates)
    if use_motor and motor is not None and motor.anchored.identified:
        parts[Relation.MOTOR] = motor.anchored  # with the robot file's J: s = 1 is trusted
    parts = {r: e for r, e in parts.items() if r in trusted}
    pooled, half = _preferred(parts, widen) if catalog else _pool(list(parts.values()), widen)
    shape: tuple[Unknown, ...] = CATALOG_SHAPE if catalog else (Unknown.STIFFNESS,)
    base = parts.get(Relation.MOTOR) or next(iter(parts.values()))
    changes: dict[Unknown, Quantity | None] = {u: pooled.get(u) for u in shape}
    agree_sigma = None
    scaled = candidates.get(Relation.MOTOR)
    refs = [r for r in trusted if r is not Relation.MOTOR]
    if scaled is not None and refs:
        reference = _reference({r: candidates[r] for r in refs}, catalog)
        scale, scale_std = _ratio(scaled, reference)
        agree_sigma = abs(scale - 1.0) / scale_std if scale_std > 0 else None
        changes[Unknown.TORQUE_SCALE] = Quantity(scale, scale_std)
        if not use_motor:  # the torque is scaled: friction and J from the J-free fit over s
            base = scaled
            changes.update({u: _over(scaled.get(u), scale) for u in SCALED})
    offset = _deflection_offset(candidates, trusted)
    if offset is not None:
        changes[Unknown.DEFLECTION_OFFSET] = offset
    clock = _clock_offset(candidates, trusted)
    if clock is not None:
        changes[Unknown.LINK_CLOCK_OFFSET] = clock
    motor_fit = parts.get(Relation.MOTOR) or scaled
    # (a catalog motor side fits no constant beside the zero: no o to read, docs)
    if motor_fit is not None and Relation.LINK in trusted and not catalog:
        changes[Unknown.TORQUE_OFFSET] = _torque_offset(motor_fit, candidates[Relation.LINK])
    stiffness = _stiffness(pooled)[0]
    return replace(
        base.updated(changes),
        method=Method.JOINT,
        stiffness_ci95=(stiffness - half, stiffness + half),
        stiffness_std_textbook=pooled.stiffness_std_textbook,
        stiffness_dof=pooled.stiffness_dof,
        stiffness_offset_spread=pooled.stiffness_offset_spread,
        stiffness_systematic=pooled.stiffness_systematic,
        epsilon_check=pooled.epsilon_check,
        checked_errors=(),  # (the relations' readings are theirs: their own records)
        stiffness_pooling_scale=pooled.stiffness_pooling_scale,
        side_disagreement_sigma=agree_sigma,
        sides_agree=None if len(available) < 2 else set(available) == set(trusted),
        trusted_side=trusted,
        trust_reason=reason,
        warnings=(*base.warnings, *notes),
    )


def _deflection_offset(
    candidates: Mapping[Relation, JointEstimate], trusted: frozenset[Relation]
) -> Quantity | None:
    """c from the trusted link side (separable there: no torque offset shares its
    constant), else from the trusted sensors' or motor side's constant."""
    for relation in (Relation.LINK, Relation.SPRING, Relation.MOTOR):
        if relation in trusted:
            return candidates[relation].get(Unknown.DEFLECTION_OFFSET)
    return None


def _clock_offset(
    candidates: Mapping[Relation, JointEstimate], trusted: frozenset[Relation]
) -> Quantity | None:
    """δ from the trusted link side: there it shares no direction with a torque delay or
    friction (the motor side's δ does, σ about 1000 times larger), else the motor side's."""
    if Relation.LINK in trusted:
        return candidates[Relation.LINK].get(Unknown.LINK_CLOCK_OFFSET)
    return None


def _torque_offset(motor: JointEstimate, link: JointEstimate) -> Quantity | None:
    """o = (sE)(c_motor − c_link) [N·m]: the motor side's constant less the link side's c.
    Its σ: each c's σ less what its ε check reads, in quadrature, and the readings'
    difference with their signs, a :data:`CHECK_ACCURACY` of each in quadrature (the
    sides err oppositely on noise-free logs: :class:`~hgcli.identify.result.CheckedError`)."""
    motor_c, link_c, motor_e = (
        motor.get(Unknown.DEFLECTION_OFFSET), link.get(Unknown.DEFLECTION_OFFSET), motor.stiffness
    )  # fmt: skip
    if motor_c is None or link_c is None or motor_e is None:
        return None
    if motor_c.std is None or link_c.std is None:
        return None
    readings = [motor.checked_error(Unknown.DEFLECTION_OFFSET),
                link.checked_error(Unknown.DEFLECTION_OFFSET)]  # fmt: skip
    noise = [max(std**2 - r.allowance**2, 0.0)
             for std, r in zip((motor_c.std, link_c.std), readings, strict=True)]  # fmt: skip
    errors = [r.error for r in readings]
    variance = sum(noise) + (errors[0] - errors[1]) ** 2 + CHECK_ACCURACY**2 * (
        errors[0] ** 2 + errors[1] ** 2)  # fmt: skip
    return Quantity(motor_e * (motor_c.value - link_c.value), abs(motor_e) * math.sqrt(variance))


def _none(
    template: JointEstimate,
    motor: MotorSide | None,
    reason: str,
    notes: list[str],
    sides_agree: bool | None,
) -> JointEstimate:
    """No headline number for this joint, and why."""
    inertia = None if motor is None else motor.anchored.get(Unknown.ROTOR_INERTIA)
    refused = JointEstimate.refused(
        template.name, Method.JOINT, template.excitation, reason,
        inertia.value if inertia is not None and inertia.std is None else None,
    )  # fmt: skip
    return replace(
        refused,
        sides_agree=sides_agree,
        trusted_side=frozenset(),
        trust_reason=reason,
        warnings=(*refused.warnings, *(n for n in notes if n not in reason)),
    )


def _pool(estimates: Sequence[JointEstimate], widen: bool = False) -> tuple[JointEstimate, float]:
    """Inverse-variance combination of the estimates' E, and its 95% half-width; with
    ``widen`` half their spread is added to σ in quadrature."""
    if len(estimates) == 1:
        only = estimates[0]
        low, high = only.stiffness_ci95 or (math.nan, math.nan)
        return only, (high - low) / 2.0
    values, stds = np.array([_stiffness(e) for e in estimates]).T
    # Weights from each σ without the part an unapplied deflection offset adds (a possible
    # shift, not noise), which is carried through the weighted mean linearly. The ε checks'
    # errors are carried with their sign (module docs); a systematic part without a check
    # behind it weighs as noise does.
    spreads = np.array([e.stiffness_offset_spread for e in estimates])
    systematic = np.array([e.stiffness_systematic for e in estimates])
    checked = np.array([e.epsilon_check is not None for e in estimates])
    errors = np.array([e.epsilon_check.error if e.epsilon_check else 0.0 for e in estimates])
    statistical = np.sqrt(np.maximum(stds**2 - spreads**2, (1e-6 * stds) ** 2))
    unread = np.where(checked, 0.0, systematic)  # a systematic part no check signs
    noise = np.sqrt(np.maximum(statistical**2 - systematic**2, 0.0) + unread**2)
    weights = statistical**-2.0
    stiffness = float(weights @ values / weights.sum())
    shift = float(weights @ spreads / weights.sum())
    bias = float(np.hypot(weights @ errors, CHECK_ACCURACY * np.linalg.norm(weights * errors)))
    bias /= weights.sum()
    # Relations that differ beyond their σ, once each is corrected by its ε check's
    # reading: S = √(χ²/(N − 1)) when over 1, of the relations whose σ is below 3√N σ of
    # the pool, as the PDG rule has it (module docs).
    close = statistical < PDG_INCLUDED * math.sqrt(len(values)) * weights.sum() ** -0.5
    scale = 1.0
    if np.count_nonzero(close) > 1:
        near, corrected = weights[close], (values - errors)[close]
        mean = float(near @ corrected / near.sum())
        chi2 = float(near @ (corrected - mean) ** 2)
        scale = max(1.0, math.sqrt(chi2 / (np.count_nonzero(close) - 1)))
    spread = float(np.hypot(np.linalg.norm(weights * noise) / weights.sum(), bias))
    std = float(np.hypot(scale * spread, shift))
    if widen:
        std = float(np.hypot(std, (values.max() - values.min()) / 2.0))
    ratios = [_ci_ratio(e) for e in estimates]
    half = max(r for r in ratios if r is not None) * std if any(ratios) else 1.96 * std
    pooled = replace(
        estimates[0].updated({Unknown.STIFFNESS: Quantity(stiffness, std)}),
        stiffness_ci95=(stiffness - half, stiffness + half),
        stiffness_std_textbook=None,
        stiffness_dof=min(e.stiffness_dof or 1 for e in estimates),
        stiffness_offset_spread=shift,
        stiffness_systematic=bias,
        epsilon_check=None,  # (each relation's own is in its method's estimate)
        stiffness_pooling_scale=scale,
    )
    return pooled, half


def _preferred(parts: Mapping[Relation, JointEstimate], widen: bool) -> tuple[JointEstimate, float]:
    """The preferred trusted relation's estimate and its 95% half-width; with ``widen`` the
    σ of K1, K2, K3 each widened by half the relations' spread."""
    chosen = _reference(parts, catalog=True)
    if widen:
        spread = {}
        for unknown in (*CATALOG_COMPARED, Unknown.CATALOG_K3):
            values = [v for e in parts.values() if (v := e.value(unknown)) is not None]
            spread[unknown] = (max(values) - min(values)) / 2.0 if values else 0.0
        chosen = chosen.allowing(spread)
    low, high = chosen.stiffness_ci95 or (math.nan, math.nan)
    return chosen, (high - low) / 2.0


def _stiffness(
    estimate: JointEstimate, unknown: Unknown = Unknown.STIFFNESS
) -> tuple[float, float]:
    """(E, σ) of an identified estimate [N·m/rad] (or of another stiffness)."""
    found = estimate.get(unknown)
    if found is None or found.std is None:
        raise ValueError(f"{estimate.name}: no {unknown.value}")
    return found.value, found.std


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
