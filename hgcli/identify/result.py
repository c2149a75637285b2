"""Values identification returns (pure data; exporters turn them into JSON/CSV)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from enum import Enum
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from hgcli.identify.covariance import Fit, beyond_noise, combined_std
from hgcli.identify.settings import ExcitationLimits, Method, Spring
from hgcli.identify.unknowns import Quantity, Unknown
from hgcli.observer.modes import Hold, Passes

if TYPE_CHECKING:
    from hgcli.identify.spring_curve import SpringCurve


@dataclass(frozen=True)
class Excitation:
    """How much the log excites one joint."""

    deflection_rms_rad: float  # RMS of q_e
    deflection_std_rad: float  # standard deviation of q_e (its variation)
    deflection_noise_rad: float  # noise floor of q_e
    snr: float  # deflection_std_rad / deflection_noise_rad
    condition: float  # of the normalized regressor (regression), NaN for paper
    informative_fraction: float  # share of samples used (paper), 1 for regression

    @classmethod
    def of(
        cls,
        deflection_rad: NDArray[np.float64],
        noise_rad: float,
        condition: float = float("nan"),
        informative_fraction: float = 1.0,
    ) -> Excitation:
        """Measures of one joint's deflection signal against its noise floor."""
        std = float(np.std(deflection_rad))
        return cls(
            deflection_rms_rad=float(np.sqrt(np.mean(deflection_rad**2))),
            deflection_std_rad=std,
            deflection_noise_rad=noise_rad,
            snr=std / noise_rad if noise_rad > 0 else float("inf"),
            condition=condition,
            informative_fraction=informative_fraction,
        )


@dataclass(frozen=True)
class Evidence:
    """How well one relation's model explains its own signal (one joint).

    ``misfit``: residual RMS over the RMS of the spring torque it identifies (E × the
    filtered deflection's spread): 0 for a perfect model, of order 1 when the model
    leaves as much unexplained as the spring explains. ``residual_correlation``: the
    residual's autocorrelation at ``CORRELATION_LAG_EPSILONS`` ε: noise after the
    observer filter has forgotten itself by then; a model error follows the motion.
    """

    misfit: float
    residual_correlation: float

    @classmethod
    def of(cls, fitted: Fit, stiffness: float, deflection_std_rad: float, lag: int) -> Evidence:
        """A fit's evidence: its residual against E × the filtered deflection's spread,
        and the residual's autocorrelation ``lag`` rows (20ε) on."""
        spring = max(abs(stiffness) * deflection_std_rad, 1e-300)
        return cls(fitted.residual_rms / spring, fitted.residual_correlation(lag))

    def poor(self) -> bool:
        """Whether the relation's own fit rules it out as a source of E: a residual over a
        quarter of the spring torque that is not noise, or over 5 % and following the
        motion. (Noise alone is not a model error: on a 10-minute 7-joint log the distal
        joint's motor side left 32 % of its small spring torque as white residual,
        correlation 0.00, its E 0.24 % precise and 0.75σ from the link side's, and was
        ruled out with "suspect the torque signal".)"""
        return (self.misfit > MAX_MISFIT and self.residual_correlation > NOISE_CORRELATION) or (
            self.misfit > STRUCTURED_MISFIT and self.residual_correlation > STRUCTURED_CORRELATION
        )

    def describe(self) -> str:
        return (
            f"residual {100 * self.misfit:.3g}% of the spring torque,"
            f" correlation {self.residual_correlation:.2f} at {CORRELATION_LAG_EPSILONS:g}ε"
        )


class Relation(Enum):
    """A relation that identifies E (hgcli.identify.joint); the value is its name."""

    MOTOR = "motor"
    LINK = "link"
    SPRING = "spring"


def side_name(relations: frozenset[Relation]) -> str:
    """How the table, JSON and CSV name a set of trusted relations: ``both`` for the motor
    and link sides, else their names joined by ``+`` (``motor+spring``), ``none``."""
    if relations == {Relation.MOTOR, Relation.LINK}:
        return "both"
    return "+".join(r.value for r in Relation if r in relations) or "none"


def parse_side(name: str) -> frozenset[Relation]:
    """The relations a :func:`side_name` names (ValueError for a name it cannot give)."""
    relations = (
        frozenset({Relation.MOTOR, Relation.LINK})
        if name == "both"
        else frozenset(Relation(part) for part in name.split("+") if name != "none")
    )
    if side_name(relations) != name:
        raise ValueError(f"not a trusted side: {name!r}")
    return relations


class Assumption(Enum):
    """An assumption a relation's E rests on; the value is its JSON name."""

    TORQUE_SCALE = "torque_scale"  # the logged motor torque is the acting one
    URDF = "urdf"  # the URDF's masses, inertias (and the gravity vector)
    SENSOR_SCALE = "sensor_scale"  # the joint torque sensors read the joint's torque

    @property
    def shown(self) -> str:
        """Its name in the table."""
        return {"torque_scale": "torque scale", "urdf": "URDF",
                "sensor_scale": "sensor scale"}[self.value]  # fmt: skip

    @staticmethod
    def listed(assumptions: Sequence[Assumption]) -> str:
        """Assumptions as a table cell names them ("—" for none)."""
        return ", ".join(a.shown for a in assumptions) or "—"


@dataclass(frozen=True)
class NuisanceMove:
    """How a nuisance moves when ε is doubled (:class:`EpsilonCheck`), in its unit."""

    unknown: Unknown
    moved: float  # at ε minus at 2ε
    noise: float  # σ of that move from the noise alone

    @classmethod
    def between(
        cls,
        unknown: Unknown,
        fits: tuple[Fit, Fit],
        coefficient: int | NDArray[np.float64],
        scale: float = 1.0,
    ) -> NuisanceMove:
        """The move of ``coefficient`` (an index, or weights of the coefficients) from the
        fit at ε to the fit at 2ε (same rows, same K), times ``scale`` (to its unit)."""
        at, twice = fits
        if isinstance(coefficient, int):
            moved = float(at.coef[coefficient] - twice.coef[coefficient])
        else:
            moved = float((at.coef - twice.coef) @ coefficient)
        return cls(unknown, moved * scale,
                   combined_std([(at, 1.0), (twice, -1.0)], coefficient) * abs(scale))  # fmt: skip

    @property
    def error(self) -> float:
        """Its error at ε beyond noise, signed, in its unit, by the same law as E's (one
        discretization error moves every coefficient of the fit): 16/15 of the move beyond
        its noise. A nuisance whose error grows with ε is read wider than it is; a fit at
        4ε to tell the laws apart costs more in noise than it gains
        (docs/identification.md)."""
        return 16.0 / 15.0 * _signed_beyond_noise(self.moved, self.noise)


@dataclass(frozen=True)
class CheckedError:
    """A nuisance's error at ε as its ε check reads it, with its sign, and the part of its
    σ (in quadrature) that reading accounts for [the nuisance's unit]: where two
    estimates are combined (the torque offset o = E (c_motor − c_link)), errors of
    opposite sign add, and the sum's σ must carry them with their signs (on noise-free
    1-link logs c_motor erred −0.14 µrad, c_link +0.06, each at 1σ: o at 1.31σ)."""

    unknown: Unknown
    error: float
    allowance: float  # ≥ |error|


def _signed_beyond_noise(difference: float, noise_std: float) -> float:
    return math.copysign(beyond_noise(difference, noise_std), difference)


# How well an ε check reads the error it finds, as a share of its reading: 1-10 %
# measured on simulated logs (hgcli.identify.joint's module docs; 50 % on one motor side).
CHECK_ACCURACY = 0.1


@dataclass(frozen=True)
class EpsilonCheck:
    """How E moves when the observer's ε is doubled (same rows, same design) [N·m/rad],
    and for the link side also when the sample rate is halved.

    The relation is exact for any ε once every term passes the same filter, but for what
    the discretization leaves: the torque held while the angles are interpolated, an
    error H that falls as (h/ε)⁴ (docs/identification.md). E at 2ε then carries 1/16 of
    H, so the move is 15/16 H, plus noise of σ ``noise``. The link side's extrapolated E
    can also keep an error A that grows with ε (what its torque's commutator term and
    extrapolation leave of the rigid-body terms' variation over the pass band), which
    can cancel H in that move; there H is read from the fit at half the sample rate
    (every other sample, same ε), which carries 16 H: ``half_rate_moved`` = 15 H, its
    noise a fifteenth of the fits'. The rest of the ε move is A's, A(ε) = −(that
    rest)/15 for an ε⁴ term."""

    moved: float  # E at ε minus E at 2ε (link side: both extrapolated)
    noise: float  # σ of that move from the noise alone (the fits' scores together)
    half_rate_moved: float | None = None  # link side: E at half the rate minus E
    nuisances: tuple[NuisanceMove, ...] = ()  # motor side: every other fitted unknown's

    @property
    def systematic(self) -> float:
        """The error at ε the checks show beyond noise [N·m/rad]."""
        hold, rest = self._parts()
        return math.hypot(hold, rest)

    @property
    def signed_systematic(self) -> float:
        """What the checks leave uncertain where their parts are read with their signs:
        the signed error, and a :data:`CHECK_ACCURACY` of each part in quadrature. Where
        H and A cancel (the link side's deflection offset on a 2-link arm's distal joint:
        H +0.13, A −0.12 µrad, its error within its noise of 0.05) the sum of their
        magnitudes is no error the estimate carries [unit of the checked coefficient]."""
        hold, rest = self._parts()
        return math.hypot(hold + rest, CHECK_ACCURACY * math.hypot(hold, rest))

    @property
    def error(self) -> float:
        """That error with its sign (E at ε minus the truth, as the checks read it)
        [N·m/rad]: where relations are pooled, errors of opposite sign cancel in the
        mean, and so they must in its σ (hgcli.identify.joint)."""
        hold, rest = self._parts()
        return hold + rest

    def _parts(self) -> tuple[float, float]:
        """(H, A) at ε, signed: the hold error (half-rate fit) and the rest of the ε
        move beyond noise, read by the ε⁻⁴ law (H) or the ε⁴ law (A); without a
        half-rate fit all of the move is H's."""
        if self.half_rate_moved is None:
            return 16.0 / 15.0 * _signed_beyond_noise(self.moved, self.noise), 0.0
        hold = self.half_rate_moved / 15.0
        return hold, -_signed_beyond_noise(self.moved - 15.0 / 16.0 * hold, self.noise) / 15.0


CORRELATION_LAG_EPSILONS = 20.0
MAX_MISFIT = 0.25  # a residual over a quarter of the spring torque: the model is wrong
STRUCTURED_MISFIT = 0.05  # ... or over 5% and following the motion
STRUCTURED_CORRELATION = 0.8
NOISE_CORRELATION = 0.2  # at 20ε filtered noise has forgotten itself (≈ 0): above, it is not


@dataclass(frozen=True)
class JointEstimate:
    """One method's estimate for one joint.

    ``quantities`` holds a :class:`~hgcli.identify.unknowns.Quantity` for every unknown
    the method has a number for (the registry in :mod:`hgcli.identify.unknowns` names
    and unitizes them); a joint that is not identified has no stiffness and nothing but
    what the robot file gave (its rotor inertia), and says why in ``warnings``.
    """

    name: str
    method: Method
    quantities: Mapping[Unknown, Quantity]
    residual_rms_nm: float  # of the method's (filtered) relation [N·m]
    r_squared: float
    excitation: Excitation
    stiffness_ci95: tuple[float, float] | None = None  # 95% interval [N·m/rad]
    stiffness_std_textbook: float | None = None  # σ²(XᵀX)⁻¹ (regression); not calibrated
    stiffness_dof: int | None = None  # degrees of freedom of stiffness_std (Student's t)
    stiffness_offset_spread: float = 0.0  # part of stiffness_std (in quadrature) [N·m/rad]:
    # how far the fit with a deflection-offset constant that was not applied puts E,
    # beyond what the noise moves it by
    stiffness_systematic: float = 0.0  # part of stiffness_std (in quadrature) [N·m/rad]:
    # the discretization's error at ε that the ε check shows (EpsilonCheck.systematic)
    epsilon_check: EpsilonCheck | None = None  # where the relation was fitted at 2ε too
    checked_errors: tuple[CheckedError, ...] = ()  # its nuisances' errors as their checks read
    stiffness_pooling_scale: float = 1.0  # joint: S ≥ 1 its pooled σ was scaled by, where
    # the relations differ beyond their σ (hgcli.identify.joint)
    side_disagreement_sigma: float | None = None  # |scale − 1| / σ: motor vs link side (joint)
    sides_agree: bool | None = None  # joint: the relations agree within their uncertainty
    evidence: Evidence | None = None  # of this method's own fit (regression, link, spring)
    trusted_side: frozenset[Relation] | None = None  # joint: the relations trusted (none: ∅)
    trust_reason: str | None = None  # joint: one line on why
    unchecked: tuple[Assumption, ...] = ()  # rested on unchecked (identify.assumptions)
    warnings: tuple[str, ...] = ()

    def get(self, unknown: Unknown) -> Quantity | None:
        return self.quantities.get(unknown)

    def checked_error(self, unknown: Unknown) -> CheckedError:
        """``unknown``'s error as its ε check reads it (0 where none does)."""
        return next((e for e in self.checked_errors if e.unknown is unknown),
                    CheckedError(unknown, 0.0, 0.0))  # fmt: skip

    def value(self, unknown: Unknown) -> float | None:
        found = self.quantities.get(unknown)
        return None if found is None else found.value

    def std(self, unknown: Unknown) -> float | None:
        found = self.quantities.get(unknown)
        return None if found is None else found.std

    def widened(self, extra: float) -> JointEstimate:
        """A copy with E's σ widened by ``extra`` [N·m/rad] in quadrature (its 95% interval
        by the same factor); unchanged when not identified or ``extra`` is 0."""
        found = self.get(Unknown.STIFFNESS)
        if found is None or found.std is None or not extra:
            return self
        std = math.hypot(found.std, extra)
        interval = self.stiffness_ci95
        if interval is not None and found.std > 0:
            factor, value = std / found.std, found.value
            interval = (value - (value - interval[0]) * factor,
                        value + (interval[1] - value) * factor)  # fmt: skip
        widened = self.updated({Unknown.STIFFNESS: Quantity(found.value, std)})
        return replace(widened, stiffness_ci95=interval)

    def allowing(self, extra: Mapping[Unknown, float]) -> JointEstimate:
        """A copy with each unknown's σ widened by ``extra`` (its unit) in quadrature, E's
        95 % interval with it (:meth:`widened`)."""
        out = self.widened(extra.get(Unknown.STIFFNESS, 0.0))
        return out.updated({
            unknown: Quantity(found.value, math.hypot(found.std, more))
            for unknown, more in extra.items()
            if unknown is not Unknown.STIFFNESS
            and (found := out.get(unknown)) is not None and found.std is not None
        })  # fmt: skip

    def checked(self, check: EpsilonCheck | None) -> JointEstimate:
        """A copy carrying ``check``, E's σ and each checked nuisance's widened by its
        systematic part (the readings kept, signed, as ``checked_errors``)."""
        if check is None:
            return self
        part = check.systematic
        errors = tuple(CheckedError(m.unknown, m.error, abs(m.error)) for m in check.nuisances)
        extra = {Unknown.STIFFNESS: part, **{e.unknown: e.allowance for e in errors}}
        return replace(self.allowing(extra), epsilon_check=check, stiffness_systematic=part,
                       checked_errors=errors)  # fmt: skip

    def updated(self, changes: Mapping[Unknown, Quantity | None]) -> JointEstimate:
        """A copy with ``changes`` applied (None removes an unknown)."""
        merged = {**self.quantities, **changes}
        return replace(self, quantities={u: q for u, q in merged.items() if q is not None})

    @property
    def trusted(self) -> str | None:
        """The trusted relations' name (:func:`side_name`); None for a single method."""
        return None if self.trusted_side is None else side_name(self.trusted_side)

    @property
    def stiffness(self) -> float | None:
        """E [N·m/rad], None when not identified."""
        return self.value(Unknown.STIFFNESS)

    @property
    def stiffness_std(self) -> float | None:
        """1σ of E [N·m/rad]."""
        return self.std(Unknown.STIFFNESS)

    @property
    def identified(self) -> bool:
        return Unknown.STIFFNESS in self.quantities

    @classmethod
    def stiffness_only(
        cls,
        name: str,
        method: Method,
        stiffness: float,
        std: float,
        half_width_95: float,
        rotor_inertia: float | None,
        residual_rms_nm: float,
        r_squared: float,
        excitation: Excitation,
        std_textbook: float | None = None,
        dof: int | None = None,
    ) -> JointEstimate:
        """An estimate of E alone (no friction or J estimated): the paper and link-side methods."""
        return cls(
            name=name, method=method,
            quantities={Unknown.STIFFNESS: Quantity(stiffness, std), **given(rotor_inertia)},
            residual_rms_nm=residual_rms_nm, r_squared=r_squared, excitation=excitation,
            stiffness_ci95=(stiffness - half_width_95, stiffness + half_width_95),
            stiffness_std_textbook=std_textbook, stiffness_dof=dof,
        )  # fmt: skip

    @classmethod
    def of_fit(
        cls,
        name: str,
        method: Method,
        fitted: Fit,
        std: float,
        excitation: Excitation,
        rotor_inertia: float | None,
        limits: ExcitationLimits,
    ) -> JointEstimate:
        """A relation's E from ``fitted`` (its first column) with σ ``std`` [N·m/rad], the
        95 % interval scaled alike; or the joint's refusal (:func:`stiffness_refusal`)."""
        e_hat = float(fitted.coef[0])
        reason = stiffness_refusal(excitation, e_hat, std, limits)
        if reason is not None:
            return cls.refused(name, method, excitation, reason, rotor_inertia)
        return cls.stiffness_only(
            name, method, e_hat, std, float(fitted.half_width(0.95)[0] / fitted.std[0]) * std,
            rotor_inertia, fitted.residual_rms, fitted.r_squared, excitation,
            float(np.sqrt(fitted.cov_textbook[0, 0])), fitted.dof,
        )  # fmt: skip

    def withheld(self) -> JointEstimate:
        """This estimate without any number of its own: what a joint whose headline method
        gives no number shows for every method (its warnings, the log's excitation and
        the robot file's J stay)."""
        nan = float("nan")
        return replace(
            self,
            quantities=given(_given_inertia(self)),
            residual_rms_nm=nan, r_squared=nan, stiffness_ci95=None,
            stiffness_std_textbook=None, stiffness_dof=None, stiffness_offset_spread=nan,
            stiffness_systematic=nan, epsilon_check=None, checked_errors=(),
            side_disagreement_sigma=None,
            evidence=None, unchecked=(), stiffness_pooling_scale=nan,
        )  # fmt: skip

    @classmethod
    def refused(
        cls,
        name: str,
        method: Method,
        excitation: Excitation,
        reason: str,
        rotor_inertia: float | None,
    ) -> JointEstimate:
        """No number for this joint, and why."""
        nan = float("nan")
        return cls(
            name=name,
            method=method,
            quantities=given(rotor_inertia),
            residual_rms_nm=nan,
            r_squared=nan,
            excitation=excitation,
            stiffness_offset_spread=nan,
            stiffness_systematic=nan,
            stiffness_pooling_scale=nan,
            warnings=(reason,),
        )


def stiffness_refusal(
    excitation: Excitation, stiffness: float, std: float, limits: ExcitationLimits
) -> str | None:
    """Why a relation's E [N·m/rad] ± ``std`` gets no number, or None."""
    if excitation.snr < limits.min_deflection_snr:
        return f"too little excitation: deflection only {excitation.snr:.1f}x its noise"
    if not stiffness > limits.min_significance * std:
        return f"stiffness {stiffness:.4g} ± {std:.2g} N·m/rad is not significantly positive"
    return None


def _given_inertia(estimate: JointEstimate) -> float | None:
    """The rotor inertia the robot file gave (a quantity without σ), or None."""
    found = estimate.get(Unknown.ROTOR_INERTIA)
    return found.value if found is not None and found.std is None else None


def given(rotor_inertia: float | None) -> dict[Unknown, Quantity]:
    """The robot file's rotor inertia as a quantity without σ (or nothing)."""
    return {} if rotor_inertia is None else {Unknown.ROTOR_INERTIA: Quantity(rotor_inertia)}


@dataclass(frozen=True)
class ObserverReport:
    """Observer settings actually used."""

    epsilon_s: float
    epsilon_auto: bool
    velocity_poles: tuple[complex, ...]  # normalized (× 1/ε)
    immersion_poles: tuple[complex, ...]
    passes: Passes
    torque_hold: Hold
    torque_hold_basis: str  # set, resampled, or how the log decided (hgcli.identify.hold)
    boundary_layer_s: float
    sample_step_s: float
    segments: int = 1  # gap-free stretches the observer ran over
    segments_used: int = 1  # long enough to outlast the boundary layer
    resampled: bool = False  # signals were brought onto a common grid (torque then FOH)


@dataclass(frozen=True)
class Identification:
    """Every method's estimates for every joint, and the settings used."""

    method: Method  # the headline method
    observer: ObserverReport
    estimates: dict[Method, tuple[JointEstimate, ...]] = field(default_factory=dict)
    spring: Spring = Spring.LINEAR  # the spring law every estimate fitted
    # per joint, the motor side's measured torque-deflection curve (None: no motor torque)
    spring_curves: tuple[SpringCurve | None, ...] = ()

    @property
    def joints(self) -> tuple[JointEstimate, ...]:
        """The headline method's estimates, robot joint order."""
        return self.estimates[self.method]
