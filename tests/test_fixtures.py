"""The shipped fixtures are what their script writes: byte for byte, except the log.

NumPy's vectorized math (sin, exp) takes different code paths on different CPUs, so
the simulated torques agree to round-off (seen: 2e-12 N·m) rather than bit for bit,
and zstd compresses them to other bytes. The log is compared decoded: the same
topics, schemas, stamps and names, the same quantized angles, torques within 1e-9 of
their peak."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np

FIXTURES = Path(__file__).resolve().parent.parent / "fixtures"


def test_regenerate_reproduces_the_shipped_fixtures(tmp_path: Path) -> None:
    copy = tmp_path / "fixtures"
    shutil.copytree(FIXTURES, copy)
    for path in (copy / "planar2").iterdir():
        path.unlink()  # the script must write every file, not find it there
    done = subprocess.run([sys.executable, str(copy / "regenerate.py")], capture_output=True,
                          text=True, check=False)  # fmt: skip
    assert done.returncode == 0, done.stderr
    shipped = sorted(p.name for p in (FIXTURES / "planar2").iterdir())
    assert sorted(p.name for p in (copy / "planar2").iterdir()) == shipped
    for name in shipped:
        got, want = copy / "planar2" / name, FIXTURES / "planar2" / name
        if name.endswith(".mcap"):
            _assert_same_log(got, want)
        else:
            assert got.read_bytes() == want.read_bytes(), name


def _decoded(path: Path) -> tuple[tuple[object, ...], dict[str, dict[str, np.ndarray]]]:  # type: ignore[type-arg]
    """(header, schemas and channels; per topic its stamps, names, angles and torques)."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    topics: dict[str, dict[str, list[object]]] = {}
    with path.open("rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        header, summary = reader.get_header(), reader.get_summary()
        assert summary is not None
        for _, channel, message, ros in reader.iter_decoded_messages(log_time_order=False):
            one = topics.setdefault(channel.topic, {"stamps": [], "names": [],
                                                    "position": [], "effort": []})  # fmt: skip
            one["stamps"].append((message.log_time, message.publish_time, message.sequence,
                                  ros.header.stamp.sec, ros.header.stamp.nanosec))  # fmt: skip
            one["names"].append(tuple(ros.name))
            one["position"].append(list(ros.position))
            one["effort"].append(list(ros.effort))
    schemas = sorted((s.name, s.encoding, s.data) for s in summary.schemas.values())
    channels = sorted((c.topic, c.message_encoding, tuple(sorted(c.metadata.items())))
                      for c in summary.channels.values())  # fmt: skip
    described = (header.profile, header.library, tuple(schemas), tuple(channels))
    arrays = {t: {k: np.array(v, dtype=object if k == "names" else float) for k, v in one.items()}
              for t, one in topics.items()}  # fmt: skip
    return described, arrays


def _assert_same_log(got: Path, want: Path) -> None:
    described, topics = _decoded(got)
    described_want, topics_want = _decoded(want)
    assert described == described_want
    assert topics.keys() == topics_want.keys()
    for topic, one in topics.items():
        other = topics_want[topic]
        assert np.array_equal(one["stamps"], other["stamps"]), topic
        assert np.array_equal(one["names"], other["names"]), topic
        assert np.array_equal(one["position"], other["position"], equal_nan=True), topic
        effort, reference = one["effort"], other["effort"]
        assert effort.shape == reference.shape, topic
        if reference.size:
            peak = float(np.nanmax(np.abs(reference)))
            assert np.array_equal(np.isnan(effort), np.isnan(reference)), topic
            assert np.nanmax(np.abs(effort - reference)) <= 1e-9 * peak, topic
