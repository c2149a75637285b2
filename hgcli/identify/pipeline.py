"""Run the observer and both identification methods on one log's segments."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import replace

import numpy as np

from hgcli.errors import BadSamplesError, IdentificationError, UsageError
from hgcli.identify import joint, link_side, paper, regression, spring_side
from hgcli.identify.assumptions import unchecked
from hgcli.identify.hold import HoldDecision, decided
from hgcli.identify.methods import Needs, lacking
from hgcli.identify.offset import DeflectionOffsets
from hgcli.identify.result import (
    CORRELATION_LAG_EPSILONS,
    Excitation,
    Identification,
    JointEstimate,
    ObserverReport,
    Relation,
)
from hgcli.identify.settings import IdentifySettings, Method, Spring
from hgcli.identify.spring_curve import SpringCurve
from hgcli.identify.unknowns import Unknown
from hgcli.model.dynamics import LinkDynamics
from hgcli.observer.chain import Chain, Hold, Realization
from hgcli.observer.epsilon import EPSILON_MIN_STEPS, choose_epsilon
from hgcli.signals import UNIFORM_STEP_TOLERANCE, FloatArray, JointSignals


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


def _refused(
    segments: Sequence[JointSignals],
    method: Method,
    noise: FloatArray,
    rotor_inertia: Sequence[float | None],
    reason: str,
) -> tuple[JointEstimate, ...]:
    """Every joint refused for one ``reason``, with its excitation measured."""
    deflection = np.concatenate([s.deflection_rad for s in segments])
    return tuple(
        JointEstimate.refused(
            name, method, Excitation.of(deflection[:, i], float(noise[i])), reason, j
        )
        for i, (name, j) in enumerate(zip(segments[0].names, rotor_inertia, strict=True))
    )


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
    coarse = replace(chain, epsilon_s=2 * epsilon)  # the ε check's (regression.epsilon_check)
    boundary = chain.boundary_layer_s()
    trim = math.ceil(boundary / step)
    usable = [s for s in segments if s.samples > 4 * trim]
    if not usable:
        raise IdentificationError(
            None,
            f"the longest gap-free stretch ({longest.duration_s:.3f} s) is too short for"
            f" ε = {epsilon * 1e3:.4g} ms (the observer's start-up transients take"
            f" {boundary:.3f} s at each end)",
        )
    noise = np.median([regression.deflection_noise(s) for s in usable], axis=0)
    names = segments[0].names
    cubic = settings.spring is Spring.CUBIC
    catalog = settings.spring is Spring.CATALOG
    limits = settings.limits
    torque = segments[0].torque_nm is not None
    spring = segments[0].spring_nm is not None
    if not (torque or spring or dynamics is not None):
        raise IdentificationError(
            None,
            "the log carries no motor torque (empty effort) and no joint torque sensors, and"
            " the robot file names no URDF: hgobs needs a torque signal or a URDF (the link"
            " side needs no torque)",
        )
    offsets = DeflectionOffsets.none(noise)
    curves: tuple[SpringCurve | None, ...] = ()
    estimates: dict[Method, tuple[JointEstimate, ...]] = {}
    motor: list[joint.MotorSide] | None = None
    joint_solution = dynamics is not None or spring
    say = stage or (lambda _: None)
    fine: link_side.FromMotorSide | None = None  # the link side's terms at ε, if made
    if torque:
        say("observer and motor side")
        lag = round(CORRELATION_LAG_EPSILONS * epsilon / step)
        # Every option set the methods need, fitted joint by joint on one set of columns:
        # the motor side alone; with a URDF or sensors also with a torque offset o, and
        # with J free (the torque-scale check; the same fit when no J is given).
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
        if dynamics is not None:  # the link side's deflection terms at ε, from these
            fine = link_side.FromMotorSide([s.samples for s in usable], trim,
                                           link_side.stride(chain), len(names))  # fmt: skip
        source = regression.MotorSideSource(tuple(usable), chain, hold, trim)
        motor_fits = regression.fit_motor_side(source, names, rotor_inertia, noise, limits,
                                               step, option_sets, lag, cubic, fine,
                                               coarse=coarse)  # fmt: skip
        if fixed is None and not resampled:
            # (not from a nonlinear spring's linear fit: its delay is the misfit's)
            decision = decided([e for e in motor_fits.estimates[0] if not _nonlinear(e)], step)
            # A sampled torque: its fits again, with FOH. (Deciding from a pilot fit first
            # would filter every joint once more for the held torques of most drives.)
            if decision.hold is not hold:
                say("motor side of a sampled torque")
                hold = decision.hold
                source = replace(source, hold=hold)
                motor_fits = regression.fit_motor_side(source, names, rotor_inertia, noise,
                                                       limits, step, option_sets, lag, cubic,
                                                       fine, coarse=coarse)  # fmt: skip
        fitted = motor_fits.estimates
        curves = motor_fits.curves
        # The deflection's zero offset, corrected before every nonlinear use of q_e.
        offsets = motor_fits.offsets
        if np.any(offsets.detected):
            usable = [s.deflection_corrected(offsets.applied_rad) for s in usable]
        estimates[Method.REGRESSION] = fitted[0]
        if free_j and not joint_solution:
            # (not where the spring is nonlinear: a linear fit's J-free s_J is its misfit's,
            # 1.049 ± 0.006 on a harmonic drive's log, and no torque scale)
            estimates[Method.REGRESSION] = tuple(
                a if _nonlinear(a) else joint.inertia_checked(joint.MotorSide(a, b))
                for a, b in zip(fitted[0], fitted[-1], strict=True)
            )
        sensitivity = {} if auto else _epsilon_warnings(fitted[0], epsilon)
        estimates[Method.PAPER] = _against(paper.aggregate(
            usable, rotor_inertia, chain, hold, trim, noise, limits
        ), estimates[Method.REGRESSION]) if not catalog else _refused(
            usable, Method.PAPER, noise, rotor_inertia, LINEAR_ONLY)  # fmt: skip
        if joint_solution:  # the motor side with a torque offset o, J as given and free
            # (a catalog's fits no o: its zero holds it, docs/harmonic-drives.md)
            anchored = fitted[0 if catalog else 1]
            scaled = fitted[-1] if free_j else anchored
            motor = [joint.MotorSide(a, b) for a, b in zip(anchored, scaled, strict=True)]
    else:
        for method in (Method.REGRESSION, Method.PAPER):
            estimates[method] = _refused(usable, method, noise, rotor_inertia, NO_TORQUE)
    references: dict[Relation, tuple[JointEstimate, ...]] = {}
    if catalog and dynamics is not None:  # the URDF's spring torque, its own shape search
        say("link side (URDF dynamics, catalog spring)")
        estimates[Method.LINK] = link_side.regress_catalog(
            usable, dynamics, chain, trim, rotor_inertia, noise, limits
        )
        references[Relation.LINK] = estimates[Method.LINK]
        estimates[Method.PAPER_FULL] = _refused(usable, Method.PAPER_FULL, noise, rotor_inertia,
                                                LINEAR_ONLY)  # fmt: skip
    elif dynamics is not None:
        say("link side (URDF dynamics)")
        estimates[Method.LINK] = link_side.regress(
            usable, dynamics, chain, trim, rotor_inertia, noise, limits, cubic, offsets,
            None if fine is None else fine.terms,  # taken from the motor side's terms
        )  # fmt: skip
        references[Relation.LINK] = estimates[Method.LINK]
        clocks = {} if motor is None else _clock_offsets(estimates[Method.LINK], motor)
        if motor is not None and clocks:
            # The link side resolves a clock offset the motor side cannot (there it shares
            # the θ̇ direction with b and the delay): the motor side's fits for the joint
            # solution again, with the terms taken that much earlier.
            say("motor side with the link side's clock offset")
            again = regression.fit_motor_side(source, names, rotor_inertia, noise, limits,
                                              step, option_sets[1:], lag, cubic,
                                              clock_s=clocks, coarse=coarse).estimates  # fmt: skip
            for k, i in enumerate(sorted(clocks)):
                motor[i] = joint.MotorSide(again[0][k], again[-1][k])
        estimates[Method.PAPER_FULL] = (
            _against(paper.aggregate_full(
                usable, rotor_inertia, dynamics, chain, obs.velocity_gains, hold, trim, noise,
                limits,
            ), estimates[Method.REGRESSION])
            if torque
            else _refused(usable, Method.PAPER_FULL, noise, rotor_inertia, NO_TORQUE)
        )  # fmt: skip
    if spring:  # (a catalog's relation has its own search: a check of the motor side)
        say("joint torque sensors (catalog spring)" if catalog else "joint torque sensors")
        estimates[Method.SPRING] = (
            spring_side.regress_catalog(usable, chain, trim, rotor_inertia, noise, limits)
            if catalog
            else spring_side.regress(usable, chain, trim, rotor_inertia, noise, limits, cubic,
                                     offsets)
        )  # fmt: skip
        references[Relation.SPRING] = estimates[Method.SPRING]
    if references:
        estimates[Method.JOINT] = joint.combine(motor, references, catalog)
    if torque and not auto:
        for key in (Method.REGRESSION, Method.JOINT):
            if key in estimates:
                estimates[key] = tuple(
                    replace(e, warnings=(*e.warnings, sensitivity[e.name]))
                    if e.name in sensitivity else e
                    for e in estimates[key]
                )  # fmt: skip
    method = settings.method
    if method is Method.JOINT and not references:
        method = Method.REGRESSION  # the motor side is all the log and robot file support
    have = {n for n, ok in ((Needs.TORQUE, torque), (Needs.URDF, dynamics is not None),
                            (Needs.SENSORS, spring)) if ok}  # fmt: skip
    if method not in estimates:  # (a method that ran refuses its joints with the reason)
        needs = " and ".join(n.value for n in lacking(method, have))
        raise IdentificationError(None, f"method {method.value} needs {needs}")
    estimates = _misfit_withheld(estimates)
    estimates = {m: tuple(replace(e, unchecked=unchecked(e)) for e in found)
                 for m, found in estimates.items()}  # fmt: skip
    report = ObserverReport(
        epsilon_s=float(epsilon),
        epsilon_auto=auto,
        velocity_poles=obs.velocity_gains.poles,
        immersion_poles=gains.poles,
        passes=obs.passes,
        torque_hold=hold,
        torque_hold_basis=decision.basis,
        boundary_layer_s=boundary,
        sample_step_s=step,
        segments=len(segments),
        segments_used=len(usable),
        resampled=resampled,
    )
    return Identification(method, report, estimates, settings.spring, curves)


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
        found = e.get(Unknown.LINK_CLOCK_OFFSET)
        if found is None or found.std is None or not math.isfinite(found.value):
            continue
        if abs(found.value) > regression.MAX_CLOCK_SHIFT_S:
            continue
        significant = abs(found.value) >= regression.CLOCK_SIGNIFICANCE * found.std
        own = motor[i].anchored.get(Unknown.LINK_CLOCK_OFFSET)
        suspect = False  # the motor side's own clock column holds something else
        if own is not None and own.std is not None and math.isfinite(own.value):
            apart = abs(own.value - found.value)
            suspect = (apart > CLOCK_DISAGREEMENT * math.hypot(own.std, found.std)
                       or abs(own.value) >= regression.CLOCK_SIGNIFICANCE * own.std)  # fmt: skip
        if significant or suspect:
            out[i] = found.value if significant else 0.0
    return out
