"""`hgobs identify log.mcap` without --robot: the robot file beside the log, else the log's
joints (motor side only, every rotor inertia estimated)."""

from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path

from typer.testing import CliRunner

from hgcli.cli.app import app
from hgcli.sim.formats import Layout
from hgcli.sim.output import write_simulation

from .conftest import arm_config

runner = CliRunner()


def _identify(log: Path, out: Path, *options: str):  # type: ignore[no-untyped-def]
    return runner.invoke(app, ["identify", str(log), "--out", str(out), *options])


def _robot_file(folder: Path, text: str, urdf: Path | None = None) -> Path:
    """A robot file in ``folder`` (with a copy of ``urdf`` beside it, if given)."""
    folder.mkdir(parents=True, exist_ok=True)
    if urdf is not None:
        shutil.copy(urdf, folder / urdf.name)
    path = folder / "described.toml"
    path.write_text(text)
    return path


def test_no_robot_file_anywhere_identifies_the_joints_the_log_names(  # type: ignore[no-untyped-def]
    planar2_files, tmp_path: Path
) -> None:
    """The 2-link log with friction and torque noise, alone in a folder: exit 0, the
    joints both topics name (the link topic's extra joint left out, and said), every J
    estimated, each E within 0.1% of the result with a robot file that gives no rotor
    inertia (with its URDF: the joint solution), and equal to it without a URDF."""
    alone = tmp_path / "alone"
    alone.mkdir()
    log = alone / "log.mcap"
    shutil.copy(planar2_files.log, log)
    out = tmp_path / "alone.json"
    result = _identify(log, out, "--csv", str(tmp_path / "alone.csv"))
    assert result.exit_code == 0, result.stderr
    first = result.stdout.splitlines()[0]
    assert first.startswith("log (no robot file: the joints the log's topics share)"), first
    assert "a robot file would add the link side (from a URDF)" in result.stderr
    assert "also names gripper, which the other topic does not: not identified" in result.stderr
    document = json.loads(out.read_text())
    assert (document["robot_file"], document["robot_source"]) == (None, "log")
    assert document["joints_from"] == "the log's topics"
    assert document["method"] == "regression"  # the motor side is all there is
    assert [j["name"] for j in document["joints"]] == ["joint1", "joint2"]
    truth = json.loads(planar2_files.truth.read_text())
    for joint, true in zip(document["joints"], truth["joints"], strict=True):
        assert joint["rotor_inertia_std"] > 0  # estimated, not given
        assert abs(joint["rotor_inertia"] - true["rotor_inertia"]) < 0.01 * true["rotor_inertia"]
    rows = list(csv.DictReader((tmp_path / "alone.csv").open()))
    assert {(r["robot_file"], r["robot_source"]) for r in rows} == {("", "log")}

    without_j = "\n".join(line for line in planar2_files.robot.read_text().splitlines()
                          if not line.startswith("rotor_inertia"))  # fmt: skip
    with_urdf = _robot_file(tmp_path / "with-urdf", without_j, planar2_files.urdf)
    plain = _robot_file(tmp_path / "plain", without_j.replace('urdf = "planar2.urdf"', ""))
    for robot, tolerance in ((with_urdf, 1e-3), (plain, 0.0)):
        given = tmp_path / f"{robot.parent.name}.json"
        result = _identify(planar2_files.log, given, "--robot", str(robot))
        assert result.exit_code == 0, result.stderr
        reference = json.loads(given.read_text())
        assert reference["robot_file"] == str(robot.resolve())
        assert reference["robot_source"] == "option"
        for ours, theirs in zip(document["joints"], reference["joints"], strict=True):
            error = abs(ours["stiffness"] - theirs["stiffness"]) / theirs["stiffness"]
            assert error <= tolerance, (robot.parent.name, ours["name"], error)


def test_a_robot_file_beside_the_log_is_used_and_named(planar2_files, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """robot.toml beside the log: the same result as --robot robot.toml, and it says so."""
    given, found = tmp_path / "given.json", tmp_path / "found.json"
    result = _identify(planar2_files.log, given, "--robot", str(planar2_files.robot))
    assert result.exit_code == 0, result.stderr
    result = _identify(planar2_files.log, found)
    assert result.exit_code == 0, result.stderr
    first = result.stdout.splitlines()[0]
    assert f"(robot file {planar2_files.robot.resolve()}, found beside the log)" in first
    a, b = json.loads(given.read_text()), json.loads(found.read_text())
    assert a["joints"] == b["joints"]
    assert (b["robot_file"], b["robot_source"]) == (
        str(planar2_files.robot.resolve()),
        "beside-log",
    )
    assert b["joints_from"] == "the robot file"


def _log_alone(tmp_path: Path, layout: Layout) -> Path:
    """A folder holding only a 2-s simulated log in ``layout`` (no robot file beside it)."""
    files = write_simulation(tmp_path / "sim", arm_config(2, noisy=False, duration_s=2.0),
                             seed=1, name="planar2", layout=layout)  # fmt: skip
    alone = tmp_path / "alone"
    alone.mkdir()
    shutil.copy(files.log, alone / "log.mcap")
    return alone


def test_topics_that_name_no_joint_in_common_say_what_each_carries(tmp_path: Path) -> None:
    """The motors' own JointState (entries joint1_motor, ...) and no robot file to map them."""
    alone = _log_alone(tmp_path, Layout.ROTOR_UNITS)
    result = _identify(alone / "log.mcap", tmp_path / "r.json")
    assert result.exit_code != 0
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith(f"hgobs: error: {alone / 'log.mcap'}: the link and motor topics")
    assert "/joint_states position: joint1, joint2, gripper" in lines[0]
    assert "/motor_states position: joint2_motor, joint1_motor" in lines[0]
    assert "a robot file (--robot) that maps them" in lines[0]
    assert not (tmp_path / "r.json").exists()


def test_a_log_without_joint_states_and_no_robot_file_points_at_robot_init(
    tmp_path: Path,
) -> None:
    """A vendor's state message only: without a robot file there is nothing to read, and
    the line says which command drafts the file that would describe it."""
    alone = _log_alone(tmp_path, Layout.VENDOR_STATE)
    result = _identify(alone / "log.mcap", tmp_path / "r.json")
    assert result.exit_code == 1
    (line,) = result.stderr.strip().splitlines()
    assert "no topic /joint_states, /motor_states (topics in the log: /robot_state" in line
    assert f"`hgobs robot init --log {alone / 'log.mcap'} > robot.toml` drafts one" in line


def test_a_bag_folder_looks_inside_itself_then_beside_itself(tmp_path: Path) -> None:
    from hgcli.robot.source import beside

    bag = tmp_path / "run1"
    bag.mkdir()
    (bag / "run1_0.db3").write_bytes(b"")
    assert beside(bag) is None
    (tmp_path / "robot.toml").write_text('name = "r"\n')
    assert beside(bag) == tmp_path / "robot.toml"
    (bag / "robot.toml").write_text('name = "r"\n')
    assert beside(bag) == bag / "robot.toml"
    assert beside(bag / "run1_0.db3") == bag / "robot.toml"  # its storage file: beside it
