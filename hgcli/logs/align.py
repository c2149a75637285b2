"""Bring a log's link and motor topics onto the observer's uniform grid, segment by segment.

Rules, in order (each counted and reported):

1. **Order and duplicates.** Samples are stably sorted by stamp; of samples with
   the same stamp the first in file order is kept (a re-sent message), and
   duplicates whose values differ are counted separately. Steps are then
   strictly positive, so no step is ever zero.
2. **Non-finite values.** A sample with a NaN/Inf in any used joint is dropped;
   the hole it leaves is a gap (rule 3), so the observer restarts after it and
   its start-up transient (the "neighbourhood" it needs) is trimmed.
3. **Gaps.** A step longer than ``GAP_FACTOR`` times the topic's median period
   splits the topic into segments; nothing is interpolated across a gap.
4. **Synchronous topics.** When at least 90% of both topics' stamps coincide
   (one driver publishing both), the common stamps are used as they are, the
   rest dropped and counted; a segment whose steps are uniform to 1% goes to
   the observer untouched.
5. **Different rates, jitter, unshared stamps.** Otherwise each segment common
   to both topics gets a uniform grid with the *slowest* topic's median period
   h, so every grid point is bracketed by real samples of every signal (no
   samples are invented beyond interpolation inside one period). A topic
   sampled faster than the grid is first anti-alias filtered: interpolated
   onto its own uniform grid, convolved with a zero-phase Kaiser-window FIR
   (passband to 0.5 of the grid's Nyquist frequency with ripple below 1e-6, stop
   band from the Nyquist frequency at -120 dB; only its fully valid output is
   kept). Each signal is then evaluated at the grid by a cubic spline through
   its samples. A zero-order-held torque acts, to first order, half a period
   later than its stamp (the centre of its hold interval), so its samples are
   placed there before the spline, and the resampled torque is treated as a
   smooth (first-order-hold) signal by the observer.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hgcli.errors import BadSamplesError, MissingJointError
from hgcli.signals import UNIFORM_STEP_TOLERANCE, FloatArray, IntArray, JointSignals, TopicSamples

GAP_FACTOR = 1.75  # a step longer than this many median periods is a gap
SYNC_FRACTION = 0.9  # shared stamps needed to treat the topics as synchronous
MIN_SEGMENT_SAMPLES = 100
FAST_RATIO = 1.25  # a topic this much faster than the grid is anti-alias filtered
FIR_RIPPLE_DB = 120.0


@dataclass(frozen=True)
class TopicTiming:
    """Time statistics of one topic's stamps (as read, before cleaning)."""

    count: int
    period_s: float  # median step
    jitter: float  # MAD of steps / median step
    out_of_order: int  # samples stamped earlier than one before them in the file
    duplicates: int  # samples whose stamp equals another's
    gaps: tuple[tuple[int, int], ...]  # (last stamp before, first stamp after) [ns]

    @staticmethod
    def of(stamps_ns: IntArray) -> TopicTiming:
        count = int(stamps_ns.size)
        if count < 2:
            return TopicTiming(count, float("nan"), float("nan"), 0, 0, ())
        running = np.maximum.accumulate(stamps_ns)
        out_of_order = int(np.sum(stamps_ns[1:] < running[:-1]))
        ordered = np.sort(stamps_ns, kind="stable")
        steps = np.diff(ordered)
        duplicates = int(np.sum(steps == 0))
        positive = steps[steps > 0]
        if positive.size == 0:
            return TopicTiming(count, float("nan"), float("nan"), out_of_order, duplicates, ())
        median = float(np.median(positive))
        jitter = float(np.median(np.abs(positive - median)) / median)
        at = np.flatnonzero(steps > GAP_FACTOR * median)
        gaps = tuple((int(ordered[i]), int(ordered[i + 1])) for i in at)
        return TopicTiming(count, median * 1e-9, jitter, out_of_order, duplicates, gaps)


@dataclass(frozen=True)
class Event:
    """Something a reviewer should see on the time axis: a gap, dropped samples [ns]."""

    start_ns: int
    end_ns: int
    text: str


@dataclass(frozen=True)
class Alignment:
    """Segments ready for the observer and what it took to make them."""

    segments: tuple[JointSignals, ...]
    resampled: bool  # True: grid made by rule 5 (torque then treated as first-order hold)
    step_s: float
    gaps: tuple[tuple[int, int], ...]  # time spans [ns] not used between segments
    warnings: tuple[str, ...]
    events: tuple[Event, ...]  # gaps and dropped samples, in time order
    samples: dict[str, int]  # per topic, as read
    used_samples: int


@dataclass(frozen=True)
class _Series:
    """One topic's cleaned samples: strictly increasing stamps, finite values."""

    topic: str
    stamps_ns: IntArray
    values: FloatArray  # (T, K)
    period_ns: float


def _columns(samples: TopicSamples, joints: Sequence[str], path: Path) -> IntArray:
    missing = [j for j in joints if j not in samples.names]
    if missing:
        raise MissingJointError(
            path,
            f"joint {', '.join(missing)} of the robot file is not on topic {samples.topic}"
            f" (it carries {', '.join(samples.names) or 'no joints'})",
        )
    return np.array([samples.names.index(j) for j in joints], dtype=np.int64)


def _runs(stamps_ns: IntArray, join_ns: int = 50_000_000) -> list[tuple[int, int]]:
    """(first, last) stamps of runs of stamps no more than ``join_ns`` apart."""
    if stamps_ns.size == 0:
        return []
    breaks = np.flatnonzero(np.diff(stamps_ns) > join_ns)
    starts = np.concatenate([[0], breaks + 1])
    ends = np.concatenate([breaks, [stamps_ns.size - 1]])
    return [(int(stamps_ns[a]), int(stamps_ns[b])) for a, b in zip(starts, ends, strict=True)]


def _ranges(stamps_ns: IntArray, origin_ns: int, limit: int = 3) -> str:
    """'t = a-b s, ...' for runs of consecutive dropped stamps (the first ``limit``)."""
    if stamps_ns.size == 0:
        return ""
    runs = [((a - origin_ns) * 1e-9, (b - origin_ns) * 1e-9) for a, b in _runs(stamps_ns)]
    shown = ", ".join(f"{a:.3f}-{b:.3f} s" if b > a else f"{a:.3f} s" for a, b in runs[:limit])
    more = f" and {len(runs) - limit} more" if len(runs) > limit else ""
    return f"t = {shown}{more}"


def _clean(topic: str, stamps: IntArray, values: FloatArray, origin_ns: int,
           warnings: list[str], events: list[Event]) -> _Series:  # fmt: skip
    timing = TopicTiming.of(stamps)
    if timing.out_of_order:
        warnings.append(f"{topic}: {timing.out_of_order} samples out of stamp order; sorted")
    order = np.argsort(stamps, kind="stable")
    stamps, values = stamps[order], values[order]
    first = np.concatenate([[True], np.diff(stamps) != 0])
    if not first.all():
        dup_rows = np.flatnonzero(~first)
        differing = int(np.sum(np.any(values[dup_rows] != values[dup_rows - 1], axis=1)))
        note = f", {differing} of them with different values" if differing else ""
        warnings.append(
            f"{topic}: {dup_rows.size} samples repeat an earlier stamp{note};"
            " kept the first of each"
        )
        stamps, values = stamps[first], values[first]
    finite = np.all(np.isfinite(values), axis=1)
    if not finite.all():
        warnings.append(
            f"{topic}: dropped {int((~finite).sum())} samples with NaN/Inf values"
            f" ({_ranges(stamps[~finite], origin_ns)}); the observer restarts after each"
        )
        events += [
            Event(a, b, f"{topic}: samples with NaN/Inf dropped") for a, b in _runs(stamps[~finite])
        ]
        stamps, values = stamps[finite], values[finite]
    steps = np.diff(stamps)
    period = float(np.median(steps)) if steps.size else float("nan")
    return _Series(topic, stamps, values, period)


def _splits(stamps: IntArray, period_ns: float) -> list[tuple[int, int]]:
    """Index ranges [i, j) of gap-free runs."""
    cuts = np.flatnonzero(np.diff(stamps) > GAP_FACTOR * period_ns) + 1
    edges = [0, *cuts.tolist(), stamps.size]
    return [(a, b) for a, b in itertools.pairwise(edges) if b > a]


def align(
    link: TopicSamples,
    motor: TopicSamples,
    joints: Sequence[str],
    path: Path,
    torque_zoh: bool = True,
    spring: TopicSamples | None = None,
) -> Alignment:
    """Segments of link angle, motor angle and torques on uniform grids, robot joint order.

    A motor topic whose effort is empty gives signals without motor torque. ``spring``:
    the joint torque sensors' topic (readings in ``effort``); it may be the link topic.
    """
    link_cols, motor_cols = _columns(link, joints, path), _columns(motor, joints, path)
    effort = motor.effort[:, motor_cols]
    torque = not (effort.size and np.all(np.isnan(effort)))
    n = len(joints)
    sources = [link, motor] + ([spring] if spring is not None else [])
    origin = int(min(t.stamps_ns.min() for t in sources))
    warnings: list[str] = []
    events: list[Event] = []
    link_values = link.position[:, link_cols]
    own_spring = spring is not None and spring.topic == link.topic
    if own_spring:  # the link topic's effort holds the joint torque sensors' readings
        link_values = np.hstack([link_values, link.effort[:, link_cols]])
    q = _clean(link.topic, link.stamps_ns, link_values, origin, warnings, events)
    motor_values = np.hstack([motor.position[:, motor_cols], effort]) if torque else (
        motor.position[:, motor_cols]
    )  # fmt: skip
    m = _clean(motor.topic, motor.stamps_ns, motor_values, origin, warnings, events)
    series = [q, m]
    if spring is not None and not own_spring:
        cols = _columns(spring, joints, path)
        series.append(
            _clean(spring.topic, spring.stamps_ns, spring.effort[:, cols], origin, warnings, events)
        )
    for one in series:
        if one.stamps_ns.size < MIN_SEGMENT_SAMPLES:
            raise BadSamplesError(
                path, f"topic {one.topic} has only {one.stamps_ns.size} usable samples"
            )
    layout = _Layout(n, torque, spring is not None, own_spring)
    common = series[0].stamps_ns
    for one in series[1:]:
        common = np.intersect1d(common, one.stamps_ns)
    sync = common.size >= SYNC_FRACTION * max(one.stamps_ns.size for one in series)
    counts = {t.topic: t.count for t in sources}
    if sync:
        period = float(np.median(np.diff(common)))
        pieces = _splits(common, period)
        uniform = True
        for a, b in pieces:
            steps = np.diff(common[a:b])
            if steps.size and np.max(np.abs(steps - period)) > UNIFORM_STEP_TOLERANCE * period:
                uniform = False
        if uniform:
            rows = [np.searchsorted(one.stamps_ns, common) for one in series]
            warnings += [
                f"{one.stamps_ns.size - common.size} samples of {one.topic} have no partner"
                " on the other topics and were dropped"
                for one in series
                if one.stamps_ns.size > common.size
            ]
            segments: list[JointSignals] = []
            for a, b in pieces:
                if b - a < MIN_SEGMENT_SAMPLES:
                    continue
                values = [one.values[r[a:b]] for one, r in zip(series, rows, strict=True)]
                segments.append(layout.signals(tuple(joints), common[a:b], values))
            gaps = _between(segments)
            return _finish(segments, False, period, gaps, warnings, events, counts, path)
    return _resample(series, layout, tuple(joints), torque_zoh, warnings, events, counts, path)


@dataclass(frozen=True)
class _Layout:
    """Where each signal sits in the cleaned series' value columns."""

    joints: int
    torque: bool  # the motor series carries effort after its angles
    spring: bool
    own_spring: bool  # the sensors' readings follow the link angles in the link series

    def signals(
        self, names: tuple[str, ...], stamps: IntArray, values: Sequence[FloatArray]
    ) -> JointSignals:
        """JointSignals from each series' values at ``stamps`` (link, motor[, spring])."""
        n = self.joints
        spring = None
        if self.spring:
            spring = values[0][:, n:] if self.own_spring else values[2]
        return JointSignals(
            names, stamps, values[0][:, :n], values[1][:, :n],
            values[1][:, n:] if self.torque else None, spring,
        )  # fmt: skip


def _between(segments: Sequence[JointSignals]) -> tuple[tuple[int, int], ...]:
    return tuple(
        (int(a.stamps_ns[-1]), int(b.stamps_ns[0])) for a, b in itertools.pairwise(segments)
    )


def _finish(
    segments: list[JointSignals],
    resampled: bool,
    period_ns: float,
    gaps: tuple[tuple[int, int], ...],
    warnings: list[str],
    events: list[Event],
    counts: dict[str, int],
    path: Path,
) -> Alignment:
    if not segments:
        raise BadSamplesError(
            path,
            f"no stretch of at least {MIN_SEGMENT_SAMPLES} samples without a gap on both topics",
        )
    if gaps:
        longest = max(b - a for a, b in gaps) * 1e-9
        warnings.append(
            f"{len(gaps)} gaps split the log into {len(segments)} segments (longest gap"
            f" {longest:.3f} s); the observer restarts in each, nothing is interpolated across"
        )
    used = sum(s.samples for s in segments)
    events = events + [Event(a, b, f"gap of {(b - a) * 1e-9:.3f} s: no data") for a, b in gaps]
    return Alignment(tuple(segments), resampled, period_ns * 1e-9, gaps, tuple(warnings),
                     tuple(sorted(events, key=lambda e: e.start_ns)), counts, used)  # fmt: skip


@dataclass(frozen=True)
class _Piece:
    """A gap-free run of one signal, ready to be evaluated anywhere in [start, end] [ns]."""

    start_ns: int
    end_ns: int
    origin_ns: int
    spline: object  # scipy CubicSpline over seconds since origin_ns


def _pieces(stamps: IntArray, values: FloatArray, period_ns: float, grid_ns: float,
            shift_ns: float) -> list[_Piece]:  # fmt: skip
    from scipy.interpolate import CubicSpline
    from scipy.signal import firwin, kaiserord

    taps = None
    if period_ns * FAST_RATIO < grid_ns:
        nyquist_grid = 0.5 / grid_ns  # [1/ns]
        fs = 1.0 / period_ns
        width = 0.5 * nyquist_grid / (0.5 * fs)  # transition 0.5..1.0 Nyquist, normalized
        numtaps, beta = kaiserord(FIR_RIPPLE_DB, width)
        numtaps |= 1  # odd: symmetric, zero phase about its centre
        taps = firwin(numtaps, 0.75 * nyquist_grid, window=("kaiser", beta), fs=fs)
    out = []
    for a, b in _splits(stamps, period_ns):
        if b - a < 4:
            continue
        origin = int(stamps[a])
        t = (stamps[a:b] - origin) * 1e-9
        y = values[a:b]
        if taps is not None:
            fine_n = int((stamps[b - 1] - origin) // period_ns) + 1
            if fine_n <= taps.size:
                continue
            fine_t = np.arange(fine_n) * period_ns * 1e-9
            fine_y = CubicSpline(t, y, axis=0)(fine_t)
            y = np.apply_along_axis(lambda c: np.convolve(c, taps, mode="valid"), 0, fine_y)
            half = taps.size // 2
            t = fine_t[half : half + y.shape[0]]
        spline = CubicSpline(t, y, axis=0)
        shift = round(shift_ns)
        out.append(_Piece(origin + round(t[0] * 1e9) + shift,
                          origin + round(t[-1] * 1e9) + shift, origin + shift, spline))  # fmt: skip
    return out


def _intersect(lists: Sequence[list[_Piece]]) -> list[tuple[int, int, tuple[_Piece, ...]]]:
    """Time spans covered by one piece of every list, with those pieces."""
    spans: list[tuple[int, int, tuple[_Piece, ...]]] = [(-(2**62), 2**62, ())]
    for pieces in lists:
        nxt = []
        for lo, hi, held in spans:
            for p in pieces:
                a, b = max(lo, p.start_ns), min(hi, p.end_ns)
                if a < b:
                    nxt.append((a, b, (*held, p)))
        spans = nxt
    return spans


def _resample(
    series: Sequence[_Series],
    layout: _Layout,
    joints: tuple[str, ...],
    torque_zoh: bool,
    warnings: list[str],
    events: list[Event],
    counts: dict[str, int],
    path: Path,
) -> Alignment:
    n = len(joints)
    q, m = series[0], series[1]
    grid = max(one.period_ns for one in series)
    step = round(grid)
    shift = 0.5 * m.period_ns if torque_zoh else 0.0
    lists = [
        _pieces(q.stamps_ns, q.values, q.period_ns, grid, 0.0),
        _pieces(m.stamps_ns, m.values[:, :n], m.period_ns, grid, 0.0),
    ]
    if layout.torque:
        lists.append(_pieces(m.stamps_ns, m.values[:, n:], m.period_ns, grid, shift))
    if len(series) > 2:
        lists.append(_pieces(series[2].stamps_ns, series[2].values, series[2].period_ns, grid, 0.0))
    segments = []
    for lo, hi, held in _intersect(lists):
        count = (hi - lo) // step + 1
        if count < MIN_SEGMENT_SAMPLES:
            continue
        stamps = lo + np.arange(count, dtype=np.int64) * step

        def at(piece: _Piece, stamps: IntArray = stamps) -> FloatArray:
            return np.asarray(piece.spline((stamps - piece.origin_ns) * 1e-9))  # type: ignore[operator]

        link_values, motor_angles, *rest = (at(p) for p in held)
        motor_values = np.hstack([motor_angles, rest.pop(0)]) if layout.torque else motor_angles
        segments.append(layout.signals(joints, stamps, [link_values, motor_values, *rest]))
    rates = " and ".join(f"{1e9 / one.period_ns:.1f} Hz" for one in series)
    topics = ", ".join(one.topic for one in series)
    warnings.append(
        f"topics {topics} ({rates}) do not share uniform stamps;"
        f" resampled onto a {step * 1e-6:.3f} ms grid (anti-aliased, cubic spline)"
    )
    gaps = _between(segments)
    return _finish(segments, True, float(step), gaps, warnings, events, counts, path)
