"""Motor signals as the motors log them: rotor angles, a sign, currents; the same
trajectory gives the same stiffness as in the JointState contract."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest
from typer.testing import CliRunner

from hgcli.cli.app import app
from hgcli.identify.settings import IdentifySettings
from hgcli.identify.unknowns import Unknown
from hgcli.robot import load_robot
from hgcli.sim.output import Layout, write_simulation
from hgcli.workflow import identify_log

from .conftest import arm_config, estimated

runner = CliRunner()


@pytest.fixture(scope="module")
def both(tmp_path_factory: pytest.TempPathFactory):  # type: ignore[no-untyped-def]
    """One trajectory (encoder offsets included) logged in each layout."""
    config = arm_config(2, noisy=True, duration_s=6.0)
    config = replace(config, sensors=replace(config.sensors, motor_offset_rad=(0.01, -0.02)))
    return {
        layout: write_simulation(
            tmp_path_factory.mktemp(layout.value), config, 4, "planar2", layout=layout
        )
        for layout in Layout
    }


def test_rotor_units_give_the_stiffness_of_the_joint_state_contract(both) -> None:  # type: ignore[no-untyped-def]
    reports = {
        k: identify_log(f.log, load_robot(f.robot), IdentifySettings()) for k, f in both.items()
    }
    plain, rotor = reports[Layout.JOINT_STATES], reports[Layout.ROTOR_UNITS]
    assert "gear_ratio" in both[Layout.ROTOR_UNITS].robot.read_text()
    for a, b, offset in zip(plain.result.joints, rotor.result.joints, (0.01, -0.02), strict=True):
        assert a.stiffness is not None
        assert b.stiffness is not None
        assert abs(b.stiffness - a.stiffness) < 1e-3 * a.stiffness
        c, _ = estimated(b, Unknown.DEFLECTION_OFFSET)  # the rotor's zero, on the link side
        assert abs(c + offset) < 1e-4


def test_a_motor_entry_missing_from_the_topic_is_one_line(both, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    files = both[Layout.ROTOR_UNITS]
    robot = tmp_path / "robot.toml"
    robot.write_text(files.robot.read_text().replace('"joint2_motor"', '"elbow_motor"')
                     .replace('urdf = "planar2.urdf"', f'urdf = "{files.urdf}"'))  # fmt: skip
    result = runner.invoke(app, ["identify", str(files.log), "--robot", str(robot)])
    assert result.exit_code == 1
    assert result.stderr.count("\n") == 1
    assert "motor entry elbow_motor of joint joint2 is not on topic /motor_states" in result.stderr
    assert "(it carries joint2_motor, joint1_motor)" in result.stderr


@pytest.mark.parametrize(("key", "value"), [("motor_sign", "0"), ("gear_ratio", "-100"),
                                            ("torque_constant", "0")])  # fmt: skip
def test_bad_motor_units_are_robot_file_errors(both, tmp_path: Path, key: str, value: str) -> None:  # type: ignore[no-untyped-def]
    files = both[Layout.ROTOR_UNITS]
    lines = [f"{key} = {value}" if line.startswith(f"{key} =") else line
             for line in files.robot.read_text().splitlines()]  # fmt: skip
    robot = tmp_path / "robot.toml"
    robot.write_text("\n".join(lines).replace('urdf = "planar2.urdf"', f'urdf = "{files.urdf}"'))
    result = runner.invoke(app, ["identify", str(files.log), "--robot", str(robot)])
    assert result.exit_code == 1
    assert f"{robot}: [joints.joint1] {key}" in result.stderr
