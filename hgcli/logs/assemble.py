"""Put the link and motor topics together into one :class:`JointSignals`."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hgcli.errors import BadSamplesError, MissingJointError
from hgcli.signals import IntArray, JointSignals, TopicSamples

MIN_MATCHED_FRACTION = 0.9


@dataclass(frozen=True)
class Assembly:
    """The joined signals and how many samples of each topic had no partner."""

    signals: JointSignals
    unmatched: dict[str, int]


def _columns(samples: TopicSamples, joints: Sequence[str], path: Path) -> IntArray:
    missing = [j for j in joints if j not in samples.names]
    if missing:
        raise MissingJointError(
            path,
            f"joint {', '.join(missing)} of the robot file is not on topic {samples.topic}"
            f" (it carries {', '.join(samples.names) or 'no joints'})",
        )
    return np.array([samples.names.index(j) for j in joints], dtype=np.int64)


def assemble(
    link: TopicSamples, motor: TopicSamples, joints: Sequence[str], path: Path
) -> Assembly:
    """Samples stamped alike on both topics, columns in robot joint order.

    Both topics must carry the same stamps (a drive that publishes link and motor
    state together); samples on only one topic are dropped and counted, and more
    than 10% unmatched is an error.
    """
    link_cols, motor_cols = _columns(link, joints, path), _columns(motor, joints, path)
    for samples in (link, motor):
        order = np.argsort(samples.stamps_ns, kind="stable")
        if np.any(np.diff(samples.stamps_ns[order]) == 0):
            raise BadSamplesError(path, f"topic {samples.topic} has duplicated stamps")
    common, li, mi = np.intersect1d(link.stamps_ns, motor.stamps_ns, return_indices=True)
    fraction = common.size / max(link.count, motor.count)
    if fraction < MIN_MATCHED_FRACTION:
        raise BadSamplesError(
            path,
            f"only {common.size} of {link.count} {link.topic} and {motor.count} {motor.topic}"
            " samples share a stamp; hgobs needs both topics stamped alike",
        )
    effort = motor.effort[np.ix_(mi, motor_cols)]
    if np.all(np.isnan(effort)):
        raise BadSamplesError(path, f"topic {motor.topic} carries no effort (motor torque)")
    signals = JointSignals(
        names=tuple(joints),
        stamps_ns=common.astype(np.int64),
        link_rad=link.position[np.ix_(li, link_cols)],
        motor_rad=motor.position[np.ix_(mi, motor_cols)],
        torque_nm=effort,
    )
    unmatched = {link.topic: link.count - common.size, motor.topic: motor.count - common.size}
    return Assembly(signals, unmatched)
