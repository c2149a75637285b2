"""A harmonic drive's catalog spring as regressors: its basis, its corners, its torques.

The catalog's three-segment spring (docs/harmonic-drives.md) is, for corners φ1 < φ2
[rad] of the deflection q = q_e, linear in its stiffnesses K1, K2, K3 [N·m/rad]:

    τ_K(q) = K1 b1(q) + K2 b2(q) + K3 b3(q),
    b1 = sgn q · min(|q|, φ1),  b2 = sgn q · clip(|q| − φ1, 0, φ2 − φ1),
    b3 = sgn q · max(|q| − φ2, 0),

so each relation that holds E q_e (the motor side, paper (2a); the link side, (2b); the
torque sensors) holds the three columns instead, each filtered as q_e is, and stays a
least-squares fit for fixed corners. The corners are chosen by the fit's residual over
them (profile least squares, :func:`search_corners`). At the optimum their uncertainty
enters by a Gauss-Newton step: the derivative columns

    ∂τ_K/∂φ1 = (K1 − K2) sgn q · 1{|q| > φ1},   ∂τ_K/∂φ2 = (K2 − K3) sgn q · 1{|q| > φ2},

added to the final fit (:func:`corner_steps`, their coefficients c1, c2 the corners'
steps times K1 − K2 and K2 − K3), whose covariance is then that of all unknowns
together. The catalog's torques follow, T1 = K1 φ1 and T2 = T1 + K2 (φ2 − φ1) [N·m], their
σ by the delta method (:func:`catalog_torques`). A prototype on a noisy 8-s 1-link log
(K1/K2/K3 = 495/765/900 N·m/rad, T1/T2 = 2.04/3.94 N·m, internal friction 0.107 N·m)
found 493/760/897, 2.02/3.88 N·m and 0.106 N·m from 372 fits in 3 s.

Also here: a joint's shape once found (:class:`SpringShape`: corners, the deflection's
zero, v_h), the raw columns every relation filters of it (:class:`SpringSignals`), and the
catalog's unknowns from a fit of them (:func:`catalog_unknowns`). Finding the shape is the
motor side's (:func:`hgcli.identify.regression.search_spring`).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import numpy as np

from hgcli.identify.columns import Key, Shape
from hgcli.identify.covariance import Fit
from hgcli.identify.friction import unsmoothed_velocity
from hgcli.identify.result import JointEstimate, NuisanceMove
from hgcli.identify.unknowns import Quantity, Unknown
from hgcli.observer.chain import Chain, Realization
from hgcli.observer.modes import Hold
from hgcli.signals import ARCMIN_PER_RAD, BoolArray, FloatArray, JointSignals, covered

if TYPE_CHECKING:
    from scipy.optimize import OptimizeResult

CORNER_GRID = 16  # quantiles of |q_e| tried for each corner
CORNER_QUANTILES = (0.05, 0.97)  # the grid's range: each segment keeps some samples
CORNER_TOLERANCE = 1e-3  # of log φ: the refined corners to 0.1 %
MIN_SEGMENT_SHARE = 0.02  # of the samples, on each segment, for a place of the corners
OUTSIDE = 1e300  # a search's value where corners cannot be (finite: Nelder-Mead's simplex
# arithmetic turns inf into NaN)
SEARCH_PRECISION = 1e-3  # of the residual's rise at 1σ (its minimum over the rows): where a
# search stops, every parameter within about √1e-3 = 0.03σ of the residual's minimum
SEARCH_RUNS = 4  # Nelder-Mead runs at most, each from where the last stopped
STALL_ITERATIONS = 20  # a shrunk run's iterations without a gain of that precision


@dataclass(frozen=True)
class Corners:
    """The deflections [rad] at which the catalog spring's torque reaches T1 and T2."""

    phi1_rad: float
    phi2_rad: float

    def __post_init__(self) -> None:
        if not 0.0 < self.phi1_rad < self.phi2_rad:
            raise ValueError(f"corners need 0 < φ1 < φ2, not {self.phi1_rad}, {self.phi2_rad}")


def basis(deflection_rad: FloatArray, corners: Corners) -> FloatArray:
    """(b1, b2, b3) of each deflection [rad], shape (..., 3): K · basis is τ_K [N·m]."""
    q = np.asarray(deflection_rad, dtype=float)
    sign, size = np.sign(q), np.abs(q)
    phi1, phi2 = corners.phi1_rad, corners.phi2_rad
    return np.stack(
        [sign * np.minimum(size, phi1), sign * np.clip(size - phi1, 0.0, phi2 - phi1),
         sign * np.maximum(size - phi2, 0.0)],
        axis=-1,
    )  # fmt: skip


def corner_steps(deflection_rad: FloatArray, corners: Corners) -> FloatArray:
    """sgn q · 1{|q| > φ} for φ1 and φ2, shape (..., 2): times K1 − K2 and K2 − K3, the
    derivatives of τ_K with respect to the corners [N·m/rad]."""
    q = np.asarray(deflection_rad, dtype=float)
    sign, size = np.sign(q), np.abs(q)
    return np.stack([sign * (size > corners.phi1_rad), sign * (size > corners.phi2_rad)], axis=-1)


def search_corners(
    deflection_rad: FloatArray,
    residual: Callable[[Corners], float],
    start: Corners | None = None,
) -> Corners:
    """The corners whose fit leaves the least ``residual`` (its sum of squares): every pair
    of a grid of :data:`CORNER_GRID` quantiles of |q_e| (or ``start`` where given), then
    Nelder-Mead in log φ from the best pair. A corner outside the range the log covers
    cannot be placed: its segment then has too few samples, which :func:`reach` tells."""
    if start is None:
        size = np.abs(np.asarray(deflection_rad, dtype=float)).ravel()
        quantiles = np.linspace(*CORNER_QUANTILES, CORNER_GRID)
        grid = np.unique(np.quantile(size[size > 0], quantiles))
        if grid.size < 2:
            raise ValueError("the deflection does not vary: no corners to place")
        tried = {
            (float(a), float(b)): residual(Corners(float(a), float(b)))
            for k, a in enumerate(grid) for b in grid[k + 1:]
        }  # fmt: skip
    else:
        tried = {(start.phi1_rad, start.phi2_rad): residual(start)}
    best = min(tried, key=tried.__getitem__)

    def objective(x: FloatArray) -> float:
        phi1, phi2 = math.exp(float(x[0])), math.exp(float(x[1]))
        if not phi1 < phi2 or not placeable(deflection_rad, Corners(phi1, phi2)):
            return OUTSIDE
        return min(residual(Corners(phi1, phi2)), OUTSIDE)

    # One run: the corners and the zero are refined together after this.
    origin = np.log(np.array(best))
    x, _ = descend(objective, origin, None, CORNER_TOLERANCE, deflection_rad.size, 200, runs=1)
    if x is origin:  # the run did not improve on it
        return Corners(*best)
    return Corners(math.exp(float(x[0])), math.exp(float(x[1])))


@dataclass
class _Run:
    """One Nelder-Mead run of :func:`descend`: its objective, watched for a stall."""

    objective: Callable[[FloatArray], float]
    precision: float
    tolerance: float
    # the last points evaluated, and the best value of the last iterations
    probes: deque[FloatArray] = field(default_factory=lambda: deque(maxlen=STALL_ITERATIONS))
    bests: deque[float] = field(default_factory=lambda: deque(maxlen=STALL_ITERATIONS + 1))

    def value(self, x: FloatArray) -> float:
        self.probes.append(np.array(x))
        return self.objective(x)

    def stalled(self, intermediate_result: OptimizeResult) -> None:
        """Ends the run where its simplex has shrunk within the tolerance and its best
        gained less than the precision over :data:`STALL_ITERATIONS` iterations. (On a
        nearly noise-free log the residual is resolved no finer than its rounding:
        vertices a few ulps apart differed by 1 % of it, no simplex met fatol, and
        runs went on to maxiter.)"""
        self.bests.append(float(intermediate_result.fun))
        if len(self.bests) <= STALL_ITERATIONS:
            return
        spread = float(np.max(np.abs(np.array(self.probes) - np.asarray(intermediate_result.x))))
        if spread <= self.tolerance and self.bests[0] - self.bests[-1] <= self.precision:
            raise StopIteration


def descend(
    objective: Callable[[FloatArray], float],
    x: FloatArray,
    steps: FloatArray | None,
    tolerance: float,
    rows: int,
    maxiter: int,
    runs: int = SEARCH_RUNS,
) -> tuple[FloatArray, float]:
    """The point of least ``objective`` (a residual sum of squares over ``rows`` rows) and
    its value, ``x`` itself where no run improves on it. Nelder-Mead from ``x``, its
    first simplex ``x`` and ``x`` + ``steps`` along each axis (None: SciPy's), then again
    from a fresh one where a run stopped, until a run gains less than
    :data:`SEARCH_PRECISION` of the residual's rise at 1σ. A run ends where its vertices
    lie within ``tolerance`` and their values within that precision. (With fatol = 0 runs
    took 150-400 iterations where 30-60 do: 4 138 residuals against 564 on a noisy
    1-link log, both sides' searches. A fresh simplex, because one that shrank on the
    way from a zero far from the spring's, the linear fit's 1.25 mrad off, stopped
    0.49 mrad short, the corners placed about it: T1, T2 at 5-6σ.)"""
    from scipy.optimize import minimize

    best = objective(x)
    for _ in range(runs):
        run = _Run(objective, SEARCH_PRECISION * best / max(rows, 1), tolerance)
        simplex = None if steps is None else np.vstack([x, x + np.diag(steps)])
        found = minimize(run.value, x, method="Nelder-Mead", callback=run.stalled,
                         options={"xatol": tolerance, "fatol": run.precision,
                                  "maxiter": maxiter, "initial_simplex": simplex})  # fmt: skip
        gained = best - float(found.fun)
        if gained > 0:
            x, best = np.asarray(found.x), float(found.fun)
        if not gained > run.precision:
            break
    return x, best


def placeable(deflection_rad: FloatArray, corners: Corners) -> bool:
    """Whether every segment keeps :data:`MIN_SEGMENT_SHARE` of the samples: one without
    any leaves its column zero (the fit singular), one with a handful a stiffness that a
    handful of samples say (a search left alone put φ1 where 0.3 % were below it)."""
    return min(reach(deflection_rad, corners)) >= MIN_SEGMENT_SHARE


def reach(deflection_rad: FloatArray, corners: Corners) -> tuple[float, float, float]:
    """The share of samples on each segment (below φ1, between, above φ2)."""
    size = np.abs(np.asarray(deflection_rad, dtype=float)).ravel()
    above1, above2 = (
        float(np.mean(size > corners.phi1_rad)),
        float(np.mean(size > corners.phi2_rad)),
    )
    return 1.0 - above1, above1 - above2, above2


@dataclass(frozen=True)
class CatalogTorques:
    """T1 and T2 [N·m] with their σ, from the stiffnesses and the corners' steps."""

    t1_nm: float
    t1_std_nm: float
    t2_nm: float
    t2_std_nm: float
    phi_rad: tuple[float, float]  # the corners after the Gauss-Newton step (may cross)


def catalog_torques(corners: Corners, coef: FloatArray, cov: FloatArray) -> CatalogTorques:
    """T1 = K1 φ1 and T2 = T1 + K2 (φ2 − φ1) after the corners' step, σ by the delta method.

    ``coef`` holds (K1, K2, K3, c1, c2) [N·m/rad, N·m/rad, N·m/rad, N·m, N·m], the
    coefficients of :func:`basis` and :func:`corner_steps` in one fit, ``cov`` their
    5 × 5 covariance; the corners' steps are c1 / (K1 − K2) and c2 / (K2 − K3) [rad]."""
    k1, k2, k3, c1, c2 = (float(v) for v in coef)
    d1, d2 = k1 - k2, k2 - k3
    phi1 = corners.phi1_rad + (c1 / d1 if d1 else 0.0)
    phi2 = corners.phi2_rad + (c2 / d2 if d2 else 0.0)
    t1 = k1 * phi1
    t2 = t1 + k2 * (phi2 - phi1)
    # Gradients with respect to (K1, K2, K3, c1, c2), φ = φ0 + c / d.
    dphi1 = np.array([-c1 / d1**2, c1 / d1**2, 0.0, 1.0 / d1, 0.0]) if d1 else np.zeros(5)
    dphi2 = np.array([0.0, -c2 / d2**2, c2 / d2**2, 0.0, 1.0 / d2]) if d2 else np.zeros(5)
    grad_t1 = np.array([phi1, 0.0, 0.0, 0.0, 0.0]) + k1 * dphi1
    grad_t2 = grad_t1 + np.array([0.0, phi2 - phi1, 0.0, 0.0, 0.0]) + k2 * (dphi2 - dphi1)
    cov = np.asarray(cov, dtype=float)
    return CatalogTorques(
        t1, math.sqrt(max(float(grad_t1 @ cov @ grad_t1), 0.0)),
        t2, math.sqrt(max(float(grad_t2 @ cov @ grad_t2), 0.0)),
        (phi1, phi2),
    )  # fmt: skip


@dataclass(frozen=True)
class SpringShape:
    """The catalog spring's nonlinear parameters of one joint, as the motor side's
    search finds them (:func:`hgcli.identify.regression.search_spring`)."""

    corners: Corners
    offset_rad: float  # the deflection's zero the terms and the basis are taken about
    hysteresis_velocity: float  # v_h [rad/s] of the internal friction Fh tanh(q̇_e / v_h)
    tangent: tuple[float, float, float] = (0.0, 0.0, 0.0)  # K3, K1 − K3, K2 − K3 [N·m/rad]


# Where q̇_e reverses, the internal friction flips while the joint sticks (q̇_e ≈ 0 for a
# while, the friction ramping from −Fh to Fh), and the column tanh(q̇_e / v_h) takes that
# instant from a rate the filter has smoothed over ε: the spring torque's relations leave
# the rows this many ε either side of each reversal out (on 8 noisy 1-link logs K1..K3's
# bias falls from 0.10/0.16/0.09 % to 0.03/0.05/0.02 % on the link side; at ±6ε σ grows
# past the errors; the motor side keeps every row: docs/harmonic-drives.md).
REVERSAL_WIDTH_EPSILONS = 3.0

# The catalog's raw columns, each filtered by G: the basis b1, b2 (coefficients K1 − K3 and
# K2 − K3, since b1 + b2 + b3 = q_e and E = K3 is the stiffness column's), the corners'
# steps, the segments' indicators (the tangent's) and tanh(q̇_e / v_h).
SPRING_COLUMNS = ("segment1", "segment2", "corner1", "corner2", "share1", "share2", "hysteresis",
                  "hysteresis_step")  # fmt: skip


@dataclass(frozen=True)
class SpringSignals:
    """One joint's deflection about the spring's zero [rad] and its unsmoothed rate
    [rad/s], per segment, untrimmed: what the catalog's columns are made of."""

    deflection: tuple[FloatArray, ...]
    rate: tuple[FloatArray, ...]
    chain: Chain
    trim: int
    every: int = 1  # rows kept: every ``every``-th after the trim (the link side's stride)

    def _keep(self, samples: int) -> slice:
        return slice(self.trim, samples - self.trim, self.every)

    def columns(
        self,
        names: Sequence[str],
        corners: Corners | None,
        velocity: float,
        offset_rad: float = 0.0,
    ) -> dict[str, FloatArray]:
        """G of each raw column ``names`` (:data:`SPRING_COLUMNS`) at ``corners`` of the
        deflection less ``offset_rad``, and v_h = ``velocity`` [rad/s], boundary trimmed and
        the segments stacked: one filter pass for all of them."""
        bank = replace(self.chain, hold=Hold.FOH, realization=Realization.FILTER)
        parts: dict[str, list[FloatArray]] = {name: [] for name in names}
        for q, rate in zip(self.deflection, self.rate, strict=True):
            raw = [_spring_column(name, q - offset_rad, rate, corners, velocity) for name in names]
            filtered = bank(np.column_stack(raw), 1)[0][self._keep(q.size)]
            for k, name in enumerate(names):
                parts[name].append(filtered[:, k])
        return {name: np.concatenate(parts[name]) for name in names}

    def samples(self) -> FloatArray:
        """The deflection's samples [rad], trimmed as the columns are, stacked."""
        return np.concatenate([q[self._keep(q.size)] for q in self.deflection])

    def near_reversals(self, width_s: float) -> BoolArray:
        """The rows (trimmed and stacked as the columns are) within ``width_s`` [s] of a
        reversal of the deflection, a sign change of its unsmoothed rate: where the
        internal friction's column is not the spring's (:data:`REVERSAL_WIDTH_EPSILONS`)."""
        reach = round(width_s / (self.every * self.chain.step_s))
        near = []
        for rate in self.rate:
            kept = rate[self._keep(rate.size)]
            flips = np.flatnonzero(np.diff(np.sign(kept)) != 0)
            near.append(covered(kept.size, flips - reach, flips + reach + 1))
        return np.concatenate(near)

    def kept(self) -> FloatArray:
        """The rows' weights for the fits of a relation with the internal friction: 0
        within :data:`REVERSAL_WIDTH_EPSILONS` ε of a reversal of the deflection, else 1."""
        width = REVERSAL_WIDTH_EPSILONS * self.chain.epsilon_s
        return np.asarray(~self.near_reversals(width), dtype=float)


def spring_signals(
    parts: Sequence[JointSignals],
    offset_rad: float,
    clock_s: float,
    chain: Chain,
    trim: int,
    every: int = 1,
) -> SpringSignals:
    """One joint's deflection q_e − ``offset_rad`` [rad] and its unsmoothed rate, per
    segment of ``parts`` (that joint's column alone); taken ``clock_s`` earlier as the
    motor side takes its terms (:meth:`hgcli.identify.regression.MotorSideTerms.clock_shifted`):
    q_e + θ − θ(t − δ), θ linearly interpolated (its error h² θ̈ / 8 is below the encoders'
    resolution at 1 kHz). The columns go through ``chain``, trimmed by ``trim``, and keep
    every ``every``-th row."""
    bank = replace(chain, hold=Hold.FOH, realization=Realization.FILTER)
    deflections, rates = [], []
    for part in parts:
        q = part.deflection_rad[:, 0] - offset_rad
        if clock_s:
            theta = part.motor_rad[:, 0]
            rows = np.arange(theta.size, dtype=float)
            q = q + theta - np.interp(rows - clock_s / chain.step_s, rows, theta)
        deflections.append(q)
        rates.append(unsmoothed_velocity(bank(q[:, None], 3), chain)[:, 0])
    return SpringSignals(tuple(deflections), tuple(rates), chain, trim, every)


def _spring_column(
    name: str, q: FloatArray, rate: FloatArray, corners: Corners | None, velocity: float
) -> FloatArray:
    """The raw column ``name`` of :data:`SPRING_COLUMNS` of deflections ``q`` [rad]."""
    if name == "hysteresis":
        return np.asarray(np.tanh(rate / velocity))
    if name == "hysteresis_step":  # d tanh(r / v) / d ln v: coefficient Fh Δ ln v_h
        x = rate / velocity
        return np.asarray(-x / np.cosh(np.clip(x, -350.0, 350.0)) ** 2)
    if corners is None:
        raise ValueError(f"the catalog's column {name} needs the corners")
    size = np.abs(q)
    if name in ("segment1", "segment2"):
        return np.asarray(basis(q, corners)[:, int(name == "segment2")])
    if name in ("corner1", "corner2"):
        return np.asarray(corner_steps(q, corners)[:, int(name == "corner2")])
    if name == "share1":
        return np.asarray(size <= corners.phi1_rad, dtype=float)
    return np.asarray((size > corners.phi1_rad) & (size <= corners.phi2_rad), dtype=float)


CORNER_SIGNIFICANCE = 5.0  # |K_a − K_b| / σ below which the corner between is not placed
CORNER_MIN_CHANGE = 0.02  # ... or |K_a − K_b| / K3 below which


def catalog_unknowns(
    fitted: Fit, columns: Mapping[Key, int], shape: SpringShape
) -> dict[Unknown, Quantity | None]:
    """K1, K2, T1, T2, Fh, the loss 2 Fh / K1 [arcmin], v_h and the deflection's zero from
    a fit with the catalog's columns (coefficients K3, K1 − K3, K2 − K3, the corners'
    steps, Fh, the zero's step), σ by the delta method on the fit's covariance. A corner
    between stiffnesses the log does not tell apart (:data:`CORNER_SIGNIFICANCE`) is not
    identified: its torque is left out (None)."""
    order = (Unknown.STIFFNESS, Shape.SEGMENT1, Shape.SEGMENT2, Shape.CORNER1, Shape.CORNER2,
             Unknown.HYSTERESIS_TORQUE)  # fmt: skip
    index = [columns[name] for name in order]
    # (K3, d1, d2, c1, c2, Fh) -> (K1, K2, K3, c1, c2, Fh)
    to_catalog = np.eye(6)
    to_catalog[:3, :3] = [[1.0, 1.0, 0.0], [1.0, 0.0, 1.0], [1.0, 0.0, 0.0]]
    coef = to_catalog @ fitted.coef[index]
    cov = to_catalog @ fitted.cov[np.ix_(index, index)] @ to_catalog.T
    torques = catalog_torques(shape.corners, coef[:5], cov[:5, :5])
    k1, fh = float(coef[0]), float(coef[5])

    phi1, phi2 = torques.phi_rad
    # A step that crosses the corners, or a middle segment narrower than its torques' σ:
    # the fit cannot place them (a linear spring's search leaves T1 = T2 ± 0.005 N·m).
    placed = 0.0 < phi1 < phi2 and torques.t2_nm - torques.t1_nm >= CORNER_SIGNIFICANCE * (
        math.hypot(torques.t1_std_nm, torques.t2_std_nm)
    )

    def apart(a: int, b: int) -> bool:
        """Whether the stiffnesses either side of a corner differ, beyond the search's own
        selection (it places the corners where noise fits best): 5σ and 2 %."""
        variance = cov[a, a] + cov[b, b] - 2.0 * cov[a, b]
        difference = abs(coef[a] - coef[b])
        return placed and bool(
            difference >= CORNER_SIGNIFICANCE * math.sqrt(max(variance, 0.0))
            and difference >= CORNER_MIN_CHANGE * abs(coef[2])
        )

    # loss = 2 Fh / K1 in arcmin: gradient in (K1, Fh)
    scale = 2.0 * ARCMIN_PER_RAD
    grad = np.zeros(6)
    grad[0], grad[5] = -scale * fh / k1**2, scale / k1
    step = columns.get(Shape.OFFSET_STEP)
    zero = (
        Quantity(shape.offset_rad + float(fitted.coef[step]), float(fitted.std[step]))
        if step is not None
        else Quantity(shape.offset_rad, None)
    )
    return {
        Unknown.CATALOG_K1: Quantity(k1, math.sqrt(cov[0, 0])),
        Unknown.CATALOG_K2: Quantity(float(coef[1]), math.sqrt(cov[1, 1])),
        Unknown.CATALOG_T1: Quantity(torques.t1_nm, torques.t1_std_nm) if apart(0, 1) else None,
        Unknown.CATALOG_T2: Quantity(torques.t2_nm, torques.t2_std_nm) if apart(1, 2) else None,
        Unknown.HYSTERESIS_TORQUE: Quantity(fh, math.sqrt(cov[5, 5])),
        Unknown.HYSTERESIS_LOSS: Quantity(scale * fh / k1, math.sqrt(max(grad @ cov @ grad, 0.0))),
        Unknown.HYSTERESIS_VELOCITY: Quantity(shape.hysteresis_velocity),
        Unknown.DEFLECTION_OFFSET: zero,
    }


def unreached(estimate: JointEstimate, deflection: FloatArray) -> JointEstimate:
    """The catalog estimate with a warning naming the corners it could not place and the
    spring torque range [N·m] the log covered (by its stiffnesses at the deflection's
    extremes): a segment beyond that range is not in the data."""
    missing = [n for n, u in (("T1", Unknown.CATALOG_T1), ("T2", Unknown.CATALOG_T2))
               if estimate.get(u) is None]  # fmt: skip
    if not missing:
        return estimate
    k1, k2 = estimate.value(Unknown.CATALOG_K1), estimate.value(Unknown.CATALOG_K2)
    stiffness = [k for k in (k1, k2, estimate.stiffness) if k]
    low, high = (float(v) for v in np.percentile(deflection, (0.5, 99.5)))
    reach = max(abs(low), abs(high)) * (max(stiffness) if stiffness else 0.0)
    said = (
        f"catalog spring: {' and '.join(missing)} not identified (the stiffnesses either side"
        f" do not differ beyond their σ, or the segment between is too narrow); the log's"
        f" spring torque stayed within ±{reach:.3g} N·m: load the joint beyond its T2 in"
        " both directions to place every corner"
    )
    return replace(estimate, warnings=(*estimate.warnings, said))


def segment_moves(fits: tuple[Fit, Fit], names: Sequence[Key]) -> list[NuisanceMove]:
    """How K1 and K2 move from the first fit to the second, where the fits' columns
    ``names`` hold their segments: K = K3 + (K − K3), the stiffness column (first) plus
    the segment's, their σ from both fits' scores (an ε check's, :class:`EpsilonCheck`)."""
    moves = []
    for unknown, column in ((Unknown.CATALOG_K1, Shape.SEGMENT1),
                            (Unknown.CATALOG_K2, Shape.SEGMENT2)):  # fmt: skip
        if column in names:
            weights = np.zeros(len(names))
            weights[[0, list(names).index(column)]] = 1.0
            moves.append(NuisanceMove.between(unknown, fits, weights))
    return moves
