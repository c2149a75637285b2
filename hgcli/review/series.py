"""The time series a reviewer needs to trust each stiffness, from a finished identification.

Per joint and sample (all gap-free segments, in order):

- link angle q, motor angle θ [rad] as logged, and the deflection q_e = q − θ − c [rad]
  less its estimated zero offset c;
- the observer's velocity and acceleration estimates of θ and q (third-order chains,
  the passes and ε that identification used) [rad/s, rad/s²];
- measured motor torque u and the torque the identified motor-side model predicts,

      û = J θ̂̈ + b θ̂̇ + f sgn(θ̂̇) − τ_K(q_e) [− Fh tanh(q̂̇_e / v_h)]   (paper (2a), motor side)

  τ_K the fitted spring law (E q_e, k1 q_e + k3 q_e³ or the catalog's segments),

  with the headline estimates of E, b, f and J, logged as s·û(t + τ_d) + o with the
  estimated torque delay, offset and (where the motor side is not trusted, its
  coefficients rescaled) scale, and the residual u − that [N·m];
- the paper method's pointwise Ê(t) = (J θ̂̈ − u) / q̂_e (paper §4; NaN where the
  deflection is too small to be informative) beside its whole-log estimate ± 2σ.

Pure NumPy: knows nothing of rerun or files.
"""

from __future__ import annotations

import hashlib
import uuid
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from hgcli.app.workflow import Report
from hgcli.identify.friction import coulomb_law
from hgcli.identify.paper import pointwise_stiffness
from hgcli.identify.result import JointEstimate, Relation
from hgcli.identify.settings import Method, Spring
from hgcli.identify.spring_curve import fitted_law
from hgcli.identify.unknowns import Unknown
from hgcli.logs.align import Event
from hgcli.observer.chain import Chain, Realization
from hgcli.observer.modes import Hold
from hgcli.signals import FloatArray, IntArray, JointSignals
from hgcli.util.threads import mapped


@dataclass(frozen=True)
class JointSeries:
    """Everything shown for one joint; arrays (T,) over all segments."""

    name: str
    link_rad: FloatArray
    motor_rad: FloatArray
    deflection_rad: FloatArray
    motor_velocity: FloatArray  # rad/s
    link_velocity: FloatArray
    motor_acceleration: FloatArray  # rad/s²
    link_acceleration: FloatArray
    torque_nm: FloatArray  # measured
    predicted_torque_nm: FloatArray | None  # None when no headline estimate
    pointwise_stiffness: FloatArray  # paper Ê(t) [N·m/rad]; NaN where not informative
    stiffness: float | None  # headline [N·m/rad]
    stiffness_std: float | None
    paper_stiffness: float | None
    paper_stiffness_std: float | None

    @property
    def residual_nm(self) -> FloatArray | None:
        if self.predicted_torque_nm is None:
            return None
        return np.asarray(self.torque_nm - self.predicted_torque_nm)


@dataclass(frozen=True)
class ReviewSeries:
    """A log's review data: one stamp axis, the joints, the events."""

    stamps_ns: IntArray  # (T,) the samples the observer ran over
    segments: tuple[tuple[int, int], ...]  # [start, stop) sample ranges of gap-free stretches
    joints: tuple[JointSeries, ...]
    events: tuple[Event, ...]


def recording_id(segments: Sequence[JointSignals]) -> str:
    """A UUID derived from the log's samples: the same log gives the same id."""
    digest = hashlib.blake2b(digest_size=16)
    for segment in segments:
        digest.update("\0".join(segment.names).encode())
        for values in (segment.stamps_ns, segment.link_rad, segment.motor_rad, segment.torque_nm,
                       segment.spring_nm):  # fmt: skip
            if values is not None:
                digest.update(np.ascontiguousarray(values).tobytes())
    return str(uuid.UUID(bytes=digest.digest()))


def _predicted_torque(
    estimate: JointEstimate,
    spring_law: Spring,
    acceleration: FloatArray,
    velocity: FloatArray,
    deflection: FloatArray,
    deflection_rate: FloatArray,
    stamps_s: FloatArray,
) -> FloatArray | None:
    """The logged torque the model predicts [N·m], with the estimated nuisances:
    s·û(t + τ_d) + o, s only where the sides disagree (else 1 was assumed)."""
    inertia, stiffness = estimate.value(Unknown.ROTOR_INERTIA), estimate.stiffness
    if stiffness is None or inertia is None:
        return None

    def value(unknown: Unknown) -> float:
        return estimate.value(unknown) or 0.0

    spring = deflection  # already less the estimated zero offset
    acting = (
        inertia * acceleration
        + value(Unknown.VISCOUS_FRICTION) * velocity
        + value(Unknown.COULOMB_FRICTION) * coulomb_law(velocity, value(Unknown.COULOMB_VELOCITY))
        - fitted_law(estimate, spring_law)(spring)
    )
    if estimate.get(Unknown.HYSTERESIS_TORQUE) is not None:  # the catalog's internal friction
        acting -= value(Unknown.HYSTERESIS_TORQUE) * np.tanh(
            deflection_rate / (value(Unknown.HYSTERESIS_VELOCITY) or 1.0)
        )
    delay = value(Unknown.TORQUE_DELAY)
    if delay:  # logged at t, acting at t + τ_d
        acting = np.interp(stamps_s + delay, stamps_s, acting)
    rescaled = estimate.trusted_side is not None and Relation.MOTOR not in estimate.trusted_side
    scale = estimate.value(Unknown.TORQUE_SCALE) if rescaled else None
    scale = 1.0 if scale is None else scale
    return np.asarray(scale * acting + value(Unknown.TORQUE_OFFSET))


def _estimates(report: Report, method: Method, index: int) -> tuple[float | None, float | None]:
    estimate = report.result.estimates[method][index]
    return estimate.stiffness, estimate.stiffness_std


def build(report: Report) -> ReviewSeries:
    """The review series of a finished :func:`~hgcli.app.workflow.identify_log` run."""
    obs, settings = report.result.observer, report.settings
    chain = Chain(
        gains=settings.observer.immersion_gains,
        epsilon_s=obs.epsilon_s,
        step_s=obs.sample_step_s,
        passes=obs.passes,
        realization=Realization.OBSERVER,
    )
    informative_share = settings.limits.paper_informative_fraction
    hold = obs.torque_hold
    headline = report.result.joints
    inertia = np.array([e.value(Unknown.ROTOR_INERTIA) or np.nan for e in headline])
    offset = np.array([e.value(Unknown.DEFLECTION_OFFSET) or 0.0 for e in headline])
    total = sum(s.samples for s in report.segments)
    # Joint-major (N, T) and filled segment by segment: each joint's series is one
    # contiguous row, and no concatenation copies them again (0.58 s of 1.56 s on a
    # 10-minute 7-joint log, as a concatenation of (T, N) parts).
    joined: dict[str, FloatArray] = {}
    bounds, start = [], 0
    angles = replace(chain, hold=Hold.FOH)
    # The motor and link chains of a segment on worker threads (lfilter releases the
    # GIL): the build is most of what --rrd adds, and the recording's own thread mostly
    # waits.
    for measured in report.segments:
        segment = measured.deflection_corrected(offset)  # q_e less its estimated zero
        motor, link = mapped(angles, (segment.motor_rad, segment.link_rad))
        if segment.torque_nm is None:  # no torque logged: no pointwise inverse either
            torque = np.full(segment.link_rad.shape, np.nan)
            pointwise, q_hat = torque, np.asarray(link[0] - motor[0])
        else:
            torque = segment.torque_nm
            pointwise, q_hat = pointwise_stiffness(segment, inertia, chain, hold, motor, link)
        part = {
            "link": measured.link_rad, "motor": measured.motor_rad,
            "deflection": segment.deflection_rad, "motor_velocity": motor[1],
            "link_velocity": link[1], "motor_acceleration": motor[2],
            "link_acceleration": link[2], "torque": torque,
            "pointwise": pointwise, "q_hat": q_hat,
        }  # fmt: skip
        stop = start + segment.samples
        for key, values in part.items():
            if key not in joined:
                joined[key] = np.empty((len(headline), total))
            joined[key][:, start:stop] = values.T
        bounds.append((start, stop))
        start = stop
    stamps = np.concatenate([s.stamps_ns for s in report.segments])
    stamps_s = stamps * 1e-9
    joints = []
    for i, estimate in enumerate(headline):
        q_hat = joined["q_hat"][i]
        informative = np.abs(q_hat) >= informative_share * np.percentile(np.abs(q_hat), 95)
        pointwise = np.where(informative, joined["pointwise"][i], np.nan)
        rate = joined["link_velocity"][i] - joined["motor_velocity"][i]
        predicted = _predicted_torque(
            estimate, report.result.spring, joined["motor_acceleration"][i],
            joined["motor_velocity"][i], joined["deflection"][i], rate, stamps_s,
        )  # fmt: skip
        paper = _estimates(report, Method.PAPER, i)
        joints.append(
            JointSeries(
                name=estimate.name,
                link_rad=joined["link"][i],
                motor_rad=joined["motor"][i],
                deflection_rad=joined["deflection"][i],
                motor_velocity=joined["motor_velocity"][i],
                link_velocity=joined["link_velocity"][i],
                motor_acceleration=joined["motor_acceleration"][i],
                link_acceleration=joined["link_acceleration"][i],
                torque_nm=joined["torque"][i],
                predicted_torque_nm=predicted,
                pointwise_stiffness=pointwise,
                stiffness=estimate.stiffness,
                stiffness_std=estimate.stiffness_std,
                paper_stiffness=paper[0],
                paper_stiffness_std=paper[1],
            )
        )
    return ReviewSeries(stamps, tuple(bounds), tuple(joints), report.events)
