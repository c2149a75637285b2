"""The excitation design: a periodic multisine per joint, scaled to the robot's limits,
its spectrum chosen for the smallest predicted σ of every joint's E.

**Parameterization.** Per joint, harmonics k f₀ of the steady part's fundamental
f₀ = 1 / (T − 2 T_r) (so the data between the ramps hold whole periods), log-spaced over
a band [f_lo, f_hi]; joint j of n takes the harmonics n k + j, so no two joints share a
frequency and their columns stay apart; amplitudes a_k ∝ f_k^(−p) (p = 0: equal
position, 1: equal velocity, 2: equal acceleration per component) and Schroeder's phases
φ_k = −π k (k − 1) / K, whose crest factor is low (more signal under the same peak).

**Limits.** Each joint's amplitudes are scaled by one factor until the first of its
limits binds: peak |q̇|, peak |q̈|, peak |u| (the motor torque the model needs along the motion,
gravity included), peak |q_e|, the position bounds; checked on the sample grid of the
log the plan is for. Torque is not linear in the amplitude (gravity stays, Coriolis
grows as its square), so the factor is found by bisection on the motion itself.

**Criterion.** The motor side's relation u = J θ̈ + b θ̇ + f tanh(θ̇/v) − E q_e + o
(paper (2a)) along the motion, least squares with white noise of the torque's and the
encoders' variance: Σ_j log(σ_Ej / E_j), the D-criterion of the stiffnesses with every
nuisance the fit carries profiled out. A harmonic drive's catalog spring has three
stiffness columns, the segments' (K1, K2, K3 over |q_e| below φ1, between, above φ2),
and the joint's term is the mean of their log(σ_K / K). It ranks spectra (band and p,
over a grid); the σ a plan states is then read from ``hgobs identify`` on the log the
plan would give (:mod:`hgcli.plan.synthesis`), with its own noise, filters and checks.

**Coverage** (catalog spring). A segment the log does not reach is not identified, so a
plan must load each joint beyond T2 in both directions and between T1 and T2 on both
sides, each on :data:`SEGMENT_SHARE` of the samples at least (twice the share the fit
needs per segment, on either side), with :data:`REVERSALS` reversals of the spring
torque or more beyond T2 on each side and between T1 and T2: reversals at several
amplitudes are what the internal friction's loop is read from. Spectra that do not
cover are not ranked; where none does, the limits do not allow it.

**The band.** Below the resonance √(E (1/J + 1/M_jj)) and the observer's reach 1/ε by
a factor (:data:`BAND_MARGIN`): there the motor and link sides no longer move as one
spring, and the filtered relation loses what the observer cannot follow.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np

from hgcli.errors import PlanError
from hgcli.identify.catalog import Corners, basis
from hgcli.model.dynamics import LinkDynamics
from hgcli.plan.reference import JointReference, Plan, Sine
from hgcli.plan.synthesis import (
    COULOMB_TRANSITION_RAD_S,
    Drive,
    Motion,
    Noise,
    along,
    sample_times,
)
from hgcli.signals import BoolArray, FloatArray
from hgcli.sim.spring import SegmentLaw

BAND_MARGIN = 4.0  # f_hi at most this far below the resonance and 1/(2π ε)
COMPONENTS = 8  # sines per joint
SLOPES = (0.0, 1.0, 2.0)  # p of a_k ∝ f_k^(−p) tried
TOPS = (0.1, 0.25, 0.5, 1.0)  # f_hi tried, as shares of the largest the band allows
LOWEST_HZ = 0.2  # f_lo: a slow component for gravity's and the offset's variation
BISECTIONS = 14  # the factor to 2^-14 of its bracket
SAFETY = 0.999  # the factor found, times this: the limits hold on the grid, not at them
COARSE = 4  # the bisection's samples: every this many of the log's
SEGMENT_SHARE = 0.04  # catalog spring: of the samples on each segment, on each side
REVERSALS = 3  # catalog spring: reversals of the spring torque per outer region, at least


@dataclass(frozen=True)
class Limits:
    """Per joint: peak |q̇| [rad/s], |u| [N·m], |q_e| [rad], the position bounds [rad] and
    peak |q̈| [rad/s²] (inf where not limited)."""

    max_velocity: tuple[float, ...]
    max_torque: tuple[float, ...]
    max_deflection: tuple[float, ...]
    position: tuple[tuple[float, float], ...]
    max_acceleration: tuple[float, ...]


@dataclass(frozen=True)
class Peaks:
    """What a motion reaches per joint (the quantities :class:`Limits` bound)."""

    velocity: tuple[float, ...]  # [rad/s]
    torque: tuple[float, ...]  # [N·m]
    deflection: tuple[float, ...]  # [rad]
    position_low: tuple[float, ...]  # [rad]
    position_high: tuple[float, ...]  # [rad]
    acceleration: tuple[float, ...]  # [rad/s²]

    @classmethod
    def of(cls, m: Motion) -> Peaks:
        def peak(x: np.ndarray) -> tuple[float, ...]:
            return tuple(float(v) for v in np.abs(x).max(axis=0))

        return cls(peak(m.link_rate), peak(m.torque_nm), peak(m.deflection_rad),
                   tuple(float(v) for v in m.link_rad.min(axis=0)),
                   tuple(float(v) for v in m.link_rad.max(axis=0)),
                   peak(m.link_acceleration))  # fmt: skip

    def excess(self, limits: Limits, j: int, offset_rad: float) -> float:
        """The largest of joint ``j``'s peaks over its limit (> 1: a limit broken), the
        position's as its excursion from ``offset_rad`` over the bound's (each grows about
        in proportion to the amplitude near a bound)."""
        low, high = limits.position[j]
        return max(self.velocity[j] / limits.max_velocity[j],
                   self.acceleration[j] / limits.max_acceleration[j],
                   self.torque[j] / limits.max_torque[j],
                   self.deflection[j] / limits.max_deflection[j],
                   (self.position_high[j] - offset_rad) / (high - offset_rad),
                   (offset_rad - self.position_low[j]) / (offset_rad - low))  # fmt: skip


@dataclass(frozen=True)
class Robot:
    """What the design needs of the robot: its joints, link dynamics, drives and the
    log it will be recorded in (rate, its sensors' noise, observer ε)."""

    names: tuple[str, ...]
    dynamics: LinkDynamics
    drive: Drive
    rate_hz: float
    noise: Noise
    epsilon_s: float

    def band_top_hz(self, offsets: Sequence[float]) -> float:
        """The highest frequency a plan may use [Hz] (module docstring)."""
        mass = np.diag(self.dynamics.mass_matrix(np.asarray(offsets, dtype=float)[None, :])[0])
        e, j = np.asarray(self.drive.stiffness), np.asarray(self.drive.rotor_inertia)
        resonance = float(np.min(np.sqrt(e * (1.0 / j + 1.0 / mass)))) / (2.0 * math.pi)
        return min(resonance, 1.0 / (2.0 * math.pi * self.epsilon_s)) / BAND_MARGIN


def candidate(
    names: Sequence[str], offsets: Sequence[float], duration_s: float, ramp_s: float,
    band_hz: tuple[float, float], slope: float,
) -> Plan:  # fmt: skip
    """The multisine of the module docstring, unit peak amplitude per joint before scaling."""
    n = len(names)
    f0 = 1.0 / (duration_s - 2.0 * ramp_s)
    lowest, highest = max(band_hz[0] / (n * f0), 1.0), max(band_hz[1] / (n * f0), 2.0)
    base = np.unique(np.round(np.geomspace(lowest, highest, COMPONENTS)).astype(int))
    joints = []
    for j, name in enumerate(names):
        harmonics = n * base + j
        freqs = harmonics * f0
        weights = freqs ** (-slope)
        weights /= weights.sum()
        count = len(harmonics)
        phases = [-math.pi * k * (k - 1) / count for k in range(1, count + 1)]
        joints.append(JointReference(name, float(offsets[j]), tuple(
            Sine(float(f), float(a), float(p) % (2 * math.pi))
            for f, a, p in zip(freqs, weights, phases, strict=True))))  # fmt: skip
    return Plan(duration_s, ramp_s, tuple(joints))


def scaled(plan: Plan, robot: Robot, limits: Limits) -> tuple[Plan, Motion]:
    """``plan`` with each joint's amplitudes scaled until its first limit binds (module
    docstring); PlanError where a joint cannot keep its limits even at rest.

    The bisection reads the peaks on every :data:`COARSE`-th sample (the recursive
    Newton–Euler pass over every row was 60 % of a 3-link 60-s plan's time); the factors
    it finds are then checked, and where needed shrunk, on every sample of the log."""
    fine = sample_times(plan, robot.rate_hz)
    offsets = np.array([j.offset_rad for j in plan.joints])

    def on(t: FloatArray) -> Callable[[FloatArray], Motion]:
        unit = plan.derivatives(t)[:3]
        unit[0] -= offsets  # the sines alone: the motion at factors f is offsets + f × these

        def at(factors: FloatArray) -> Motion:
            link = unit * factors
            link[0] += offsets
            return along(t, link, robot.dynamics, robot.drive)

        return at

    def excess(at: Callable[[FloatArray], Motion], factors: FloatArray) -> FloatArray:
        peaks = Peaks.of(at(factors))
        return np.array([peaks.excess(limits, j, offsets[j]) for j in range(len(factors))])

    def kept(at: Callable[[FloatArray], Motion], factors: FloatArray) -> BoolArray:
        return np.asarray(excess(at, factors) <= 1.0)

    coarse, exact = on(fine[::COARSE]), on(fine)
    n = len(plan.joints)
    for j, name in enumerate(robot.names):  # (before any peak is read against its bounds)
        low_rad, high_rad = limits.position[j]
        if not low_rad < offsets[j] < high_rad:
            raise PlanError(None, f"{name}: its offset {offsets[j]:g} rad is not inside its"
                            f" position bounds [{low_rad:g}, {high_rad:g}] rad: move"
                            " --offset")  # fmt: skip
    rest = Peaks.of(exact(np.zeros(n)))
    for j, name in enumerate(robot.names):
        if rest.excess(limits, j, offsets[j]) > 1.0:
            raise PlanError(None, f"{name}: holding its offset already breaks a limit"
                            f" (torque {rest.torque[j]:.3g} N·m, deflection"
                            f" {rest.deflection[j]:.3g} rad): raise --max-torque /"
                            " --max-deflection or move the offset")  # fmt: skip
    low, high = np.zeros(n), np.ones(n)
    while True:  # an upper bracket: every joint past a limit (or far out)
        grow = kept(coarse, high) & (high < 1e3)
        if not grow.any():
            break
        high = np.where(grow, 2.0 * high, high)
    for _ in range(BISECTIONS):  # every joint at once: the others' motion loads each
        mid = 0.5 * (low + high)
        ok = kept(coarse, mid)
        low, high = np.where(ok, mid, low), np.where(ok, high, mid)
    factors = low * SAFETY
    # Between the coarse samples, or by the joints' coupling, a limit may still break on
    # the log's grid: shrink those joints. A peak is about linear in its factor near the
    # bound but not proportional to it (the torque holding gravity stays), so the step is
    # the secant's through the last two readings; a plain factor/excess step crawled where
    # gravity held most of the torque (45 full-rate passes per candidate, a 3-link 60-s plan).
    over = excess(exact, factors)
    before: tuple[FloatArray, FloatArray] | None = None
    while (over > 1.0).any():
        step = factors * SAFETY / over
        if before is not None:
            with np.errstate(divide="ignore", invalid="ignore"):
                slope = (over - before[1]) / (factors - before[0])
                secant = factors + (SAFETY - over) / slope
            step = np.where((slope > 0) & (secant > 0) & (secant < factors), secant, step)
        before = (factors, over)
        factors = np.where(over > 1.0, step, factors)
        over = excess(exact, factors)
    joints = tuple(j.scaled(float(f)) for j, f in zip(plan.joints, factors, strict=True))
    return replace(plan, joints=joints), exact(factors)


def criterion(m: Motion, robot: Robot) -> float:
    """Σ_j log(σ_Ej / E_j) of the motor side's least squares along ``m`` (module docstring)."""
    dtheta, ddtheta, deflection = m.motor_rate, m.motor_acceleration, m.deflection_rad
    total, peak = 0.0, float(np.abs(m.torque_nm).max())
    law = robot.drive.catalog
    for j, e in enumerate(robot.drive.stiffness):
        torque_sigma = robot.noise.torque_std(j, peak)
        noise = torque_sigma**2 + e**2 * robot.noise.deflection_variance(j) + 1e-30
        if law is None:
            spring, nominal = deflection[:, j : j + 1], np.array([e])
        else:
            phi1, phi2 = law.corners_rad
            spring = basis(deflection[:, j], Corners(float(phi1[j]), float(phi2[j])))
            nominal = np.array([law.k1[j], law.k2[j], e])
        x = np.column_stack([ddtheta[:, j], dtheta[:, j],
                             np.tanh(dtheta[:, j] / COULOMB_TRANSITION_RAD_S),
                             spring, np.ones(len(m.t_s))])  # fmt: skip
        scale = np.linalg.norm(x, axis=0)
        scale[scale == 0] = 1.0
        cov = np.linalg.pinv((x / scale).T @ (x / scale)) * noise
        k = np.arange(3, 3 + len(nominal))
        variances = np.maximum(cov[k, k] / scale[k] ** 2, 1e-300)
        total += float(np.mean(0.5 * np.log(variances) - np.log(nominal)))
    return total


@dataclass(frozen=True)
class Coverage:
    """Where one joint's spring torque goes over a plan (catalog spring): the shares of
    the samples below T1, between T1 and T2 on the negative and positive sides, beyond
    T2 on either side, and the reversals (turning points) of the torque in each of those
    four outer regions."""

    below_t1: float
    between: tuple[float, float]  # (negative, positive)
    beyond: tuple[float, float]
    reversals_between: tuple[int, int]
    reversals_beyond: tuple[int, int]
    range_nm: tuple[float, float]  # the spring torque's least and greatest [N·m]

    @classmethod
    def of(cls, m: Motion, law: SegmentLaw) -> tuple[Coverage, ...]:
        """Every joint's coverage along ``m``."""
        # the torque the spring carries, τ_K(q_e) = −τ_link, sign as the deflection's
        torques = law.elastic(m.deflection_rad)
        return tuple(cls._joint(torques[:, j], float(law.t1[j]), float(law.t2[j]))
                     for j in range(torques.shape[1]))  # fmt: skip

    @classmethod
    def _joint(cls, torque: FloatArray, t1: float, t2: float) -> Coverage:
        regions = (torque < -t2, (torque >= -t2) & (torque < -t1),
                   (torque > t1) & (torque <= t2), torque > t2)  # fmt: skip
        rate = np.diff(torque)
        turns = np.flatnonzero(np.sign(rate[1:]) * np.sign(rate[:-1]) < 0) + 1
        counts = [int(np.count_nonzero(r[turns])) for r in regions]
        shares = [float(np.mean(r)) for r in regions]
        return cls(float(np.mean(np.abs(torque) <= t1)), (shares[1], shares[2]),
                   (shares[0], shares[3]), (counts[1], counts[2]), (counts[0], counts[3]),
                   (float(torque.min()), float(torque.max())))  # fmt: skip

    def missing(self) -> list[str]:
        """What the joint's plan lacks (module docstring), each as a phrase; [] if none."""
        out = []
        for what, shares in (("beyond T2", self.beyond), ("between T1 and T2", self.between)):
            if min(shares) < SEGMENT_SHARE:
                out.append(f"{what} on both sides {100 * SEGMENT_SHARE:g} % of the time"
                           f" (reached: {100 * shares[0]:.2g} % negative,"
                           f" {100 * shares[1]:.2g} % positive)")  # fmt: skip
        if self.below_t1 < SEGMENT_SHARE:
            out.append(f"below T1 {100 * SEGMENT_SHARE:g} % of the time"
                       f" (reached: {100 * self.below_t1:.2g} %)")  # fmt: skip
        turns = (*self.reversals_between, *self.reversals_beyond)
        if not out and min(turns) < REVERSALS:
            out.append(f"{REVERSALS} reversals beyond T2 and between T1 and T2 on each side"
                       f" (reached: {', '.join(map(str, turns))})")  # fmt: skip
        return out

    @property
    def complete(self) -> bool:
        """Whether every segment is loaded enough on both sides (module docstring)."""
        return not self.missing()


@dataclass(frozen=True)
class Design:
    """The chosen plan, its motion and peaks, and per joint its catalog spring's
    coverage (() for a linear spring)."""

    plan: Plan
    motion: Motion
    peaks: Peaks
    coverage: tuple[Coverage, ...] = ()


def design(
    robot: Robot, duration_s: float, ramp_s: float, offsets: Sequence[float], limits: Limits
) -> Design:
    """The plan of the grid of bands and slopes (:data:`TOPS`, :data:`SLOPES`) whose
    motion, scaled to ``limits``, has the smallest :func:`criterion`."""
    top = robot.band_top_hz(offsets)
    steady = duration_s - 2.0 * ramp_s
    if steady * LOWEST_HZ < 2.0:
        raise PlanError(None, f"{duration_s:g} s leaves {steady:g} s between the ramps: under two"
                        f" periods of {LOWEST_HZ:g} Hz, the slowest useful frequency;"
                        " plan a longer --duration")  # fmt: skip
    if top <= LOWEST_HZ * 2.0:
        raise PlanError(None, f"the band below the resonance and the observer's reach ends at"
                        f" {top:.3g} Hz, no band above {LOWEST_HZ:g} Hz is left: check"
                        " --stiffness (too soft for these rotor inertias?)")  # fmt: skip
    best: tuple[float, Design] | None = None
    tried: list[tuple[Coverage, ...]] = []
    law = robot.drive.catalog
    for share in TOPS:
        band = (LOWEST_HZ, max(share * top, 2.0 * LOWEST_HZ))
        for slope in SLOPES:
            plan, m = scaled(candidate(robot.names, offsets, duration_s, ramp_s, band, slope),
                             robot, limits)  # fmt: skip
            coverage = () if law is None else Coverage.of(m, law)
            tried.append(coverage)
            if not all(c.complete for c in coverage):
                continue
            value = criterion(m, robot)
            if best is None or value < best[0]:
                best = (value, Design(plan, m, Peaks.of(m), coverage))
    if best is None:
        raise _uncovered(robot, tried)
    return best[1]


def _uncovered(robot: Robot, tried: Sequence[tuple[Coverage, ...]]) -> PlanError:
    """The error where no spectrum covers the catalog segments (``tried``: each
    candidate's coverage per joint): the joint that fell short on most, the spring torque
    range its widest plan reached and what to change."""
    law = robot.drive.catalog
    assert law is not None
    short = [sum(not c[j].complete for c in tried) for j in range(len(robot.names))]
    j = int(np.argmax(short))
    reach = max((c[j] for c in tried), key=lambda c: min(-c.range_nm[0], c.range_nm[1]))
    low, high = reach.range_nm
    return PlanError(None, f"{robot.names[j]}: within these limits its spring torque stays"
                     f" within {low:.3g} to {high:.3g} N·m (T1 = {law.t1[j]:.3g}, T2 ="
                     f" {law.t2[j]:.3g} N·m), so no plan loads it {'; '.join(reach.missing())}:"
                     " raise --max-torque / --max-velocity, or move --offset to where"
                     " gravity loads it less")  # fmt: skip
