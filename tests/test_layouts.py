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


def test_start_and_end_pick_the_part_of_the_log_to_use(both) -> None:  # type: ignore[no-untyped-def]
    files = both[Layout.JOINT_STATES]
    out = files.log.parent / "window.json"
    args = ["identify", str(files.log), "--robot", str(files.robot), "-q"]
    result = runner.invoke(app, [*args, "--start", "1.5", "--end", "4.5", "--out", str(out)])
    assert result.exit_code == 0, result.stderr
    import json

    log = json.loads(out.read_text())["log"]
    assert log["window_s"] == [1.5, 4.5]
    assert log["duration_s"] == pytest.approx(3.0, abs=2e-3)
    for options, problem in (
        (["--start", "7"], "--start 7 s is past the log's end (6.000 s)"),
        (["--start", "3", "--end", "2"], "--end 2 s must be after --start 3 s"),
        (["--start", "-1"], "--start must be a time ≥ 0 [s], not -1.0"),
        (["--end", "inf"], "--end must be a time ≥ 0 [s], not inf"),
    ):
        refused = runner.invoke(app, [*args, *options])
        assert refused.exit_code == 2, options
        assert problem in refused.stderr


def test_manifest_start_and_end_columns(tmp_path: Path) -> None:
    from hgcli.fleet.manifest import read_manifest
    from hgcli.signals import Window
    from hgcli.workflow import IdentifyOptions

    manifest = tmp_path / "fleet.csv"
    manifest.write_text("log,robot_id,start_s,end_s\na.mcap,r1,2,8.5\nb.mcap,r2,,\n")
    a, b = read_manifest(manifest, tmp_path / "robot.toml")
    assert (a.window, b.window) == (Window(2.0, 8.5), Window())
    assert a.options(IdentifyOptions()).window == Window(2.0, 8.5)
    assert b.options(IdentifyOptions()) == IdentifyOptions()
    manifest.write_text("log,robot_id,start_s\na.mcap,r1,soon\n")
    result = runner.invoke(app, ["batch", "--manifest", str(manifest), "--robot", "r.toml",
                                 "--out-dir", str(tmp_path / "o")])  # fmt: skip
    assert result.exit_code == 2
    assert "start_s 'soon' is not a number of seconds" in result.stderr
