"""What a log holds, for ``hgobs inspect``: topics, types, counts, rates, gaps, order."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hgcli.logs.align import TopicTiming
from hgcli.logs.containers.base import Connection, Scan
from hgcli.logs.decode.definitions import Decoder, decoder_for, is_joint_state
from hgcli.logs.decode.jointstate import MalformedMessageError
from hgcli.logs.reader import ProgressFn, open_log
from hgcli.signals import IntArray


@dataclass(frozen=True)
class TopicInventory:
    """One topic of a log."""

    topic: str
    msgtype: str
    encoding: str
    definition_format: str
    count: int
    start_ns: int | None  # log (receive) time of the first and last message
    end_ns: int | None
    log_timing: TopicTiming  # from log (receive) times
    header_timing: TopicTiming | None  # from header.stamp (JointState only)
    header_start_ns: int | None  # earliest header.stamp
    joint_names: tuple[str, ...]  # JointState only: names of the first message
    undecodable: int  # JointState messages that did not decode


@dataclass(frozen=True)
class Inventory:
    """Everything ``hgobs inspect`` reports."""

    path: Path
    container: str
    topics: tuple[TopicInventory, ...]
    data_loss: tuple[str, ...]
    notes: tuple[str, ...]


class _Topic:
    def __init__(self, conn: Connection) -> None:
        self.conn = conn
        self.log_times: list[IntArray] = []
        self.header: list[IntArray] = []
        self.names: tuple[str, ...] = ()
        self.undecodable = 0


def inventory(path: Path, progress: ProgressFn | None = None) -> Inventory:
    """Read every message of the log at ``path`` once and summarize each topic."""
    scan = Scan(path, "")
    topics: dict[str, _Topic] = {}
    decoders: dict[str, Decoder] = {}
    for conn, batch in open_log(path, scan, lambda c: True):
        entry = topics.setdefault(conn.topic, _Topic(conn))
        entry.log_times.append(batch.log_time_ns)
        if is_joint_state(conn) or (conn.encoding == "json" and not conn.msgtype):
            try:
                if conn.key not in decoders:  # parsing a stored definition costs ~5 ms
                    decoders[conn.key] = decoder_for(conn)
                blocks = decoders[conn.key].decode(batch)
            except MalformedMessageError:
                entry.undecodable += batch.count
                continue
            if blocks and not entry.names:
                entry.names = blocks[0].names
            stamps = np.concatenate([b.header_ns for b in blocks]) if blocks else np.array([])
            rows = np.concatenate([b.rows for b in blocks]) if blocks else np.array([], int)
            entry.header.append(stamps[np.argsort(rows, kind="stable")].astype(np.int64))
        if progress is not None:
            progress(scan.bytes_done, scan.bytes_total)
    for conn in scan.connections.values():
        topics.setdefault(conn.topic, _Topic(conn))
    for name, entry in sorted(topics.items()):  # what no reader of the file would get
        if entry.undecodable:
            scan.lose(f"{entry.undecodable} messages of {name} do not decode as"
                      " sensor_msgs/msg/JointState")  # fmt: skip
    out = []
    for name in sorted(topics):
        entry = topics[name]
        log_times = np.concatenate(entry.log_times) if entry.log_times else np.array([], np.int64)
        header = np.concatenate(entry.header) if entry.header else None
        out.append(
            TopicInventory(
                topic=name,
                msgtype=entry.conn.msgtype,
                encoding=entry.conn.encoding,
                definition_format=entry.conn.definition_format,
                count=int(log_times.size),
                start_ns=int(log_times.min()) if log_times.size else None,
                end_ns=int(log_times.max()) if log_times.size else None,
                log_timing=TopicTiming.of(log_times),
                header_timing=None if header is None else TopicTiming.of(header),
                header_start_ns=int(header.min()) if header is not None and header.size else None,
                joint_names=entry.names,
                undecodable=entry.undecodable,
            )
        )
    origin = min((t.start_ns for t in out if t.start_ns is not None), default=None)
    return Inventory(
        path=path,
        container=scan.container,
        topics=tuple(out),
        data_loss=tuple(loss.describe(origin) for loss in scan.losses),
        notes=tuple(scan.notes),
    )
