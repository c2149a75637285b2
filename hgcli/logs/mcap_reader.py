"""Read JointState topics from a bare MCAP file into arrays.

Decoding is per message with mcap-ros2-support (cdr encoding, ros2msg schemas).
The reader only turns messages into :class:`~hgcli.signals.TopicSamples`; it knows
nothing about robots or identification.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from hgcli.errors import LogError, MissingTopicError
from hgcli.logs.contract import TimeSource
from hgcli.logs.ros2_msgs import JOINT_STATE
from hgcli.signals import TopicSamples

ProgressFn = Callable[[int, int], None]  # (messages read, messages in total)


class _TopicBuffer:
    """Accumulates one topic's messages; joint order fixed by the first message."""

    def __init__(self, topic: str) -> None:
        self.topic = topic
        self.names: tuple[str, ...] | None = None
        self.stamps: list[int] = []
        self.position: list[list[float]] = []
        self.effort: list[list[float]] = []
        self._order: list[int] | None = None  # message index for each of self.names
        self._message_names: tuple[str, ...] | None = None

    def add(self, stamp: int, names: Sequence[str], position: Sequence[float],
            effort: Sequence[float]) -> None:  # fmt: skip
        names = tuple(names)
        if self.names is None:
            self.names = names
        if names != self._message_names:
            missing = [n for n in self.names if n not in names]
            if missing:
                raise LogError(
                    None,
                    f"topic {self.topic}: a message at stamp {stamp} ns lacks joints"
                    f" {', '.join(missing)} that earlier messages carry",
                )
            self._order = [names.index(n) for n in self.names]
            self._message_names = names
        assert self._order is not None
        n = len(names)
        if len(position) != n:
            raise LogError(
                None,
                f"topic {self.topic}: message at stamp {stamp} ns has {n} names"
                f" but {len(position)} positions",
            )
        self.stamps.append(stamp)
        self.position.append([position[i] for i in self._order])
        if len(effort) == n:
            self.effort.append([effort[i] for i in self._order])
        else:
            self.effort.append([float("nan")] * len(self._order))

    def samples(self) -> TopicSamples:
        width = len(self.names or ())
        return TopicSamples(
            topic=self.topic,
            names=self.names or (),
            stamps_ns=np.asarray(self.stamps, dtype=np.int64),
            position=np.asarray(self.position, dtype=float).reshape(-1, width),
            effort=np.asarray(self.effort, dtype=float).reshape(-1, width),
        )


def read_mcap(
    path: Path,
    topics: Sequence[str],
    time_source: TimeSource = TimeSource.HEADER,
    progress: ProgressFn | None = None,
) -> dict[str, TopicSamples]:
    """Every message of ``topics`` in ``path``; stamps are int64 nanoseconds."""
    from mcap.exceptions import McapError
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    try:
        with open(path, "rb") as stream:
            reader = make_reader(stream, decoder_factories=[DecoderFactory()])
            summary = reader.get_summary()
            present = {}
            total = 0
            if summary is not None:
                present = {
                    ch.topic: summary.schemas.get(ch.schema_id) for ch in summary.channels.values()
                }
                counts = summary.statistics.channel_message_counts if summary.statistics else {}
                total = sum(
                    counts.get(cid, 0) for cid, ch in summary.channels.items() if ch.topic in topics
                )
                missing = [t for t in topics if t not in present]
                if missing:
                    raise MissingTopicError(path, _missing_message(missing, sorted(present)))
                for t in topics:
                    schema = present[t]
                    if schema is None or schema.name != JOINT_STATE:
                        kind = "no schema" if schema is None else f"type {schema.name}"
                        raise LogError(path, f"topic {t} has {kind}, not {JOINT_STATE}")
            buffers = {t: _TopicBuffer(t) for t in topics}
            done = 0
            for _schema, channel, message, decoded in reader.iter_decoded_messages(
                topics=list(topics), log_time_order=False
            ):
                if time_source is TimeSource.HEADER:
                    stamp = decoded.header.stamp.sec * 1_000_000_000 + decoded.header.stamp.nanosec
                else:
                    stamp = message.log_time
                buffers[channel.topic].add(
                    int(stamp), decoded.name, decoded.position, decoded.effort
                )
                done += 1
                if progress is not None and done % 5000 == 0:
                    progress(done, total)
            if progress is not None:
                progress(done, total or done)
    except FileNotFoundError as err:
        raise LogError(path, "no such file") from err
    except IsADirectoryError as err:
        raise LogError(path, "is a directory, not an MCAP file") from err
    except LogError as err:
        if err.path is None:
            raise type(err)(path, err.problem) from err
        raise
    except (McapError, ValueError, KeyError, AttributeError, EOFError, OSError) as err:
        raise LogError(path, f"cannot read as MCAP: {err}") from err
    empty = [t for t, b in buffers.items() if not b.stamps]
    if empty:
        raise MissingTopicError(path, _missing_message(empty, sorted(present)))
    return {t: b.samples() for t, b in buffers.items()}


def _missing_message(missing: Sequence[str], present: Sequence[str]) -> str:
    listed = ", ".join(present) if present else "none"
    return f"no messages on topic {', '.join(missing)} (topics in the log: {listed})"
