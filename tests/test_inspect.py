"""``hgobs inspect``: every container, the MCAP conformance files, gaps and ordering."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from hgcli.cli.app import app
from hgcli.signals import TopicSamples
from hgcli.sim.formats import LogFormat
from hgcli.sim.writers import write_log

runner = CliRunner()
CONFORMANCE = Path(__file__).parent / "conformance" / "mcap"
CONFORMANCE_FILES = sorted(CONFORMANCE.glob("*.mcap"))
assert len(CONFORMANCE_FILES) == 12, f"conformance files missing from {CONFORMANCE}"


def _inspect(path: Path) -> dict:  # type: ignore[type-arg]
    result = runner.invoke(app, ["inspect", str(path), "--json"])
    assert result.exit_code == 0, result.stderr
    return json.loads(result.stdout)  # type: ignore[no-any-return]


def _topics(n: int = 2000) -> list[TopicSamples]:
    rng = np.random.default_rng(4)
    stamps = 1_767_225_600_000_000_000 + np.arange(n, dtype=np.int64) * 2_000_000  # 500 Hz
    link = TopicSamples("/joint_states", ("j1", "j2"), stamps, rng.normal(size=(n, 2)),
                        np.full((n, 2), np.nan))  # fmt: skip
    keep = np.ones(n, dtype=bool)
    keep[500:600] = False  # a 0.2 s gap on the motor topic
    m = int(keep.sum())
    motor = TopicSamples("/motor_states", ("j2", "j1"), stamps[keep], rng.normal(size=(m, 2)),
                         rng.normal(size=(m, 2)))  # fmt: skip
    return [link, motor]


@pytest.mark.parametrize("fmt", list(LogFormat), ids=lambda f: f.value)
def test_inspect_every_container(tmp_path: Path, fmt: LogFormat) -> None:
    path = tmp_path / f"log{fmt.suffix}"
    write_log(path, _topics(), fmt)
    document = _inspect(path)
    topics = {t["topic"]: t for t in document["topics"]}
    assert set(topics) == {"/joint_states", "/motor_states"}
    link, motor = topics["/joint_states"], topics["/motor_states"]
    assert link["messages"] == 2000
    assert motor["messages"] == 1900
    assert link["type"] in ("sensor_msgs/msg/JointState", "sensor_msgs/JointState")
    assert link["encoding"] == {"mcap-json": "json", "mcap-ros1": "ros1"}.get(
        fmt.value, "ros1" if fmt.value.startswith("ros1") else "cdr"
    )
    assert link["header_stamp"]["rate_hz"] == pytest.approx(500.0)
    assert link["header_stamp"]["jitter_fraction"] == 0.0
    assert motor["joint_names"] == ["j2", "j1"]
    (gap,) = motor["header_stamp"]["gaps_ns"]
    assert gap[1] - gap[0] == 202_000_000
    assert link["header_stamp"]["gaps_ns"] == []
    assert document["data_loss"] == []


def test_inspect_table_names_gaps_and_order(tmp_path: Path) -> None:
    link, motor = _topics()
    rows = np.concatenate([np.arange(1000)[::-1], np.arange(1000, link.count)])
    shuffled = TopicSamples(link.topic, link.names, link.stamps_ns[rows], link.position[rows],
                            link.effort[rows])  # fmt: skip
    path = tmp_path / "log.mcap"
    from mcap.writer import Writer

    from hgcli.logs.decode.jointstate import Encoding
    from hgcli.logs.decode.ros2_msgs import JOINT_STATE, joint_state_schema
    from hgcli.sim.writers import payloads

    with open(path, "wb") as handle:  # file order = receive order, stamps shuffled
        writer = Writer(handle)
        writer.start(profile="ros2")
        schema = writer.register_schema(JOINT_STATE, "ros2msg", joint_state_schema().encode())
        for topic in (shuffled, motor):
            cid = writer.register_channel(topic.topic, "cdr", schema)
            for k, p in enumerate(payloads(topic, Encoding.CDR)):
                writer.add_message(cid, 1_000 + k, p, int(topic.stamps_ns[k]))
        writer.finish()
    result = runner.invoke(app, ["inspect", str(path)])
    assert result.exit_code == 0
    out = result.stdout
    assert "/joint_states joints: j1, j2" in out
    assert "999 out of order" in out
    assert "/motor_states gap: 0.202 s after t = 0.998 s" in out


@pytest.mark.parametrize("path", CONFORMANCE_FILES, ids=lambda p: p.name)
def test_inspect_conformance_files(path: Path) -> None:
    expected = json.loads(path.with_suffix(".json").read_text())["records"]
    channels = {f["fields"][0][1] for f in expected if f["type"] == "Channel"}
    messages = sum(1 for r in expected if r["type"] == "Message")
    document = _inspect(path)
    topics = {dict(r["fields"])["topic"] for r in expected if r["type"] == "Channel"}
    assert {t["topic"] for t in document["topics"]} == topics
    assert sum(t["messages"] for t in document["topics"]) == messages
    assert len(channels) == len(document["topics"])


@pytest.mark.parametrize("path", CONFORMANCE_FILES, ids=lambda p: p.name)
def test_identify_says_the_joint_topics_are_missing(path: Path, planar2_files) -> None:  # type: ignore[no-untyped-def]
    result = runner.invoke(app, ["identify", str(path), "--robot", str(planar2_files.robot)])
    assert result.exit_code == 1
    (line,) = result.stderr.strip().splitlines()
    assert line.startswith(f"hgobs: error: {path}: no topic /joint_states, /motor_states")


def test_inspect_imports_neither_the_estimator_nor_scipy(planar2_files) -> None:  # type: ignore[no-untyped-def]
    """`inspect` stays quick (benchmarks/startup.py: 0.28 s on a 6 KB bag, 1.2x a bare typer
    command): the methods' registry is pure Python, the estimator is not imported."""
    import subprocess
    import sys

    code = (
        "import sys\nfrom hgcli.cli.app import main\n"
        f"sys.argv = ['hgobs', 'inspect', {str(planar2_files.log)!r}]\n"
        "try:\n    main()\nexcept SystemExit:\n    pass\n"
        "heavy = [m for m in ('scipy', 'hgcli.identify.pipeline', 'hgcli.identify.result',"
        " 'rosbags.typesys.stores.ros2_humble', 'pinocchio', 'rerun', 'dask')"
        " if m in sys.modules]\n"
        "print('HEAVY', heavy, file=sys.stderr)\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=60)  # fmt: skip
    assert "HEAVY []" in done.stderr, done.stderr


def test_short_dropouts_are_told_apart_from_gaps(tmp_path: Path) -> None:
    """Lost messages of at most 3 samples (which identify bridges) are dropouts; longer
    holes are gaps (where the observer restarts)."""
    link, motor = _topics()
    keep = np.ones(link.count, dtype=bool)
    keep[[100, 700, 701, 702]] = False  # one sample, then three: both bridged by identify
    keep[1500:1504] = False  # four: a gap
    holed = TopicSamples(link.topic, link.names, link.stamps_ns[keep], link.position[keep],
                         link.effort[keep])  # fmt: skip
    path = tmp_path / "log.mcap"
    write_log(path, [holed, motor])
    document = _inspect(path)
    timing = {t["topic"]: t["header_stamp"] for t in document["topics"]}["/joint_states"]
    assert [b - a for a, b in timing["dropouts_ns"]] == [4_000_000, 8_000_000]
    assert [b - a for a, b in timing["gaps_ns"]] == [10_000_000]
    result = runner.invoke(app, ["inspect", str(path)])
    assert result.exit_code == 0, result.stderr
    assert "dropouts: at most 3 missing samples, which identify bridges" in result.stdout


def test_inspect_names_the_robot_file_beside_the_log(planar2_files) -> None:  # type: ignore[no-untyped-def]
    result = runner.invoke(app, ["inspect", str(planar2_files.log)])
    assert result.exit_code == 0, result.stderr
    assert f"robot file beside the log: {planar2_files.robot}" in result.stdout
