"""Time handling: order, duplicates, NaN, gaps, different rates and jitter (hgcli.logs.align)."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from hgcli.app.workflow import identify_log
from hgcli.identify.settings import IdentifySettings
from hgcli.logs.align import align, signals_of
from hgcli.logs.contract import TopicContract
from hgcli.observer.modes import Hold
from hgcli.robot.file import JointSpec, Robot
from hgcli.signals import TopicSamples
from hgcli.sim.output import joint_names, topics_of
from hgcli.sim.timing import LogTiming, TopicSchedule, sampled_topics
from hgcli.sim.writers import write_log

from .conftest import arm_config, simulated

NAMES = ("joint1", "joint2")
PATH = Path("test.mcap")


def _sync_topics() -> list[TopicSamples]:
    """Fresh copies (tests change them in place; the simulation is shared)."""
    return [_take(t, np.arange(t.count)) for t in topics_of(simulated(2, True), 0, NAMES,
                                                            TopicContract())]  # fmt: skip


def _take(t: TopicSamples, rows: np.ndarray) -> TopicSamples:  # type: ignore[type-arg]
    return TopicSamples(t.topic, t.names, t.stamps_ns[rows], t.position[rows], t.effort[rows])


def test_reordered_and_duplicated_samples_give_the_clean_result() -> None:
    link, motor = _sync_topics()
    clean = align(signals_of(link, motor), NAMES, PATH)
    rng = np.random.default_rng(0)
    rows = np.arange(link.count)
    rows[1000:1400] = rng.permutation(rows[1000:1400])  # out of order
    rows = np.concatenate([rows, [5, 6, 7, 2000]])  # re-sent messages
    messy = align(signals_of(_take(link, rows), motor), NAMES, PATH)
    assert len(messy.segments) == len(clean.segments) == 1
    for a, b in zip(messy.segments, clean.segments, strict=True):
        assert np.array_equal(a.stamps_ns, b.stamps_ns)
        assert np.array_equal(a.link_rad, b.link_rad)
    text = " ".join(messy.warnings)
    assert "/joint_states: " in text
    assert "out of stamp order; sorted" in text
    assert "4 samples repeat an earlier stamp; kept the first of each" in text
    assert np.all(np.diff(messy.segments[0].stamps_ns) > 0)


def test_duplicates_with_different_values_are_counted() -> None:
    link, motor = _sync_topics()
    rows = np.concatenate([np.arange(link.count), [10, 11]])
    dup = _take(link, rows)
    dup.position[-2:] += 1.0
    result = align(signals_of(dup, motor), NAMES, PATH)
    assert "2 samples repeat an earlier stamp, 2 of them with different values" in " ".join(
        result.warnings
    )
    assert np.array_equal(result.segments[0].link_rad[10], link.position[10, :2])


def test_a_gap_splits_the_log_and_nothing_is_interpolated_across() -> None:
    link, motor = _sync_topics()
    keep = np.ones(motor.count, dtype=bool)
    keep[3000:3300] = False  # 0.3 s of motor messages lost
    result = align(signals_of(link, _take(motor, np.flatnonzero(keep))), NAMES, PATH)
    assert len(result.segments) == 2
    (gap,) = result.gaps
    assert gap == (int(motor.stamps_ns[2999]), int(motor.stamps_ns[3300]))
    for segment in result.segments:
        assert not np.any((segment.stamps_ns > gap[0]) & (segment.stamps_ns < gap[1]))


def test_non_finite_samples_are_dropped_with_their_time_range() -> None:
    link, motor = _sync_topics()
    true_angle = motor.position[4000, 1]
    motor.effort[[2500, 2501, 6000], 0] = np.nan
    motor.position[4000, 1] = np.inf
    motor.position[7000:7004, 0] = np.nan  # four in a row: a gap
    result = align(signals_of(link, motor), NAMES, PATH)
    warning = next(w for w in result.warnings if "NaN/Inf" in w)
    assert "dropped 8 samples" in warning
    assert "t = 2.500-2.501 s, 4.000 s, 6.000 s and 1 more" in warning
    # The holes of one to three samples are bridged, the one of four splits the log.
    assert len(result.segments) == 2
    assert result.bridged == {"/joint_states": 0, "/motor_states": 4}
    first = result.segments[0]
    assert first.samples == 7000
    for segment in result.segments:
        assert np.all(np.isfinite(segment.torque_nm))
        assert np.all(np.isfinite(segment.motor_rad))
    # The torque is held (zero-order hold); the angle is interpolated (2^20 counts/rev).
    # (The motor topic lists the joints reversed: its column 0 is joint2.)
    assert first.torque_nm[2500, 1] == first.torque_nm[2501, 1] == motor.effort[2499, 0]
    assert abs(first.motor_rad[4000, 0] - true_angle) < 2 * 2 * np.pi / 2**20


def test_short_dropouts_are_bridged_consistently_on_both_topics() -> None:
    link, motor = _sync_topics()
    rng = np.random.default_rng(5)

    def isolated() -> np.ndarray:  # type: ignore[type-arg]
        """40 single losses, away from each other and from the runs below."""
        at = 100 + 150 * np.arange(50) + rng.integers(0, 50, 50)
        return at[(np.abs(at - 3000) > 100) & (np.abs(at - 5000) > 100)][:40]

    lost_link, lost_motor = isolated(), isolated()
    lost_motor = np.concatenate([lost_motor, [3000, 3001, 3002]])  # three in a row
    lost_link = np.concatenate([lost_link, np.arange(5000, 5004)])  # four in a row: a gap

    def without(t: TopicSamples, lost: np.ndarray) -> TopicSamples:  # type: ignore[type-arg]
        return _take(t, np.setdiff1d(np.arange(t.count), lost))

    result = align(signals_of(without(link, lost_link), without(motor, lost_motor)), NAMES, PATH)
    clean = align(signals_of(link, motor), NAMES, PATH)
    assert len(result.segments) == 2
    assert result.used_samples == clean.used_samples - 4
    assert result.bridged["/motor_states"] == np.unique(lost_motor).size
    assert result.bridged["/joint_states"] == np.setdiff1d(lost_link, np.arange(5000, 5004)).size
    grid = np.concatenate([s.stamps_ns for s in result.segments])
    assert np.array_equal(grid, np.delete(link.stamps_ns, np.arange(5000, 5004)))
    rows = np.delete(np.arange(link.count), np.arange(5000, 5004))
    got_link = np.concatenate([s.link_rad for s in result.segments])
    got_motor = np.concatenate([s.motor_rad for s in result.segments])
    got_torque = np.concatenate([s.torque_nm for s in result.segments])
    # Angles within two encoder counts of the truth; the torque the sample before's.
    flip = [1, 0]  # the motor topic lists the joints reversed
    assert np.max(np.abs(got_link - link.position[rows][:, :2])) < 2 * 2 * np.pi / 2**19
    assert np.max(np.abs(got_motor - motor.position[rows][:, flip])) < 2 * 2 * np.pi / 2**20
    held = np.isin(rows, lost_motor)
    previous = rows[held] - 1
    while np.any(np.isin(previous, lost_motor)):
        previous = np.where(np.isin(previous, lost_motor), previous - 1, previous)
    assert np.array_equal(got_torque[held], motor.effort[previous][:, flip])
    assert np.array_equal(got_torque[~held], motor.effort[rows[~held]][:, flip])
    text = " ".join(result.warnings)
    assert "/motor_states: 43 samples missing in 41 dropouts of at most 3 samples bridged" in text
    assert "gaps split the log into 2 segments" in text


def _smooth(t: np.ndarray) -> np.ndarray:  # type: ignore[type-arg]
    return np.column_stack([np.sin(2 * np.pi * 1.3 * t) + 0.2 * np.sin(2 * np.pi * 7.1 * t),
                            0.5 * np.cos(2 * np.pi * 3.7 * t)])  # fmt: skip


@pytest.mark.parametrize(("jitter", "alias_amplitude"), [(0.0, 1e-3), (0.2, 0.0)])
def test_resampling_is_accurate_and_removes_what_would_alias(
    jitter: float, alias_amplitude: float
) -> None:
    rng = np.random.default_rng(1)
    t0 = 1_767_225_600_000_000_000

    def topic(name: str, rate: float, jitter: float, alias: float) -> TopicSamples:
        n = int(6 * rate)
        t = np.arange(n) / rate + rng.uniform(-jitter, jitter, n) / rate
        # 380 Hz is above the 400 Hz grid's Nyquist frequency and would alias to 20 Hz.
        values = _smooth(t) + alias * np.sin(2 * np.pi * 380.0 * t)[:, None]
        stamps = t0 + np.round(t * 1e9).astype(np.int64)
        return TopicSamples(name, NAMES, stamps, values, values)

    link = topic("/joint_states", 1000.0, jitter, alias_amplitude)
    motor = topic("/motor_states", 400.0, 0.2, 0.0)
    result = align(signals_of(link, motor), NAMES, PATH, torque_zoh=False)
    assert result.resampled
    assert result.step_s == pytest.approx(1 / 400, rel=0.01)
    (segment,) = result.segments
    steps = np.diff(segment.stamps_ns)
    assert np.all(steps == steps[0])
    truth = _smooth((segment.stamps_ns - t0) * 1e-9)
    # Filtered fast topic: the alias is gone and the smooth part exact to 2e-7 rad.
    assert np.max(np.abs(segment.link_rad - truth)) < 2e-7
    # Slow topic: cubic spline within one jittered 2.5 ms period.
    assert np.max(np.abs(segment.motor_rad - truth)) < 1e-6


def _identify_topics(tmp_path: Path, name: str, topics: list[TopicSamples], hold: Hold):  # type: ignore[no-untyped-def]
    path = tmp_path / f"{name}.mcap"
    write_log(path, topics)
    config = arm_config(2, noisy=True)
    inertia = config.model.rotor_inertia
    robot = Robot(
        name="planar2", path=str(path),
        joints=tuple(JointSpec(n, j) for n, j in zip(NAMES, inertia, strict=True)),
        urdf=None, topics=TopicContract(), epsilon_s=None, torque_hold=hold,
    )  # fmt: skip
    return identify_log(path, robot, IdentifySettings(), robot.topics)


def _sampled(timing: LogTiming) -> list[TopicSamples]:
    return sampled_topics(simulated(2, True), 0, joint_names(2), TopicContract(), timing,
                          arm_config(2, True), seed=11)  # fmt: skip


def _assert_same_within_sigma(report, reference) -> None:  # type: ignore[no-untyped-def]
    for got, ref in zip(report.result.joints, reference.result.joints, strict=True):
        sigma = np.hypot(got.stiffness_std, ref.stiffness_std)
        assert abs(got.stiffness - ref.stiffness) < 3 * sigma, (
            got.name,
            got.stiffness,
            ref.stiffness,
        )


def test_identify_at_1000_and_400_hz_with_jitter_matches_the_synchronous_log(
    tmp_path: Path,
) -> None:
    reference = _identify_topics(tmp_path, "sync", _sync_topics(), Hold.ZOH)
    timing = LogTiming(TopicSchedule(1000.0, 0.2), TopicSchedule(400.0, 0.2))
    report = _identify_topics(tmp_path, "async", _sampled(timing), Hold.FOH)
    assert report.result.observer.resampled
    assert report.result.observer.sample_step_s == pytest.approx(1 / 400, rel=0.01)
    assert any(re.search(r"resampled onto a 2\.\d+ ms grid", w) for w in report.warnings)
    _assert_same_within_sigma(report, reference)


def test_identify_with_dropped_bursts_matches_the_complete_log(tmp_path: Path) -> None:
    reference = _identify_topics(tmp_path, "sync", _sync_topics(), Hold.ZOH)
    timing = LogTiming(TopicSchedule(1000.0), TopicSchedule(1000.0), drop_bursts=3)
    report = _identify_topics(tmp_path, "bursts", _sampled(timing), Hold.ZOH)
    assert report.log.segments >= 4
    assert len(report.log.gaps) == report.log.segments - 1
    assert any("gaps split the log" in w for w in report.warnings)
    _assert_same_within_sigma(report, reference)


def test_isolated_lost_messages_are_bridged_and_bursts_still_split(tmp_path: Path) -> None:
    reference = _identify_topics(tmp_path, "sync", _sync_topics(), Hold.ZOH)
    # 0.5 % of single messages lost on each topic, and two 50 ms bursts.
    timing = LogTiming(TopicSchedule(1000.0), TopicSchedule(1000.0), drop_bursts=2,
                       drop_fraction=0.005)  # fmt: skip
    report = _identify_topics(tmp_path, "lossy", _sampled(timing), Hold.ZOH)
    samples = reference.log.used_samples
    assert report.log.used_samples >= 0.95 * samples
    bridged = report.log.bridged_samples
    assert 0.8 * 0.005 * samples < bridged["/joint_states"] < 1.2 * 0.005 * samples
    assert 0.8 * 0.005 * samples < bridged["/motor_states"] < 1.2 * 0.005 * samples
    assert 3 <= report.log.segments <= 5  # the bursts split it (one per burst, if apart)
    _assert_same_within_sigma(report, reference)
