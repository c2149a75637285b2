"""Robot description files."""

from __future__ import annotations

from pathlib import Path

import pytest

from hgcli.errors import RobotFileError
from hgcli.logs.contract import TimeSource
from hgcli.observer.chain import Hold
from hgcli.robot import JointSpec, load_robot, robot_toml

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
    assert robot.torque_hold is Hold.FOH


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
