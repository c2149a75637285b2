"""hgcli.logs.align's rules on small synthetic topics of known signals: seconds, no simulation
(tests/test_timing.py runs the same rules through whole simulated identifications)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hgcli.logs.align import align, signals_of
from hgcli.signals import TopicSamples

NAMES = ("joint1", "joint2")
PATH = Path("synthetic.mcap")
START_NS = 1_700_000_000_000_000_000


def _angles(t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # type: ignore[type-arg]
    """(link, motor, torque), (T, 2): smooth, known at any instant."""
    w = 2 * np.pi * np.array([0.7, 1.1])
    link = 0.3 * np.sin(w * t_s[:, None])
    motor = link + 0.01 * np.sin(2 * w * t_s[:, None])
    return link, motor, 5.0 * np.cos(w * t_s[:, None])


def _topics(rate_hz: float = 1000.0, seconds: float = 2.0, link_rate_hz: float | None = None,
            link_offset_ns: int = 0) -> tuple[TopicSamples, TopicSamples]:  # fmt: skip
    step = round(1e9 / rate_hz)
    stamps = START_NS + np.arange(round(seconds * rate_hz), dtype=np.int64) * step
    link_step = round(1e9 / (link_rate_hz or rate_hz))
    link_stamps = START_NS + link_offset_ns + np.arange(
        round(seconds * (link_rate_hz or rate_hz)), dtype=np.int64) * link_step  # fmt: skip
    q = _angles((link_stamps - START_NS) * 1e-9)[0]
    _, theta, u = _angles((stamps - START_NS) * 1e-9)
    link = TopicSamples("/joint_states", NAMES, link_stamps, q, np.full_like(q, np.nan))
    return link, TopicSamples("/motor_states", NAMES, stamps, theta, u)


def _without(topic: TopicSamples, rows: np.ndarray) -> TopicSamples:  # type: ignore[type-arg]
    keep = np.setdiff1d(np.arange(topic.count), rows)
    return TopicSamples(topic.topic, topic.names, topic.stamps_ns[keep], topic.position[keep],
                        topic.effort[keep])  # fmt: skip


def test_synchronous_topics_go_to_the_observer_untouched() -> None:
    link, motor = _topics()
    aligned = align(signals_of(link, motor), NAMES, PATH)
    (segment,) = aligned.segments
    assert not aligned.resampled
    assert aligned.step_s == 1e-3
    assert np.array_equal(segment.stamps_ns, link.stamps_ns)
    assert np.array_equal(segment.link_rad, link.position)
    assert np.array_equal(segment.motor_rad, motor.position)
    assert segment.torque_nm is not None
    assert np.array_equal(segment.torque_nm, motor.effort)
    assert aligned.gaps == ()
    assert aligned.warnings == ()


def test_a_gap_splits_the_segments_and_nothing_is_made_up_across_it() -> None:
    link, motor = _topics()
    lost = np.arange(800, 850)  # 50 ms of both topics
    aligned = align(signals_of(_without(link, lost), _without(motor, lost)), NAMES, PATH)
    first, second = aligned.segments
    assert first.stamps_ns[-1] == link.stamps_ns[799]
    assert second.stamps_ns[0] == link.stamps_ns[850]
    assert aligned.gaps == ((int(link.stamps_ns[799]), int(link.stamps_ns[850])),)
    assert aligned.used_samples == link.count - lost.size


def test_one_lost_sample_is_bridged_by_the_cubic_through_its_neighbours() -> None:
    link, motor = _topics()
    aligned = align(signals_of(_without(link, np.array([1000])), motor), NAMES, PATH)
    (segment,) = aligned.segments
    assert aligned.bridged["/joint_states"] == 1
    assert np.array_equal(segment.stamps_ns, motor.stamps_ns)
    truth = link.position[1000]
    assert np.max(np.abs(segment.link_rad[1000] - truth)) < 1e-9  # the cubic's h⁴ q⁗ error


def test_a_non_finite_sample_is_dropped_and_bridged() -> None:
    link, motor = _topics()
    position = link.position.copy()
    position[500, 1] = np.nan
    broken = TopicSamples(link.topic, NAMES, link.stamps_ns, position, link.effort)
    aligned = align(signals_of(broken, motor), NAMES, PATH)
    (segment,) = aligned.segments
    assert np.all(np.isfinite(segment.link_rad))
    assert np.max(np.abs(segment.link_rad[500] - link.position[500])) < 1e-9
    assert aligned.bridged["/joint_states"] == 1


def test_a_slower_link_topic_sets_the_grid_and_every_signal_is_resampled_onto_it() -> None:
    """Link at 500 Hz 0.3 ms after the motor's 1 kHz: a 2 ms grid (the slower topic's),
    each signal the cubic spline of its samples there (the faster one anti-alias filtered
    first, its motion far below the grid's Nyquist frequency)."""
    link, motor = _topics(link_rate_hz=500.0, link_offset_ns=300_000)
    aligned = align(signals_of(link, motor), NAMES, PATH, torque_zoh=False)
    assert aligned.resampled
    assert abs(aligned.step_s - 2e-3) < 1e-12
    for segment in aligned.segments:
        assert np.all(np.diff(segment.stamps_ns) == 2_000_000)
        q, theta, u = _angles((segment.stamps_ns - START_NS) * 1e-9)
        assert np.max(np.abs(segment.link_rad - q)) < 1e-8
        assert np.max(np.abs(segment.motor_rad - theta)) < 1e-7
        assert segment.torque_nm is not None
        assert np.max(np.abs(segment.torque_nm - u)) < 1e-5
