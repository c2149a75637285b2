"""Robot description files."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from hgcli.errors import RobotFileError
from hgcli.identify.settings import TorqueHold
from hgcli.logs.contract import TimeSource
from hgcli.robot.file import JointSpec, load_robot, robot_toml

GOOD = """
name = "planar2"
[joints.joint1]
rotor_inertia = 0.8
[joints.joint2]
[topics]
motor = "/drive/state"
time_source = "log"
[observer]
epsilon_s = 0.005
torque_hold = "foh"
"""


def test_good_file(tmp_path: Path) -> None:
    path = tmp_path / "r.toml"
    path.write_text(GOOD)
    robot = load_robot(path)
    assert robot.name == "planar2"
    assert robot.joint_names == ("joint1", "joint2")  # the file's order
    assert robot.rotor_inertia == (0.8, None)
    assert robot.topics.link == "/joint_states"
    assert robot.topics.motor == "/drive/state"
    assert robot.topics.time_source is TimeSource.LOG
    assert robot.epsilon_s == 0.005
    assert robot.torque_hold is TorqueHold.FOH


def test_written_file_reads_back(tmp_path: Path) -> None:
    path = tmp_path / "r.toml"
    path.write_text(robot_toml("x", (JointSpec("a", 0.5), JointSpec("b"))))
    assert load_robot(path).joints == (JointSpec("a", 0.5), JointSpec("b"))


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("name = ", "malformed TOML"),
        ("[joints.a]\nrotor_inertia = 1.0\n", 'missing "name"'),
        ('name = "x"\n', "no joints"),
        ('name = "x"\n[joints]\n', "no joints"),
        ('name = "x"\n[joints.a]\nrotor_inertia = -1\n', "rotor_inertia must be a positive number"),
        (
            'name = "x"\n[joints.a]\nrotor_inertia = "big"\n',
            "rotor_inertia must be a positive number",
        ),
        ('name = "x"\n[joints.a]\nrotor_inertial = 1.0\n', "unknown key rotor_inertial"),
        ('name = "x"\nurdf = "nope.urdf"\n[joints.a]\n', "urdf 'nope.urdf' does not exist"),
        (
            'name = "x"\n[joints.a]\n[observer]\ntorque_hold = "cubic"\n',
            "torque_hold must be one of",
        ),
        ("name = 3\n[joints.a]\n", "name must be a non-empty string"),
        (
            '<?xml version="1.0"?>\n<robot name="r"><link name="a"/></robot>\n',
            "is a URDF, not a robot file; `hgobs robot init --urdf .*bad.toml > robot.toml`",
        ),
    ],
)
def test_bad_files_say_what_is_wrong(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(RobotFileError, match=message) as info:
        load_robot(path)
    assert str(path) in info.value.message
    assert "\n" not in info.value.message


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(RobotFileError, match="no such robot file"):
        load_robot(tmp_path / "none.toml")


def test_the_worked_robot_files_of_the_docs_are_valid(tmp_path: Path) -> None:
    import re

    page = (Path(__file__).parents[1] / "docs" / "real-robots.md").read_text()
    blocks = re.findall(r"```toml\n(.*?)```", page, flags=re.DOTALL)
    assert len(blocks) == 4
    urdf = Path(__file__).parents[1] / "fixtures" / "planar2" / "planar2.urdf"
    for k, block in enumerate(blocks):
        robot = tmp_path / f"robot{k}.toml"
        robot.write_text(block.replace('urdf = "arm.urdf"', f'urdf = "{urdf}"'))
        loaded = load_robot(robot)
        assert loaded.joint_names == ("joint1", "joint2")


@pytest.mark.parametrize(
    ("signals", "problem"),
    [
        ('link_angle = { topic = "/s", field = "q", unit = "deg" }',
         "unknown key unit in [signals] link_angle (allowed: field, names, topic)"),
        ('link_angle = { topic = "/s" }', '[signals] link_angle needs field = "..."'),
        ('joint_angle = { topic = "/s", field = "q" }', "unknown key joint_angle in [signals]"),
        ('link_angle = { topic = "/s", field = "a..b" }',
         "field 'a..b' is not a dotted field path"),
        ('link_angle = { topic = "/s", field = "q" }\n[topics]\nlink = "/j"',
         "[signals] link_angle and [topics] link both say where it is; keep one"),
        ('motor_torque = "tau"', "[signals] motor_torque must be a table"),
    ],
)  # fmt: skip
def test_bad_signals_tables_are_one_line(tmp_path: Path, signals: str, problem: str) -> None:
    robot = tmp_path / "robot.toml"
    robot.write_text(f'name = "r"\n[joints.j1]\n[signals]\n{signals}\n')
    with pytest.raises(RobotFileError, match=re.escape(problem)):
        load_robot(robot)


def test_signals_table_over_the_defaults(tmp_path: Path) -> None:
    from hgcli.logs.contract import Signal, Source

    robot = tmp_path / "robot.toml"
    robot.write_text('name = "r"\n[joints.j1]\n[signals]\nmotor_angle = { topic = "/s",'
                     ' field = "m.theta", names = "m.names" }\n')  # fmt: skip
    sources = load_robot(robot).topics.sources()
    assert sources[Signal.MOTOR_ANGLE] == Source("/s", "m.theta", "m.names")
    assert sources[Signal.LINK_ANGLE] == Source("/joint_states", "position")
    assert sources[Signal.MOTOR_TORQUE] == Source("/motor_states", "effort")
