"""The catalog spring on a relation whose target is the spring's torque itself.

Two relations give the spring torque τ_s without the motor's: a joint torque sensor
reads it, and the link side computes it from the URDF, τ_s = M(q) q̈ + c + g (paper
(2b)). Per joint, with q_e = q − θ measured and every term through the same G
(docs/harmonic-drives.md for the law):

    G τ_s = −K3 G(q_e − c) − (K1 − K3) G b1 − (K2 − K3) G b2 − Fh G tanh(q̇_e / v_h)
            − d sG q_e,

b1, b2 the segments' basis functions at the corners, c the deflection's zero and d the
joint's own damping. The shape (corners, zero, v_h) is searched on the relation alone
(the motor side's search, :func:`hgcli.identify.regression.shape_of`), then one fit
carries the corners', the zero's and v_h's Gauss-Newton columns, so their σ come with
the rest. No constant: a sensor's offset o_s is read into the zero (o_s / K, as the
linear relation's c holds o_s / E). With a constant beside the zero, the zero of a
gravity-loaded joint (its deflection mostly on one side) traded with the corners:
66 ± 1.8 µrad for none, T1 1.9 % off at 9σ, on a 1-link log; without it 2.5 ± 1.8 µrad
and T1 at 2σ. The ε check is the fit at 2ε on the same rows, the shape held.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np

from hgcli.identify.catalog import (
    SPRING_COLUMNS,
    SpringShape,
    SpringSignals,
    catalog_unknowns,
    segment_moves,
    unreached,
)
from hgcli.identify.catalog import spring_signals as signals_of
from hgcli.identify.columns import Key, Shape
from hgcli.identify.context import FitContext
from hgcli.identify.covariance import Fit, at_one_k, fit
from hgcli.identify.regression import SpringTrial, shape_of
from hgcli.identify.result import (
    CORRELATION_LAG_EPSILONS,
    EpsilonCheck,
    Evidence,
    Excitation,
    JointEstimate,
    NuisanceMove,
)
from hgcli.identify.settings import Method
from hgcli.identify.unknowns import Quantity, Unknown
from hgcli.observer.chain import Chain, Realization
from hgcli.observer.modes import Hold
from hgcli.signals import FloatArray, JointSignals

# G τ_s [N·m], (rows, N): the spring torque of ``segments`` through ``chain``, each
# segment trimmed by ``trim`` and every ``every``-th row kept, segments stacked.
SpringTorque = Callable[[Sequence[JointSignals], Chain, int, int], FloatArray]

CHECKED: dict[Key, Unknown] = {  # column -> the nuisance its ε check widens
    Unknown.HYSTERESIS_TORQUE: Unknown.HYSTERESIS_TORQUE,
    Shape.OFFSET_STEP: Unknown.DEFLECTION_OFFSET,
    Unknown.SPRING_DAMPING: Unknown.SPRING_DAMPING,
}


def deflection_terms(
    segments: Sequence[JointSignals], chain: Chain, trim: int, every: int = 1
) -> tuple[FloatArray, FloatArray]:
    """(G q_e, sG q_e) [rad, rad/s], (rows, N): trimmed, every ``every``-th row, stacked."""
    bank = replace(chain, hold=Hold.FOH, realization=Realization.FILTER)
    parts: tuple[list[FloatArray], list[FloatArray]] = ([], [])
    for segment in segments:
        keep = slice(trim, segment.samples - trim, every)
        deflection = bank(segment.deflection_rad, 2)
        parts[0].append(deflection[0][keep])
        parts[1].append(deflection[1][keep])
    return np.concatenate(parts[0]), np.concatenate(parts[1])


def regress_catalog(
    context: FitContext, every: int, torque: SpringTorque, method: Method
) -> tuple[JointEstimate, ...]:
    """Per joint the catalog spring from the spring torque ``torque`` (module docstring),
    evaluated on every ``every``-th row; the estimates are ``method``'s."""
    segments, chain, trim = context.segments, context.chain, context.trim
    rotor_inertia, deflection_noise, limits = (
        context.rotor_inertia, context.deflection_noise, context.limits
    )  # fmt: skip
    deflection, rate = deflection_terms(segments, chain, trim, every)
    target = torque(segments, chain, trim, every)
    step = every * chain.step_s
    lag = round(CORRELATION_LAG_EPSILONS * chain.epsilon_s / step)
    check = _CheckTerms.of(segments, chain, every, torque)
    estimates = []
    for i, name in enumerate(segments[0].names):
        signals = signals_of([s.column(i) for s in segments], 0.0, 0.0, chain, trim, every)
        kept = signals.kept()  # (as zeros: the rows stay one series for the spectra)
        base = [-deflection[:, i], -rate[:, i]]
        trial = SpringTrial.of_columns(signals, base, target[:, i], sign=-1.0, kept=kept)
        shape = shape_of(trial, 0.0)
        columns = _catalog_columns(signals, shape, deflection[:, i], rate[:, i])
        fitted = fit(np.column_stack(list(columns.values())) * kept[:, None],
                     target[:, i] * kept, step)  # fmt: skip
        index = {column: k for k, column in enumerate(columns)}
        excitation = Excitation.of(deflection[:, i], float(deflection_noise[i]), fitted.condition)
        estimate = JointEstimate.of_fit(name, method, fitted, float(fitted.std[0]), excitation,
                                        rotor_inertia[i], limits)  # fmt: skip
        if not estimate.identified:
            estimates.append(estimate)
            continue
        k = index[Unknown.SPRING_DAMPING]
        changes: dict[Unknown, Quantity | None] = {
            Unknown.SPRING_DAMPING: Quantity(float(fitted.coef[k]), float(fitted.std[k])),
            **catalog_unknowns(fitted, index, shape),
        }
        evidence = Evidence.of(fitted, float(fitted.coef[0]), excitation.deflection_std_rad, lag)
        estimate = replace(estimate.updated(changes), evidence=evidence)
        estimate = estimate.checked(check.epsilon_check(i, shape))
        estimate = estimate.updated({Unknown.CATALOG_K3: estimate.get(Unknown.STIFFNESS)})
        estimates.append(unreached(estimate, deflection[:, i] - shape.offset_rad))
    return tuple(estimates)


def _catalog_columns(
    signals: SpringSignals, shape: SpringShape, deflection: FloatArray, rate: FloatArray
) -> dict[Key, FloatArray]:
    """The relation's columns for the catalog spring (:func:`regress_catalog`), keyed as
    :func:`~hgcli.identify.catalog.catalog_unknowns` reads them."""
    made = signals.columns(SPRING_COLUMNS, shape.corners, shape.hysteresis_velocity,
                           shape.offset_rad)  # fmt: skip
    k3, d1, d2 = shape.tangent
    return {
        Unknown.STIFFNESS: -(deflection - shape.offset_rad),
        Shape.SEGMENT1: -made["segment1"], Shape.SEGMENT2: -made["segment2"],
        Unknown.HYSTERESIS_TORQUE: -made["hysteresis"], Unknown.SPRING_DAMPING: -rate,
        Shape.CORNER1: -made["corner1"], Shape.CORNER2: -made["corner2"],
        Shape.OFFSET_STEP: k3 + d1 * made["share1"] + d2 * made["share2"],
        Shape.HYSTERESIS_STEP: -made["hysteresis_step"],
    }  # fmt: skip


@dataclass(frozen=True)
class _CheckTerms:
    """The ε check's terms, once for every joint: the segments long enough for the 2ε
    chain's boundary layers, and at ε and 2ε the deflection terms and spring torque on
    the rows that chain has settled on."""

    kept: Sequence[JointSignals]
    chains: tuple[Chain, Chain]
    wide: int  # rows trimmed at each end of a segment
    every: int
    terms: Sequence[tuple[FloatArray, FloatArray, FloatArray]]  # (G q_e, sG q_e, G τ_s) each

    @classmethod
    def of(
        cls, segments: Sequence[JointSignals], chain: Chain, every: int, torque: SpringTorque
    ) -> _CheckTerms:
        coarse = replace(chain, epsilon_s=2.0 * chain.epsilon_s)
        wide = math.ceil(coarse.boundary_layer_s() / chain.step_s)
        kept = [s for s in segments if s.samples > 4 * wide]
        terms = [(*deflection_terms(kept, at, wide, every), torque(kept, at, wide, every))
                 for at in (chain, coarse)] if kept else []  # fmt: skip
        return cls(kept, (chain, coarse), wide, every, terms)

    def epsilon_check(self, i: int, shape: SpringShape) -> EpsilonCheck | None:
        """Joint ``i``'s catalog fit at ε against 2ε, the shape held: how far the
        discretization moves each coefficient (:class:`EpsilonCheck`), K1 and K2 as sums
        of two. None where no segment is long enough."""
        if not self.terms:
            return None
        parts = [s.column(i) for s in self.kept]
        designs = []
        kept = None  # the rows the fit at ε keeps, for both (one set of rows)
        for at, (deflection, rate, torque) in zip(self.chains, self.terms, strict=True):
            signals = signals_of(parts, 0.0, 0.0, at, self.wide, self.every)
            kept = signals.kept() if kept is None else kept
            columns = _catalog_columns(signals, shape, deflection[:, i], rate[:, i])
            designs.append((np.column_stack(list(columns.values())) * kept[:, None],
                            torque[:, i] * kept))  # fmt: skip
        order = list(columns)
        step = self.every * self.chains[0].step_s

        def again(frequencies: int) -> tuple[Fit, Fit]:
            return (fit(*designs[0], step, frequencies),
                    fit(*designs[1], step, frequencies))  # fmt: skip

        first, second = at_one_k(again(0), again)

        nuisances = [NuisanceMove.between(unknown, (first, second), order.index(column))
                     for column, unknown in CHECKED.items()]  # fmt: skip
        nuisances += segment_moves((first, second), order)
        own = NuisanceMove.between(Unknown.STIFFNESS, (first, second), 0)
        return EpsilonCheck(own.moved, own.noise, nuisances=tuple(nuisances))
