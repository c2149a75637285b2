"""The decoder of any message type against rosbags' own deserializer, on messages whose
strings and arrays change length (several layouts per batch) in CDR and ROS 1."""

from __future__ import annotations

import numpy as np
import pytest

from hgcli.logs.containers.base import Connection
from hgcli.logs.decode import messages
from hgcli.logs.decode.jointstate import RawBatch
from hgcli.logs.decode.messages import Pick, decoder
from hgcli.logs.decode.msgtypes import message_type

STATE = "test_msgs/msg/State"
DEFINITION = """std_msgs/Header header
string mode
int16 counter
float32[3] small
Drive[] drives
float64[] tail
string[] labels
================================================================================
MSG: test_msgs/Drive
string name
uint8 flags
float64 angle
float64[2] pair
"""


def _messages(encoding: str, n: int = 300):  # type: ignore[no-untyped-def]
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE if encoding == "cdr" else Stores.ROS1_NOETIC)
    store.register(get_types_from_msg(DEFINITION, STATE))
    t = store.types
    rng = np.random.default_rng(1)
    out = []
    for k in range(n):
        drives = [t["test_msgs/msg/Drive"](name=("d" * (1 + (k + j) % 3)), flags=j,
                                           angle=float(rng.normal()), pair=rng.normal(size=2))
                  for j in range(2 + k % 2)]  # fmt: skip
        header = t["std_msgs/msg/Header"](
            **({"seq": k} if encoding == "ros1" else {}),
            stamp=t["builtin_interfaces/msg/Time"](sec=100 + k, nanosec=7 * k),
            frame_id="base" if k % 5 else "b",
        )
        m = t[STATE](header=header, mode="run" if k % 2 else "idle", counter=k - 100,
                     small=rng.normal(size=3).astype(np.float32), drives=drives,
                     tail=rng.normal(size=k % 4), labels=["x", "y" * (k % 2 + 1)])  # fmt: skip
        serialize = store.serialize_cdr if encoding == "cdr" else store.serialize_ros1
        out.append((m, bytes(serialize(m, STATE))))
    return out


def _batch(payloads: list[bytes]) -> RawBatch:
    lengths = np.array([len(p) for p in payloads], dtype=np.int64)
    offsets = np.concatenate([[0], np.cumsum(lengths)[:-1]]).astype(np.int64)
    data = np.frombuffer(b"".join(payloads), dtype=np.uint8)
    return RawBatch(data, offsets, lengths, np.arange(len(payloads), dtype=np.int64))


PICKS = [Pick("small"), Pick("counter"), Pick("tail")]


def _decoded(encoding: str, pairs):  # type: ignore[no-untyped-def]
    fmt = "ros2msg" if encoding == "cdr" else "ros1msg"
    conn = Connection("1", "/state", STATE, encoding, DEFINITION, fmt)
    dec = decoder(message_type(conn), PICKS, encoding)
    blocks = dec.decode(_batch([p for _, p in pairs]))
    rows = {}
    for block in blocks:
        for r, row in enumerate(block.rows.tolist()):
            assert block.header_ns is not None
            rows[row] = (int(block.header_ns[r]), [v[1][r].tolist() for v in block.picks])
    return rows


@pytest.mark.parametrize("encoding", ["cdr", "ros1"])
def test_fields_equal_rosbags_deserializer(encoding: str) -> None:
    pairs = _messages(encoding)
    rows = _decoded(encoding, pairs)
    assert sorted(rows) == list(range(len(pairs)))
    for k, (m, _) in enumerate(pairs):
        stamp, (small, counter, tail) = rows[k]
        assert stamp == m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
        assert small == m.small.astype(np.float64).tolist()
        assert counter == [float(m.counter)]
        assert tail == m.tail.tolist()


@pytest.mark.parametrize("encoding", ["cdr", "ros1"])
def test_one_by_one_path_gives_the_same_fields(encoding: str, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    pairs = [p for p in _messages(encoding, 60) if p[0].tail.size == 2]  # one tail size
    vectorized = _decoded(encoding, pairs)
    monkeypatch.setattr(messages, "MAX_TEMPLATES", 0)  # every message through rosbags
    assert _decoded(encoding, pairs) == vectorized
