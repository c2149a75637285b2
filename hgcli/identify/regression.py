"""Whole-log least squares on the motor-side relation, consistently filtered.

Motor side of the reduced model (docs/math.md §1), per joint:

    J θ̈ + b θ̇ + f sgn(θ̇) = u + E q_e.

Every term goes through the same low-pass G(s) of the third-order chain (paper
§4 eq. (25); docs/math.md §4, "consistent filtering"): the acceleration as the
chain's top state ``s²G θ``, the velocity as ``s G θ``, and ``G u``, ``G q_e`` and
``G sgn(θ̂̇)``. Because G is linear and time-invariant the filtered relation

    J s²Gθ + b sGθ + f G sgn(θ̂̇) = G u + E G q_e

holds exactly (up to the friction nonlinearity), whatever ε; pairing the chain's
lagged, attenuated acceleration with raw u and q_e (the *naive* regression) does
not, and biases E by tens of percent at practical ε. Unknowns per joint are
``(E, b, f)`` and also J when the robot file leaves it out. The covariance is
autocorrelation-consistent (:mod:`hgcli.identify.covariance`).

The torque delay τ_d enters as u(t − τ_d) ≈ u − τ_d u̇, the column −sG u. It carries
the logged torque's noise as the target does, so the fits are instrumental-variables
ones: the delay's column is paired with the torque rate the encoders predict,
J s³Gθ + b s²Gθ + f sG sgn − E sG q_e (:meth:`JointPool.instrumented`).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, fields, replace

import numpy as np

from hgcli.identify.catalog import (
    OUTSIDE,
    SPRING_COLUMNS,
    Corners,
    SpringShape,
    SpringSignals,
    catalog_unknowns,
    descend,
    placeable,
    search_corners,
    segment_moves,
    spring_signals,
    unreached,
)
from hgcli.identify.columns import Key, Shape
from hgcli.identify.covariance import Fit, at_one_k, combined_std
from hgcli.identify.friction import coulomb_law, unsmoothed_velocity
from hgcli.identify.moments import ColumnFn, Pool
from hgcli.identify.offset import DeflectionOffsets, detected, pull
from hgcli.identify.result import (
    EpsilonCheck,
    Evidence,
    Excitation,
    JointEstimate,
    NuisanceMove,
    given,
)
from hgcli.identify.settings import ExcitationLimits, Method, Spring
from hgcli.identify.spring_curve import SpringCurve, fitted_law, measured_curve
from hgcli.identify.unknowns import Quantity, Unknown
from hgcli.observer.chain import Chain, Realization
from hgcli.observer.epsilon import noise_level
from hgcli.observer.modes import Hold
from hgcli.signals import FloatArray, JointSignals
from hgcli.util.threads import mapped


@dataclass(frozen=True)
class MotorSideTerms:
    """The filtered terms of the motor-side relation, (T, N) each, boundary trimmed."""

    motor_angle: FloatArray  # G θ [rad]
    acceleration: FloatArray  # s²G θ [rad/s²]
    velocity: FloatArray  # sG θ [rad/s]
    coulomb_sign: FloatArray  # G sgn(θ̂̇) or G tanh(θ̂̇ / v): :func:`coulomb_law`
    torque: FloatArray  # G u [N·m]
    deflection: FloatArray  # G q_e [rad]
    torque_rate: FloatArray  # sG u [N·m/s]: the delay's regressor
    deflection_rate: FloatArray  # sG q_e [rad/s]: the clock offset's regressor
    deflection_cubed: FloatArray  # G q_e³ [rad³]: the cubic spring's regressor
    lengths: tuple[int, ...] | None = None  # rows of each segment stacked (None: one)
    coulomb_velocity: tuple[float, ...] | None = None  # per joint v_f [rad/s] (None: sgn)

    def _like(self, arrays: Mapping[str, FloatArray], **changes: object) -> MotorSideTerms:
        """Terms of ``arrays`` with this one's segment lengths and friction law."""
        meta = {"lengths": self.lengths, "coulomb_velocity": self.coulomb_velocity}
        return MotorSideTerms(**arrays, **{**meta, **changes})  # type: ignore[arg-type]

    @staticmethod
    def concatenate(parts: Sequence[MotorSideTerms]) -> MotorSideTerms:
        """The terms of several segments, one after the other (a shift in time stays
        within each: :meth:`clock_shifted`, the torque delay's columns)."""
        lengths = tuple(n for p in parts for n in p.segment_lengths())
        arrays = {name: np.concatenate([getattr(p, name) for p in parts]) for name in TERM_ARRAYS}
        return parts[0]._like(arrays, lengths=lengths)

    def rows(self, which: slice) -> MotorSideTerms:
        """The rows ``which`` (within one segment) as terms of one segment."""
        return self._like({name: getattr(self, name)[which] for name in TERM_ARRAYS}, lengths=None)

    def segment_lengths(self) -> tuple[int, ...]:
        """Rows of each stacked segment (one segment: all rows)."""
        return self.lengths or (self.deflection.shape[0],)

    def joint(self, i: int) -> MotorSideTerms:
        """Joint ``i``'s terms alone, (T, 1) each."""
        arrays = {name: getattr(self, name)[:, i : i + 1] for name in TERM_ARRAYS}
        v = self.coulomb_velocity
        return self._like(arrays, coulomb_velocity=None if v is None else v[i : i + 1])

    def transition(self, i: int) -> float:
        """Joint ``i``'s Coulomb transition velocity v_f [rad/s] (0: the sign)."""
        return 0.0 if self.coulomb_velocity is None else self.coulomb_velocity[i]

    def clock_shifted(self, offset_s: float, step_s: float) -> MotorSideTerms:
        """The terms of the instants the link topic shows when its clock is ``offset_s`` ahead.

        At grid time t the link angle is q(t − δ) while θ and u are of t; taking θ and u
        at t − δ too (shifting the smooth filtered signals) and the deflection as
        G q_e + Gθ − Gθ(t − δ) makes every term of the relation refer to t − δ. The
        cubic term is corrected to first order (3 (Gq_e)² Δ, Δ the deflection change).
        """

        lengths = self.segment_lengths()

        def late(x: FloatArray) -> FloatArray:
            return np.column_stack([
                _each_segment(x[:, k], lengths, lambda v: _shifted(v, offset_s, step_s))
                for k in range(x.shape[1])
            ])  # fmt: skip

        change = self.motor_angle - late(self.motor_angle)
        return self._like({
            "motor_angle": late(self.motor_angle),
            "acceleration": late(self.acceleration),
            "velocity": late(self.velocity),
            "coulomb_sign": late(self.coulomb_sign),
            "torque": late(self.torque),
            "deflection": self.deflection + change,
            "torque_rate": late(self.torque_rate),
            "deflection_rate": self.deflection_rate + self.velocity - late(self.velocity),
            "deflection_cubed": self.deflection_cubed + 3.0 * self.deflection**2 * change,
        })  # fmt: skip


TERM_ARRAYS = tuple(
    f.name for f in fields(MotorSideTerms)
    if f.name not in ("lengths", "coulomb_velocity")
)  # fmt: skip


def _each_segment(
    values: FloatArray, lengths: Sequence[int], change: Callable[[FloatArray], FloatArray]
) -> FloatArray:
    """``change`` applied to each segment's rows of ``values`` on its own (a shift in
    time must not carry one segment's samples into the next, across a gap)."""
    if len(lengths) == 1:
        return change(values)
    cuts = np.cumsum(lengths)[:-1]
    return np.concatenate([change(part) for part in np.split(values, cuts)])


def filtered_terms(
    signals: JointSignals,
    chain: Chain,
    torque_hold: Hold,
    trim: int,
    coulomb_velocity: float | Sequence[float] = 0.0,
) -> MotorSideTerms:
    """Pass every signal of the relation through the same filter bank ``s^j G``; the
    Coulomb friction's shape by :func:`coulomb_law` with ``coulomb_velocity`` [rad/s]
    (one for every joint, or one each)."""
    transitions = np.broadcast_to(np.asarray(coulomb_velocity, dtype=float), (len(signals.names),))
    bank = replace(chain, hold=Hold.FOH, realization=Realization.FILTER)
    torque_bank = replace(chain, hold=torque_hold, realization=Realization.FILTER)
    motor = bank(signals.motor_rad)
    friction = coulomb_law(unsmoothed_velocity(motor, chain), transitions)
    keep = slice(trim, signals.samples - trim)
    torque = torque_bank(signals.motor_torque(), 3 if torque_hold is Hold.ZOH else 2)
    deflection = bank(signals.deflection_rad, 2)
    cubed = deflection_cubed(signals, chain, trim)
    return MotorSideTerms(
        motor_angle=motor[0][keep],
        acceleration=motor[2][keep],
        velocity=motor[1][keep],
        coulomb_sign=bank(friction, 1)[0][keep],
        torque=_torque(torque, chain.step_s, torque_hold)[keep],
        deflection=deflection[0][keep],
        torque_rate=torque[1][keep],
        deflection_rate=deflection[1][keep],
        deflection_cubed=cubed,
        coulomb_velocity=tuple(float(v) for v in transitions),
    )


def deflection_cubed(signals: JointSignals, chain: Chain, trim: int) -> FloatArray:
    """G q_e³ [rad³], boundary trimmed: the cubic spring's regressor."""
    bank = replace(chain, hold=Hold.FOH, realization=Realization.FILTER)
    return np.asarray(bank(signals.deflection_rad**3, 1)[0][trim : signals.samples - trim])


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
        motor_angle=motor[0][keep],
        acceleration=motor[2][keep],
        velocity=motor[1][keep],
        coulomb_sign=np.sign(motor[1][keep]),
        torque=signals.motor_torque()[keep],
        deflection=signals.deflection_rad[keep],
        torque_rate=observer(signals.motor_torque())[1][keep],
        deflection_rate=observer(signals.deflection_rad)[1][keep],
        deflection_cubed=signals.deflection_rad[keep] ** 3,
    )


@dataclass(frozen=True)
class FitOptions:
    """Which optional unknowns the motor-side fit carries."""

    spring: Spring = Spring.LINEAR  # CUBIC: k3 q_e³; CATALOG: the segments' columns
    constant: bool = False  # κ = E c + o for every joint (with a URDF: the torque offset)
    free_inertia: bool = False  # J fitted even when the robot file gives it (scale check)
    check_linearity: bool = True  # a linear fit warns when a cubic term is significant

    @property
    def cubic(self) -> bool:
        return self.spring is Spring.CUBIC

    @property
    def catalog(self) -> bool:
        return self.spring is Spring.CATALOG


# The pool of one joint's fits (hgcli.identify.moments): its columns, by the terms they are.
POOL_COLUMNS = ("deflection", "velocity", "coulomb_sign", "acceleration", "deflection_cubed",
                "deflection_rate")  # fmt: skip
REGRESSORS: dict[Key, tuple[str, float]] = {  # a fit's column -> (pool column, sign);
    # the delay's is −sG u at the delay, the offset step's −G K(q_e) (JointPool.design)
    Unknown.STIFFNESS: ("deflection", 1.0), Unknown.VISCOUS_FRICTION: ("velocity", -1.0),
    Unknown.COULOMB_FRICTION: ("coulomb_sign", -1.0),
    Unknown.ROTOR_INERTIA: ("acceleration", -1.0),
    Unknown.CUBIC_STIFFNESS: ("deflection_cubed", 1.0), Unknown.DEFLECTION_OFFSET: ("ones", -1.0),
    Unknown.LINK_CLOCK_OFFSET: ("deflection_rate", 1.0),
    # the catalog spring (SpringPart): K1 − K3, K2 − K3, the corners' steps, Fh, its rate
    Shape.SEGMENT1: ("segment1", 1.0), Shape.SEGMENT2: ("segment2", 1.0),
    Shape.CORNER1: ("corner1", 1.0), Shape.CORNER2: ("corner2", 1.0),
    Unknown.HYSTERESIS_TORQUE: ("hysteresis", 1.0), Shape.HYSTERESIS_STEP: ("hysteresis_step", 1.0),
}  # fmt: skip
RATES = {"jerk": "acceleration", "coulomb_rate": "coulomb_sign"}  # pool column -> d/dt of term
DERIVATIVES = {  # pool column -> the pool column of its rate (the delay's instrument)
    "acceleration": "jerk", "velocity": "acceleration", "coulomb_sign": "coulomb_rate",
    "deflection": "deflection_rate",
}  # fmt: skip
CATALOG_COLUMNS: tuple[Key, ...] = (Shape.SEGMENT1, Shape.SEGMENT2, Unknown.HYSTERESIS_TORQUE,
                                    Shape.CORNER1, Shape.CORNER2, Shape.OFFSET_STEP,
                                    Shape.HYSTERESIS_STEP)  # fmt: skip
CHECKED_NUISANCES: dict[Key, Unknown] = {  # a fit's column -> the unknown whose σ its ε
    # check widens (the constant's as c = κ / E)
    **{u: u for u in (Unknown.VISCOUS_FRICTION, Unknown.COULOMB_FRICTION, Unknown.ROTOR_INERTIA,
                      Unknown.CUBIC_STIFFNESS, Unknown.DEFLECTION_OFFSET, Unknown.TORQUE_DELAY,
                      Unknown.HYSTERESIS_TORQUE)},
    Shape.OFFSET_STEP: Unknown.DEFLECTION_OFFSET,
}  # fmt: skip


class JointPool:
    """One joint's filtered terms as a pool of columns with their sufficient statistics:
    every fit of the joint (delay passes, clock and offset trials, J free, the cubic
    trial, every method's options) reads them, in O(columns²) per fit.

    The torque delay enters as G u and sG u shifted by whole samples: a delay of
    (m + a) steps is the cubic interpolation of the shifts by m − 1 … m + 2 (ends held,
    :func:`fractional_shifts`), which is :func:`_shifted` exactly, so each whole-sample
    shift is added to the pool once and any delay between is a combination of its columns.
    """

    def __init__(
        self, terms: MotorSideTerms, i: int, step_s: float, spring: SpringPart | None = None
    ) -> None:
        self.terms, self.i, self.step_s, self.spring = terms, i, step_s, spring
        rows = terms.deflection.shape[0]

        def view(name: str) -> ColumnFn:
            return lambda: np.asarray(getattr(terms, name)[:, i])

        def rate(name: str) -> ColumnFn:
            # (of ``terms``, not of ``self``: a column that held the pool would make a cycle
            # that kept every joint's terms alive until the collector ran, 1.9 GB against
            # 1.0 GB on a 10-minute 7-joint log)
            return lambda: _rate(np.asarray(getattr(terms, name)[:, i]),
                                 terms.segment_lengths(), step_s)  # fmt: skip

        columns = {name: view(name) for name in POOL_COLUMNS}
        columns["ones"] = lambda: np.ones(rows)
        columns.update({name: rate(term) for name, term in RATES.items()})
        if spring is not None:
            made = spring.columns()
            columns.update({name: functools.partial(made.__getitem__, name) for name in made})
            k3, d1, d2 = spring.shape.tangent
            if k3 > 0:
                columns[CLOCK_RATE] = functools.partial(_clock_rate, terms, i, made, k3, d1, d2)
        self.pool = Pool(rows, step_s, columns)

    def clock_shifted(self, offset_s: float) -> JointPool:
        """The pool of the joint's terms taken ``offset_s`` earlier
        (:meth:`MotorSideTerms.clock_shifted`), the catalog's columns with them."""
        spring = None if self.spring is None else self.spring.later(offset_s)
        terms = self.terms.joint(self.i).clock_shifted(offset_s, self.step_s)
        return JointPool(terms, 0, self.step_s, spring)

    @property
    def deflection(self) -> FloatArray:
        return np.asarray(self.terms.deflection[:, self.i])

    def _torque(self, delay_s: float) -> tuple[FloatArray, FloatArray]:
        """Pool vectors of G u and sG u delayed by ``delay_s``."""
        shifts = fractional_shifts(delay_s / self.step_s)
        torque, rate = self.terms.torque[:, self.i], self.terms.torque_rate[:, self.i]
        lengths = self.terms.segment_lengths()
        columns: dict[str, ColumnFn] = {}
        for m, _ in shifts:
            lag = functools.partial(_lagged, m=m)
            columns[f"torque@{m}"] = functools.partial(_each_segment, torque, lengths, lag)
            columns[f"torque_rate@{m}"] = functools.partial(_each_segment, rate, lengths, lag)
        self.pool.add(columns)
        u = sum(w * self.pool.unit(f"torque@{m}") for m, w in shifts)
        du = sum(w * self.pool.unit(f"torque_rate@{m}") for m, w in shifts)
        return np.asarray(u), np.asarray(du)

    def torque(self, delay_s: float) -> FloatArray:
        """G u(t − ``delay_s``) [N·m], (T,)."""
        return self.pool.column(self._torque(delay_s)[0])

    def design(
        self, names: Sequence[Key], known_inertia: float, delay_s: float
    ) -> tuple[FloatArray, FloatArray]:
        """(A, c): the regressors named ``names`` and the target J s²Gθ − G u(t − τ_d) as
        combinations of the pool's columns."""
        torque, rate = self._torque(delay_s)
        target = known_inertia * self.pool.unit("acceleration") - torque
        columns = []
        for name in names:
            if name is Unknown.TORQUE_DELAY:
                columns.append(-rate)
            elif name is Shape.OFFSET_STEP:
                columns.append(-self._tangent())
            elif name is Unknown.LINK_CLOCK_OFFSET and CLOCK_RATE in self.pool.index:
                columns.append(self.pool.unit(CLOCK_RATE))
            else:
                column, sign = REGRESSORS[name]
                columns.append(sign * self.pool.unit(column))
        return np.column_stack(columns), target

    def instrumented(
        self, names: Sequence[Key], known_inertia: float, delay_s: float
    ) -> tuple[FloatArray, FloatArray, FloatArray] | None:
        """(A, c, B): :meth:`design` and its instruments, each column its own but the
        delay's, whose instrument is the torque rate the motion predicts; None where the
        columns are not finite.

        The delay's column −sG u(t − τ_d) carries the logged torque's noise, and so does
        the target: least squares reads the noise's own rate as information on τ_d (its
        Gram entry Σ (sG n)², which a shift of pure noise never changes), so the delay's σ
        was too small and its passes fell short where the torque is mostly noise in the
        pass band (a 3-link arm's distal joint: delay RMS z 1.9). The relation predicts
        G u = J s²Gθ + b sGθ + f G sgn − E G q_e − … from the encoders alone (coefficients
        by a least-squares solve of this design); the rate of that prediction is the
        delay's instrument: free of the torque's noise, and near the column's own signal
        part, so the instrumental-variables fit keeps the column's information on τ_d and
        none of the noise's. Terms without a rate here (the cubic, catalog and clock
        columns) are left out of the prediction: the instrument stays valid, a little
        less efficient.
        """
        a, c = self.design(names, known_inertia, delay_s)
        if not self.pool.finite(a, c):
            return None
        coef = self.pool.solve(a, c)
        rate = known_inertia * self.pool.unit("jerk")
        for k, name in enumerate(names):
            column, sign = REGRESSORS.get(name, ("", 0.0))
            derivative = DERIVATIVES.get(column)
            if derivative is not None and np.isfinite(coef[k]):
                rate = rate - coef[k] * sign * self.pool.unit(derivative)
        b = a.copy()
        b[:, list(names).index(Unknown.TORQUE_DELAY)] = -rate
        return a, c, b

    def _tangent(self) -> FloatArray:
        """G K(q_e) as a pool vector: the catalog spring's tangent stiffness at each
        deflection [N·m/rad], by the shape's last stiffnesses, which a step Δ of the
        deflection's zero moves the spring torque by (−K Δ to first order)."""
        if self.spring is None:
            raise ValueError("the offset's step needs the catalog spring's columns")
        k3, d1, d2 = self.spring.shape.tangent
        unit = self.pool.unit
        return np.asarray(k3 * unit("ones") + d1 * unit("share1") + d2 * unit("share2"))


CLOCK_RATE = "clock_rate"  # the catalog spring's clock column (:func:`_clock_rate`)


def _clock_rate(
    terms: MotorSideTerms, i: int, made: dict[str, FloatArray], k3: float, d1: float, d2: float
) -> FloatArray:
    """The clock column of a catalog spring: r sG q_e + (r − 1) sGθ with r = K(q_e) / K3.

    A link clock δ ahead makes the measured deflection q_e − δ q̇ (q_e = q − θ, so
    q̇ = θ̇ + q̇_e) and moves the spring torque by K(q_e) δ q̇ = K3 δ [sGθ + r sG q_e +
    (r − 1) sGθ]: the first part the viscous column takes (b' = b − K3 δ, as for a
    linear spring, where r = 1 and this column is the deflection rate), the rest this
    column with coefficient K3 δ. r is the shape's tangent at the filtered shares (its
    product with the rates taken of the filtered signals: a second-order inconsistency,
    in a column whose coefficient is the clock's)."""
    ratio = 1.0 + (d1 * made["share1"] + d2 * made["share2"]) / k3
    rate, velocity = terms.deflection_rate[:, i], terms.velocity[:, i]
    return np.asarray(ratio * rate + (ratio - 1.0) * velocity)


@dataclass(frozen=True)
class SpringPart:
    """Where a joint pool's catalog columns come from: the shape, and the motor side's
    source at a clock shift [s], through ``chain`` and ``trim`` (None, 0: the source's)."""

    shape: SpringShape
    source: MotorSideSource
    i: int
    clock_s: float = 0.0
    chain: Chain | None = None
    trim: int = 0

    def columns(self) -> dict[str, FloatArray]:
        signals = self.source.spring_signals(
            self.i, self.shape.offset_rad, self.clock_s, self.chain, self.trim
        )
        return signals.columns(SPRING_COLUMNS, self.shape.corners, self.shape.hysteresis_velocity)

    def later(self, offset_s: float) -> SpringPart:
        """The same columns of the terms taken ``offset_s`` earlier."""
        return replace(self, clock_s=self.clock_s + offset_s)


@dataclass(frozen=True)
class JointFit:
    """One joint's fit: the least squares, the refined delay [s], the design and columns."""

    fit: Fit
    delay_s: float
    design: tuple[FloatArray, FloatArray]  # (A, c) over its pool
    columns: dict[Key, int]  # unknown -> column of fit.coef
    instruments: FloatArray | None = None  # B over its pool (JointPool.instrumented)
    clock_shift_s: float = 0.0  # the motor-side terms were taken this much earlier

    def refit(self, pool: JointPool, residual: bool = False, frequencies: int = 0) -> Fit:
        """The same fit again (from the pool it came from), with its residual samples
        formed or at ``frequencies``."""
        return pool.pool.fit(*self.design, residual, frequencies, self.instruments)

    def with_residual(self, pool: JointPool) -> JointFit:
        """The same fit with its residual samples formed (from the pool it came from)."""
        return replace(self, fit=self.refit(pool, residual=True))

    def coef(self, name: Key) -> float | None:
        index = self.columns.get(name)
        return None if index is None else float(self.fit.coef[index])

    def std(self, name: Key) -> float | None:
        index = self.columns.get(name)
        return None if index is None else float(self.fit.std[index])


CLOCK_SIGNIFICANCE = 3.0  # |Eδ| / σ above which the clock offset is applied
MAX_CLOCK_SHIFT_S = 0.01  # larger first-order offsets are not re-sampled by
DELAY_PASSES = 2
NONLINEAR_SPRING = "the residual shows a nonlinear spring"  # how the warning begins
NONLINEARITY_SIGNIFICANCE = 5.0  # |k3| / σ above which a linear fit warns
NONLINEARITY_MIN_STIFFENING = 0.02  # ... and the spring stiffens by this much at the largest q_e


def regress(
    terms: MotorSideTerms,
    names: Sequence[str],
    rotor_inertia: Sequence[float | None],
    deflection_noise: FloatArray,
    limits: ExcitationLimits,
    step_s: float,
    options: FitOptions = FitOptions(),
    offsets: DeflectionOffsets | None = None,
    correlation_lag: int = 0,
) -> tuple[JointEstimate, ...]:
    """Per joint least squares of the filtered relation; columns (E, b', f[, J, k3], κ, τ_d, c).

    The constant κ = E c + o [N·m] takes a deflection zero offset c (encoders not zeroed
    together: the measured q_e is the true one plus c, so E q_e,m = E q_e + E c) and a
    torque offset o, which the motor side alone cannot tell apart. It is a column for
    every joint with ``options.constant``, else where ``offsets`` (the first estimate,
    :func:`preliminary_offset`) detected one (:mod:`hgcli.identify.offset`); c = κ / E
    is reported on top of the offset the terms were already corrected by. Where it was
    not applied, c is the same fit's with the constant, and E's σ is widened by how
    far that fit's E is from the headline's (:mod:`hgcli.identify.offset`).
    ``correlation_lag`` [rows] is where the residual's whiteness is read
    (:class:`~hgcli.identify.result.Evidence`).

    The torque delay τ_d enters linearly to first order, u(t − τ_d) ≈ u − τ_d u̇, so its
    regressor is −sG u; the fit is then repeated with G u shifted by the estimate, which
    removes the second-order term (two passes reach 1e-6 s on simulated delays).

    A clock offset δ of the link topic (its stamps minus the motor topic's for one
    instant) makes the measured deflection q_e − δ q̇ = q_e − δ (θ̇ + q̇_e); the relation
    then reads ... = u + E q_e,m + Eδ θ̇ + Eδ q̇_e,m, so the column sG q_e carries
    c = Eδ (δ = c/E, first order; the second-order term is below 1e-3 of E at 1.5 ms)
    and the viscous column b' = b − Eδ, corrected back after the fit. The offset is
    applied only when c is 3σ from zero: the motor-side terms are then re-taken δ̂
    earlier (:meth:`MotorSideTerms.clock_shifted`) and refitted, the column keeping the
    rest (the first-order model alone left E biased by several σ at 2 ms). Otherwise the
    joint is refitted without the column (b and δ share the θ̇ direction, so a free δ
    costs b its precision) and δ is reported with its σ as not detected.

    With ``options.cubic`` the spring torque is k1 q_e + k3 q_e³ (column G q_e³; E = k1).
    Without it, a significant k3 in a trial fit is reported as a warning.
    """
    detected = np.zeros(len(names), dtype=bool) if offsets is None else offsets.detected
    return tuple(
        _each(_Joint(JointPool(terms, i, step_s), name, rotor_inertia[i],
                     float(deflection_noise[i]), limits, offsets, correlation_lag),
              [options], bool(detected[i]))[0]
        for i, name in enumerate(names)
    )  # fmt: skip


@dataclass(frozen=True)
class _Joint:
    """What every fit of one joint shares."""

    pool: JointPool  # its terms (column ``pool.i``; ``offsets`` are indexed alike)
    name: str
    known_j: float | None
    deflection_noise: float  # [rad]
    limits: ExcitationLimits
    offsets: DeflectionOffsets | None
    correlation_lag: int
    clock_shift_s: float | None = None  # known clock: the pool's terms taken this much earlier
    # the linearity check's harmonic-drive trial (made once for every option set)
    drive: DriveCheck | None = None


def _each(
    joint: _Joint, option_sets: Sequence[FitOptions], offset_detected: bool
) -> list[JointEstimate]:
    """The joint's estimate with each option set, its columns made once for all."""
    pool = joint.pool
    with pool.pool.kept():
        return [
            _regress_joint(joint, pool,
                           replace(options, constant=options.constant or offset_detected))
            for options in option_sets
        ]  # fmt: skip


def _regress_joint(context: _Joint, pool: JointPool, options: FitOptions) -> JointEstimate:
    """The joint's estimate with ``options`` (:func:`regress`)."""
    i, name, known_j = pool.i, context.name, context.known_j
    limits, offsets = context.limits, context.offsets
    known = context.clock_shift_s
    # A clock offset known from the link side (σ of µs) is held: a clock column here
    # would share the θ̇ direction with the delay and soak up its error (σ of 0.2 ms).
    joint = _fit_joint(pool, known_j, options, clock=known is None)
    if joint is not None and known is not None:
        joint = replace(joint, clock_shift_s=known)
    clock_fit = joint
    shift = None if known is not None else _clock_offset(joint)
    used = pool  # the terms of the final fit
    applied = False  # the clock offset re-taken and kept
    if joint is not None and shift is not None:
        # Re-take the motor-side terms δ̂ earlier and refit: the column keeps the rest.
        shifted = pool.clock_shifted(shift)
        refit = _fit_joint(shifted, known_j, options, True, joint.delay_s, 1)
        if refit is not None:
            clock_fit = replace(refit, clock_shift_s=shift)
            # Kept only where the refined offset is still significant: the first-order
            # one can overshoot (−0.95 ms detected, −0.41 ± 0.29 ms once re-taken, b
            # 0.13 for 0.5 N·m·s/rad on a log without any).
            applied = _clock_significant(clock_fit, shift)
            if applied:
                joint, used = clock_fit, shifted
    # The column stays where the offset was applied, or is significant but too large to
    # re-take (then only its first-order correction is applied).
    if (
        joint is not None
        and known is None
        and not (applied or (shift is None and _clock_significant(joint)))
    ):
        # No clock offset to speak of: fit without its column, which otherwise costs
        # the viscous friction its precision (b and δ share the θ̇ direction). Its delay
        # afresh, not from the clock trial's: where the motor's inertial torque is small
        # beside the spring's, the delay's and the clock's columns are nearly one and the
        # trial's delay can be tens of ms out (its σ says so), too far for one pass.
        joint = _fit_joint(pool, known_j, options, False)
        joint = joint if joint is None else replace(joint, clock_shift_s=0.0)
    condition = joint.fit.condition if joint is not None else float("inf")
    excitation = Excitation.of(pool.deflection, context.deflection_noise, condition)
    e_hat = joint.coef(Unknown.STIFFNESS) if joint is not None else None
    reason = _refusal(excitation, joint, limits, float("nan") if e_hat is None else e_hat)
    if joint is None or clock_fit is None or reason is not None:
        return JointEstimate.refused(
            name, Method.REGRESSION, excitation, reason or "no finite data", known_j
        )
    prior = None if offsets is None else _prior(offsets, i)
    spread = 0.0
    if prior is not None and not options.constant:
        # The offset was not applied: the same fit with its constant, whose E the
        # headline σ must cover too (a stiff joint's E hangs on its mean deflection).
        clock = Unknown.LINK_CLOCK_OFFSET in joint.columns
        with_offset = _fit_joint(used, known_j, replace(options, constant=True), clock,
                                 joint.delay_s, 1)  # fmt: skip
        if with_offset is not None and (e_with := with_offset.coef(Unknown.STIFFNESS)):
            spread = _offset_allowance(used, joint, with_offset)
            kappa, kappa_std = (
                with_offset.coef(Unknown.DEFLECTION_OFFSET),
                with_offset.std(Unknown.DEFLECTION_OFFSET),
            )
            if kappa is not None and kappa_std is not None:
                prior = (prior[0], Quantity(kappa / e_with, kappa_std / abs(e_with)))
    joint = joint.with_residual(used)
    evidence = Evidence.of(
        joint.fit, e_hat or 0.0, excitation.deflection_std_rad, context.correlation_lag
    )
    estimate = _estimate(name, joint, clock_fit, excitation, known_j, prior, evidence, spread,
                         None if used.spring is None else used.spring.shape)  # fmt: skip
    transition = Quantity(pool.terms.transition(pool.i))  # a choice of model: no σ
    estimate = estimate.updated({Unknown.COULOMB_VELOCITY: transition})
    if options.check_linearity and options.spring is Spring.LINEAR and estimate.identified:
        estimate = _check_linearity(estimate, pool, known_j, options, context.drive)
    return estimate


def _offset_allowance(pool: JointPool, a: JointFit, b: JointFit) -> float:
    """What an unapplied offset adds to E's σ [N·m/rad] (:func:`~hgcli.identify.offset.pull`)
    from fits ``a`` without and ``b`` with its constant, at one K so their scores combine
    (:func:`~hgcli.identify.covariance.combined_std`)."""
    one, two = at_one_k((a.fit, b.fit), lambda k: (
        a.refit(pool, frequencies=k), b.refit(pool, frequencies=k)
    ))  # fmt: skip
    i, j = a.columns[Unknown.STIFFNESS], b.columns[Unknown.STIFFNESS]
    noise = combined_std([(one, 1.0), (two, -1.0)], i) if i == j else float("inf")
    return pull(float(one.coef[i] - two.coef[j]), noise)


def _clock_significant(joint: JointFit, shift_s: float = 0.0) -> bool:
    """Whether the clock offset, ``shift_s`` [s] the terms were taken earlier plus the
    column's c/E, is :data:`CLOCK_SIGNIFICANCE` σ from zero."""
    k = joint.columns[Unknown.LINK_CLOCK_OFFSET]
    c, c_std = float(joint.fit.coef[k]), float(joint.fit.std[k])
    total = c + shift_s * (joint.coef(Unknown.STIFFNESS) or 0.0)  # E δ [N·m·s/rad]
    return bool(abs(total) >= CLOCK_SIGNIFICANCE * c_std)


def _clock_offset(joint: JointFit | None) -> float | None:
    """The first-order clock offset δ̂ = c/E [s] to re-take the terms by, or None.

    None when not significant, or when larger than MAX_CLOCK_SHIFT_S: the column then
    soaks up a model mismatch rather than a clock offset (seen on inconsistently
    filtered terms), and only its first-order correction is applied.
    """
    if joint is None or not _clock_significant(joint):
        return None
    stiffness = joint.coef(Unknown.STIFFNESS) or 0.0
    shift = (
        (joint.coef(Unknown.LINK_CLOCK_OFFSET) or 0.0) / stiffness
        if stiffness > 0
        else float("inf")
    )
    return shift if abs(shift) <= MAX_CLOCK_SHIFT_S else None


def _fit_joint(
    pool: JointPool,
    known_j: float | None,
    options: FitOptions,
    clock: bool,
    delay_s: float = 0.0,
    passes: int = DELAY_PASSES,
) -> JointFit | None:
    """The joint's fit, the torque delay refined from ``delay_s`` over ``passes``.

    Not iterated to convergence: where the torque is mostly noise in the pass band (a
    7-joint arm's distal joint, E = 50 N·m/rad) least squares' own minimum lay ms away
    from the true delay, and converged Gauss-Newton found it (−2.5 ms at 12σ on a log
    without any; delay RMS z 2.8 over 56 intervals, 1.35 with two passes). With the
    delay's instrument (:meth:`JointPool.instrumented`) four passes still gave the motor
    side's delay an RMS z of 2.19 against 1.08 with two (112 intervals, 7-link logs with
    1 % torque noise): where the delay is barely determined the steps wander. Two passes
    reach 1e-6 s where the delay is well determined.

    The relation J s²Gθ + b sGθ + f G sgn = G u + E G q_e (+ k3 G q_e³), with a known J
    moved to the target ``J s²Gθ − G u`` and the optional unknowns as further columns.
    Passes before the last only move the delay (plain least squares, no covariance).
    None when the terms are not finite.
    """
    names, inertia = _columns(known_j, options, clock)
    columns = {name: k for k, name in enumerate(names)}
    delay = delay_s
    for _ in range(passes - 1):
        design = pool.instrumented(names, inertia, delay)
        if design is None:
            return None
        step = float(pool.pool.solve(*design)[columns[Unknown.TORQUE_DELAY]])
        if not np.isfinite(step):
            break
        delay += step
    design = pool.instrumented(names, inertia, delay)
    if design is None:
        return None
    a, c, b = design
    joint = JointFit(pool.pool.fit(a, c, instruments=b), delay, (a, c), columns, b)
    return replace(joint, delay_s=delay + (joint.coef(Unknown.TORQUE_DELAY) or 0.0))


def _columns(
    known_j: float | None, options: FitOptions, clock: bool, steps: bool = True
) -> tuple[list[Key], float]:
    """A joint fit's columns, and the J moved to its target (0 where J is a column); the
    catalog spring's with its corners' and offset's steps unless not ``steps``."""
    fit_j = known_j is None or options.free_inertia
    names: list[Key] = [Unknown.STIFFNESS, Unknown.VISCOUS_FRICTION, Unknown.COULOMB_FRICTION]
    names += [Unknown.ROTOR_INERTIA] * fit_j + [Unknown.CUBIC_STIFFNESS] * options.cubic
    if options.catalog:
        names += list(CATALOG_COLUMNS if steps else CATALOG_COLUMNS[:3])
    names += (
        [Unknown.DEFLECTION_OFFSET] * options.constant
        + [Unknown.TORQUE_DELAY]
        + [Unknown.LINK_CLOCK_OFFSET] * clock
    )
    return names, 0.0 if fit_j else known_j or 0.0


def preliminary_offset(
    pool: JointPool, known_j: float | None, cubic: bool = False
) -> tuple[float, float]:
    """The joint's c = κ / E [rad] and its σ from a fit of (E, κ, b, f[, J][, k3]): the
    first estimate of the deflection offset, which decides where it is applied
    (:mod:`hgcli.identify.offset`). (0, NaN) where the fit finds no E > 0.

    With ``cubic`` the spring's own k3 q_e³ is fitted too (its mean under a gravity load
    would otherwise pass for an offset); the offset is then removed to first order (the
    q_e² term of k3 (q_e − c)³ is left to the final fit's residual).
    """
    names = [
        Unknown.STIFFNESS,
        Unknown.DEFLECTION_OFFSET,
        Unknown.VISCOUS_FRICTION,
        Unknown.COULOMB_FRICTION,
    ]
    names += [Unknown.ROTOR_INERTIA] * (known_j is None) + [Unknown.CUBIC_STIFFNESS] * cubic
    design = pool.design(names, known_j or 0.0, 0.0)
    if not pool.pool.finite(*design):
        return 0.0, float("nan")
    fitted = pool.pool.fit(*design)
    e_hat = float(fitted.coef[0])
    if not e_hat > 0:
        return 0.0, float("nan")
    return float(fitted.coef[1] / e_hat), float(fitted.std[1] / e_hat)


@dataclass(frozen=True)
class MotorSideSource:
    """How the motor side's filtered terms are made, one joint at a time, from the
    gap-free segments (a joint's terms are 9 arrays of the log's length: all joints at
    once held 300 MB on a 10-minute 7-joint log)."""

    segments: tuple[JointSignals, ...]
    chain: Chain
    hold: Hold
    trim: int

    def joint(
        self,
        i: int,
        offset_rad: float = 0.0,
        chain: Chain | None = None,
        trim: int = 0,
        coulomb_velocity: float = 0.0,
    ) -> MotorSideTerms:
        """Joint ``i``'s terms, (T, 1) each, segments stacked; of q_e − ``offset_rad``;
        through ``chain`` and trimmed by ``trim`` where given (then of the segments
        longer than four such trims); the friction's shape by ``coulomb_velocity``."""
        chain, trim = chain or self.chain, trim or self.trim
        parts = self._parts(i, trim)
        if offset_rad:
            parts = [s.deflection_corrected(np.array([offset_rad])) for s in parts]
        # (the segments on worker threads: lfilter runs without the GIL)
        return MotorSideTerms.concatenate(
            mapped(lambda s: filtered_terms(s, chain, self.hold, trim, coulomb_velocity), parts)
        )

    def _parts(self, i: int, trim: int) -> list[JointSignals]:
        return [s.column(i) for s in self.segments if s.samples > 4 * trim]

    def spring_signals(
        self,
        i: int,
        offset_rad: float = 0.0,
        clock_s: float = 0.0,
        chain: Chain | None = None,
        trim: int = 0,
    ) -> SpringSignals:
        """Joint ``i``'s :func:`~hgcli.identify.catalog.spring_signals`, of the segments
        longer than four trims (``chain``, ``trim``: the source's where not given)."""
        trim = trim or self.trim
        return spring_signals(self._parts(i, trim), offset_rad, clock_s, chain or self.chain,
                              trim)  # fmt: skip

    def velocities(self, i: int) -> list[FloatArray]:
        """Joint ``i``'s unsmoothed motor velocity [rad/s] per segment, untrimmed (T, 1)."""
        bank = replace(self.chain, hold=Hold.FOH, realization=Realization.FILTER)
        return [unsmoothed_velocity(bank(p.motor_rad, 3), self.chain)
                for p in self._parts(i, self.trim)]  # fmt: skip

    def coulomb_columns(
        self, velocities: Sequence[FloatArray], transitions: Sequence[float]
    ) -> list[FloatArray]:
        """The friction column G tanh(θ̂̇ / v), (T,), of each ``v`` [rad/s], from a joint's
        :meth:`velocities` (made once: each column is then one filter pass)."""
        bank = replace(self.chain, hold=Hold.FOH, realization=Realization.FILTER)
        keep = slice(self.trim, -self.trim or None)

        def column(t: float) -> FloatArray:  # (the segments on worker threads, as in joint())
            return np.concatenate(mapped(lambda v: bank(coulomb_law(v, t), 1)[0][keep, 0],
                                         velocities))  # fmt: skip

        return [column(t) for t in transitions]


HYSTERESIS_VELOCITIES = (1e-3, 3e-3, 1e-2, 3e-2, 1e-1)  # × the RMS deflection rate: v_h tried
# ... and these, in turn, while the grid's widest is the best: up to the RMS rate itself,
# past which tanh is a damping. A grid ending at 0.1 of the rate could not reach a drive
# whose v_h is wider: a 1-link drive at 10 mrad/s (0.32 of its rate) was fitted 3.1
# mrad/s, Fh 13 % low, a 0.10 ms delay at 4σ; a 3-link arm's distal joint at 30 mrad/s
# 18-21 mrad/s (now 34-36; docs/harmonic-drives.md).
HYSTERESIS_WIDER = (3e-1, 1.0)
HYSTERESIS_TOLERANCE = 0.03  # of log v_h: v_h to 3 %


def search_spring(
    source: MotorSideSource,
    i: int,
    terms: MotorSideTerms,
    clock_s: float = 0.0,
) -> SpringShape:
    """Joint ``i``'s catalog spring shape: its corners, the deflection's zero and v_h.

    Profile least squares of the motor side's relation (``terms``, of the deflection as
    measured, taken ``clock_s`` earlier as the columns here are; delay linearized) with
    the spring's columns b1, b2 and the internal friction: the corners over a grid
    (:func:`search_corners`) about the zero the linear fit gives (its constant over E),
    v_h over :data:`HYSTERESIS_VELOCITIES`, then the corners and the zero c together by
    Nelder-Mead, and v_h again. The zero is a parameter of the spring's shape, not a
    constant column: a zero offset shifts the curve, and K(q_e) c is not constant where
    the stiffness changes (a Gauss-Newton step in c from 0 alone ran off to 13 mrad on a
    log with a 2 mrad offset, its first corners placed about the wrong zero). The terms
    need not be taken again for each c: in them c enters as −K3 c, a constant of the
    stiffness column (:meth:`SpringTrial._normal`).

    J is a column here even where the robot file gives it: the shape is the deflection's,
    and with J free a torque-scale error scales every coefficient alike and leaves it
    where it is. (With a logged torque 1.08 times the acting one and J held, the search
    bent the spring to take up the misfit: K1 1451 for 495 N·m/rad, no T1 placed.)"""
    names, inertia = _columns(None, FitOptions(), clock=False)
    pool = JointPool(terms, 0, source.chain.step_s)
    with pool.pool.kept():
        zero, _ = preliminary_offset(pool, None)
        a, c = pool.design(names, inertia, 0.0)
        columns = [pool.pool.column(a[:, k]) for k in range(a.shape[1])]
        target = pool.pool.column(c)
    trial = SpringTrial.of_columns(source.spring_signals(i, 0.0, clock_s), columns, target)
    return shape_of(trial, zero)


def shape_of(trial: SpringTrial, zero: float) -> SpringShape:
    """The shape whose fit of ``trial``'s relation leaves the least residual, from the
    zero ``zero`` [rad] (:func:`search_spring`, the steps after its first guess)."""
    rms = float(np.sqrt(np.mean(np.concatenate(trial.signals.rate) ** 2)))
    velocity = rms * HYSTERESIS_VELOCITIES[2] if rms > 0 else 1.0
    corners = search_corners(
        trial.signals.samples() - zero,
        functools.partial(trial.residual, velocity=velocity, offset_rad=zero),
    )
    if rms > 0:
        velocity = _hysteresis_velocity(trial, corners, zero, rms)
    corners, zero = _corners_and_zero(trial, corners, zero, velocity)
    if rms > 0:  # again at the zero found (chosen about the linear fit's, it erred 20-fold)
        velocity = _hysteresis_velocity(trial, corners, zero, rms)
    coef = trial.solve(corners, velocity, zero)
    p = trial.samples.shape[1] - 2
    tangent = (float(coef[0]), float(coef[p]), float(coef[p + 1]))
    return SpringShape(corners, zero, velocity, tangent)


ZERO_TOLERANCE = 1e-3  # of the deflection's spread: the zero's precision in the search


def _corners_and_zero(
    trial: SpringTrial, corners: Corners, zero: float, velocity: float
) -> tuple[Corners, float]:
    """The corners and the zero [rad] that leave the least residual, from ``corners`` and
    ``zero``: Nelder-Mead in (log φ1, log φ2, c / σ_q) (c in units of the deflection's
    spread, so one tolerance serves all three)."""
    deflection = trial.signals.samples()
    unit = float(np.std(deflection)) or corners.phi1_rad

    def objective(x: FloatArray) -> float:
        phi1, phi2, c = math.exp(float(x[0])), math.exp(float(x[1])), float(x[2]) * unit
        if not phi1 < phi2 or not placeable(deflection - c, Corners(phi1, phi2)):
            return OUTSIDE
        return min(trial.residual(Corners(phi1, phi2), velocity, c), OUTSIDE)

    start = np.array([math.log(corners.phi1_rad), math.log(corners.phi2_rad), zero / unit])
    x, _ = descend(objective, start, np.array([0.1, 0.1, 0.2]), ZERO_TOLERANCE,
                   trial.samples.shape[0], 400)  # fmt: skip
    if x is start:  # no run improved on it
        return corners, zero
    return Corners(math.exp(float(x[0])), math.exp(float(x[1]))), float(x[2]) * unit


def _hysteresis_velocity(trial: SpringTrial, corners: Corners, zero: float, rms: float) -> float:
    """v_h [rad/s] of the internal friction Fh tanh(q̇_e / v_h) whose fit at ``corners``
    leaves the least residual: the grid :data:`HYSTERESIS_VELOCITIES` × the RMS
    deflection rate ``rms``, refined between the best one's neighbours. The residual is
    sharp in v_h (×2.8 from the true 1 mrad/s to 3 mrad/s on a 1-link log); the grid's
    best alone left Fh 5-13 % low at 3-6σ, and the torque delay 3σ off, which takes up
    the friction's lag."""

    def residual(v: float) -> float:
        return trial.residual(corners, v, zero)

    grid = [rms * g for g in HYSTERESIS_VELOCITIES]
    tried = {v: residual(v) for v in grid}
    for wider in HYSTERESIS_WIDER:  # (while the widest is the best: see the constants)
        if min(tried, key=tried.__getitem__) != grid[-1]:
            break
        grid.append(rms * wider)
        tried[grid[-1]] = residual(grid[-1])
    return refined_minimum(residual, grid, HYSTERESIS_TOLERANCE, tried=tried)


def refined_minimum(
    residual: Callable[[float], float],
    grid: Sequence[float],
    tolerance: float,
    ends: bool = True,
    tried: Mapping[float, float] | None = None,
) -> float:
    """The value (> 0) with the least ``residual``: of ``grid``, and of a bounded search
    in its log between the best one's neighbours to ``tolerance`` (where the best is at an
    end of the grid, between it and its neighbour; not at all unless ``ends``); ``tried``:
    residuals of grid points known already."""
    from scipy.optimize import minimize_scalar

    tried = {v: tried[v] if tried is not None and v in tried else residual(v) for v in grid}
    best = min(range(len(grid)), key=lambda k: tried[grid[k]])
    if ends or 0 < best < len(grid) - 1:
        low, high = grid[max(best - 1, 0)], grid[min(best + 1, len(grid) - 1)]
        found = minimize_scalar(lambda x: residual(math.exp(x)),
                                bounds=(math.log(low), math.log(high)),
                                method="bounded", options={"xatol": tolerance})  # fmt: skip
        tried[math.exp(float(found.x))] = float(found.fun)
    return min(tried, key=tried.__getitem__)


@dataclass(frozen=True)
class SpringTrial:
    """The fits of the corner search: the relation's columns without the spring's
    segments, as samples with their Gram matrix, to which each trial's b1, b2 and
    internal friction are added. Written out rather than added to a :class:`Pool`: a
    pool's statistics grow with every column it holds (its Gram and block spectra padded
    on each add: 16 of 20 s of a search of 600 trials on an 8-s log); here a trial costs
    its three columns' filter pass and their products with the (T, p + 2) samples."""

    signals: SpringSignals
    samples: FloatArray  # (T, p + 2): the relation's p columns, ones, the target
    gram: FloatArray  # samplesᵀ samples
    friction: dict[float, FloatArray]  # v_h -> G tanh(q̇_e / v_h), made once each
    sign: float = 1.0  # of the spring's columns in the relation (the first is G q_e's)
    kept: FloatArray | None = None  # 1 for the rows fitted, 0 for those left out

    @staticmethod
    def of_columns(
        signals: SpringSignals, columns: Sequence[FloatArray], target: FloatArray,
        sign: float = 1.0, kept: FloatArray | None = None,
    ) -> SpringTrial:  # fmt: skip
        """The trial of a relation ``target`` = Σ β ``columns``, the first sign · G q_e;
        ``kept``: the rows' weights (0 leaves a row out)."""
        samples = np.column_stack([*columns, np.ones(target.shape[0]), target])
        if kept is not None:
            samples = samples * kept[:, None]
        return SpringTrial(signals, samples, samples.T @ samples, {}, sign, kept)

    def _extra(self, corners: Corners, velocity: float, offset_rad: float) -> FloatArray:
        made = self.signals.columns(["segment1", "segment2"], corners, velocity, offset_rad)
        if velocity not in self.friction:
            self.friction[velocity] = self.signals.columns(["hysteresis"], None, velocity)[
                "hysteresis"
            ]
        extra = self.sign * np.column_stack([made["segment1"], made["segment2"],
                                             self.friction[velocity]])  # fmt: skip
        return extra if self.kept is None else extra * self.kept[:, None]

    def _normal(
        self, corners: Corners, velocity: float, offset_rad: float
    ) -> tuple[FloatArray, FloatArray, float] | None:
        """XᵀX, Xᵀy and yᵀy of the relation with b1, b2 at ``corners`` about the zero
        ``offset_rad`` (the stiffness column G q_e − c) and tanh(q̇_e / ``velocity``); None
        where a column is not finite."""
        extra = self._extra(corners, velocity, offset_rad)
        if not np.all(np.isfinite(extra)):
            return None
        p = self.samples.shape[1] - 2
        # (relation's columns, ones, target) -> (columns with G q_e − c, target)
        mapping = np.zeros((p + 2, p + 1))
        mapping[:p, :p] = np.eye(p)
        mapping[p, 0] = -self.sign * offset_rad
        mapping[p + 1, p] = 1.0
        base = mapping.T @ self.gram @ mapping
        cross = mapping.T @ (self.samples.T @ extra)
        xtx = np.block([[base[:p, :p], cross[:p]], [cross[:p].T, extra.T @ extra]])
        xty = np.concatenate([base[:p, p], cross[p]])
        return xtx, xty, float(base[p, p])

    def _fit(
        self, corners: Corners, velocity: float, offset_rad: float
    ) -> tuple[FloatArray, float] | None:
        """The least squares of unit-scaled columns: (coefficients, residual sum of
        squares [N²·m²]), None where a column is not finite."""
        normal = self._normal(corners, velocity, offset_rad)
        if normal is None:
            return None
        xtx, xty, yty = normal
        scale = np.sqrt(np.where(np.diag(xtx) > 0, np.diag(xtx), 1.0))
        rhs = xty / scale
        inverse = np.linalg.pinv(xtx / np.outer(scale, scale))
        return np.asarray(inverse @ rhs / scale), max(yty - float(rhs @ inverse @ rhs), 0.0)

    def solve(self, corners: Corners, velocity: float, offset_rad: float) -> FloatArray:
        """The coefficients: the relation's columns, then K1 − K3, K2 − K3, Fh."""
        found = self._fit(corners, velocity, offset_rad)
        return np.full(self.samples.shape[1] + 1, np.nan) if found is None else found[0]

    def residual(self, corners: Corners, velocity: float, offset_rad: float = 0.0) -> float:
        """The fit's residual sum of squares [N²·m²]."""
        found = self._fit(corners, velocity, offset_rad)
        return float("inf") if found is None else found[1]


COULOMB_TRANSITIONS = (1e-3, 3e-3, 1e-2, 3e-2, 1e-1)  # × the joint's RMS motor velocity
COULOMB_TOLERANCE = 0.03  # of log v: v to 3 %


def coulomb_transition(
    source: MotorSideSource,
    i: int,
    terms: MotorSideTerms,
    known_j: float | None,
    spring: SpringPart | None = None,
) -> tuple[float, FloatArray | None]:
    """The Coulomb friction's transition velocity v [rad/s] of f tanh(θ̇ / v) that fits
    joint ``i`` best, and its column (None: the sign, v = 0, fits best).

    A sign where the friction passes zero smoothly leaves an error at every reversal
    that the fit puts into b and f (on a simulator with f tanh(θ̇ / 0.01 rad/s): b
    +1 %, f −1 %, 2σ on 8-s 1-link logs). v is chosen by the least-squares residual of
    the relation (E, b, f, J, constant, delay) over a grid of :data:`COULOMB_TRANSITIONS`
    times the joint's RMS motor velocity, refined by a bounded scalar search in log v
    between the best one's neighbours.
    Where the log does not tell (few reversals, noise) the residuals are alike and
    b and f are too, whichever wins. With ``spring`` the relation holds the catalog
    spring's columns (its zero in the shape, no constant): against a linear spring the
    residual is the spring's shape, and v then left b and f 1-4 % off at 2-4σ.
    """
    pool = JointPool(terms, 0, source.chain.step_s, spring)
    options = FitOptions(spring=Spring.CATALOG) if spring else FitOptions(constant=True)
    names, inertia = _columns(known_j, options, clock=False, steps=False)
    speed = float(np.sqrt(np.mean(terms.velocity[:, 0] ** 2)))
    if not speed > 0:
        return 0.0, None
    k = names.index(Unknown.COULOMB_FRICTION)
    tried: dict[float, tuple[float, FloatArray | None]] = {}

    def residual(v: float, column: FloatArray | None) -> float:
        if column is not None:
            pool.pool.add({f"coulomb@{v!r}": lambda: column})
        a, c = pool.design(names, inertia, 0.0)
        if column is not None:
            a[:, k] = -pool.pool.unit(f"coulomb@{v!r}")
        ss = pool.pool.residual_ss(a, c) if pool.pool.finite(a, c) else float("inf")
        tried[v] = (ss, column)
        return ss

    velocities = source.velocities(i)
    with pool.pool.kept():
        residual(0.0, None)
        # The residual is sharp in v (×3.4 from the best v to 2.5 v): a parabola through
        # the grid left v 35 % low, and b, f 0.8σ off on average; hence the search.
        refined_minimum(lambda v: residual(v, source.coulomb_columns(velocities, [v])[0]),
                        [speed * g for g in COULOMB_TRANSITIONS], COULOMB_TOLERANCE,
                        ends=False)  # fmt: skip
    v = min(tried, key=lambda v: tried[v][0])
    return v, tried[v][1]


def epsilon_pools(
    terms: MotorSideTerms,
    source: MotorSideSource,
    i: int,
    offset_rad: float,
    coarse: Chain,
    clock_s: float = 0.0,
    coulomb_velocity: float = 0.0,
    shape: SpringShape | None = None,
) -> tuple[JointPool, JointPool] | None:
    """The ε check's pools (:func:`epsilon_check`): joint ``i``'s ``terms`` at ε (of q_e −
    ``offset_rad``, taken ``clock_s`` earlier, friction by ``coulomb_velocity``, the
    catalog spring's columns by ``shape``) and its terms at 2ε (``coarse``), on the same
    rows: of the segments longer than four boundary layers of 2ε (None if none is)."""
    wide = math.ceil(coarse.boundary_layer_s() / coarse.step_s)
    margin = wide - source.trim
    fine, start = [], 0
    for segment, rows in zip(source.segments, terms.segment_lengths(), strict=True):
        if segment.samples > 4 * wide:
            fine.append(terms.rows(slice(start + margin, start + rows - margin)))
        start += rows
    if not fine:
        return None
    rough = source.joint(i, offset_rad, coarse, wide, coulomb_velocity)
    rough = rough.clock_shifted(clock_s, coarse.step_s) if clock_s else rough
    step = source.chain.step_s
    # (the catalog's columns at ε trimmed by 2ε's boundary layer are the fine rows' own)
    fine_spring = None if shape is None else SpringPart(shape, source, i, clock_s, None, wide)
    rough_spring = None if shape is None else SpringPart(shape, source, i, clock_s, coarse, wide)
    return (JointPool(MotorSideTerms.concatenate(fine), 0, step, fine_spring),
            JointPool(rough, 0, step, rough_spring))  # fmt: skip


def epsilon_check(
    pools: tuple[JointPool, JointPool],
    estimate: JointEstimate,
    known_j: float | None,
    options: FitOptions,
) -> EpsilonCheck | None:
    """E at ε against E at 2ε on the same rows (``pools``: :func:`epsilon_pools`), with
    ``estimate``'s design and delay, and the σ of that move from the noise alone
    (docs/identification.md, what σ contains). None where a fit has no finite data."""
    delay = estimate.value(Unknown.TORQUE_DELAY)
    if not estimate.identified or delay is None:
        return None
    names, inertia = _columns(known_j, options, clock=False)
    fits = []
    for pool in pools:
        design = pool.instrumented(names, inertia, delay)
        if design is None:
            return None
        a, c, b = design
        fits.append(pool.pool.fit(a, c, instruments=b))
    pair = (fits[0], fits[1])
    e_hat = float(fits[0].coef[0])
    nuisances = []
    for k, name in enumerate(names):
        unknown = CHECKED_NUISANCES.get(name)
        if unknown is None:
            continue
        # (the constant as c = κ/E [rad], the deflection offset it reports)
        scale = 1.0 / abs(e_hat) if name is Unknown.DEFLECTION_OFFSET else 1.0
        nuisances.append(NuisanceMove.between(unknown, pair, k, scale))
    nuisances += segment_moves(pair, names)
    own = NuisanceMove.between(Unknown.STIFFNESS, pair, 0)
    return EpsilonCheck(own.moved, own.noise, nuisances=tuple(nuisances))


@dataclass(frozen=True)
class MotorSideFits:
    """Every option set's estimates, the deflection offsets found on the way, and each
    joint's measured spring curve (of the first option set's fit)."""

    estimates: tuple[tuple[JointEstimate, ...], ...]  # per option set, per joint
    offsets: DeflectionOffsets
    curves: tuple[SpringCurve | None, ...] = ()


def _curve(pool: JointPool, estimate: JointEstimate, spring: Spring) -> SpringCurve | None:
    """The joint's measured spring curve (:mod:`hgcli.identify.spring_curve`) from its
    final terms (about the zero they were corrected by) and ``estimate``'s J, b, f, delay."""
    if not estimate.identified:
        return None
    terms, i = pool.terms, pool.i
    inertia, viscous, coulomb, delay = (
        estimate.value(u) or 0.0
        for u in (Unknown.ROTOR_INERTIA, Unknown.VISCOUS_FRICTION, Unknown.COULOMB_FRICTION,
                  Unknown.TORQUE_DELAY)
    )  # fmt: skip
    torque = (inertia * terms.acceleration[:, i] + viscous * terms.velocity[:, i]
              + coulomb * terms.coulomb_sign[:, i] - pool.torque(delay))  # fmt: skip
    return measured_curve(terms.deflection[:, i], terms.deflection_rate[:, i], torque,
                          fitted_law(estimate, spring))  # fmt: skip


def fit_motor_side(
    source: MotorSideSource,
    names: Sequence[str],
    rotor_inertia: Sequence[float | None],
    deflection_noise: FloatArray,
    limits: ExcitationLimits,
    step_s: float,
    option_sets: Sequence[FitOptions],
    correlation_lag: int = 0,
    cubic: bool = False,
    keep: Callable[[int, MotorSideTerms], None] | None = None,
    clock_s: Mapping[int, float] | None = None,
    coarse: Chain | None = None,
) -> MotorSideFits:
    """The motor side of every joint, one joint at a time: its terms filtered once, its
    deflection offset estimated (:func:`preliminary_offset`) and where detected its terms
    taken of the corrected deflection, then every option set fitted (:func:`regress`);
    ``keep`` is shown each joint's final terms before they are let go.

    With ``clock_s`` (joint index → the link clock's offset [s], known from the link
    side), only those joints, their terms taken that much earlier first
    (:meth:`MotorSideTerms.clock_shifted`): the delay, torque scale and friction then
    need not share the θ̇ direction with a clock column the motor side cannot resolve.

    With ``coarse`` (the chain at 2ε) every estimate carries its :func:`epsilon_check`
    and E's σ its systematic part.
    """
    n = len(names)
    value, std = np.zeros(n), np.full(n, np.nan)
    out: list[list[JointEstimate]] = [[] for _ in option_sets]
    curves: list[SpringCurve | None] = []
    catalog = option_sets[0].catalog  # (every option set fits the same spring)
    chosen = range(n) if clock_s is None else sorted(clock_s)
    for i in chosen:
        name, known = names[i], None if clock_s is None else clock_s[i]

        unshifted = source.joint(i)
        transition, column = coulomb_transition(source, i, unshifted, rotor_inertia[i])
        if column is not None:
            unshifted = replace(unshifted, coulomb_sign=column[:, None],
                                coulomb_velocity=(transition,))  # fmt: skip

        def late(terms: MotorSideTerms, known: float | None = known) -> MotorSideTerms:
            """``terms`` taken the known clock offset earlier (as they are without one)."""
            return terms.clock_shifted(known, step_s) if known else terms

        def taken(
            offset_rad: float = 0.0,
            i: int = i,
            transition: float = transition,
            unshifted: MotorSideTerms = unshifted,
        ) -> MotorSideTerms:
            return late(
                source.joint(i, offset_rad, coulomb_velocity=transition)
                if offset_rad
                else unshifted
            )

        shape, offsets = None, None
        if catalog:
            # The spring's zero is part of its shape (search_spring): applied, never a column.
            shape = search_spring(source, i, taken(), known or 0.0)
            transition, terms, pool = _catalog_pool(source, i, shape, known, late,
                                                    rotor_inertia[i])  # fmt: skip
            applied = shape.offset_rad
        else:
            terms = taken()
            pool = JointPool(terms, 0, step_s)
            with pool.pool.kept():
                value[i], std[i] = preliminary_offset(pool, rotor_inertia[i], cubic)
            applied = 0.0
            if detected(float(value[i]), float(std[i]), float(deflection_noise[i])):
                applied = float(value[i])
                terms = taken(applied)
                pool = JointPool(terms, 0, step_s)
            offsets = _one(DeflectionOffsets(value, std, deflection_noise), i)
        drive = None if catalog else DriveCheck(source, i, applied, known or 0.0)
        context = _Joint(pool, name, rotor_inertia[i], float(deflection_noise[i]), limits,
                         offsets, correlation_lag, known, drive)  # fmt: skip
        joint = _each(context, option_sets, offsets is not None and bool(offsets.detected[0]))
        clock = None if known is not None or shape is None else _found_clock(joint[0])
        if shape is not None and clock is not None:
            # A link clock offset the catalog fit found: the shape searched again with the
            # terms taken that much earlier (searched without it, the misfit of K(q_e) δ q̇
            # placed the corners and v_h: T1 25 % low, K2 14σ off on a 1-link log with a
            # 1 ms offset), and every fit again with it.
            shape = search_spring(source, i, taken().clock_shifted(clock, step_s), clock)
            transition, terms, pool = _catalog_pool(source, i, shape, known, late,
                                                    rotor_inertia[i])  # fmt: skip
            applied = shape.offset_rad
            context = replace(context, pool=pool)
            joint = _each(context, option_sets, False)
        checks = (
            None
            if coarse is None
            else epsilon_pools(terms, source, i, applied, coarse, known or 0.0, transition, shape)
        )
        for k, estimate in enumerate(joint):
            if checks is not None:
                options = replace(option_sets[k], constant=option_sets[k].constant
                                  or (bool(applied) and not catalog))  # fmt: skip
                estimate = estimate.checked(epsilon_check(checks, estimate, rotor_inertia[i],
                                                          options))  # fmt: skip
            if catalog and estimate.identified:  # E is K3: said under the catalog's name too
                estimate = estimate.updated({Unknown.CATALOG_K3: estimate.get(Unknown.STIFFNESS)})
                estimate = unreached(estimate, terms.deflection[:, 0])
            out[k].append(estimate)
        curves.append(_curve(pool, out[0][-1], option_sets[0].spring))
        if keep is not None:
            keep(i, terms)
    estimates = tuple(tuple(e) for e in out)
    return MotorSideFits(estimates, DeflectionOffsets(value, std, deflection_noise), tuple(curves))


def _catalog_pool(
    source: MotorSideSource,
    i: int,
    shape: SpringShape,
    known: float | None,
    late: Callable[[MotorSideTerms], MotorSideTerms],
    rotor_inertia: float | None,
) -> tuple[float, MotorSideTerms, JointPool]:
    """Joint ``i``'s terms and pool for the catalog spring ``shape`` (its zero applied to
    the deflection; the terms taken the ``known`` clock offset earlier by ``late``), and
    the Coulomb friction's transition velocity [rad/s], found again against the shape."""
    spring = SpringPart(shape, source, i, known or 0.0)
    again = source.joint(i, shape.offset_rad)
    transition, column = coulomb_transition(source, i, late(again), rotor_inertia, spring)
    if column is not None:
        again = replace(again, coulomb_sign=column[:, None], coulomb_velocity=(transition,))
    terms = late(again)
    return transition, terms, JointPool(terms, 0, source.chain.step_s, spring)


@dataclass(frozen=True)
class ClockEstimate:
    """A fitted link clock offset δ that could be applied: finite, with σ, within
    :data:`MAX_CLOCK_SHIFT_S`."""

    value_s: float
    std_s: float

    @property
    def significant(self) -> bool:
        """δ is :data:`CLOCK_SIGNIFICANCE` σ from zero."""
        return abs(self.value_s) >= CLOCK_SIGNIFICANCE * self.std_s

    @classmethod
    def of(cls, estimate: JointEstimate) -> ClockEstimate | None:
        """The clock offset ``estimate`` fitted, or None: not fitted, no σ, not finite,
        or beyond :data:`MAX_CLOCK_SHIFT_S`."""
        found = estimate.get(Unknown.LINK_CLOCK_OFFSET)
        if found is None or found.std is None or not math.isfinite(found.value):
            return None
        return cls(found.value, found.std) if abs(found.value) <= MAX_CLOCK_SHIFT_S else None


def _found_clock(estimate: JointEstimate) -> float | None:
    """The link clock offset [s] a motor-side fit estimated and applied, or None (none
    found, or held)."""
    found = ClockEstimate.of(estimate)
    return found.value_s if found is not None and found.value_s and found.significant else None


def _one(offsets: DeflectionOffsets, i: int) -> DeflectionOffsets:
    """Joint ``i``'s offsets alone (as joint 0 of one)."""
    return DeflectionOffsets(offsets.value_rad[i : i + 1], offsets.std_rad[i : i + 1],
                             offsets.floor_rad[i : i + 1])  # fmt: skip


def _prior(offsets: DeflectionOffsets, i: int) -> tuple[float, Quantity]:
    """(what joint ``i``'s terms were corrected by, the first estimate of c)."""
    return float(offsets.applied_rad[i]), Quantity(
        float(offsets.value_rad[i]), float(offsets.std_rad[i])
    )


def _deflection_offset(
    joint: JointFit, e_hat: float, prior: tuple[float, Quantity] | None
) -> Quantity | None:
    """c [rad]: the correction already applied plus κ / E where the constant is a column,
    else the first estimate (not applied: not detected)."""
    kappa, kappa_std = joint.coef(Unknown.DEFLECTION_OFFSET), joint.std(Unknown.DEFLECTION_OFFSET)
    applied = 0.0 if prior is None else prior[0]
    if kappa is not None and kappa_std is not None:
        return Quantity(applied + kappa / e_hat, kappa_std / e_hat)
    return None if prior is None else prior[1]


def _refusal(
    excitation: Excitation, joint: JointFit | None, limits: ExcitationLimits, estimate: float
) -> str | None:
    """Why this joint gets no number, or None."""
    if excitation.snr < limits.min_deflection_snr:
        return (
            f"too little excitation: deflection varies by {excitation.deflection_std_rad:.2e} rad,"
            f" only {excitation.snr:.1f}x its noise floor (need {limits.min_deflection_snr:g}x)"
        )
    if (
        joint is None
        or not np.isfinite(joint.fit.condition)
        or joint.fit.condition > limits.max_condition
    ):
        cond = float("inf") if joint is None else joint.fit.condition
        return (
            f"regression is singular (condition number {cond:.2e}): excitation is not varied enough"
        )
    std = joint.std(Unknown.STIFFNESS) or float("nan")
    if not estimate > limits.min_significance * std:
        return (
            f"stiffness {estimate:.4g} ± {std:.2g} N·m/rad is not significantly positive:"
            " too little excitation"
        )
    return None


def _estimate(
    name: str,
    joint: JointFit,
    clock_fit: JointFit,
    excitation: Excitation,
    known_j: float | None,
    prior: tuple[float, Quantity] | None,
    evidence: Evidence,
    spread: float = 0.0,
    shape: SpringShape | None = None,
) -> JointEstimate:
    """The estimate from the final fit; the clock offset from the fit that carried it;
    E's σ widened by ``spread`` [N·m/rad] in quadrature (an offset not applied); the
    catalog spring's unknowns where the fit has its columns (``shape``: their corners)."""
    fitted = joint.fit
    k = joint.columns[Unknown.STIFFNESS]
    e_hat, e_std = float(fitted.coef[k]), float(np.hypot(fitted.std[k], spread))
    half = float(fitted.half_width(0.95)[k]) * e_std / max(float(fitted.std[k]), 1e-300)
    c, c_std = (
        clock_fit.coef(Unknown.LINK_CLOCK_OFFSET) or 0.0,
        clock_fit.std(Unknown.LINK_CLOCK_OFFSET) or 0.0,
    )
    e_clock, e_clock_std = (
        clock_fit.coef(Unknown.STIFFNESS) or 0.0,
        clock_fit.std(Unknown.STIFFNESS) or 0.0,
    )
    offset = clock_fit.clock_shift_s + c / e_clock if e_clock else float("nan")
    offset_std: float | None = (
        float(np.hypot(c_std / e_clock, offset * e_clock_std / e_clock))
        if e_clock
        else float("nan")
    )
    if (
        Unknown.LINK_CLOCK_OFFSET not in clock_fit.columns
    ):  # held where the link side gave it: not estimated
        offset, offset_std = clock_fit.clock_shift_s, None
    v = joint.columns[Unknown.VISCOUS_FRICTION]
    viscous, viscous_std = float(fitted.coef[v]), float(fitted.std[v])
    if (
        Unknown.LINK_CLOCK_OFFSET in joint.columns
    ):  # applied: b' = b − Eδ, b = b' + c and σ of the sum
        c = joint.columns[Unknown.LINK_CLOCK_OFFSET]
        viscous += float(fitted.coef[c])
        variance = fitted.cov[v, v] + fitted.cov[c, c] + 2.0 * fitted.cov[v, c]
        viscous_std = float(np.sqrt(max(variance, 0.0)))

    def quantity(column: Key, value: float | None = None) -> Quantity | None:
        coef, std = joint.coef(column), joint.std(column)
        return None if coef is None else Quantity(coef if value is None else value, std)

    quantities = {
        Unknown.STIFFNESS: Quantity(e_hat, e_std),
        Unknown.VISCOUS_FRICTION: Quantity(viscous, viscous_std),
        Unknown.COULOMB_FRICTION: quantity(Unknown.COULOMB_FRICTION),
        Unknown.ROTOR_INERTIA: quantity(Unknown.ROTOR_INERTIA)
        or given(known_j).get(Unknown.ROTOR_INERTIA),
        Unknown.CUBIC_STIFFNESS: quantity(Unknown.CUBIC_STIFFNESS),
        Unknown.TORQUE_DELAY: Quantity(joint.delay_s, joint.std(Unknown.TORQUE_DELAY)),
        Unknown.LINK_CLOCK_OFFSET: Quantity(offset, offset_std),
        Unknown.DEFLECTION_OFFSET: _deflection_offset(joint, e_hat, prior),
        **({} if shape is None else catalog_unknowns(fitted, joint.columns, shape)),
    }
    return JointEstimate(
        name=name,
        method=Method.REGRESSION,
        quantities={u: q for u, q in quantities.items() if q is not None},
        residual_rms_nm=fitted.residual_rms,
        r_squared=fitted.r_squared,
        excitation=excitation,
        stiffness_ci95=(e_hat - half, e_hat + half),
        stiffness_std_textbook=float(np.sqrt(fitted.cov_textbook[k, k])),
        stiffness_dof=fitted.dof,
        stiffness_offset_spread=spread,
        evidence=evidence,
    )


def _stiffening(pool: JointPool, k1: float, k3: float) -> float:
    """How much stiffer (tangent, 3 k3 q_e² / k1) the spring is at the largest deflection."""
    largest = float(np.percentile(np.abs(pool.deflection), 99.5))
    return 3.0 * k3 * largest**2 / k1


def _check_linearity(
    estimate: JointEstimate,
    pool: JointPool,
    known_j: float | None,
    options: FitOptions,
    drive: DriveCheck | None = None,
) -> JointEstimate:
    """Warn when a trial fit finds the spring clearly nonlinear: one with a cubic term,
    and (``drive``) one with a harmonic drive's segments at fixed corners and its
    internal friction (:func:`_drive_trial`); the warning names
    the law whose trial fits better."""
    cubic = replace(options, spring=Spring.CUBIC)
    delay = estimate.value(Unknown.TORQUE_DELAY) or 0.0
    trial = _fit_joint(pool, known_j, cubic, False, delay, 1)
    if trial is None:
        return estimate
    columns = trial.columns
    k1, k3 = (
        float(trial.fit.coef[columns[c]]) for c in (Unknown.STIFFNESS, Unknown.CUBIC_STIFFNESS)
    )
    k3_std = float(trial.fit.std[columns[Unknown.CUBIC_STIFFNESS]])
    change = _stiffening(pool, k1, k3) if k1 > 0 else 0.0
    stiffening = (abs(k3) >= NONLINEARITY_SIGNIFICANCE * k3_std
                  and abs(change) >= NONLINEARITY_MIN_STIFFENING)  # fmt: skip
    found = None if drive is None else drive(pool, known_j, delay)
    if (
        found is not None
        and (found.hysteretic or found.segmented)
        and (found.hysteretic or not stiffening or found.residual_ss < trial.fit.residual_ss)
    ):
        return replace(estimate, warnings=(*estimate.warnings, found.warning()))
    if not stiffening:
        return estimate
    kind = "stiffer" if change > 0 else "softer"
    warning = (
        f"{NONLINEAR_SPRING}: a cubic term k3 = {k3:.4g} ± {k3_std:.2g}"
        f" N·m/rad³ makes it {100 * abs(change):.0f}% {kind} at the largest deflection;"
        " fit it with --spring cubic"
    )
    return replace(estimate, warnings=(*estimate.warnings, warning))


class DriveCheck:
    """Joint ``i``'s harmonic-drive trial (:func:`_drive_trial`), fitted on the first
    option set that asks and kept for the others: the trial only decides whether to warn,
    and each fit of it costs its columns' statistics over the whole log (fitted for every
    option set it made a 10-minute 7-joint identification 9 % slower)."""

    def __init__(self, source: MotorSideSource, i: int, offset_rad: float, clock_s: float):
        self._signals = functools.partial(source.spring_signals, i, offset_rad, clock_s)
        self._made: list[_DriveTrial | None] = []

    def __call__(
        self, pool: JointPool, known_j: float | None, delay_s: float
    ) -> _DriveTrial | None:
        if not self._made:
            self._made.append(_drive_trial(pool, known_j, delay_s, self._signals()))
        return self._made[0]


TRIAL_CORNERS = (1 / 3, 2 / 3)  # quantiles of |q_e| at which the drive trial's corners sit
HYSTERESIS_SHARE = 0.01  # of the RMS spring torque: internal friction worth a warning


@dataclass(frozen=True)
class _DriveTrial:
    """The linearity check's fit with a harmonic drive's segments and internal friction."""

    stiffness: tuple[Quantity, Quantity, Quantity]  # K1, K2, K3 [N·m/rad] at fixed corners
    friction: Quantity  # Fh [N·m]
    residual_ss: float
    segmented: bool  # K1 or K2 clearly apart from K3
    hysteretic: bool  # Fh clearly there

    def warning(self) -> str:
        k = ", ".join(f"K{n + 1} = {q.value:.4g} ± {q.std or 0:.2g}"
                      for n, q in enumerate(self.stiffness))  # fmt: skip
        parts = []
        if self.segmented:
            parts.append(f"its stiffness changes with the torque ({k} N·m/rad in a trial"
                         " with corners at a third and two thirds of the deflection)")  # fmt: skip
        if self.hysteretic:
            parts.append(f"it has internal friction (Fh = {self.friction.value:.3g}"
                         f" ± {self.friction.std or 0:.2g} N·m, a hysteresis loop)")  # fmt: skip
        return (
            f"{NONLINEAR_SPRING}: {' and '.join(parts)}, as a harmonic drive's does; E of a"
            " linear fit depends on the torque range the log covered, and its delay, clock"
            " and offsets take up the misfit: fit it with --spring catalog"
        )


def _drive_trial(
    pool: JointPool, known_j: float | None, delay_s: float, signals: SpringSignals
) -> _DriveTrial | None:
    """The joint's fit with the catalog spring's b1, b2 at corners :data:`TRIAL_CORNERS`
    and Fh tanh(q̇_e / v_h) at v_h a hundredth of the RMS deflection rate: cheap (one
    filter pass, no search), enough to tell a drive's spring from a linear one."""
    q = signals.samples()
    rate = np.concatenate(signals.rate)
    size = np.abs(q)
    low, high = (float(v) for v in np.quantile(size, TRIAL_CORNERS))
    speed = float(np.sqrt(np.mean(rate**2)))
    if not 0.0 < low < high or not speed > 0:
        return None
    made = signals.columns([REGRESSORS[k][0] for k in CATALOG_COLUMNS[:3]], Corners(low, high),
                           HYSTERESIS_VELOCITIES[2] * speed)  # fmt: skip
    if not all(np.all(np.isfinite(v)) for v in made.values()):
        return None
    pool.pool.add({f"trial {n}": functools.partial(made.__getitem__, n) for n in made})
    names, inertia = _columns(known_j, FitOptions(), clock=False)
    a, c = pool.design(names, inertia, delay_s)
    grown = pool.pool.size - c.shape[0]  # (the design was made of the pool before)
    a = np.column_stack([np.pad(a, ((0, grown), (0, 0))),
                         *(pool.pool.unit(f"trial {n}") for n in made)])  # fmt: skip
    c = np.pad(c, (0, grown))
    fitted = pool.pool.fit(a, c)
    p = len(names)
    k3, k3_std = float(fitted.coef[0]), float(fitted.std[0])
    quantities = []
    apart = False
    for k in (p, p + 1):  # K − K3 = the segment's coefficient
        weights = np.zeros(a.shape[1])
        weights[[0, k]] = 1.0
        std = math.sqrt(max(float(weights @ fitted.cov @ weights), 0.0))
        quantities.append(Quantity(k3 + float(fitted.coef[k]), std))
        d, d_std = float(fitted.coef[k]), float(fitted.std[k])
        apart |= (abs(d) >= NONLINEARITY_SIGNIFICANCE * d_std
                  and abs(d) >= NONLINEARITY_MIN_STIFFENING * abs(k3))  # fmt: skip
    fh, fh_std = float(fitted.coef[p + 2]), float(fitted.std[p + 2])
    torque = abs(k3) * float(np.sqrt(np.mean(q**2)))
    hysteretic = fh >= NONLINEARITY_SIGNIFICANCE * fh_std and fh >= HYSTERESIS_SHARE * torque
    stiffness = (quantities[0], quantities[1], Quantity(k3, k3_std))
    return _DriveTrial(stiffness, Quantity(fh, fh_std), fitted.residual_ss, apart, hysteretic)


def _rate(values: FloatArray, lengths: Sequence[int], step_s: float) -> FloatArray:
    """d/dt of ``values`` [their unit/s], central differences within each segment: an
    instrument only (:meth:`JointPool.instrumented`), where its error costs efficiency,
    not bias."""
    return _each_segment(values, lengths, lambda v: np.asarray(np.gradient(v, step_s)))


def _lagged(values: FloatArray, m: int) -> FloatArray:
    """``values`` delayed by ``m`` whole samples, ends held: v[clip(k − m, 0, T − 1)]."""
    if m == 0:
        return values
    m = max(-values.size, min(m, values.size))
    if m > 0:
        return np.concatenate([np.full(m, values[0]), values[: values.size - m]])
    return np.concatenate([values[-m:], np.full(-m, values[-1])])


def fractional_shifts(position: float) -> list[tuple[int, float]]:
    """(whole-sample shift m, weight) whose sum Σ w S_m v delays a smooth v by ``position``
    samples: four-point (cubic) Lagrange interpolation between the whole shifts.

    Not linear interpolation: its gain 1 − a(1 − a)(1 − cos ωh) at a fraction a of a
    sample smooths whatever noise the filtered torque carries, least at whole samples, so
    a fit's residual dips between them; where the torque is mostly noise in the pass
    band (a 3-link arm's distal joint, 0.3 % torque noise) the delay's least squares then
    had a local minimum either side of each sample and landed on one at random (delays
    of +0.8 ms at 3σ on a joint without any). The cubic's gain departs from 1 by
    O((ωh)⁴), 1e-4 at the chain's bandwidth (ε = 4h), and its residual is smooth.
    """
    whole = math.floor(position)
    a = position - whole
    if a == 0.0:
        return [(whole, 1.0)]
    weights = (-a * (a - 1.0) * (a - 2.0) / 6.0, (a + 1.0) * (a - 1.0) * (a - 2.0) / 2.0,
               -(a + 1.0) * a * (a - 2.0) / 2.0, (a + 1.0) * a * (a - 1.0) / 6.0)  # fmt: skip
    return [(whole + j - 1, w) for j, w in enumerate(weights)]


def _shifted(values: FloatArray, delay_s: float, step_s: float) -> FloatArray:
    """``values`` (smooth: after G) delayed by ``delay_s``: v(t − τ) by
    :func:`fractional_shifts`; ends held."""
    if delay_s == 0.0:
        return values
    shifts = fractional_shifts(delay_s / step_s)
    return np.asarray(sum(w * _lagged(values, m) for m, w in shifts))


def deflection_noise(signals: JointSignals) -> FloatArray:
    """Noise floor of q_e per joint [rad]."""
    q_e = signals.deflection_rad
    # No sensor resolves 1e-9 of its range: a floor that keeps round-off from
    # passing for excitation in noise-free data.
    floor = np.maximum(1e-9 * np.max(np.abs(q_e), axis=0), 1e-12)
    return np.asarray(np.maximum(noise_level(q_e), floor))
