"""Fleet statistics: robust per-joint centre and spread, outliers, drift (pure NumPy).

Per robot and joint the logs give E_k ± σ_k at times t_k [weeks since the robot's
first log]. **Drift** is the least-squares line E = a + b t over at least
``min_logs_for_drift`` logs; σ_b is the larger of the residual-based
√(SSR / (n − 2) / Sxx) and the logs' own √(Σ (t_k − t̄)² σ_k²) / Sxx, and the drift is
flagged when |b| / σ_b exceeds Student's t at ``drift_level`` (two-sided, n − 2
degrees of freedom) and |b| / a exceeds ``min_drift_per_week``.

A robot's **level** for a joint is the mean of its logs (σ: the larger of the
scatter's standard error and the logs' own), or a for a flagged drift (the stiffness
at its first log: a wearing joint is not an outlier for having worn). Per joint the
fleet's **centre** is the median of the robots' levels and its **spread**
1.4826 × their median absolute deviation. A level is an **outlier** when
|level − centre| > ``outlier_sigma`` · √(spread² + σ_level²) (its own σ counts) and
|level − centre| > ``min_deviation`` · centre (a fleet built alike can have a spread
far below what matters). Outliers need at least ``min_robots`` robots.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, replace
from datetime import datetime, timezone

import numpy as np
from scipy import stats

from hgcli.fleet.table import OK, FleetRow
from hgcli.identify.unknowns import Unknown

SECONDS_PER_WEEK = 7 * 24 * 3600.0


@dataclass(frozen=True)
class Thresholds:
    outlier_sigma: float = 4.0
    min_deviation: float = 0.03  # fraction of the fleet's centre
    min_drift_per_week: float = 0.0025  # fraction of the stiffness per week
    drift_level: float = 0.999  # two-sided confidence of a flagged drift
    min_logs_for_drift: int = 3
    min_robots: int = 3


@dataclass(frozen=True)
class Series:
    """One robot's joint over time."""

    robot_id: str
    joint: str
    recorded_at: tuple[str, ...]  # ISO 8601, sorted
    weeks: tuple[float, ...]  # since the first log
    stiffness: tuple[float, ...]  # N·m/rad
    stiffness_std: tuple[float, ...]


@dataclass(frozen=True)
class Drift:
    robot_id: str
    joint: str
    logs: int
    intercept: float  # N·m/rad at the robot's first log
    slope_per_week: float  # N·m/rad per week
    slope_std_per_week: float
    relative_per_week: float  # slope / intercept
    t: float  # slope / its σ
    flagged: bool


@dataclass(frozen=True)
class Level:
    robot_id: str
    joint: str
    level: float  # N·m/rad
    level_std: float
    logs: int
    from_trend: bool  # the drift line's value at the first log


@dataclass(frozen=True)
class JointFleet:
    joint: str
    robots: int
    centre: float  # N·m/rad: median of the levels
    spread: float  # N·m/rad: 1.4826 MAD of the levels


@dataclass(frozen=True)
class Outlier:
    robot_id: str
    joint: str
    level: float
    level_std: float
    centre: float
    spread: float
    z: float  # (level − centre) / √(spread² + level_std²)
    deviation: float  # (level − centre) / centre


@dataclass(frozen=True)
class Failure:
    """A log of the batch that gave no result (failures.csv)."""

    robot_id: str
    log: str
    kind: str  # e.g. unreadable-log, damaged-log, unidentifiable
    message: str


@dataclass(frozen=True)
class RobotJoint:
    """One robot's joint as its latest log gives it, and what its logs said."""

    robot_id: str
    joint: str
    logs: int
    recorded_at: str  # of the latest log
    stiffness: float | None  # N·m/rad, the latest log's (None: no number)
    stiffness_std: float | None
    trusted_side: str
    unchecked: str  # assumptions the number rests on unchecked, "; "-joined
    warnings: tuple[str, ...]  # of every log of this robot's joint, each once


@dataclass(frozen=True)
class Suspect:
    """A log whose identification suspects a signal or a model (its warnings say whom)."""

    robot_id: str
    joint: str
    log: str
    warnings: str


SUSPECTS = "suspect "  # how identify's warnings that suspect a signal or model say it


@dataclass(frozen=True)
class Verdict:
    thresholds: Thresholds
    joints: tuple[JointFleet, ...]
    levels: tuple[Level, ...]
    outliers: tuple[Outlier, ...]
    drifts: tuple[Drift, ...]
    series: tuple[Series, ...]
    rows_used: int
    rows_excluded: int  # rows without a usable stiffness (status not ok)
    notes: tuple[str, ...]
    failures: tuple[Failure, ...] = ()
    robots: tuple[RobotJoint, ...] = ()
    suspects: tuple[Suspect, ...] = ()
    untested: tuple[str, ...] = ()  # tests that could not run, and why

    @property
    def passed(self) -> bool:
        """No outlier, no flagged drift, no failed log, no log that suspects a signal or
        model, and something to judge."""
        drifting = any(d.flagged for d in self.drifts)
        flagged = self.outliers or drifting or self.failures or self.suspects
        return bool(self.rows_used) and not flagged


def _time(text: str) -> datetime:
    moment = datetime.fromisoformat(text.replace("Z", "+00:00"))
    return moment if moment.tzinfo else moment.replace(tzinfo=timezone.utc)


def collect(rows: Iterable[FleetRow]) -> tuple[list[Series], int, int]:
    """Usable rows grouped per robot and joint, sorted by time; (series, used, excluded)."""
    groups: dict[tuple[str, str], list[tuple[datetime, str, float, float]]] = {}
    used = excluded = 0
    for row in rows:
        e, s, when = row.stiffness, row.stiffness_std, row.recorded_at
        if row.status != OK or e is None or s is None or not when:
            excluded += 1
            continue
        used += 1
        groups.setdefault((row.robot_id, row.joint), []).append((_time(when), when, e, s))
    series = []
    for (robot, joint), points in sorted(groups.items()):
        points.sort()
        t0 = points[0][0]
        series.append(
            Series(
                robot, joint, tuple(p[1] for p in points),
                tuple((p[0] - t0).total_seconds() / SECONDS_PER_WEEK for p in points),
                tuple(p[2] for p in points), tuple(p[3] for p in points),
            )
        )  # fmt: skip
    return series, used, excluded


def drift(series: Series, thresholds: Thresholds) -> Drift | None:
    """The stiffness trend of one robot's joint, or None with too few logs or no span."""
    n = len(series.weeks)
    t, e, s = (np.asarray(v, dtype=float) for v in (series.weeks, series.stiffness,
                                                   series.stiffness_std))  # fmt: skip
    if n < thresholds.min_logs_for_drift or np.ptp(t) <= 0:
        return None
    centred = t - t.mean()
    sxx = float(centred @ centred)
    slope = float(centred @ (e - e.mean()) / sxx)
    intercept = float(e.mean() - slope * t.mean())
    residual = e - (intercept + slope * t)
    scatter = math.sqrt(float(residual @ residual) / (n - 2) / sxx)
    own = math.sqrt(float(np.sum(centred**2 * s**2))) / sxx
    std = max(scatter, own)
    t_stat = slope / std if std > 0 else math.copysign(math.inf, slope)
    limit = float(stats.t.ppf(0.5 + thresholds.drift_level / 2.0, n - 2))
    relative = slope / intercept if intercept else math.nan
    flagged = abs(t_stat) > limit and abs(relative) > thresholds.min_drift_per_week
    return Drift(series.robot_id, series.joint, n, intercept, slope, std, relative,
                 t_stat, flagged)  # fmt: skip


def level(series: Series, trend: Drift | None) -> Level:
    e, s = np.asarray(series.stiffness), np.asarray(series.stiffness_std)
    n = e.size
    if trend is not None and trend.flagged:
        t = np.asarray(series.weeks)
        centred = t - t.mean()
        scale = trend.slope_std_per_week * math.sqrt(float(centred @ centred))  # residual σ
        std = math.hypot(scale * math.sqrt(1.0 / n + t.mean() ** 2 / float(centred @ centred)),
                         float(s[0]))  # fmt: skip
        return Level(series.robot_id, series.joint, trend.intercept, std, n, True)
    scatter = float(np.std(e, ddof=1)) / math.sqrt(n) if n > 1 else 0.0
    own = float(np.sqrt(np.mean(s**2))) / math.sqrt(n)
    return Level(series.robot_id, series.joint, float(e.mean()), max(scatter, own), n, False)


def analyse(
    rows: Sequence[FleetRow],
    thresholds: Thresholds = Thresholds(),
    failures: Sequence[Failure] = (),
) -> Verdict:
    """Every robot's level and drift per joint, the fleet's centre, and the flags; a
    harmonic drive's K1 and K2 (``--spring catalog``) as joints of their own, "joint1 K1",
    so that each segment has its outliers and drift (K3 is the stiffness)."""
    series, used, excluded = collect(rows)
    series += collect(catalog_rows(rows))[0]
    drifts = [d for d in (drift(s, thresholds) for s in series) if d is not None]
    by_key = {(d.robot_id, d.joint): d for d in drifts}
    levels = [level(s, by_key.get((s.robot_id, s.joint))) for s in series]
    joints, outliers, notes = [], [], []
    for joint in sorted({lv.joint for lv in levels}):
        group = [lv for lv in levels if lv.joint == joint]
        values = np.array([lv.level for lv in group])
        centre = float(np.median(values))
        spread = 1.4826 * float(np.median(np.abs(values - centre)))
        joints.append(JointFleet(joint, len(group), centre, spread))
        if len(group) < thresholds.min_robots:
            notes.append(f"{joint}: only {len(group)} robots; no outlier test")
            continue
        for lv in group:
            deviation = lv.level - centre
            z = deviation / math.hypot(spread, lv.level_std)
            relative = deviation / centre
            if abs(z) > thresholds.outlier_sigma and abs(relative) > thresholds.min_deviation:
                outliers.append(Outlier(lv.robot_id, joint, lv.level, lv.level_std, centre,
                                        spread, z, relative))  # fmt: skip
    untested = [f"outliers of {j.joint}: only {j.robots} robots (needs {thresholds.min_robots})"
                for j in joints if j.robots < thresholds.min_robots]  # fmt: skip
    short = [s for s in series if len(s.weeks) < thresholds.min_logs_for_drift]
    if short:
        most = max(len(s.weeks) for s in short)
        untested.append(f"drift of {len(short)} of {len(series)} robot joints: {most} log"
                        f"{'s' if most != 1 else ''} at most (needs"
                        f" {thresholds.min_logs_for_drift})")  # fmt: skip
    robots, suspects = _robots(rows)
    return Verdict(thresholds, tuple(joints), tuple(levels), tuple(outliers), tuple(drifts),
                   tuple(series), used, excluded, tuple(notes), tuple(failures), robots,
                   suspects, tuple(untested))  # fmt: skip


CATALOG_SERIES = (("K1", Unknown.CATALOG_K1), ("K2", Unknown.CATALOG_K2))  # (label, unknown)


def catalog_rows(rows: Iterable[FleetRow]) -> list[FleetRow]:
    """The rows of a catalog spring's K1 and K2 as stiffness rows of joints "<joint> K1"
    and "<joint> K2" (none where no row has them)."""
    return [replace(row, joint=f"{row.joint} {label}", stiffness=found.value,
                    stiffness_std=found.std)
            for row in rows for label, unknown in CATALOG_SERIES
            if (found := row.quantities.get(unknown)) is not None]  # fmt: skip


def _robots(rows: Iterable[FleetRow]) -> tuple[tuple[RobotJoint, ...], tuple[Suspect, ...]]:
    """Per robot and joint its latest log's number and every log's warnings; and every
    log whose warnings suspect a signal or model."""
    groups: dict[tuple[str, str], list[FleetRow]] = {}
    suspects = []
    for row in rows:
        groups.setdefault((row.robot_id, row.joint), []).append(row)
        if SUSPECTS in row.warnings:
            suspects.append(Suspect(row.robot_id, row.joint, row.log, row.warnings))
    out = []
    for (robot, joint), found in sorted(groups.items()):
        found.sort(key=lambda r: _time(r.recorded_at) if r.recorded_at else _EARLY)
        latest = found[-1]
        said = dict.fromkeys(w for r in found for w in r.warnings.split("; ") if w)
        ok = latest.status == OK
        out.append(RobotJoint(
            robot, joint, len(found), latest.recorded_at or "",
            latest.stiffness if ok else None, latest.stiffness_std if ok else None,
            latest.trusted, "; ".join(a.value for a in latest.unchecked), tuple(said),
        ))  # fmt: skip
    return tuple(out), tuple(suspects)


_EARLY = datetime(1, 1, 1, tzinfo=timezone.utc)
