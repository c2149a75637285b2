"""One log's identification as named steps: the observer designed (ε, its filters), the
motor side, the link side, the joint torque sensors, the joint solution and the headline."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np

from hgcli.errors import BadSamplesError, IdentificationError, UsageError
from hgcli.identify import joint, link_side, paper, regression, spring_side
from hgcli.identify.assumptions import unchecked
from hgcli.identify.context import FitContext
from hgcli.identify.hold import HoldDecision, decided
from hgcli.identify.methods import Needs, lacking
from hgcli.identify.result import (
    CORRELATION_LAG_EPSILONS,
    Identification,
    JointEstimate,
    ObserverReport,
    Relation,
)
from hgcli.identify.settings import IdentifySettings, Method
from hgcli.identify.spring_curve import SpringCurve
from hgcli.identify.unknowns import Unknown
from hgcli.model.dynamics import LinkDynamics
from hgcli.observer.chain import Chain, Realization
from hgcli.observer.epsilon import EPSILON_MIN_STEPS, choose_epsilon
from hgcli.observer.modes import Hold
from hgcli.signals import UNIFORM_STEP_TOLERANCE, JointSignals


def check_grid(signals: JointSignals) -> float:
    """The uniform sample step [s]; raises when samples are not on one grid."""
    if signals.samples < 100:
        raise IdentificationError(None, f"only {signals.samples} samples; need at least 100")
    steps = np.diff(signals.stamps_ns)
    if np.any(steps <= 0):
        raise BadSamplesError(None, "sample stamps are not strictly increasing")
    median = float(np.median(steps))
    jitter = float(np.max(np.abs(steps - median)) / median)
    if jitter > UNIFORM_STEP_TOLERANCE:
        raise BadSamplesError(
            None,
            f"sample steps vary by up to {100 * jitter:.1f}% of the median"
            f" {median * 1e-6:.3f} ms; hgobs needs a uniform grid",
        )
    for name, values in (
        ("link angle", signals.link_rad),
        ("motor angle", signals.motor_rad),
        ("motor torque", signals.torque_nm),
        ("joint torque sensor", signals.spring_nm),
    ):
        if values is None:
            continue
        bad = ~np.isfinite(values)
        if bad.any():
            rows, cols = np.nonzero(bad)
            t0 = (signals.stamps_ns[rows.min()] - signals.stamps_ns[0]) * 1e-9
            t1 = (signals.stamps_ns[rows.max()] - signals.stamps_ns[0]) * 1e-9
            joints = sorted({signals.names[c] for c in cols})
            raise BadSamplesError(
                None,
                f"{int(bad.sum())} non-finite {name} samples (joints {', '.join(joints)})"
                f" between t = {t0:.3f} s and {t1:.3f} s",
            )
    return median * 1e-9


NO_TORQUE = f"no {Needs.TORQUE.value} (its effort is empty): this relation needs it"
# The catalog spring is fitted on the motor side, the link side and the joint torque
# sensors' relation; the paper's methods fit E q_e and would report another spring's number.
LINEAR_ONLY = (
    "--spring catalog is fitted on the motor side, the link side and the torque sensors'"
    " relation only: this relation holds a linear spring"
)


# A move of E between a user's ε and 2ε is said beyond both: 2σ of the move's noise (the
# 95% half-width) and 0.01% of E (noise-free logs have tiny σ; such a move matters to no one).
EPSILON_SENSITIVITY_SIGMAS = 2.0
EPSILON_SENSITIVITY_RELATIVE = 1e-4
CLOCK_DISAGREEMENT = 2.0  # σ of their difference: the motor side's clock column is suspect


def _epsilon_warnings(estimates: Sequence[JointEstimate], epsilon: float) -> dict[str, str]:
    """Per joint, a warning where a user's ε leaves the motor side's E depending on ε: its
    :class:`~hgcli.identify.result.EpsilonCheck` moved beyond its noise (the automatic
    choice keeps that move small; either way it is part of σ)."""
    out = {}
    for e in estimates:
        check, value = e.epsilon_check, e.stiffness
        if check is None or value is None:
            continue
        if abs(check.moved) > max(EPSILON_SENSITIVITY_SIGMAS * check.noise,
                                  EPSILON_SENSITIVITY_RELATIVE * abs(value)):  # fmt: skip
            sigmas = abs(check.moved) / check.noise if check.noise > 0 else float("inf")
            out[e.name] = (
                f"ε = {epsilon * 1e3:.4g} ms (set by the user): the motor side's stiffness moves"
                f" by {-check.moved:+.4g} N·m/rad ({sigmas:.1f}σ of the move's noise) at 2ε;"
                f" the estimate depends on ε (σ includes {e.stiffness_systematic:.2g} N·m/rad"
                " for it; the automatic choice avoids this)"
            )
    return out


def identify(
    segments: Sequence[JointSignals],
    rotor_inertia: Sequence[float | None],
    settings: IdentifySettings,
    resampled: bool = False,
    dynamics: LinkDynamics | None = None,
    stage: Callable[[str], None] | None = None,
) -> Identification:
    """Estimate every joint's stiffness with every method over gap-free ``segments``;
    ``stage`` is told what runs now (for a progress display).

    The observer runs separately over each segment (never across a gap) and the
    start-up transient at each end is trimmed; the methods then use the trimmed
    samples of all segments together. ``resampled`` signals come from
    :mod:`hgcli.logs.align`'s resampling, whose torque is smooth (first-order hold).
    With link ``dynamics`` (from the robot file's URDF) the link-side relation is
    identified too (:mod:`hgcli.identify.link_side`).
    """
    say = stage or (lambda _: None)
    design = _observer(segments, settings, resampled)
    context = design.context(rotor_inertia, settings)
    torque = segments[0].torque_nm is not None
    sensors = segments[0].spring_nm is not None
    if not (torque or sensors or dynamics is not None):
        raise IdentificationError(
            None,
            "the log carries no motor torque (empty effort) and no joint torque sensors, and"
            " the robot file names no URDF: hgobs needs a torque signal or a URDF (the link"
            " side needs no torque)",
        )
    motor = None
    if torque:
        say("observer and motor side")
        motor = _motor_side(context, design, settings, dynamics, sensors, say)
        context = motor.context
        estimates = dict(motor.estimates)
    else:
        estimates = {m: context.refused(m, NO_TORQUE) for m in (Method.REGRESSION, Method.PAPER)}
    references: dict[Relation, tuple[JointEstimate, ...]] = {}
    sides = None if motor is None else motor.sides
    if dynamics is not None:
        link, full, sides = _link_side(context, dynamics, motor, settings, say)
        estimates[Method.LINK] = references[Relation.LINK] = link
        estimates[Method.PAPER_FULL] = full
    if sensors:
        say("joint torque sensors (catalog spring)" if context.catalog else "joint torque sensors")
        estimates[Method.SPRING] = references[Relation.SPRING] = (
            spring_side.regress_catalog(context) if context.catalog
            else spring_side.regress(context)
        )  # fmt: skip
    if references:
        estimates[Method.JOINT] = joint.combine(sides, references, context.catalog)
    if motor is not None:
        estimates = _said(estimates, motor.sensitivity)
    method = _headline(settings.method, estimates, torque, dynamics is not None, sensors)
    estimates = _misfit_withheld(estimates)
    estimates = {m: tuple(replace(e, unchecked=unchecked(e)) for e in found)
                 for m, found in estimates.items()}  # fmt: skip
    decision = design.decision if motor is None else motor.decision
    report = design.report(settings, context.hold, decision, len(segments))
    curves = () if motor is None else motor.curves
    return Identification(method, report, estimates, settings.spring, curves)


@dataclass(frozen=True)
class _Observer:
    """The observer designed for one log: ε, its filters, and what their start-up leaves."""

    epsilon_s: float
    auto: bool  # ε chosen from the data
    chain: Chain
    boundary_s: float  # the start-up transient at each end of a segment [s]
    usable: tuple[JointSignals, ...]  # segments long enough to outlast it
    decision: HoldDecision  # the torque's hold before the log is asked
    resampled: bool  # the signals were brought onto a common grid (torque then smooth)

    @property
    def trim(self) -> int:
        return math.ceil(self.boundary_s / self.chain.step_s)

    @property
    def coarse(self) -> Chain:
        """The chain at 2ε (the ε check's: regression.epsilon_check)."""
        return replace(self.chain, epsilon_s=2 * self.epsilon_s)

    def context(
        self, rotor_inertia: Sequence[float | None], settings: IdentifySettings
    ) -> FitContext:
        noise = np.median([regression.deflection_noise(s) for s in self.usable], axis=0)
        return FitContext(self.usable, self.chain, self.trim, tuple(rotor_inertia), noise,
                          settings.limits, self.decision.hold, settings.spring)  # fmt: skip

    def report(
        self, settings: IdentifySettings, hold: Hold, decision: HoldDecision, segments: int
    ) -> ObserverReport:
        return ObserverReport(
            epsilon_s=float(self.epsilon_s), epsilon_auto=self.auto,
            velocity_poles=settings.observer.velocity_gains.poles,
            immersion_poles=self.chain.gains.poles, passes=settings.observer.passes,
            torque_hold=hold, torque_hold_basis=decision.basis, boundary_layer_s=self.boundary_s,
            sample_step_s=self.chain.step_s, segments=segments, segments_used=len(self.usable),
            resampled=self.resampled,
        )  # fmt: skip


def _observer(
    segments: Sequence[JointSignals], settings: IdentifySettings, resampled: bool
) -> _Observer:
    """The observer for ``segments``: ε (the settings' or chosen from the data), the
    filter, the segments that outlast its start-up, and the torque's hold as far as the
    settings decide it."""
    if not segments:
        raise IdentificationError(None, "no samples to identify from")
    steps = [check_grid(s) for s in segments]
    step = steps[0]
    if any(abs(h - step) > 1e-6 * step for h in steps):
        raise BadSamplesError(None, "segments have different sample steps")
    obs = settings.observer
    fixed = obs.torque_hold.fixed()
    hold = Hold.FOH if resampled else (fixed or Hold.ZOH)  # auto: held until the log says
    decision = HoldDecision(hold, (
        "smooth: resampled onto a common grid" if resampled
        else "set by the robot file or --torque-hold" if fixed is not None
        else "held (not tested: no motor torque)"
    ))  # fmt: skip
    gains = obs.immersion_gains
    auto = obs.epsilon_s is None
    longest = max(segments, key=lambda s: s.samples)
    epsilon = choose_epsilon(longest.motor_rad, step, gains).epsilon_s if auto else obs.epsilon_s
    assert epsilon is not None
    if epsilon < step:
        raise UsageError(
            None,
            f"ε = {epsilon:.3g} s is below the floor this log's rate allows: one sample step,"
            f" {step:.3g} s (the observer's bandwidth would pass the sampling itself; the"
            f" automatic choice stays at or above {EPSILON_MIN_STEPS:g} steps)",
        )
    chain = Chain(gains, epsilon, step, passes=obs.passes, realization=Realization.FILTER)
    boundary = chain.boundary_layer_s()
    trim = math.ceil(boundary / step)
    usable = tuple(s for s in segments if s.samples > 4 * trim)
    if not usable:
        raise IdentificationError(
            None,
            f"the longest gap-free stretch ({longest.duration_s:.3f} s) is too short for"
            f" ε = {epsilon * 1e3:.4g} ms (the observer's start-up transients take"
            f" {boundary:.3f} s at each end)",
        )
    return _Observer(epsilon, auto, chain, boundary, usable, decision, resampled)


@dataclass(frozen=True)
class _MotorSide:
    """The motor side's results, and what the relations after it reuse."""

    context: FitContext  # with the torque's hold and the deflection offsets it found
    decision: HoldDecision
    estimates: dict[Method, tuple[JointEstimate, ...]]  # regression and paper
    sides: list[joint.MotorSide] | None  # its fits for the joint solution
    curves: tuple[SpringCurve | None, ...]
    sensitivity: dict[str, str]  # joint -> a user's ε moves its E (hgcli's own ε: none)
    fine: link_side.FromMotorSide | None  # the link side's terms at ε, made from its own
    refit: Callable[[dict[int, float]], tuple[tuple[JointEstimate, ...], ...]]  # its fits
    # for the joint solution again, with the terms of these joints taken a clock earlier


def _motor_side(
    context: FitContext,
    design: _Observer,
    settings: IdentifySettings,
    dynamics: LinkDynamics | None,
    sensors: bool,
    say: Callable[[str], None],
) -> _MotorSide:
    """The motor side's regression (every option set the other relations need, fitted
    joint by joint on one set of columns), the torque's hold from the log where nothing
    set it, the deflection offsets, and the paper's estimate."""
    names, rotor_inertia, limits, catalog = (
        context.names, context.rotor_inertia, context.limits, context.catalog
    )  # fmt: skip
    step, epsilon, coarse = context.chain.step_s, design.epsilon_s, design.coarse
    joint_solution = dynamics is not None or sensors
    lag = round(CORRELATION_LAG_EPSILONS * epsilon / step)
    # The motor side alone; with a URDF or sensors also with a torque offset o, and with J
    # free (the torque-scale check; the same fit when no J is given).
    option_sets = [regression.FitOptions(spring=settings.spring)]
    free_j = any(j is not None for j in rotor_inertia)
    if joint_solution and not catalog:
        option_sets.append(regression.FitOptions(spring=settings.spring, constant=True))
        if free_j:
            # (its linearity check too: where the torque is scaled, the joint solution
            # reports from this fit, and a stiffening spring must still be said)
            option_sets.append(regression.FitOptions(spring=settings.spring, constant=True,
                                                     free_inertia=True))  # fmt: skip
    elif free_j:  # the motor side alone (or a catalog's), checked by the robot file's J
        option_sets.append(regression.FitOptions(spring=settings.spring, free_inertia=True))
    fine = None
    if dynamics is not None:  # the link side's deflection terms at ε, from these
        fine = link_side.FromMotorSide([s.samples for s in context.segments], context.trim,
                                       link_side.stride(context.chain), len(names))  # fmt: skip
    source = regression.MotorSideSource(context.segments, context.chain, context.hold,
                                        context.trim)  # fmt: skip

    def fits(
        source: regression.MotorSideSource, fine: link_side.FromMotorSide | None
    ) -> regression.MotorSideFits:
        return regression.fit_motor_side(source, names, rotor_inertia, context.deflection_noise,
                                         limits, step, option_sets, lag, context.cubic, fine,
                                         coarse=coarse)  # fmt: skip

    motor_fits = fits(source, fine)
    decision = design.decision
    if settings.observer.torque_hold.fixed() is None and not design.resampled:
        # (not from a nonlinear spring's linear fit: its delay is the misfit's)
        decision = decided([e for e in motor_fits.estimates[0] if not _nonlinear(e)], step)
        # A sampled torque: its fits again, with FOH. (Deciding from a pilot fit first
        # would filter every joint once more for the held torques of most drives.)
        if decision.hold is not context.hold:
            say("motor side of a sampled torque")
            source = replace(source, hold=decision.hold)
            motor_fits = fits(source, fine)
    fitted = motor_fits.estimates
    # The deflection's zero offset, corrected before every nonlinear use of q_e.
    offsets = motor_fits.offsets
    segments = context.segments
    if np.any(offsets.detected):
        segments = tuple(s.deflection_corrected(offsets.applied_rad) for s in segments)
    context = replace(context, segments=segments, hold=source.hold, offsets=offsets)
    regressed = fitted[0]
    if free_j and not joint_solution:
        # (not where the spring is nonlinear: a linear fit's J-free s_J is its misfit's,
        # 1.049 ± 0.006 on a harmonic drive's log, and no torque scale)
        regressed = tuple(
            a if _nonlinear(a) else joint.inertia_checked(joint.MotorSide(a, b))
            for a, b in zip(fitted[0], fitted[-1], strict=True)
        )
    estimates = {
        Method.REGRESSION: regressed,
        Method.PAPER: context.refused(Method.PAPER, LINEAR_ONLY) if catalog
        else _against(paper.aggregate(context), regressed),
    }  # fmt: skip
    sides = None
    if joint_solution:  # the motor side with a torque offset o, J as given and free
        # (a catalog's fits no o: its zero holds it, docs/harmonic-drives.md)
        anchored = fitted[0 if catalog else 1]
        scaled = fitted[-1] if free_j else anchored
        sides = [joint.MotorSide(a, b) for a, b in zip(anchored, scaled, strict=True)]

    def refit(clocks: dict[int, float]) -> tuple[tuple[JointEstimate, ...], ...]:
        return regression.fit_motor_side(
            source, names, rotor_inertia, context.deflection_noise, limits, step,
            option_sets[1:], lag, context.cubic, clock_s=clocks, coarse=coarse,
        ).estimates  # fmt: skip

    sensitivity = {} if design.auto else _epsilon_warnings(fitted[0], epsilon)
    return _MotorSide(context, decision, estimates, sides, motor_fits.curves, sensitivity,
                      fine, refit)  # fmt: skip


def _link_side(
    context: FitContext,
    dynamics: LinkDynamics,
    motor: _MotorSide | None,
    settings: IdentifySettings,
    say: Callable[[str], None],
) -> tuple[tuple[JointEstimate, ...], tuple[JointEstimate, ...], list[joint.MotorSide] | None]:
    """The link side's estimates and the paper's full-model ones; and the motor side's
    fits for the joint solution, refitted where the link side found a clock offset."""
    sides = None if motor is None else motor.sides
    if context.catalog:  # the URDF's spring torque, its own shape search
        say("link side (URDF dynamics, catalog spring)")
        return (link_side.regress_catalog(context, dynamics),
                context.refused(Method.PAPER_FULL, LINEAR_ONLY), sides)  # fmt: skip
    say("link side (URDF dynamics)")
    fine = None if motor is None or motor.fine is None else motor.fine.terms
    link = link_side.regress(context, dynamics, fine)  # (fine: from the motor side's terms)
    if motor is None:
        return link, context.refused(Method.PAPER_FULL, NO_TORQUE), sides
    clocks = {} if sides is None else _clock_offsets(link, sides)
    if sides is not None and clocks:
        # The link side resolves a clock offset the motor side cannot (there it shares the
        # θ̇ direction with b and the delay): the motor side's fits for the joint solution
        # again, with the terms taken that much earlier.
        say("motor side with the link side's clock offset")
        again = motor.refit(clocks)
        sides = list(sides)
        for k, i in enumerate(sorted(clocks)):
            sides[i] = joint.MotorSide(again[0][k], again[-1][k])
    full = paper.aggregate_full(context, dynamics, settings.observer.velocity_gains)
    return link, _against(full, motor.estimates[Method.REGRESSION]), sides


def _said(
    estimates: dict[Method, tuple[JointEstimate, ...]], sensitivity: dict[str, str]
) -> dict[Method, tuple[JointEstimate, ...]]:
    """The regression's and the joint solution's estimates with the warning that a
    user's ε moves their E, where it does."""
    out = dict(estimates)
    for key in (Method.REGRESSION, Method.JOINT):
        if key in out:
            out[key] = tuple(replace(e, warnings=(*e.warnings, sensitivity[e.name]))
                             if e.name in sensitivity else e for e in out[key])  # fmt: skip
    return out


def _headline(
    asked: Method,
    estimates: dict[Method, tuple[JointEstimate, ...]],
    torque: bool,
    urdf: bool,
    sensors: bool,
) -> Method:
    """The headline method: the one asked for (the joint solution falls back on the
    regression where the motor side is all the log and robot file support), refused
    with what it needs where it could not run."""
    method = Method.REGRESSION if asked is Method.JOINT and Method.JOINT not in estimates else asked
    if method not in estimates:  # (a method that ran refuses its joints with the reason)
        have = {n for n, ok in ((Needs.TORQUE, torque), (Needs.URDF, urdf),
                                (Needs.SENSORS, sensors)) if ok}  # fmt: skip
        needs = " and ".join(n.value for n in lacking(method, have))
        raise IdentificationError(None, f"method {method.value} needs {needs}")
    return method


# What a linear fit of a nonlinear spring makes up: its misfit follows the motion, and the
# delay (sG u), the clock (sG q_e), the offsets (constants) and the torque scale (the two
# sides' E apart) take up what they can of it (a harmonic drive's log read a 2.1 ms delay,
# a 0.6 ms clock and −0.22 mrad offset, none of them there).
MISFIT_NUISANCES = (Unknown.TORQUE_DELAY, Unknown.LINK_CLOCK_OFFSET, Unknown.DEFLECTION_OFFSET,
                    Unknown.TORQUE_SCALE, Unknown.TORQUE_OFFSET)  # fmt: skip
MISFIT_SAID = (
    "its torque delay, link clock, offsets and torque scale are not reported: a linear"
    " spring's misfit would pass for them"
)


def _nonlinear(estimate: JointEstimate) -> bool:
    """Whether a linearity check found the joint's spring nonlinear."""
    return any(w.startswith(regression.NONLINEAR_SPRING) for w in estimate.warnings)


def _misfit_withheld(
    estimates: dict[Method, tuple[JointEstimate, ...]],
) -> dict[Method, tuple[JointEstimate, ...]]:
    """Every method's estimates, without :data:`MISFIT_NUISANCES` (nor the warnings that
    read them, of a scaled torque) for the joints whose spring a linearity check found
    nonlinear: a shape mismatch is not reported as a nuisance."""
    nonlinear = {e.name for found in estimates.values() for e in found if _nonlinear(e)}
    if not nonlinear:
        return estimates

    def withheld(e: JointEstimate) -> JointEstimate:
        if e.name not in nonlinear or not e.identified:
            return e
        kept = tuple(w for w in e.warnings if joint.SCALED_TORQUE not in w)
        said = (*kept, MISFIT_SAID) if MISFIT_SAID not in kept else kept
        return replace(e.updated(dict.fromkeys(MISFIT_NUISANCES)), warnings=said)

    return {m: tuple(withheld(e) for e in found) for m, found in estimates.items()}


def _against(
    estimates: Sequence[JointEstimate], reference: Sequence[JointEstimate]
) -> tuple[JointEstimate, ...]:
    """The paper's pointwise inverses with E's σ widened by their distance from the
    motor-side regression's E (in quadrature): they pair observer estimates with raw
    signals, which biases them by up to 0.75 % of E on noise-free simulated logs while
    their block spread is ten times smaller (docs/identification.md)."""
    out = []
    for e, r in zip(estimates, reference, strict=True):
        value, other = e.stiffness, r.stiffness
        out.append(e if value is None or other is None else e.widened(abs(value - other)))
    return tuple(out)


def _clock_offsets(
    link: Sequence[JointEstimate], motor: Sequence[joint.MotorSide]
) -> dict[int, float]:
    """Joint index → the link clock's offset [s] where the link side detected one, where
    the motor side's own (σ about 1000 times the link side's) is 2σ from it, or where the
    motor side applied its own and the link side finds none: there the motor side's clock
    column holds something else, and b with it (b' = b − Eδ: a spurious −0.65 ± 0.15 ms
    made b −0.08 for 0.5 N·m·s/rad on one of 24 simulated logs; on noise-free 3-link logs
    the motor side's column took up its discretization error as −0.34 ± 0.10 µs, which
    left b and the delay 3-5σ off)."""
    out = {}
    for i, e in enumerate(link):
        found = regression.ClockEstimate.of(e)
        if found is None:
            continue
        own = motor[i].anchored.get(Unknown.LINK_CLOCK_OFFSET)
        suspect = False  # the motor side's own clock column holds something else
        if own is not None and own.std is not None and math.isfinite(own.value):
            apart = abs(own.value - found.value_s)
            suspect = (apart > CLOCK_DISAGREEMENT * math.hypot(own.std, found.std_s)
                       or abs(own.value) >= regression.CLOCK_SIGNIFICANCE * own.std)  # fmt: skip
        if found.significant or suspect:
            out[i] = found.value_s if found.significant else 0.0
    return out
