"""Run the observer and both identification methods on one log's signals."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from hgcli.errors import BadSamplesError, IdentificationError
from hgcli.identify import paper, regression
from hgcli.identify.result import Identification, ObserverReport
from hgcli.identify.settings import IdentifySettings, Method
from hgcli.observer.chain import Chain, Realization
from hgcli.observer.epsilon import choose_epsilon
from hgcli.signals import JointSignals

MAX_STEP_JITTER = 0.01  # relative deviation of any step from the median step


def check_grid(signals: JointSignals) -> float:
    """The uniform sample step [s]; raises when samples are not on one grid."""
    if signals.samples < 100:
        raise IdentificationError(None, f"only {signals.samples} samples; need at least 100")
    steps = np.diff(signals.stamps_ns)
    if np.any(steps <= 0):
        raise BadSamplesError(None, "sample stamps are not strictly increasing")
    median = float(np.median(steps))
    jitter = float(np.max(np.abs(steps - median)) / median)
    if jitter > MAX_STEP_JITTER:
        raise BadSamplesError(
            None,
            f"sample steps vary by up to {100 * jitter:.1f}% of the median"
            f" {median * 1e-6:.3f} ms; hgobs needs a uniform grid",
        )
    for name, values in (
        ("link angle", signals.link_rad),
        ("motor angle", signals.motor_rad),
        ("motor torque", signals.torque_nm),
    ):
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


def identify(
    signals: JointSignals,
    rotor_inertia: Sequence[float | None],
    settings: IdentifySettings,
) -> Identification:
    """Estimate every joint's stiffness with every method; see the method modules."""
    step = check_grid(signals)
    obs = settings.observer
    gains = obs.immersion_gains
    auto = obs.epsilon_s is None
    epsilon = choose_epsilon(signals.motor_rad, step, gains).epsilon_s if auto else obs.epsilon_s
    assert epsilon is not None
    chain = Chain(gains, epsilon, step, passes=obs.passes, realization=Realization.FILTER)
    boundary = chain.boundary_layer_s()
    trim = math.ceil(boundary / step)
    if signals.samples <= 4 * trim:
        raise IdentificationError(
            None,
            f"log of {signals.duration_s:.3f} s is too short for ε = {epsilon * 1e3:.2f} ms"
            f" (the observer's start-up transients take {boundary:.3f} s at each end)",
        )
    noise = regression.deflection_noise(signals)
    terms = regression.filtered_terms(signals, chain, obs.torque_hold, trim)
    estimates = {
        Method.REGRESSION: regression.regress(
            terms, signals.names, rotor_inertia, noise, settings.limits, step
        ),
        Method.PAPER: paper.aggregate(
            signals, rotor_inertia, chain, obs.torque_hold, trim, noise,
            settings.limits,
        ),
    }  # fmt: skip
    report = ObserverReport(
        epsilon_s=float(epsilon),
        epsilon_auto=auto,
        velocity_poles=obs.velocity_gains.poles,
        immersion_poles=gains.poles,
        passes=obs.passes.value,
        torque_hold=obs.torque_hold.value,
        boundary_layer_s=boundary,
        sample_step_s=step,
    )
    return Identification(settings.method, report, estimates)
