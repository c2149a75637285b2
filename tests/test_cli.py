"""The hgobs command: CliRunner for behaviour, one real subprocess for the console script."""

from __future__ import annotations

import csv
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from hgcli.cli.app import app
from hgcli.logs.reader import read_joint_states
from hgcli.sim.writers import write_log

runner = CliRunner()


def _identify(log: Path, robot: Path, *options: str):  # type: ignore[no-untyped-def]
    return runner.invoke(app, ["identify", str(log), "--robot", str(robot), *options])


def _assert_one_line_error(result, *fragments: str) -> None:  # type: ignore[no-untyped-def]
    assert result.exit_code != 0
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("hgobs: error: ")
    for fragment in fragments:
        assert fragment in lines[0]
    assert "Traceback" not in result.stderr + result.stdout


def test_simulate_then_identify_writes_json_and_csv(tmp_path: Path) -> None:
    sim = runner.invoke(
        app,
        ["simulate", str(tmp_path / "sim"), "--links", "2", "--duration", "5", "--seed", "2",
         "--link-cpr", "524288", "--motor-cpr", "1048576", "--torque-noise", "0.003",
         "--viscous", "0.5,0.3", "--coulomb", "0.4,0.2"],
    )  # fmt: skip
    assert sim.exit_code == 0, sim.stderr
    files = {p.name for p in (tmp_path / "sim").iterdir()}
    assert files == {"log.mcap", "robot.toml", "planar2.urdf", "truth.json"}
    truth = json.loads((tmp_path / "sim" / "truth.json").read_text())
    out, table = tmp_path / "result.json", tmp_path / "result.csv"
    result = runner.invoke(
        app,
        ["identify", str(tmp_path / "sim" / "log.mcap"),
         "--robot", str(tmp_path / "sim" / "robot.toml"), "--out", str(out), "--csv", str(table)],
    )  # fmt: skip
    assert result.exit_code == 0, result.stderr
    assert "joint1" in result.stdout
    assert "N·m/rad" in result.stdout
    document = json.loads(out.read_text())
    assert document["method"] == "joint"  # the default, with a URDF
    assert document["robot"] == "planar2"
    assert document["observer"]["epsilon_s"] > 0
    assert document["observer"]["immersion_poles"]
    assert document["log"]["samples"] == {"/joint_states": 5001, "/motor_states": 5001}
    for joint, true in zip(document["joints"], truth["joints"], strict=True):
        assert joint["name"] == true["name"]
        assert joint["stiffness"] == pytest.approx(true["stiffness"], rel=0.01)
        assert joint["stiffness_std"] > 0
        assert set(joint["methods"]) == {"joint", "regression", "paper", "link-side", "paper-full"}
        assert joint["excitation"]["snr"] > 20
    rows = list(csv.DictReader(table.open()))
    assert [r["joint"] for r in rows] == ["joint1", "joint2"]
    assert float(rows[0]["stiffness_nm_per_rad"]) == pytest.approx(
        document["joints"][0]["stiffness"]
    )
    for row, joint in zip(rows, document["joints"], strict=True):  # every method's E where it ran
        for method in ("joint", "regression", "paper", "link-side", "paper-full"):
            column = f"{method.replace('-', '_')}_stiffness_nm_per_rad"
            assert float(row[column]) == joint["methods"][method]["stiffness"]
        assert row["spring_torque_stiffness_nm_per_rad"] == ""  # no torque sensors: not run
    assert not list(tmp_path.glob(".*.tmp"))  # atomic writes leave nothing behind


def test_paper_method_as_headline(planar2_files) -> None:  # type: ignore[no-untyped-def]
    result = _identify(planar2_files.log, planar2_files.robot, "--method", "paper")
    assert result.exit_code == 0, result.stderr
    assert "method: paper" in result.stdout


def test_missing_topic(planar2_files) -> None:  # type: ignore[no-untyped-def]
    result = _identify(planar2_files.log, planar2_files.robot, "--motor-topic", "/drive")
    _assert_one_line_error(
        result,
        str(planar2_files.log),
        "/drive",
        "topics in the log: /joint_states [sensor_msgs/msg/JointState],"
        " /motor_states [sensor_msgs/msg/JointState]",
    )


def test_robot_joint_absent_from_the_log(planar2_files, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    robot = tmp_path / "r.toml"
    robot.write_text(
        'name = "x"\n[joints.joint1]\nrotor_inertia = 0.8\n[joints.wrist]\nrotor_inertia = 0.1\n'
    )
    result = _identify(planar2_files.log, robot)
    _assert_one_line_error(result, "wrist", "/joint_states")


@pytest.mark.parametrize(
    "text", ["name = [", 'name = "x"\n', "[joints.joint1]\nrotor_inertia = 0.8\n"]
)
def test_malformed_or_incomplete_robot_file(planar2_files, tmp_path: Path, text: str) -> None:  # type: ignore[no-untyped-def]
    robot = tmp_path / "bad.toml"
    robot.write_text(text)
    result = _identify(planar2_files.log, robot)
    _assert_one_line_error(result, str(robot))


@pytest.mark.parametrize("which", ["log", "robot"])
def test_nonexistent_file(planar2_files, tmp_path: Path, which: str) -> None:  # type: ignore[no-untyped-def]
    log = tmp_path / "none.mcap" if which == "log" else planar2_files.log
    robot = tmp_path / "none.toml" if which == "robot" else planar2_files.robot
    result = _identify(log, robot)
    _assert_one_line_error(result, "none.", "no such")


def test_nan_samples_are_dropped_and_reported(planar2_files, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    topics = read_joint_states(planar2_files.log, ["/joint_states", "/motor_states"]).topics
    motor = topics["/motor_states"]
    motor.position[3000:3010, 0] = np.nan
    motor.effort[3005, 1] = np.inf
    bad = tmp_path / "nan.mcap"
    write_log(bad, [topics["/joint_states"], motor])
    result = _identify(bad, planar2_files.robot, "--out", str(tmp_path / "r.json"))
    assert result.exit_code == 0, result.stderr
    assert (
        "/motor_states: dropped 10 samples with NaN/Inf values (t = 3.000-3.009 s)" in result.stderr
    )
    assert "1 gaps split the log into 2 segments" in result.stderr
    document = json.loads((tmp_path / "r.json").read_text())
    assert document["observer"]["segments"] == 2
    truth = json.loads(planar2_files.truth.read_text())
    for joint, true in zip(document["joints"], truth["joints"], strict=True):
        assert abs(joint["stiffness"] - true["stiffness"]) < 4 * joint["stiffness_std"]
    assert "Traceback" not in result.stderr


def test_inputs_are_never_modified(planar2_files) -> None:  # type: ignore[no-untyped-def]
    before = planar2_files.log.read_bytes(), planar2_files.robot.read_bytes()
    result = _identify(planar2_files.log, planar2_files.robot, "-q")
    assert result.exit_code == 0
    assert (planar2_files.log.read_bytes(), planar2_files.robot.read_bytes()) == before


def test_bad_simulate_option_is_one_line(tmp_path: Path) -> None:
    result = runner.invoke(
        app, ["simulate", str(tmp_path / "s"), "--links", "2", "--stiffness", "1,2,3"]
    )
    _assert_one_line_error(result, "--stiffness has 3 values for 2 joints")


def test_simulate_a_harmonic_drive_writes_its_catalog_truth(tmp_path: Path) -> None:
    out = tmp_path / "hd"
    args = ["simulate", str(out), "--links", "1", "--duration", "2", "--spring", "catalog",
            "--catalog-t1", "6", "--catalog-t2", "20", "--hysteresis", "0.3",
            "--spring-torque"]  # fmt: skip
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    joint = json.loads((out / "truth.json").read_text())["joints"][0]
    assert joint["spring_model"] == "catalog"
    assert (joint["catalog_k1"], joint["catalog_k2"]) == pytest.approx((0.55 * 900, 0.85 * 900))
    assert (joint["catalog_k3"], joint["catalog_t1_nm"], joint["catalog_t2_nm"]) == (900, 6, 20)
    assert joint["hysteresis_loss_arcmin"] == pytest.approx(2 * 0.3 / 495 * 10800 / math.pi)
    for bad, message in (([], "--spring catalog needs --catalog-t1 and --catalog-t2"),
                         (["--catalog-t1", "5", "--catalog-t2", "3"], "0 < T1 < T2")):  # fmt: skip
        again = ["simulate", str(tmp_path / "bad"), "--links", "1", "--spring", "catalog", *bad]
        _assert_one_line_error(runner.invoke(app, again), message)


def test_real_console_script(planar2_files, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    exe = Path(sys.executable).with_name("hgobs")
    command = [str(exe)] if exe.exists() else [sys.executable, "-m", "hgcli"]
    out = tmp_path / "r.json"
    done = subprocess.run(
        [*command, "identify", str(planar2_files.log), "--robot", str(planar2_files.robot),
         "--out", str(out)],
        capture_output=True, text=True, timeout=120, check=False,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert json.loads(out.read_text())["joints"][0]["name"] == "joint1"
    missing = subprocess.run(
        [*command, "identify", str(tmp_path / "nope.mcap"), "--robot", str(planar2_files.robot)],
        capture_output=True, text=True, timeout=60, check=False,
    )  # fmt: skip
    assert missing.returncode == 2
    assert missing.stderr.count("\n") == 1
    assert "Traceback" not in missing.stderr
    help_run = subprocess.run(
        [*command, "--help"], capture_output=True, text=True, timeout=60, check=False
    )
    assert help_run.returncode == 0
    assert "identify" in help_run.stdout


def test_simulate_any_format_and_rates_then_identify(tmp_path: Path) -> None:
    out = tmp_path / "sim"
    sim = runner.invoke(
        app,
        ["simulate", str(out), "--links", "1", "--duration", "4", "--format", "ros2-sqlite3",
         "--link-rate", "1000", "--motor-rate", "500", "--jitter", "0.1"],
    )  # fmt: skip
    assert sim.exit_code == 0, sim.stderr
    assert (out / "log" / "metadata.yaml").is_file()
    assert 'torque_hold = "foh"' in (out / "robot.toml").read_text()
    truth = json.loads((out / "truth.json").read_text())
    assert truth["log_format"] == "ros2-sqlite3"
    assert truth["timing"]["motor"]["rate_hz"] == 500.0
    report = tmp_path / "r.json"
    result = _identify(out / "log", out / "robot.toml", "--out", str(report), "-q")
    assert result.exit_code == 0, result.stderr
    document = json.loads(report.read_text())
    assert document["log"]["container"].startswith("ROS 2 bag")
    assert document["observer"]["resampled"] is True
    (joint,) = document["joints"]
    assert abs(joint["stiffness"] - truth["joints"][0]["stiffness"]) < 0.01 * joint["stiffness"]


def test_inspect_reports_data_loss_with_exit_code_3(planar2_files, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    data = planar2_files.log.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    result = runner.invoke(app, ["inspect", str(cut)])
    assert result.exit_code == 3
    assert "data loss" in result.stderr
    assert "Traceback" not in result.stderr


def test_the_cli_offers_every_method_and_shows_units_in_help() -> None:
    from hgcli.identify.methods import METHODS, Method

    helped = runner.invoke(app, ["identify", "-h"], env={"COLUMNS": "400"})
    text = " ".join(helped.output.split())
    for method in Method:  # every method a choice, and described from its registry entry
        assert method.value in text.split("--method")[1].split(">")[0]
        assert f"{method.value}: {' '.join(METHODS[method].summary.split())}" in text
    result = runner.invoke(app, ["simulate", "-h"], env={"COLUMNS": "200"})
    assert result.exit_code == 0
    for option, unit in (("--torque-delay", "[s]"), ("--clock-offset", "[s]"),
                         ("--rotor-inertia", "[kg·m²]"), ("--link-length", "[m]"),
                         ("--motor-offset", "[rad]")):  # fmt: skip
        text = " ".join(result.output.split())  # the help as one line, wrapping undone
        described = text.split(f" {option} ")[1].split(" --")[0]
        assert unit in described, described


def _on_a_terminal(args: list[str]) -> tuple[int, str]:
    """Run hgobs with stderr on a pseudo-terminal; (exit code, what the terminal got)."""
    import os
    import pty
    import subprocess
    import sys

    leader, follower = pty.openpty()
    process = subprocess.Popen([sys.executable, "-m", "hgcli", *args], stdout=subprocess.DEVNULL,
                               stderr=follower, env={**os.environ, "COLUMNS": "120"})  # fmt: skip
    os.close(follower)
    chunks = []
    while True:
        try:
            chunk = os.read(leader, 65536)
        except OSError:  # the follower side closed: the process ended
            break
        if not chunk:
            break
        chunks.append(chunk)
    os.close(leader)
    return process.wait(timeout=120), b"".join(chunks).decode("utf-8", errors="replace")


def test_identify_and_simulate_show_their_stages_on_a_terminal(
    planar2_files, tmp_path: Path
) -> None:  # type: ignore[no-untyped-def]
    rrd = str(tmp_path / "f.rrd")
    code, seen = _on_a_terminal(["identify", str(planar2_files.log), "--robot",
                                 str(planar2_files.robot), "--rrd", rrd])  # fmt: skip
    assert code == 0, seen
    for step in ("reading the log", "loading the URDF", "aligning the signals",
                 "observer and motor side", "link side", "writing the recording"):  # fmt: skip
        assert step in seen, step
    code, seen = _on_a_terminal(["simulate", str(tmp_path / "sim"), "--duration", "2"])
    assert code == 0, seen
    assert "simulating 2 s at 1000 Hz" in seen
    assert "writing the log (mcap)" in seen
