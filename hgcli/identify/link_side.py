"""Whole-log least squares on the link-side relation, which needs no torque at all.

Link side of the reduced model (paper eq. (2b); docs/math.md §1), per joint i:

    [M(q) q̈ + c(q, q̇) + g(q)]_i = −E_i q_e,i.

Consistent filtering, as for the motor side (paper §4 eq. (25); docs/math.md §4): every
term passes through the same low-pass G of the chain (filter realization). The
deflection as G q_e; the rigid-body torque τ(q, q̇, q̈) = M(q) q̈ + c(q, q̇) + g(q) as

    G τ ≈ τ(Gq, sGq, s²Gq) + { G[τ(q, v, a)] − τ(Gq, Gv, Ga) },

v, a the log's own central-difference rates of q. The first term is exact where M and c
are constant (its linear part is s²Gq, the deflection's own filter); the braces are G's
commutator with the rigid-body terms, which the first term misses (M and c vary over the
pass band), evaluated on v, a: what their error leaves is that commutator applied to
it, second order. Gravity comes out exactly G g(q). (The observer's own estimates would
not do: the high-gain chain attenuates its acceleration state differently from its
position state, which biased E by −1.7% at ε = 4 ms and −6.8% at 8 ms on noise-free
logs. Without the braces the error grew as ε², −1.6e-4, −6.2e-4, −2.5e-3 of E at 4, 8
and 16 ms, and on a wrist joint whose resonance lies near 1/ε its series converged too
slowly for an extrapolation in ε² to remove it: a 10-minute 7-joint log's distal link
clocks read +3.0σ and +3.7σ.)

E is still fitted at ε and at 2ε on the same samples and extrapolated to ε → 0
(Richardson): E = E_ε + (E_ε − E_2ε)/3, its noise σ from both fits' scores together
(:func:`hgcli.identify.covariance.combined_std`). What the extrapolation leaves is
measured on the log and added to σ (:class:`hgcli.identify.result.EpsilonCheck`): the
discretization's (h/ε)⁴ part from the same fits at half the sample rate, the part that
grows with ε from the extrapolated E at ε against the one at 2ε (fits at ε, 2ε and 4ε on
the rows the 4ε chain has settled on).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, fields, replace

import numpy as np
from scipy.interpolate import CubicSpline

from hgcli.identify import catalog_relation
from hgcli.identify.catalog_relation import SpringTorque
from hgcli.identify.columns import Key
from hgcli.identify.context import FitContext
from hgcli.identify.covariance import Fit, at_one_k, combined_std
from hgcli.identify.moments import ColumnFn, Pool
from hgcli.identify.offset import detected, pull
from hgcli.identify.regression import CLOCK_SIGNIFICANCE, MAX_CLOCK_SHIFT_S, MotorSideTerms
from hgcli.identify.result import (
    CORRELATION_LAG_EPSILONS,
    CheckedError,
    EpsilonCheck,
    Evidence,
    Excitation,
    JointEstimate,
    stiffness_refusal,
)
from hgcli.identify.settings import Method
from hgcli.identify.unknowns import Quantity, Unknown
from hgcli.model.dynamics import LinkDynamics
from hgcli.observer.chain import Chain, Realization
from hgcli.observer.modes import Hold
from hgcli.signals import BoolArray, FloatArray, JointSignals
from hgcli.util.threads import mapped


def stride(chain: Chain) -> int:
    """Every how many samples the filtered relation is evaluated.

    After G (bandwidth about 1/ε) the terms vary on the scale of ε, so rows ε/2
    apart carry nearly all the information; the model is evaluated there only
    (pinocchio's RNEA is a Python-level call per row, about 10 µs).
    """
    return max(1, int(chain.epsilon_s / (2.0 * chain.step_s)))


def torque_terms(
    segments: Sequence[JointSignals],
    dynamics: LinkDynamics,
    chain: Chain,
    trim: int,
    every: int,
    fine: Sequence[FloatArray],
) -> FloatArray:
    """G τ of the module docstring [N·m] on every ``every``-th row, trimmed, segments
    stacked.

    ``fine``: τ(q, v, a) of each segment (:func:`fine_torque`), (T, N).
    """
    bank = replace(chain, hold=Hold.FOH, realization=Realization.FILTER)
    parts = []
    for segment, full in zip(segments, fine, strict=True):
        keep = slice(trim, segment.samples - trim, every)
        q, dq, ddq = (x[keep] for x in bank(segment.link_rad))
        v, a = (bank(x, 1)[0][keep] for x in _rates(segment))
        commutator = bank(full, 1)[0][keep] - dynamics.inertial_torque(q, v, a)
        parts.append(dynamics.inertial_torque(q, dq, ddq) + commutator)
    return np.concatenate(parts)


def torque_terms_at(
    segments: Sequence[JointSignals],
    dynamics: LinkDynamics,
    chains: Sequence[Chain],
    trim: int,
    every: int,
    fine: Sequence[FloatArray],
) -> list[FloatArray]:
    """:func:`torque_terms` through each of ``chains``, on worker threads (each filters
    and evaluates the RNEA alone: lfilter and pinocchio's batched call release the GIL)."""
    return mapped(lambda chain: torque_terms(segments, dynamics, chain, trim, every, fine),
                  chains)  # fmt: skip


def _rates(segment: JointSignals) -> tuple[FloatArray, FloatArray]:
    """v, a: the link angles' rates [rad/s, rad/s²] by central differences (``np.gradient``;
    a cubic spline's took 8 times as long, and only G's commutator sees their error)."""
    step_s = (segment.stamps_ns[-1] - segment.stamps_ns[0]) * 1e-9 / max(segment.samples - 1, 1)
    v = np.gradient(segment.link_rad, step_s, axis=0)
    return v, np.gradient(v, step_s, axis=0)


def fine_torque(dynamics: LinkDynamics, segment: JointSignals) -> FloatArray:
    """τ(q, v, a) of every sample of ``segment`` [N·m], (T, N): M q̈ + c + g on the log's
    angles and their rates (:func:`_rates`), filtered by each chain in :func:`torque_terms`."""
    return dynamics.inverse_dynamics(segment.link_rad, *_rates(segment))


def spring_torque(dynamics: LinkDynamics, segments: Sequence[JointSignals]) -> SpringTorque:
    """The link side's spring torque G τ as the catalog relation reads it
    (:data:`~hgcli.identify.catalog_relation.SpringTorque`), for ``segments`` or some of
    them: τ(q, v, a) of each is evaluated once (the relation asks at ε and for its check at
    ε and 2ε; only the filters differ)."""
    fine = {id(s): fine_torque(dynamics, s) for s in segments}

    def torque(parts: Sequence[JointSignals], chain: Chain, trim: int, every: int) -> FloatArray:
        return torque_terms(parts, dynamics, chain, trim, every, [fine[id(s)] for s in parts])

    return torque


def regress_catalog(context: FitContext, dynamics: LinkDynamics) -> tuple[JointEstimate, ...]:
    """Per joint the catalog spring (``--spring catalog``) from G τ_link,i, the relation
    of the joint torque sensors with the URDF's torque for theirs
    (:mod:`hgcli.identify.catalog_relation`), on every :func:`stride`-th row.

    Not extrapolated to ε → 0 as the linear link side is: with G's commutator in its
    torque (:func:`torque_terms`) what it leaves at ε is the discretization's (h/ε)⁴
    part, the law its ε check reads (docs/harmonic-drives.md). No clock offset is fitted
    here (the motor side's catalog fit has one).
    """
    return catalog_relation.regress_catalog(
        context, stride(context.chain), spring_torque(dynamics, context.segments), Method.LINK
    )


@dataclass(frozen=True)
class DeflectionTerms:
    """Filtered deflection terms of the link-side relation, (rows, N) each."""

    deflection: FloatArray  # G q_e [rad]
    motor_velocity: FloatArray  # sG θ [rad/s]: the clock offset's regressor
    deflection_cubed: FloatArray  # G q_e³ [rad³]

    def replaced(self, joints: Sequence[int], terms: DeflectionTerms) -> DeflectionTerms:
        """These terms with the columns ``joints`` from ``terms`` (which has those only)."""
        out = []
        for f in fields(self):
            values = np.array(getattr(self, f.name))
            values[:, list(joints)] = getattr(terms, f.name)
            out.append(values)
        return DeflectionTerms(*out)

    def pool(
        self,
        torque: FloatArray,
        i: int,
        step_s: float,
        cubic: bool,
        rows: BoolArray | slice = slice(None),
    ) -> Pool:
        """Joint ``i``'s target G τ and regressors as a pool (:mod:`hgcli.identify.moments`):
        the trial, final and offset fits of the joint read it; of the ``rows`` only (a
        mask: the ε check's), each column taken when the pool needs it, not copied whole."""
        count = int(np.count_nonzero(rows)) if isinstance(rows, np.ndarray) else torque.shape[0]
        columns: dict[str, ColumnFn] = {
            "torque": lambda: np.asarray(torque[rows, i]),
            "deflection": lambda: np.asarray(self.deflection[rows, i]),
            "ones": lambda: np.ones(count),
            "motor_velocity": lambda: np.asarray(self.motor_velocity[rows, i]),
        }
        if cubic:
            columns["deflection_cubed"] = lambda: np.asarray(self.deflection_cubed[rows, i])
        return Pool(count, step_s, columns)


REGRESSORS: dict[Key, tuple[str, float]] = {  # column of a fit -> (pool column, sign)
    Unknown.STIFFNESS: ("deflection", -1.0), Unknown.DEFLECTION_OFFSET: ("ones", 1.0),
    Unknown.CUBIC_STIFFNESS: ("deflection_cubed", -1.0),
    Unknown.LINK_CLOCK_OFFSET: ("motor_velocity", -1.0),
}  # fmt: skip


def _fit(
    pool: Pool,
    clock: bool,
    cubic: bool,
    constant: bool,
    residual: bool = False,
    frequencies: int = 0,
) -> tuple[Fit, list[Key]]:
    """The fit of G τ on −G q_e [, 1] [, −G q_e³] [, −sG θ], and the columns' names
    (``frequencies``: K at least, :meth:`~hgcli.identify.moments.Pool.fit`)."""
    optional = ((Unknown.DEFLECTION_OFFSET, constant), (Unknown.CUBIC_STIFFNESS, cubic),
                (Unknown.LINK_CLOCK_OFFSET, clock))  # fmt: skip
    names: list[Key] = [Unknown.STIFFNESS, *(key for key, wanted in optional if wanted)]
    design = np.column_stack([REGRESSORS[n][1] * pool.unit(REGRESSORS[n][0]) for n in names])
    return pool.fit(design, pool.unit("torque"), residual, frequencies), names


@dataclass(frozen=True)
class _Extrapolated:
    """A design's fits at ε and 2ε on the same rows and at one K, with the constant column
    (``held``) and, where it is not applied, without it (``free``): E extrapolated to
    ε → 0, (4 E_ε − E_2ε)/3, as the headline is, with and without the constant."""

    held: tuple[Fit, Fit]
    free: tuple[Fit, Fit] | None

    WEIGHTS = (4.0 / 3.0, -1.0 / 3.0)

    @classmethod
    def of(cls, pools: tuple[Pool, Pool], clock: bool, cubic: bool, applied: bool,
           made: Sequence[Fit] = ()) -> _Extrapolated:  # fmt: skip
        """``made``: fits already made, in the order free at ε, 2ε, held at ε, 2ε (held
        only where ``applied``); made again at one K where theirs differ."""
        kinds = (True,) if applied else (False, True)

        def again(k: int = 0) -> list[Fit]:
            return [_fit(p, clock, cubic, c, frequencies=k)[0] for c in kinds for p in pools]

        fits = at_one_k(list(made) or again(), again)
        held = (fits[-2], fits[-1])
        return cls(held, None if applied else (fits[0], fits[1]))

    def stiffness(self, with_constant: bool) -> float:
        """E extrapolated, (4 E_ε − E_2ε)/3, of the fits with or without the constant."""
        fine, rough = self.held if with_constant or self.free is None else self.free
        return (4.0 * float(fine.coef[0]) - float(rough.coef[0])) / 3.0

    def constant_move(self) -> tuple[float, float]:
        """How much the extrapolated E moves with the constant as a column, and the move's
        noise σ (:func:`_spread`)."""
        if self.free is None:
            return 0.0, 0.0
        weights = (*self.WEIGHTS, *(-w for w in self.WEIGHTS))
        terms = list(zip((*self.held, *self.free), weights, strict=True))
        moved = sum(w * float(f.coef[0]) for f, w in terms)
        return moved, combined_std(terms)


def _without_hold(
    full: tuple[float, float], half: tuple[float, float] | None
) -> tuple[float, float]:
    """A quantity (value, noise σ) with the discretization's hold error taken out, from its
    value at the full and, where it runs, at half the sample rate, where that error is 16
    times larger (:class:`EpsilonCheck`): (16 x_full − x_half)/15. The two noises are
    taken as independent (every other sample is shared)."""
    if half is None:
        return full
    value = (16.0 * full[0] - half[0]) / 15.0
    return value, math.hypot(16.0 / 15.0 * full[1], half[1] / 15.0)


def _spread(full: _Extrapolated, half: _Extrapolated | None) -> float:
    """What an unapplied offset adds to E's σ (:func:`~hgcli.identify.offset.pull`): how
    far the constant moves E as it is reported (extrapolated to ε → 0), with the hold
    error taken out (:func:`_without_hold`).

    Not of the fits at ε alone: there the constant took the part of the relation's ε²
    error that a constant can hold (it grew 4-fold from ε to 2ε, as that error did),
    which moved E by 10-50 times its noise σ on offset-free 3-link logs (measured before
    the torque carried G's commutator, :func:`torque_terms`, which removed most of that
    error); and the extrapolated constant still held 0.5 µrad of the hold error (16-fold
    at half the rate), 5σ from zero, moving E by 3-6 σ. A real offset is the same at
    every ε and rate.
    """
    moved = _without_hold(full.constant_move(), None if half is None else half.constant_move())
    return pull(*moved)


def deflection_terms(
    segments: Sequence[JointSignals],
    chain: Chain,
    trim: int,
    every: int,
    clock_offset_s: FloatArray,
    joints: Sequence[int] | None = None,
) -> DeflectionTerms:
    """The deflection terms, each joint's motor angle taken ``clock_offset_s`` earlier
    (of the ``joints`` given only, in that order; default every joint).

    At grid time t the link topic shows q(t − δ); the deflection that goes with it is
    q(t − δ) − θ(t − δ), so θ is interpolated (cubic spline) at t − δ per joint.
    """
    bank = replace(chain, hold=Hold.FOH, realization=Realization.FILTER)
    columns = list(range(segments[0].link_rad.shape[1])) if joints is None else list(joints)
    parts = []
    for segment in segments:
        keep = slice(trim, segment.samples - trim, every)
        motor = segment.motor_rad[:, columns]
        t = (segment.stamps_ns - segment.stamps_ns[0]) * 1e-9
        for k, i in enumerate(columns):
            if clock_offset_s[i]:
                motor[:, k] = CubicSpline(t, segment.motor_rad[:, i])(t - clock_offset_s[i])
        q_e = segment.link_rad[:, columns] - motor
        parts.append(
            DeflectionTerms(
                deflection=bank(q_e, 1)[0][keep],
                motor_velocity=bank(motor, 2)[1][keep],
                deflection_cubed=bank(q_e**3, 1)[0][keep],
            )
        )
    return DeflectionTerms(
        *(np.concatenate([getattr(p, f.name) for p in parts]) for f in fields(DeflectionTerms))
    )


class FromMotorSide:
    """The unshifted deflection terms at ε, gathered joint by joint from the motor side's
    filtered terms (the same filters: G q_e, sG θ, G q_e³) instead of filtering again.

    Segment s of ``samples[s]`` samples holds rows [``motor_trim``, n − ``motor_trim``)
    of the motor side's terms; the link side keeps [2·``motor_trim``, n − 2·``motor_trim``)
    every ``every``-th (its fits at 2ε need the longer settling).
    """

    def __init__(self, samples: Sequence[int], motor_trim: int, every: int, joints: int):
        rows, start, trim = [], 0, 2 * motor_trim
        for n in samples:
            rows.append(np.arange(start + trim - motor_trim, start + n - trim - motor_trim, every))
            start += n - 2 * motor_trim
        self._pick = np.concatenate(rows)
        shape = (self._pick.size, joints)
        self.terms = DeflectionTerms(np.empty(shape), np.empty(shape), np.empty(shape))

    def __call__(self, i: int, terms: MotorSideTerms) -> None:
        """Take joint ``i``'s columns from its motor-side terms, (T, 1) each."""
        self.terms.deflection[:, i] = terms.deflection[self._pick, 0]
        self.terms.motor_velocity[:, i] = terms.velocity[self._pick, 0]
        self.terms.deflection_cubed[:, i] = terms.deflection_cubed[self._pick, 0]


def regress(
    context: FitContext, dynamics: LinkDynamics, fine: DeflectionTerms | None = None
) -> tuple[JointEstimate, ...]:
    """Per joint E from G τ_link,i = −E_i G (q_e,i − c_i), extrapolated to ε → 0.

    A constant column carries E c: c is the deflection zero offset (measured minus
    true q_e, the encoders not zeroed together). It is tried on every joint and kept
    where ``offsets`` (the motor side's first estimate) or this side's own trial fit
    detects one (:mod:`hgcli.identify.offset`); c is reported on top of the offset the
    segments were already corrected by. Unlike on the motor side, no torque offset
    shares the column: the link side separates c from the motor side's torque offset.

    A clock offset δ of the link topic makes the measured deflection q_e − δ θ̇ (to
    first order, at the link signals' own instants), so the relation gains the column
    −sG θ with coefficient c = Eδ. As on the motor side it is kept only when 3σ from
    zero; then the motor angle is re-sampled δ earlier (:func:`deflection_terms`) and
    the fit repeated, the column taking the rest (a first-order δ alone left E biased
    by 2e-4 at 1.5 ms). With ``cubic`` the spring is k1 q_e + k3 q_e³ (E = k1).
    ``fine``: the deflection terms at ε, when the motor side made them already
    (:class:`FromMotorSide`).
    """
    segments, chain, trim = context.segments, context.chain, context.trim
    rotor_inertia, deflection_noise, limits = (
        context.rotor_inertia, context.deflection_noise, context.limits
    )  # fmt: skip
    cubic, offsets = context.cubic, context.found_offsets()
    coarse = replace(chain, epsilon_s=2 * chain.epsilon_s)
    trim = 2 * trim  # the samples the 2ε chain has settled on, for both fits
    usable = [s for s in segments if s.samples > 2 * trim]
    every = stride(chain)
    step = every * chain.step_s
    rigid = [fine_torque(dynamics, s) for s in usable]
    # The ε check (module docs): the rows the 4ε chain has settled on, and its terms there.
    inner = np.concatenate([_settled(s.samples, trim, every, 2 * trim) for s in usable])
    quad = replace(chain, epsilon_s=4 * chain.epsilon_s)
    torque, torque_2, torque_4 = torque_terms_at(usable, dynamics, (chain, coarse, quad), trim,
                                                 every, rigid)  # fmt: skip
    del rigid  # (every sample's τ: 200 MB on a 60-minute 7-joint log)
    halved = _HalfRate.of(usable, dynamics, chain, trim, every)
    n = dynamics.dof
    shift = np.zeros(n)
    fine = fine or deflection_terms(usable, chain, trim, every, shift)
    applied = offsets.applied_rad
    pools = [fine.pool(torque, i, step, cubic) for i in range(n)]
    trial = [_fit(pools[i], True, cubic, True) for i in range(n)]
    clock = [abs(f.coef[-1]) >= CLOCK_SIGNIFICANCE * f.std[-1] for f, _ in trial]
    constant = [
        bool(offsets.detected[i])
        or detected(
            float(f.coef[1] / f.coef[0]), float(f.std[1] / abs(f.coef[0])), offsets.floor_rad[i]
        )
        for i, (f, _) in enumerate(trial)
    ]
    for i, (f, _) in enumerate(trial):
        offset = f.coef[-1] / f.coef[0] if f.coef[0] > 0 else np.inf
        if clock[i] and abs(offset) <= MAX_CLOCK_SHIFT_S:  # larger: first order only
            shift[i] = offset
    if np.any(shift):  # only the shifted joints' terms are taken again
        moved = [int(i) for i in np.flatnonzero(shift)]
        again = deflection_terms(usable, chain, trim, every, shift, moved)
        fine = fine.replaced(moved, again)
        pools = [fine.pool(torque, i, step, cubic) if shift[i] else pools[i] for i in range(n)]

    def one(i: int) -> JointEstimate:
        """Joint ``i``'s estimate (every joint's terms at ε are ``fine``'s)."""
        name = dynamics.joints[i]
        fitted, names = _fit(pools[i], clock[i], cubic, constant[i], residual=True)
        # The terms at 2ε joint by joint: only one joint's are held on each thread.
        coarse_terms = deflection_terms(usable, coarse, trim, every, shift, [i])
        coarse_pool = coarse_terms.pool(torque_2[:, i : i + 1], 0, step, cubic)
        fitted_2 = _fit(coarse_pool, clock[i], cubic, constant[i])[0]
        excitation = Excitation.of(
            fine.deflection[:, i], float(deflection_noise[i]), fitted.condition
        )
        e_fine, e_rough = float(fitted.coef[0]), float(fitted_2.coef[0])
        correction = (e_fine - e_rough) / 3.0
        e_hat = e_fine + correction
        # σ of the extrapolation (4 E_ε − E_2ε) / 3 from both fits' scores (same rows)
        noise = combined_std([(fitted, 4.0 / 3.0), (fitted_2, -1.0 / 3.0)])
        # c from the fit that carries the constant: the final one where it is applied,
        # else the same design with it, whose E the headline σ must cover too.
        if constant[i]:
            holder = fitted
        elif clock[i] and not shift[i]:  # the trial fit had this very design
            holder = trial[i][0]
        else:
            holder = _fit(pools[i], clock[i], cubic, True)[0]
        at_half = None if halved is None else halved.pools(i, shift, cubic)
        made = (fitted, fitted_2) if constant[i] else (
            fitted, fitted_2, holder, _fit(coarse_pool, clock[i], cubic, True)[0])  # fmt: skip
        full = _Extrapolated.of((pools[i], coarse_pool), clock[i], cubic, constant[i], made)
        slow = None if at_half is None else _Extrapolated.of(at_half, clock[i], cubic,
                                                             constant[i])  # fmt: skip
        spread = 0.0 if constant[i] else _spread(full, slow)
        quad_terms = deflection_terms(usable, quad, trim, every, shift, [i])
        check_pools = (
            fine.pool(torque, i, step, cubic, inner),
            coarse_terms.pool(torque_2[:, i : i + 1], 0, step, cubic, inner),
            quad_terms.pool(torque_4[:, i : i + 1], 0, step, cubic, inner),
        )
        check = _epsilon_check(check_pools, clock[i], cubic, constant[i])
        if check is not None and slow is not None:
            check = replace(check, half_rate_moved=slow.stiffness(constant[i]) - e_hat)
        systematic = 0.0 if check is None else check.systematic
        std = float(np.hypot(np.hypot(noise, spread), systematic))
        reason = stiffness_refusal(excitation, e_hat, std, limits)
        if reason is not None:
            return JointEstimate.refused(name, Method.LINK, excitation, reason, rotor_inertia[i])
        half = float(fitted.half_width(0.95)[0] / fitted.std[0]) * std
        estimate = JointEstimate.stiffness_only(
            name, Method.LINK, e_hat, std, half, rotor_inertia[i], fitted.residual_rms,
            fitted.r_squared,
            excitation, float(np.sqrt(fitted.cov_textbook[0, 0])), fitted.dof,
        )  # fmt: skip
        # The clock's δ = Eδ/E and c = κ/E, each from the design that carries its column
        # (the final fit's, else the trial's: clock and constant), extrapolated to ε → 0
        # as E is and checked as E is: on a 10-minute 7-joint log, from the fits at ε
        # alone, c was up to 12σ and δ 13σ from their truth (c's bias grew as ε²: 2.7 µrad
        # at ε = 4 ms, 10 µrad at 8 ms on a simulated joint with σ 0.3 µrad, before the
        # torque carried G's commutator; the hold error's part remains).
        # (the final fits where they carry the clock column, else the trial's design)
        pair: Sequence[Fit]
        half_fits: Sequence[Fit] | None
        if clock[i]:
            carrier, pair = (True, constant[i]), (fitted, fitted_2)
            half_fits = None if slow is None else (slow.held if constant[i] else slow.free)
        else:
            carrier = (True, True)
            pair = _at_one_k((pools[i], coarse_pool), True, cubic, True)
            half_fits = None if at_half is None else _at_one_k(at_half, True, cubic, True)
        delta, delta_error = _nuisance(pair, check_pools, half_fits, carrier, cubic, -1, e_hat,
                                       Unknown.LINK_CLOCK_OFFSET)  # fmt: skip
        c_hat, c_error = _nuisance(full.held, check_pools, None if slow is None else slow.held,
                                   (clock[i], True), cubic, 1, e_hat,
                                   Unknown.DEFLECTION_OFFSET)  # fmt: skip
        offset_std = math.hypot(delta.std or 0.0, delta.value * std / e_hat)
        changes = {
            Unknown.LINK_CLOCK_OFFSET: Quantity(shift[i] + delta.value, offset_std),
            Unknown.DEFLECTION_OFFSET: Quantity(float(applied[i] + c_hat.value), c_hat.std),
        }
        if cubic:  # extrapolated to ε → 0 as E is
            j = names.index(Unknown.CUBIC_STIFFNESS)
            k3_fix = float(fitted.coef[j] - fitted_2.coef[j]) / 3.0
            k3_std = float(np.hypot(fitted.std[j], k3_fix))
            changes[Unknown.CUBIC_STIFFNESS] = Quantity(float(fitted.coef[j]) + k3_fix, k3_std)
        lag = round(CORRELATION_LAG_EPSILONS * chain.epsilon_s / step)
        evidence = Evidence.of(fitted, e_fine, excitation.deflection_std_rad, lag)
        return replace(estimate.updated(changes), evidence=evidence,
                       stiffness_offset_spread=spread, stiffness_systematic=systematic,
                       epsilon_check=check,
                       checked_errors=tuple(e for e in (delta_error, c_error) if e is not None),
                       )  # fmt: skip

    # Joints on worker threads: each holds its own terms at 2ε and 4ε, of every few rows
    # only (the motor side's, of every row, are one joint's at a time: two at once held
    # 1.4 times the peak memory of a 60-minute 7-joint log, docs/benchmarks.md)
    return tuple(mapped(one, range(n)))


@dataclass(frozen=True)
class _HalfRate:
    """The link side at half the sample rate (every other sample, the same ε): where the
    discretization's error is 16 times the full rate's (:class:`EpsilonCheck`)."""

    segments: tuple[JointSignals, ...]
    chain: Chain
    trim: int
    every: int
    torque: FloatArray  # at ε, every joint
    torque_2: FloatArray  # at 2ε

    @classmethod
    def of(
        cls, segments: Sequence[JointSignals], dynamics: LinkDynamics, chain: Chain, trim: int,
        every: int,
    ) -> _HalfRate | None:  # fmt: skip
        """None where ε is below two steps of the halved rate or no segment is long enough."""
        half = replace(chain, step_s=2 * chain.step_s)
        if chain.epsilon_s < 2 * half.step_s:
            return None
        trim, every = max(trim // 2, 1), max(every // 2, 1)
        decimated = tuple(_every_other(s) for s in segments if s.samples > 4 * trim)
        if not decimated:
            return None
        rigid = [fine_torque(dynamics, s) for s in decimated]
        coarse = replace(half, epsilon_s=2 * chain.epsilon_s)
        at, twice = torque_terms_at(decimated, dynamics, (half, coarse), trim, every, rigid)
        return cls(decimated, half, trim, every, at, twice)

    def pools(self, i: int, shift: FloatArray, cubic: bool) -> tuple[Pool, Pool]:
        """Joint ``i``'s pools at ε and 2ε at half the rate."""
        step = self.every * self.chain.step_s
        coarse = replace(self.chain, epsilon_s=2 * self.chain.epsilon_s)

        def at(chain: Chain, torque: FloatArray) -> Pool:
            terms = deflection_terms(self.segments, chain, self.trim, self.every, shift, [i])
            return terms.pool(torque[:, i : i + 1], 0, step, cubic)

        return at(self.chain, self.torque), at(coarse, self.torque_2)


def _every_other(signals: JointSignals) -> JointSignals:
    """Every other sample of ``signals`` (half the rate)."""
    return JointSignals(
        signals.names, signals.stamps_ns[::2], signals.link_rad[::2], signals.motor_rad[::2],
        None if signals.torque_nm is None else signals.torque_nm[::2],
        None if signals.spring_nm is None else signals.spring_nm[::2],
    )  # fmt: skip


def _settled(samples: int, trim: int, every: int, settle: int) -> BoolArray:
    """Which of a segment's rows (every ``every``-th from ``trim`` to ``samples − trim``)
    lie ``settle`` samples or more from both ends."""
    grid = np.arange(trim, samples - trim, every)
    return np.asarray((grid >= settle) & (grid < samples - settle))


def _at_one_k(pools: Sequence[Pool], clock: bool, cubic: bool, constant: bool) -> Sequence[Fit]:
    """One design's fits of ``pools`` (the same rows) at one K (:func:`at_one_k`)."""

    def again(k: int = 0) -> list[Fit]:
        return [_fit(p, clock, cubic, constant, frequencies=k)[0] for p in pools]

    return at_one_k(again(), again)


def _nuisance(
    pair: Sequence[Fit],
    check_pools: Sequence[Pool],
    half: Sequence[Fit] | None,
    design: tuple[bool, bool],
    cubic: bool,
    k: int,
    e_hat: float,
    unknown: Unknown,
) -> tuple[Quantity, CheckedError | None]:
    """Coefficient ``k`` of a design (clock, constant) over E [its unit: rad for the
    constant, s for the clock's], extrapolated to ε → 0 as E is from its fits at ε and 2ε
    (``pair``, at one K), its σ the noise and what the same checks as E's find
    (:class:`EpsilonCheck`): the ε move of the extrapolation (fits of ``check_pools``, at
    ε, 2ε and 4ε on the rows the 4ε chain has settled on) and the half rate (``half``);
    and that error as the checks read it, ``unknown``'s."""
    scale = 1.0 / e_hat
    terms = list(zip(pair, (4.0 / 3.0, -1.0 / 3.0), strict=True))
    value = sum(w * float(f.coef[k]) for f, w in terms) * scale
    noise = combined_std(terms, k) * abs(scale)
    check = _at_one_k(check_pools, design[0], cubic, design[1])
    if not all(np.all(np.isfinite(f.coef)) for f in check):
        return Quantity(value, noise), None
    weights = list(zip(check, (4.0 / 3.0, -5.0 / 3.0, 1.0 / 3.0), strict=True))
    moved = sum(w * float(f.coef[k]) for f, w in weights) * scale
    half_moved = None
    if half is not None:
        fine, rough = (float(f.coef[k]) for f in half)
        half_moved = (4.0 * fine - rough) / 3.0 * scale - value
    found = EpsilonCheck(moved, combined_std(weights, k) * abs(scale), half_moved)
    allowance = found.signed_systematic
    return (Quantity(value, math.hypot(noise, allowance)),
            CheckedError(unknown, found.error, allowance))  # fmt: skip


def _epsilon_check(pools: Sequence[Pool], clock: bool, cubic: bool,
                   constant: bool) -> EpsilonCheck | None:  # fmt: skip
    """The extrapolated E at ε against the one at 2ε (of fits at ε, 2ε and 4ε on the
    same rows, ``pools``): the move (4 E_ε − 5 E_2ε + E_4ε) / 3 and its noise."""
    fits = [_fit(pool, clock, cubic, constant)[0] for pool in pools]
    if not all(np.all(np.isfinite(f.coef)) for f in fits):
        return None
    weights = (4.0 / 3.0, -5.0 / 3.0, 1.0 / 3.0)
    moved = float(sum(w * f.coef[0] for w, f in zip(weights, fits, strict=True)))
    return EpsilonCheck(moved, combined_std(list(zip(fits, weights, strict=True))))
