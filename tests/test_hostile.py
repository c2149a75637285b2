"""Hostile and mistaken input: one line each, never a traceback, never a silent wrong number."""

from __future__ import annotations

import csv
import io
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from hgcli.cli.app import app
from hgcli.signals import TopicSamples
from hgcli.sim.writers import write_log
from hgcli.util.text import printable, spreadsheet_safe

runner = CliRunner()
HUGE = "9" * 400  # a TOML integer no float holds


def _robot(planar2_files, tmp_path: Path, text: str) -> Path:  # type: ignore[no-untyped-def]
    robot = tmp_path / "robot.toml"
    robot.write_text(text.replace('urdf = "planar2.urdf"', f'urdf = "{planar2_files.urdf}"'))
    return robot


@pytest.mark.parametrize(
    ("edit", "problem"),
    [
        (lambda t: t.replace("rotor_inertia = 0.8", f"rotor_inertia = {HUGE}"), "too large"),
        (lambda t: f"gravity = [0, 0, {HUGE}]\n" + t, "too large"),
        (lambda t: "gravity = [nan, inf, -inf]\n" + t, "must be finite"),
        (lambda t: t + f"\n[observer]\nepsilon_s = {HUGE}\n", "too large"),
    ],
    ids=["inertia", "gravity", "gravity-nan", "epsilon"],
)
def test_hostile_numbers_in_the_robot_file(planar2_files, tmp_path: Path, edit, problem) -> None:  # type: ignore[no-untyped-def]
    robot = _robot(planar2_files, tmp_path, edit(planar2_files.robot.read_text()))
    result = runner.invoke(app, ["identify", str(planar2_files.log), "--robot", str(robot)])
    assert result.exit_code == 1
    assert result.stderr.count("\n") == 1
    assert f"{robot}:" in result.stderr
    assert problem in result.stderr
    assert len(result.stderr) < 300  # the 400 digits are not echoed whole


@pytest.mark.parametrize("epsilon", ["1e-300", "1e-12", "0.0001", "inf", "nan", "-1"])
def test_an_epsilon_the_log_cannot_support_is_refused(planar2_files, epsilon: str) -> None:  # type: ignore[no-untyped-def]
    result = runner.invoke(app, ["identify", str(planar2_files.log), "--robot",
                                 str(planar2_files.robot), "--epsilon", epsilon])  # fmt: skip
    assert result.exit_code == 2
    assert result.stderr.count("\n") == 1
    assert "Traceback" not in result.stderr
    if epsilon in ("1e-300", "1e-12", "0.0001"):
        assert "below the floor" in result.stderr
        assert "0.001 s" in result.stderr  # the floor, one sample step at 1 kHz


def test_an_epsilon_the_estimate_depends_on_is_said(planar2_files, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """ε = 1 ms (one sample) on the fixture: the motor side's E moves by many σ of that
    move's noise at 2ε on both joints, so it is said, and σ holds what the ε check found
    (E stays within 3σ of the truth for every method that ran); at the automatic 4 ms
    nothing is said."""
    import json

    args = ["identify", str(planar2_files.log), "--robot", str(planar2_files.robot), "-q"]
    out = tmp_path / "r.json"
    tight = runner.invoke(app, [*args, "--epsilon", "0.001", "--out", str(out)])
    assert tight.exit_code == 0, tight.stderr
    said = [w for w in tight.stderr.splitlines() if "moves by" in w]
    assert [w.split(": ")[4] for w in said] == ["joint1", "joint2"], tight.stderr
    assert all("ε = 1 ms (set by the user)" in w for w in said)
    assert all("the estimate depends on ε" in w for w in said)
    truth = json.loads(planar2_files.truth.read_text())["joints"]
    for joint, true in zip(json.loads(out.read_text())["joints"], truth, strict=True):
        assert any("ε = 1 ms (set by the user)" in w for w in joint["warnings"])
        for method in ("joint", "regression", "link-side"):
            found = joint["methods"][method]
            assert found["stiffness_systematic"] > 0, method
            error = found["stiffness"] - true["stiffness"]
            assert abs(error) <= 3 * found["stiffness_std"], (joint["name"], method, error)
    chosen = runner.invoke(app, [*args, "--epsilon", "0.004"])
    assert chosen.exit_code == 0, chosen.stderr
    assert "moves by" not in chosen.stderr


def test_the_same_topic_for_link_and_motor_is_refused(planar2_files) -> None:  # type: ignore[no-untyped-def]
    robot = str(planar2_files.robot)
    result = runner.invoke(app, ["identify", str(planar2_files.log), "--robot", robot,
                                 "--motor-topic", "/joint_states"])  # fmt: skip
    assert result.exit_code == 2
    assert "the deflection would be zero" in result.stderr


def test_escapes_and_formulas_in_names_are_neutralized(planar2_files, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """A joint named ESC[2J=... reaches neither the terminal raw nor a spreadsheet as a formula."""
    from hgcli.logs.reader import read_joint_states

    evil, formula = "\x1b[2J=HYPERLINK(1)", "=1+2"
    topics = read_joint_states(planar2_files.log, ["/joint_states", "/motor_states"]).topics
    renamed = []
    for topic in topics.values():
        names = tuple(evil if n == "joint1" else formula if n == "joint2" else n
                      for n in topic.names)  # fmt: skip
        renamed.append(TopicSamples(topic.topic, names, topic.stamps_ns, topic.position,
                                    topic.effort))  # fmt: skip
    log = tmp_path / "evil.mcap"
    write_log(log, renamed)
    text = planar2_files.robot.read_text().replace('urdf = "planar2.urdf"\n', "")  # names only
    text = text.replace("[joints.joint1]", '[joints."\\u001b[2J=HYPERLINK(1)"]')
    robot = _robot(planar2_files, tmp_path, text.replace("[joints.joint2]", '[joints."=1+2"]'))
    out = tmp_path / "r.csv"
    result = runner.invoke(app, ["identify", str(log), "--robot", str(robot), "--csv", str(out)])
    assert result.exit_code == 0, result.stderr
    assert "\x1b" not in result.stdout + result.stderr
    assert "\\x1b[2J=HYPERLINK(1)" in result.stdout
    rows = list(csv.DictReader(io.StringIO(out.read_text())))
    assert [r["joint"] for r in rows] == [evil, f"'{formula}"]  # a formula made text
    assert rows[0]["method"] == "regression"


def test_text_helpers() -> None:
    assert printable("joint1") == "joint1"
    assert printable("a\nb\x1b") == "a\\nb\\x1b"
    assert spreadsheet_safe("-3 dB") == "'-3 dB"
    assert spreadsheet_safe("joint") == "joint"
    assert np.isfinite(1.0)


def _chain_urdf(joints: int) -> str:
    links = "".join(f'<link name="l{i}"/>' for i in range(joints + 1))
    chain = "".join(
        f'<joint name="j{i}" type="revolute"><parent link="l{i}"/><child link="l{i + 1}"/>'
        '<axis xyz="0 0 1"/><limit effort="1" velocity="1" lower="-1" upper="1"/></joint>'
        for i in range(joints)
    )
    return f'<robot name="r">{links}{chain}</robot>'


@pytest.mark.parametrize(
    ("content", "problem"),
    [
        (lambda: _chain_urdf(10_000), "has 10000 joints; more than 512 are refused"),
        (
            lambda: '<?xml version="1.0"?><!DOCTYPE r [<!ENTITY a "aaaa">]><robot name="r"/>',
            "has a DTD",
        ),
        (lambda: "<robot>" + " " * (17 * 2**20) + "</robot>", "a URDF over 16 MiB is refused"),
    ],
    ids=["10k-joints", "dtd", "huge"],
)
def test_urdfs_beyond_the_bounds_are_one_line(planar2_files, tmp_path: Path, content,  # type: ignore[no-untyped-def]
                                              problem: str) -> None:  # fmt: skip
    urdf = tmp_path / "hostile.urdf"
    urdf.write_text(content())
    text = planar2_files.robot.read_text().replace('urdf = "planar2.urdf"', f'urdf = "{urdf}"')
    robot = tmp_path / "robot.toml"
    robot.write_text(text)
    result = runner.invoke(app, ["identify", str(planar2_files.log), "--robot", str(robot)])
    assert result.exit_code == 1
    assert result.stderr.startswith(f"hgobs: error: {urdf}: ")
    assert problem in result.stderr
    assert result.stderr.count("\n") == 1


def _bomb(path: Path, mib: int) -> None:
    """An MCAP of a few KB whose one chunk claims (and decompresses to) ``mib`` MiB."""
    import struct
    import zlib

    import zstandard

    def record(op: int, body: bytes) -> bytes:
        return struct.pack("<BQ", op, len(body)) + body

    def text(value: str) -> bytes:
        return struct.pack("<I", len(value)) + value.encode()

    zeros, crc = bytes(1 << 20), 0
    packer = zstandard.ZstdCompressor().compressobj()
    parts = []
    for _ in range(mib):
        parts.append(packer.compress(zeros))
        crc = zlib.crc32(zeros, crc)
    data = b"".join([*parts, packer.flush()])
    chunk = struct.pack("<QQQI", 0, 1, mib << 20, crc) + text("zstd")
    chunk += struct.pack("<Q", len(data)) + data
    magic = b"\x89MCAP0\r\n"
    path.write_bytes(magic + record(1, text("ros2") + text("bomb")) + record(6, chunk)
                     + record(0x0F, bytes(4)) + record(2, bytes(20)) + magic)  # fmt: skip


def test_a_decompression_bomb_costs_no_memory(planar2_files, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """16 KB claiming a 512 MiB chunk: refused before decompression, peak memory bounded."""
    from tests.peak import peak_run

    path = tmp_path / "bomb.mcap"
    _bomb(path, 512)
    assert path.stat().st_size < 20_000
    for args in (["inspect", str(path)], ["identify", str(path), "--robot",
                                          str(planar2_files.robot)]):  # fmt: skip
        run = peak_run(args)
        assert run.exit_code in (1, 3), run.output
        assert "over hgobs' limit of 64 MiB per chunk" in run.output
        assert run.peak_bytes < 300 * 2**20, f"{args[0]}: peak {run.peak_bytes / 2**20:.0f} MiB"


def test_fifos_and_devices_are_refused_not_read(planar2_files, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    import os

    fifo = tmp_path / "log.mcap"
    os.mkfifo(fifo)
    for path in (fifo, Path("/dev/zero")):
        for args in (["inspect", str(path)],
                     ["identify", str(path), "--robot", str(planar2_files.robot)]):  # fmt: skip
            result = runner.invoke(app, args)
            assert result.exit_code == 1, result.stderr
            assert "is not a regular file" in result.stderr
            assert result.stderr.count("\n") == 1


def test_the_urdf_parsers_own_words_become_one_line(planar2_files, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """urdfdom prints its reason on descriptor 2 ("Error: ... at line N in model.cpp"):
    it becomes part of hgobs' one line, and nothing else reaches the terminal."""
    import subprocess
    import sys

    urdf = planar2_files.robot.parent / "planar2.urdf"
    text = urdf.read_text().replace(
        '<robot name="planar2">', '<robot name="planar2"><link name="x"/>'
    )
    (tmp_path / "planar2.urdf").write_text(text)
    (tmp_path / "robot.toml").write_text(planar2_files.robot.read_text())
    done = subprocess.run([sys.executable, "-m", "hgcli", "identify", str(planar2_files.log),
                           "--robot", str(tmp_path / "robot.toml")], capture_output=True,
                          text=True, timeout=120)  # fmt: skip
    assert done.returncode == 1
    assert done.stderr.count("\n") == 1, done.stderr
    assert "pinocchio cannot read the URDF: Failed to find root link" in done.stderr
    assert "model.cpp" not in done.stderr


def test_a_draft_robot_file_quotes_what_it_must(planar2_files, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """Joint names with spaces, dots, quotes and non-ASCII letters stay one valid TOML key."""
    import tomllib

    urdf = (planar2_files.robot.parent / "planar2.urdf").read_text()
    names = {"joint1": 'left "arm".1', "joint2": "ellbögen 2"}
    for old, new in names.items():
        urdf = urdf.replace(f'"{old}"', '"' + new.replace('"', "&quot;") + '"')
    path = tmp_path / "odd.urdf"
    path.write_text(urdf)
    result = runner.invoke(app, ["robot", "init", "--urdf", str(path)])
    assert result.exit_code == 0, result.stderr
    parsed = tomllib.loads(result.stdout)
    assert list(parsed["joints"]) == list(names.values())
