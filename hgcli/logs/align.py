"""Bring a log's link and motor topics onto the observer's uniform grid, segment by segment.

Rules, in order (each counted and reported):

1. **Order and duplicates.** Samples are stably sorted by stamp; of samples with
   the same stamp the first in file order is kept (a re-sent message), and
   duplicates whose values differ are counted separately. Steps are then
   strictly positive, so no step is ever zero.
2. **Non-finite values.** A sample with a NaN/Inf in any used joint is dropped;
   the hole it leaves is a dropout (rule 3): bridged if short, else a gap after
   which the observer restarts and its start-up transient is trimmed.
3. **Dropouts and gaps.** A step longer than ``GAP_FACTOR`` times the topic's median
   period is a dropout. One of at most ``BRIDGE_MAX_SAMPLES`` missing samples is
   bridged: the missing stamps are the other topics' stamps inside it (or evenly
   spaced), the angles there the cubic through the two real samples either side, a
   zero-order-held torque the value held. Bridged samples span at most 4 periods,
   the shortest ε the observer uses (``EPSILON_MIN_STEPS``): its response to them
   lasts no longer than to one real sample and their error is the cubic's (h⁴·q⁗/128
   over one missing sample, far below encoder resolution for motion the observer
   passes). A longer dropout is a gap: it splits the topic into segments, nothing is
   interpolated across it, and the observer restarts after it.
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
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from hgcli.errors import BadSamplesError, MissingJointError
from hgcli.logs.contract import Signal
from hgcli.signals import (
    UNIFORM_STEP_TOLERANCE,
    BoolArray,
    FloatArray,
    IntArray,
    JointSignals,
    SignalSamples,
    TopicSamples,
)

GAP_FACTOR = 1.75  # a step longer than this many median periods is a dropout
BRIDGE_MAX_SAMPLES = 3  # a dropout of at most this many missing samples is bridged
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
    # Dropouts of at most BRIDGE_MAX_SAMPLES missing samples, which identify bridges
    # (rule 3), apart from ``gaps``: the longer ones, where the observer restarts.
    dropouts: tuple[tuple[int, int], ...] = ()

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
        dropout, short = _dropouts(steps, median)
        at = np.flatnonzero(dropout)
        short = short[at]
        spans = [(int(ordered[i]), int(ordered[i + 1])) for i in at]
        gaps = tuple(g for g, s in zip(spans, short, strict=True) if not s)
        dropouts = tuple(g for g, s in zip(spans, short, strict=True) if s)
        return TopicTiming(count, median * 1e-9, jitter, out_of_order, duplicates, gaps, dropouts)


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
    bridged: dict[str, int] = field(default_factory=dict)  # per topic: samples filled (rule 3)


@dataclass(frozen=True)
class _Series:
    """One topic's cleaned samples: strictly increasing stamps, finite values."""

    topic: str
    stamps_ns: IntArray
    values: FloatArray  # (T, K)
    period_ns: float


def _columns(samples: SignalSamples, joints: Sequence[str], path: Path) -> IntArray:
    names = samples.names or ()
    missing = [j for j in joints if j not in names]
    if missing:
        raise MissingJointError(
            path,
            f"joint {', '.join(missing)} of the robot file is not in {samples.label}"
            f" (it has {', '.join(names) or 'no joints'})",
        )
    return np.array([names.index(j) for j in joints], dtype=np.int64)


def _runs(stamps_ns: IntArray, join_ns: int = 50_000_000) -> list[tuple[int, int]]:
    """(first, last) stamps of runs of stamps no more than ``join_ns`` apart."""
    if stamps_ns.size == 0:
        return []
    breaks = np.flatnonzero(np.diff(stamps_ns) > join_ns)
    starts = np.concatenate([[0], breaks + 1])
    ends = np.concatenate([breaks, [stamps_ns.size - 1]])
    return [(int(stamps_ns[a]), int(stamps_ns[b])) for a, b in zip(starts, ends, strict=True)]


def _ranges(stamps_ns: IntArray, origin_ns: int, limit: int = 3, join_ns: int = 50_000_000) -> str:
    """'t = a-b s, ...' for runs of stamps no more than ``join_ns`` apart (the first ``limit``)."""
    if stamps_ns.size == 0:
        return ""
    runs = [((a - origin_ns) * 1e-9, (b - origin_ns) * 1e-9) for a, b in _runs(stamps_ns, join_ns)]
    shown = ", ".join(f"{a:.3f}-{b:.3f} s" if b > a else f"{a:.3f} s" for a, b in runs[:limit])
    more = f" and {len(runs) - limit} more" if len(runs) > limit else ""
    return f"t = {shown}{more}"


MAX_MAGNITUDE = 1e12  # [rad, N·m]: beyond any measurement, far below float64 overflow


def _clean(topic: str, stamps: IntArray, values: FloatArray, origin_ns: int,
           warnings: list[str], events: list[Event]) -> _Series:  # fmt: skip
    timing = TopicTiming.of(stamps)
    if timing.out_of_order:
        warnings.append(f"{topic}: {timing.out_of_order} samples out of stamp order; sorted")
    if timing.out_of_order:  # (in order, the usual case: no copy of the values)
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
    # A magnitude no angle [rad] or torque [N·m] reaches is screened like ±inf: 1e308
    # passes isfinite and overflows the first square the estimator takes.
    with np.errstate(invalid="ignore"):
        finite = np.all(np.abs(values) <= MAX_MAGNITUDE, axis=1)  # False for NaN too
    if not finite.all():
        dropped = values[~finite]
        beyond = bool(np.any(np.isfinite(dropped) & (np.abs(dropped) > MAX_MAGNITUDE)))
        huge = f" or magnitudes over {MAX_MAGNITUDE:.0e}" if beyond else ""
        warnings.append(
            f"{topic}: dropped {int((~finite).sum())} samples with NaN/Inf values{huge}"
            f" ({_ranges(stamps[~finite], origin_ns)}); each hole is a dropout: bridged if"
            f" at most {BRIDGE_MAX_SAMPLES} samples, else a gap the observer restarts after"
        )
        events += [
            Event(a, b, f"{topic}: samples with NaN/Inf dropped") for a, b in _runs(stamps[~finite])
        ]
        stamps, values = stamps[finite], values[finite]
    steps = np.diff(stamps)
    period = float(np.median(steps)) if steps.size else float("nan")
    return _Series(topic, stamps, values, period)


@dataclass(frozen=True)
class _Bridged:
    """Samples one topic's dropouts had bridged: how many, and the spans [ns]."""

    samples: int
    spans: tuple[tuple[int, int], ...]  # (last real stamp before, first after)


def _dropouts(steps: IntArray, period: float) -> tuple[BoolArray, BoolArray]:
    """Per step between stamps [ns]: a dropout (over GAP_FACTOR periods), and one short
    enough to bridge (at most BRIDGE_MAX_SAMPLES missing; meaningful where a dropout)."""
    return steps > GAP_FACTOR * period, np.rint(steps / period) - 1 <= BRIDGE_MAX_SAMPLES


def _holes(one: _Series) -> tuple[IntArray, IntArray]:
    """(index of the last real sample before each short dropout, samples missing in it)."""
    stamps = one.stamps_ns
    if stamps.size < 4:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    steps = np.diff(stamps)
    dropout, short = _dropouts(steps, one.period_ns)
    holes = np.flatnonzero(dropout & short)
    return holes, np.rint(steps[holes] / one.period_ns).astype(np.int64) - 1


def _bridge(
    one: _Series, found: tuple[IntArray, IntArray], held: IntArray, union_ns: IntArray
) -> tuple[_Series, _Bridged]:
    """``one`` with its short dropouts filled (rule 3): angles (and every column not in
    ``held``) by the cubic through the two real samples either side, the ``held`` columns
    (a zero-order-held torque) by their last value. The filled stamps are the other
    topics' stamps inside the hole where they number the missing samples, else evenly
    spaced."""
    stamps, values = one.stamps_ns, one.values
    holes, missing = found  # (:func:`_holes`)
    if holes.size == 0:
        return one, _Bridged(0, ())
    m = np.maximum(missing, 1)
    hole = np.repeat(np.arange(holes.size), m)  # the hole of each filled sample
    k = np.arange(hole.size) - np.repeat(np.cumsum(m) - m, m) + 1  # 1..m within its hole
    before, after = stamps[holes], stamps[holes + 1]
    evenly = before[hole] + np.rint(k * (after - before)[hole] / (m[hole] + 1)).astype(np.int64)
    lo = np.searchsorted(union_ns, before, "right")
    hi = np.searchsorted(union_ns, after, "left")
    shared = (hi - lo) == m
    taken = union_ns[np.minimum(lo[hole] + k - 1, union_ns.size - 1)]
    filled_ns = np.where(shared[hole], taken, evenly)
    # Cubic (Lagrange) through 4 real samples around each hole: a spline's order at
    # a few holes' cost, rather than a spline through every sample of the topic.
    base = np.clip(holes - 1, 0, stamps.size - 4)[hole]  # (a series with holes has ≥ 4 samples)
    nodes = base[:, None] + np.arange(4)
    t = (stamps[nodes] - before[hole][:, None]) * 1e-9
    x = ((filled_ns - before[hole]) * 1e-9)[:, None]
    weights = np.ones((hole.size, 4))
    for a in range(4):
        for b in range(4):
            if a != b:
                weights[:, a] *= (x[:, 0] - t[:, b]) / (t[:, a] - t[:, b])
    filled = np.einsum("fa,fac->fc", weights, values[nodes])
    filled[:, held] = values[holes[hole]][:, held]
    at = np.searchsorted(stamps, filled_ns)
    merged = _Series(one.topic, np.insert(stamps, at, filled_ns),
                     np.insert(values, at, filled, axis=0), one.period_ns)  # fmt: skip
    spans = tuple(zip(before.tolist(), after.tolist(), strict=True))
    return merged, _Bridged(int(hole.size), spans)


def _held(places: Mapping[Signal, tuple[int, slice]], torque_zoh: bool) -> dict[int, IntArray]:
    """Per series, the columns a dropout holds rather than interpolates: a zero-order-held
    motor torque (the drive held it; the joint torque sensors measure, so interpolate)."""
    held: dict[int, list[int]] = {}
    for signal, (g, cols) in places.items():
        if signal is Signal.MOTOR_TORQUE and torque_zoh:
            held.setdefault(g, []).extend(range(cols.start or 0, cols.stop))
    return {g: np.array(c, dtype=np.int64) for g, c in held.items()}


def _bridged(series: list[_Series], held: Mapping[int, IntArray], origin_ns: int,
             warnings: list[str]) -> tuple[list[_Series], dict[str, int]]:  # fmt: skip
    """Every series with its short dropouts bridged (rule 3), and the count per topic."""
    counts = {one.topic: 0 for one in series}
    found = [_holes(one) for one in series]
    if not any(holes.size for holes, _ in found):
        return series, counts  # (the usual case: no union of the topics' stamps to form)
    union = series[0].stamps_ns
    for one in series[1:]:
        if not np.array_equal(union, one.stamps_ns):
            union = np.union1d(union, one.stamps_ns)
    out = []
    none = np.zeros(0, dtype=np.int64)
    for g, one in enumerate(series):
        filled, done = _bridge(one, found[g], held.get(g, none), union)
        out.append(filled)
        counts[one.topic] = done.samples
        if done.samples:
            what = "angles interpolated" + (", the held torque held" if g in held else "")
            warnings.append(
                f"{one.topic}: {done.samples} samples missing in {len(done.spans)} dropouts"
                f" of at most {BRIDGE_MAX_SAMPLES} samples bridged ({what};"
                f" {_ranges(np.array([a for a, _ in done.spans]), origin_ns, join_ns=0)})"
            )
    return out, counts


def _splits(stamps: IntArray, period_ns: float) -> list[tuple[int, int]]:
    """Index ranges [i, j) of gap-free runs."""
    cuts = np.flatnonzero(np.diff(stamps) > GAP_FACTOR * period_ns) + 1
    edges = [0, *cuts.tolist(), stamps.size]
    return [(a, b) for a, b in itertools.pairwise(edges) if b > a]


def signals_of(
    link: TopicSamples, motor: TopicSamples, spring: TopicSamples | None = None
) -> dict[Signal, SignalSamples]:
    """The signals of JointState topics in the log contract (the motor topic's effort is
    the motor torque, the spring topic's the joint torque sensors')."""

    out = {Signal.LINK_ANGLE: link.signal("position"), Signal.MOTOR_ANGLE: motor.signal("position"),
           Signal.MOTOR_TORQUE: motor.signal("effort")}  # fmt: skip
    if spring is not None:
        out[Signal.SPRING_TORQUE] = spring.signal("effort")
    return out


def align(
    signals: Mapping[Signal, SignalSamples],
    joints: Sequence[str],
    path: Path,
    torque_zoh: bool = True,
) -> Alignment:
    """Segments of link angle, motor angle and torques on uniform grids, robot joint order.

    A motor torque that is missing or NaN throughout gives signals without it; the joint
    torque sensors are optional. Signals read from one topic (same stamps) are cleaned
    together: a sample dropped from one is dropped from all of them.
    """
    picked: dict[Signal, tuple[SignalSamples, FloatArray]] = {}
    for signal, samples in signals.items():
        values = samples.values[:, _columns(samples, joints, path)]
        if signal is Signal.MOTOR_TORQUE and (values.size and np.all(np.isnan(values))):
            continue  # the motor topic carries no torque
        picked[signal] = (samples, values)
    groups: list[tuple[SignalSamples, list[Signal]]] = []
    for signal, (samples, _) in picked.items():
        for first, members in groups:
            if first.topic == samples.topic and np.array_equal(first.stamps_ns, samples.stamps_ns):
                members.append(signal)
                break
        else:
            groups.append((samples, [signal]))
    origin = int(min(t.stamps_ns.min() for t, _ in groups))
    warnings: list[str] = []
    events: list[Event] = []
    series, places = [], {}
    for g, (first, members) in enumerate(groups):
        n = len(joints)
        for k, signal in enumerate(members):
            places[signal] = (g, slice(k * n, (k + 1) * n))
        values = np.hstack([picked.pop(signal)[1] for signal in members])
        series.append(_clean(first.topic, first.stamps_ns, values, origin, warnings, events))
        del values  # (the picked columns and their stack go as each series is made)
    series, bridged = _bridged(series, _held(places, torque_zoh), origin, warnings)
    for one in series:
        if one.stamps_ns.size < MIN_SEGMENT_SAMPLES:
            raise BadSamplesError(
                path, f"topic {one.topic} has only {one.stamps_ns.size} usable samples"
            )
    layout = _Layout(places)
    common = series[0].stamps_ns
    for one in series[1:]:
        shared = np.array_equal(common, one.stamps_ns) and bool(np.all(np.diff(common) > 0))
        if not shared:  # (shared stamps, strictly increasing: the usual case, 0.4 s less)
            common = np.intersect1d(common, one.stamps_ns)
    sync = common.size >= SYNC_FRACTION * max(one.stamps_ns.size for one in series)
    counts = {first.topic: first.count for first, _ in groups}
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
                taken = [_rows(one.values, r[a:b]) for one, r in zip(series, rows, strict=True)]
                segments.append(layout.signals(tuple(joints), common[a:b], taken))
            gaps = _between(segments)
            done = _finish(segments, False, period, gaps, warnings, events, counts, path)
            return replace(done, bridged=bridged)
    done = _resample(series, layout, tuple(joints), torque_zoh, warnings, events, counts, path)
    return replace(done, bridged=bridged)


def _rows(values: FloatArray, rows: IntArray) -> FloatArray:
    """``values[rows]``: a view where the rows are consecutive (the usual case), else a copy."""
    if rows.size and rows[-1] - rows[0] == rows.size - 1:
        return values[int(rows[0]) : int(rows[-1]) + 1]
    return values[rows]


@dataclass(frozen=True)
class _Layout:
    """Where each signal sits: (series index, its columns in that series' values)."""

    places: dict[Signal, tuple[int, slice]]

    def signals(
        self, names: tuple[str, ...], stamps: IntArray, values: Sequence[FloatArray]
    ) -> JointSignals:
        """JointSignals from each series' values at ``stamps``."""

        def of(signal: Signal) -> FloatArray | None:
            place = self.places.get(signal)
            return None if place is None else values[place[0]][:, place[1]]

        link, motor = of(Signal.LINK_ANGLE), of(Signal.MOTOR_ANGLE)
        if link is None or motor is None:
            raise ValueError("align needs link and motor angles")
        return JointSignals(names, stamps, link, motor, of(Signal.MOTOR_TORQUE),
                            of(Signal.SPRING_TORQUE))  # fmt: skip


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
    grid = max(one.period_ns for one in series)
    step = round(grid)
    order = list(layout.places)
    lists = []
    for signal in order:
        g, cols = layout.places[signal]
        one = series[g]
        zoh = signal is Signal.MOTOR_TORQUE and torque_zoh
        shift = 0.5 * one.period_ns if zoh else 0.0
        lists.append(_pieces(one.stamps_ns, one.values[:, cols], one.period_ns, grid, shift))
    by_signal = _Layout({signal: (k, slice(None)) for k, signal in enumerate(order)})
    segments = []
    for lo, hi, held in _intersect(lists):
        count = (hi - lo) // step + 1
        if count < MIN_SEGMENT_SAMPLES:
            continue
        stamps = lo + np.arange(count, dtype=np.int64) * step

        def at(piece: _Piece, stamps: IntArray = stamps) -> FloatArray:
            return np.asarray(piece.spline((stamps - piece.origin_ns) * 1e-9))  # type: ignore[operator]

        segments.append(by_signal.signals(joints, stamps, [at(p) for p in held]))
    rates = " and ".join(f"{1e9 / one.period_ns:.1f} Hz" for one in series)
    topics = ", ".join(one.topic for one in series)
    warnings.append(
        f"topics {topics} ({rates}) do not share uniform stamps;"
        f" resampled onto a {step * 1e-6:.3f} ms grid (anti-aliased, cubic spline)"
    )
    gaps = _between(segments)
    return _finish(segments, True, float(step), gaps, warnings, events, counts, path)
