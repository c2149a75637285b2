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

from collections.abc import Callable, Sequence
from dataclasses import replace

import numpy as np

from hgcli.identify import catalog_relation
from hgcli.identify.columns import Key
from hgcli.identify.context import FitContext
from hgcli.identify.covariance import Fit, at_one_k, combined_std, fit
from hgcli.identify.offset import detected, pull
from hgcli.identify.result import CORRELATION_LAG_EPSILONS, Evidence, Excitation, JointEstimate
from hgcli.identify.settings import Method
from hgcli.identify.unknowns import Quantity, Unknown
from hgcli.observer.chain import Chain, Realization
from hgcli.observer.modes import Hold
from hgcli.signals import FloatArray, JointSignals

STIFFNESS, CONSTANT = 0, 2  # columns of the trial fit


def _terms(
    segments: Sequence[JointSignals], chain: Chain, trim: int, cubic: bool
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray | None]:
    """(G q_e, sG q_e, G τ_s, G q_e³ or None), boundary trimmed, segments stacked."""
    deflection, rate = catalog_relation.deflection_terms(segments, chain, trim)
    cubed = None
    if cubic:
        bank = replace(chain, hold=Hold.FOH, realization=Realization.FILTER)
        cubed = np.concatenate([bank(s.deflection_rad**3, 1)[0][trim : s.samples - trim]
                                for s in segments])  # fmt: skip
    return deflection, rate, sensor_torque(segments, chain, trim), cubed


def regress(context: FitContext) -> tuple[JointEstimate, ...]:
    """Per joint (E, d[, c][, k3]) from the sensors' torque (module docstring); the
    constant is kept where the motor side's offsets or this fit detect an offset
    (:mod:`hgcli.identify.offset`)."""
    segments, chain, trim = context.segments, context.chain, context.trim
    rotor_inertia, deflection_noise, limits = (
        context.rotor_inertia, context.deflection_noise, context.limits
    )  # fmt: skip
    deflection, rate, torque, cubed = _terms(segments, chain, trim, context.cubic)
    lag = round(CORRELATION_LAG_EPSILONS * chain.epsilon_s / chain.step_s)
    offsets = context.found_offsets()
    estimates = []
    for i, name in enumerate(segments[0].names):
        columns: dict[Key, FloatArray] = {
            Unknown.STIFFNESS: -deflection[:, i], Unknown.SPRING_DAMPING: -rate[:, i],
            Unknown.DEFLECTION_OFFSET: np.ones(deflection.shape[0]),
        }  # fmt: skip
        if cubed is not None:
            columns[Unknown.CUBIC_STIFFNESS] = -cubed[:, i]
        trial = fitted = fit(np.column_stack(list(columns.values())), torque[:, i], chain.step_s)
        keep = bool(offsets.detected[i]) or detected(
            float(trial.coef[CONSTANT] / trial.coef[STIFFNESS]),
            float(trial.std[CONSTANT] / abs(trial.coef[STIFFNESS])),
            float(offsets.floor_rad[i]),
        )
        if not keep:  # refitted without the constant (hgcli.identify.offset)
            del columns[Unknown.DEFLECTION_OFFSET]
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
        estimate = JointEstimate.of_fit(name, Method.SPRING, fitted, std, excitation,
                                        rotor_inertia[i], limits)  # fmt: skip
        if not estimate.identified:
            estimates.append(estimate)
            continue

        coef, sd, k = fitted.coef, fitted.std, index[Unknown.SPRING_DAMPING]
        changes = {
            Unknown.SPRING_DAMPING: Quantity(float(coef[k]), float(sd[k])),
            Unknown.DEFLECTION_OFFSET: Quantity(  # from the fit that carried the constant
                float(offsets.applied_rad[i] + trial.coef[CONSTANT] / trial.coef[STIFFNESS]),
                float(trial.std[CONSTANT] / abs(trial.coef[STIFFNESS])),
            ),
        }
        if cubed is not None:
            k = index[Unknown.CUBIC_STIFFNESS]
            changes[Unknown.CUBIC_STIFFNESS] = Quantity(float(coef[k]), float(sd[k]))
        evidence = Evidence.of(fitted, e_hat, excitation.deflection_std_rad, lag)
        estimates.append(
            replace(estimate.updated(changes), evidence=evidence, stiffness_offset_spread=spread)
        )
    return tuple(estimates)


def _without_and_with(
    design: FloatArray, target: FloatArray, step_s: float
) -> Callable[[int], tuple[Fit, Fit]]:
    """The fits of ``target`` on ``design`` without and with a constant column, at a K."""

    def again(frequencies: int) -> tuple[Fit, Fit]:
        constant = np.column_stack([design, np.ones(design.shape[0])])
        return (fit(design, target, step_s, frequencies),
                fit(constant, target, step_s, frequencies))  # fmt: skip

    return again


def sensor_torque(
    segments: Sequence[JointSignals], chain: Chain, trim: int, every: int = 1
) -> FloatArray:
    """G τ_s [N·m], (rows, N): the sensors' readings through ``chain``, trimmed, every
    ``every``-th row, segments stacked (:data:`~hgcli.identify.catalog_relation.SpringTorque`)."""
    bank = replace(chain, hold=Hold.FOH, realization=Realization.FILTER)
    parts = []
    for segment in segments:
        assert segment.spring_nm is not None
        parts.append(bank(segment.spring_nm, 1)[0][trim : segment.samples - trim : every])
    return np.concatenate(parts)


def regress_catalog(context: FitContext) -> tuple[JointEstimate, ...]:
    """Per joint the catalog spring (``--spring catalog``, docs/harmonic-drives.md) from
    the sensors' torque (:mod:`hgcli.identify.catalog_relation`)."""
    return catalog_relation.regress_catalog(context, 1, sensor_torque, Method.SPRING)
