"""Whole-log least squares on joint torque sensor readings: no model, no motor torque.

A joint torque sensor (Franka's, KUKA iiwa's, Kinova Gen3's τ_J) reads the torque the
joint applies to the link, which by the link-side relation (paper (2b); docs/nuisances.md)
is the spring's, per joint:

    τ_s = M(q) q̈ + c + g = −E (q_e − c) − d q̇_e      (q_e = q − θ, measured)

with c the deflection zero offset [rad] and d the joint's own damping [N·m·s/rad]
(zero for a pure spring; fitted, since a sensor behind a damped transmission shows it).
Every term goes through the same low-pass G of the observer chain (consistent
filtering), which keeps the relation exact for the filtered signals:

    G τ_s = −E G q_e − d sG q_e + (E c + o_s)

The constant takes the sensor's own offset o_s as well, so c = constant / E here
includes o_s / E (the link side, where it runs, separates them). With ``cubic`` the
spring is k1 q_e + k3 q_e³ (E = k1). The covariance is autocorrelation-consistent.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import replace

import numpy as np

from hgcli.identify.catalog import (
    SPRING_COLUMNS,
    SpringShape,
    SpringSignals,
    catalog_unknowns,
    spring_signals,
)
from hgcli.identify.covariance import Fit, at_one_k, combined_std, fit
from hgcli.identify.offset import DeflectionOffsets, detected, pull
from hgcli.identify.regression import SpringTrial, shape_of
from hgcli.identify.result import (
    CORRELATION_LAG_EPSILONS,
    EpsilonCheck,
    Evidence,
    Excitation,
    JointEstimate,
    NuisanceMove,
    stiffness_refusal,
)
from hgcli.identify.settings import ExcitationLimits, Method
from hgcli.identify.unknowns import Quantity, Unknown
from hgcli.observer.chain import Chain, Hold, Realization
from hgcli.signals import FloatArray, JointSignals

STIFFNESS, CONSTANT = 0, 2  # columns of the trial fit


def _terms(
    segments: Sequence[JointSignals], chain: Chain, trim: int, cubic: bool
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray | None]:
    """(G q_e, sG q_e, G τ_s, G q_e³ or None), boundary trimmed, segments stacked."""
    bank = replace(chain, hold=Hold.FOH, realization=Realization.FILTER)
    parts: list[list[FloatArray]] = [[], [], [], []]
    for segment in segments:
        assert segment.spring_nm is not None
        keep = slice(trim, segment.samples - trim)
        deflection = bank(segment.deflection_rad, 2)
        parts[0].append(deflection[0][keep])
        parts[1].append(deflection[1][keep])
        parts[2].append(bank(segment.spring_nm, 1)[0][keep])
        if cubic:
            parts[3].append(bank(segment.deflection_rad**3, 1)[0][keep])
    deflection, rate, torque = (np.concatenate(p) for p in parts[:3])
    return deflection, rate, torque, np.concatenate(parts[3]) if cubic else None


def regress(
    segments: Sequence[JointSignals],
    chain: Chain,
    trim: int,
    rotor_inertia: Sequence[float | None],
    deflection_noise: FloatArray,
    limits: ExcitationLimits,
    cubic: bool = False,
    offsets: DeflectionOffsets | None = None,
) -> tuple[JointEstimate, ...]:
    """Per joint (E, d[, c][, k3]) from the sensors' torque (module docstring); the
    constant is kept where ``offsets`` or this fit detects an offset
    (:mod:`hgcli.identify.offset`)."""
    deflection, rate, torque, cubed = _terms(segments, chain, trim, cubic)
    lag = round(CORRELATION_LAG_EPSILONS * chain.epsilon_s / chain.step_s)
    if offsets is None:
        offsets = DeflectionOffsets.none(np.asarray(deflection_noise))
    estimates = []
    for i, name in enumerate(segments[0].names):
        columns = {"stiffness": -deflection[:, i], "damping": -rate[:, i],
                   "constant": np.ones(deflection.shape[0])}  # fmt: skip
        if cubed is not None:
            columns["cubic"] = -cubed[:, i]
        trial = fitted = fit(np.column_stack(list(columns.values())), torque[:, i], chain.step_s)
        keep = bool(offsets.detected[i]) or detected(
            float(trial.coef[CONSTANT] / trial.coef[STIFFNESS]),
            float(trial.std[CONSTANT] / abs(trial.coef[STIFFNESS])),
            float(offsets.floor_rad[i]),
        )
        if not keep:  # refitted without the constant (hgcli.identify.offset)
            del columns["constant"]
            fitted = fit(np.column_stack(list(columns.values())), torque[:, i], chain.step_s)
        index = {column: k for k, column in enumerate(columns)}
        excitation = Excitation.of(deflection[:, i], float(deflection_noise[i]), fitted.condition)
        e_hat = float(fitted.coef[STIFFNESS])
        spread = 0.0  # where the offset is not applied: the trial's pull beyond noise
        if not keep:
            again = _without_and_with(np.column_stack(list(columns.values())), torque[:, i],
                                      chain.step_s)  # fmt: skip
            one, two = at_one_k((fitted, trial), again)
            noise = combined_std([(two, 1.0), (one, -1.0)], STIFFNESS)
            spread = pull(float(two.coef[STIFFNESS] - one.coef[STIFFNESS]), noise)
        std = float(np.hypot(fitted.std[STIFFNESS], spread))
        estimate = _first_estimate(name, fitted, std, excitation, rotor_inertia[i], limits)
        if not estimate.identified:
            estimates.append(estimate)
            continue

        coef, sd, k = fitted.coef, fitted.std, index["damping"]
        changes = {
            Unknown.SPRING_DAMPING: Quantity(float(coef[k]), float(sd[k])),
            Unknown.DEFLECTION_OFFSET: Quantity(  # from the fit that carried the constant
                float(offsets.applied_rad[i] + trial.coef[CONSTANT] / trial.coef[STIFFNESS]),
                float(trial.std[CONSTANT] / abs(trial.coef[STIFFNESS])),
            ),
        }
        if cubed is not None:
            k = index["cubic"]
            changes[Unknown.CUBIC_STIFFNESS] = Quantity(float(coef[k]), float(sd[k]))
        evidence = Evidence.of(fitted, e_hat, excitation.deflection_std_rad, lag)
        estimates.append(
            replace(estimate.updated(changes), evidence=evidence, stiffness_offset_spread=spread)
        )
    return tuple(estimates)


def _first_estimate(
    name: str,
    fitted: Fit,
    std: float,
    excitation: Excitation,
    rotor_inertia: float | None,
    limits: ExcitationLimits,
) -> JointEstimate:
    """The relation's E from ``fitted`` with σ ``std`` [N·m/rad] (its 95 % interval
    scaled alike), or the joint's refusal."""
    e_hat = float(fitted.coef[STIFFNESS])
    reason = stiffness_refusal(excitation, e_hat, std, limits)
    if reason is not None:
        return JointEstimate.refused(name, Method.SPRING, excitation, reason, rotor_inertia)
    return JointEstimate.stiffness_only(
        name, Method.SPRING, e_hat, std,
        float(fitted.half_width(0.95)[STIFFNESS] / fitted.std[STIFFNESS]) * std,
        rotor_inertia, fitted.residual_rms, fitted.r_squared, excitation,
        float(np.sqrt(fitted.cov_textbook[STIFFNESS, STIFFNESS])), fitted.dof,
    )  # fmt: skip


def _without_and_with(
    design: FloatArray, target: FloatArray, step_s: float
) -> Callable[[int], tuple[Fit, Fit]]:
    """The fits of ``target`` on ``design`` without and with a constant column, at a K."""

    def again(frequencies: int) -> tuple[Fit, Fit]:
        constant = np.column_stack([design, np.ones(design.shape[0])])
        return (fit(design, target, step_s, frequencies),
                fit(constant, target, step_s, frequencies))  # fmt: skip

    return again


def regress_catalog(
    segments: Sequence[JointSignals],
    chain: Chain,
    trim: int,
    rotor_inertia: Sequence[float | None],
    deflection_noise: FloatArray,
    limits: ExcitationLimits,
) -> tuple[JointEstimate, ...]:
    """Per joint the catalog spring (``--spring catalog``, docs/harmonic-drives.md) from
    the sensors' torque:

        G τ_s = −K3 G(q_e − c) − (K1 − K3) G b1 − (K2 − K3) G b2 − Fh G tanh(q̇_e / v_h)
                − d sG q_e,

    the shape (corners, zero c, v_h) searched on this relation alone (the motor side's
    search, :func:`hgcli.identify.regression.shape_of`), then one fit with the corners',
    the zero's and v_h's Gauss-Newton columns. No constant: as on the motor side, a
    sensor offset o_s is read into the zero (o_s / K, as the linear relation's c holds
    o_s / E). With a constant beside the zero, the zero of a gravity-loaded joint (its
    deflection mostly on one side) traded with the corners: 66 ± 1.8 µrad for none, T1
    1.9 % off at 9σ, on a 1-link log; without it 2.5 ± 1.8 µrad and T1 at 2σ."""
    deflection, rate, torque, _ = _terms(segments, chain, trim, False)
    lag = round(CORRELATION_LAG_EPSILONS * chain.epsilon_s / chain.step_s)
    estimates = []
    for i, name in enumerate(segments[0].names):
        signals = spring_signals([s.column(i) for s in segments], 0.0, 0.0, chain, trim)
        base = [-deflection[:, i], -rate[:, i]]
        shape = shape_of(SpringTrial.of_columns(signals, base, torque[:, i], sign=-1.0), 0.0)
        columns = _catalog_columns(signals, shape, deflection[:, i], rate[:, i])
        fitted = fit(np.column_stack(list(columns.values())), torque[:, i], chain.step_s)
        index = {column: k for k, column in enumerate(columns)}
        excitation = Excitation.of(deflection[:, i], float(deflection_noise[i]), fitted.condition)
        e_hat, std = float(fitted.coef[STIFFNESS]), float(fitted.std[STIFFNESS])
        estimate = _first_estimate(name, fitted, std, excitation, rotor_inertia[i], limits)
        if not estimate.identified:
            estimates.append(estimate)
            continue
        k = index["damping"]
        changes: dict[Unknown, Quantity | None] = {
            Unknown.SPRING_DAMPING: Quantity(float(fitted.coef[k]), float(fitted.std[k])),
            **catalog_unknowns(fitted, index, shape),
        }
        evidence = Evidence.of(fitted, e_hat, excitation.deflection_std_rad, lag)
        estimate = replace(estimate.updated(changes), evidence=evidence)
        estimate = estimate.checked(_epsilon_check(segments, chain, i, shape))
        estimates.append(estimate.updated({Unknown.CATALOG_K3: estimate.get(Unknown.STIFFNESS)}))
    return tuple(estimates)


def _catalog_columns(
    signals: SpringSignals, shape: SpringShape, deflection: FloatArray, rate: FloatArray
) -> dict[str, FloatArray]:
    """The sensors' relation's columns for the catalog spring (:func:`regress_catalog`),
    named as :func:`~hgcli.identify.catalog.catalog_unknowns` reads them."""
    made = signals.columns(SPRING_COLUMNS, shape.corners, shape.hysteresis_velocity,
                           shape.offset_rad)  # fmt: skip
    k3, d1, d2 = shape.tangent
    return {
        "stiffness": -(deflection - shape.offset_rad),
        "segment1": -made["segment1"], "segment2": -made["segment2"],
        "hysteresis": -made["hysteresis"], "damping": -rate,
        "corner1": -made["corner1"], "corner2": -made["corner2"],
        "offset_step": k3 + d1 * made["share1"] + d2 * made["share2"],
        "hysteresis_step": -made["hysteresis_step"],
    }  # fmt: skip


CHECKED = {
    "hysteresis": Unknown.HYSTERESIS_TORQUE,
    "offset_step": Unknown.DEFLECTION_OFFSET,
    "damping": Unknown.SPRING_DAMPING,
}  # column -> the nuisance its ε check widens


def _epsilon_check(
    segments: Sequence[JointSignals], chain: Chain, i: int, shape: SpringShape
) -> EpsilonCheck:
    """Joint ``i``'s catalog fit at ε against 2ε on the same rows (those 2ε's boundary
    layers leave), the shape held: how far the discretization moves each coefficient
    (:class:`~hgcli.identify.result.EpsilonCheck`), K1 and K2 as sums of two."""
    coarse = replace(chain, epsilon_s=2.0 * chain.epsilon_s)
    wide = math.ceil(coarse.boundary_layer_s() / chain.step_s)
    kept = [s.column(i) for s in segments if s.samples > 4 * wide]
    designs = []
    for at in (chain, coarse):
        deflection, rate, torque, _ = _terms(kept, at, wide, False)
        signals = spring_signals(kept, 0.0, 0.0, at, wide)
        columns = _catalog_columns(signals, shape, deflection[:, 0], rate[:, 0])
        designs.append((np.column_stack(list(columns.values())), torque[:, 0]))
    order = list(columns)

    def again(frequencies: int) -> tuple[Fit, Fit]:
        return (fit(*designs[0], chain.step_s, frequencies),
                fit(*designs[1], chain.step_s, frequencies))  # fmt: skip

    first = again(0)
    fits = at_one_k(first, again)
    moved = fits[0].coef - fits[1].coef

    def move(weights: FloatArray) -> tuple[float, float]:
        return float(moved @ weights), combined_std([(fits[0], 1.0), (fits[1], -1.0)], weights)

    nuisances = []
    for column, unknown in CHECKED.items():
        weights = np.zeros(len(order))
        weights[order.index(column)] = 1.0
        nuisances.append(NuisanceMove(unknown, *move(weights)))
    for unknown, column in ((Unknown.CATALOG_K1, "segment1"), (Unknown.CATALOG_K2, "segment2")):
        weights = np.zeros(len(order))
        weights[[0, order.index(column)]] = 1.0
        nuisances.append(NuisanceMove(unknown, *move(weights)))
    e_moved, e_noise = move(np.eye(len(order))[0])
    return EpsilonCheck(e_moved, e_noise, nuisances=tuple(nuisances))
