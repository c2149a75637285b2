"""Logs as real robots give them: encoder zero offsets, wrong models, no torque, joint
torque sensors. Every case runs the default method with no flags naming the problem."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import pytest
from typer.testing import CliRunner

from hgcli.app.workflow import Report, identify_log
from hgcli.cli.app import app
from hgcli.identify.result import Assumption
from hgcli.identify.settings import IdentifySettings, Method
from hgcli.identify.unknowns import Unknown
from hgcli.robot.file import load_robot
from hgcli.sim.arm_urdf import planar_urdf
from hgcli.sim.output import SimFiles, write_simulation
from hgcli.sim.simulate import SimConfig

from .conftest import arm_config, estimated

runner = CliRunner()
STIFF = (4000.0, 1500.0)  # N·m/rad: deflections of a few mrad, far below the offsets below
OFFSETS = (0.05, -0.05)  # motor encoder zero offsets [rad], link side


def _config(stiffness: tuple[float, ...] = (900.0, 500.0), **sensors: object) -> SimConfig:
    config = arm_config(2, noisy=True, duration_s=8.0)
    config = replace(config, model=replace(config.model, stiffness=stiffness))
    return replace(config, sensors=replace(config.sensors, **sensors))  # type: ignore[arg-type]


def _identify(files: SimFiles, robot: Path | None = None) -> Report:
    return identify_log(files.log, load_robot(robot or files.robot), IdentifySettings())


@pytest.fixture(scope="module")
def stiff(tmp_path_factory: pytest.TempPathFactory) -> tuple[Report, Report]:
    """The same stiff-arm trajectory logged without and with encoder zero offsets."""
    plain = write_simulation(tmp_path_factory.mktemp("plain"), _config(STIFF), 7, "planar2")
    offset = write_simulation(
        tmp_path_factory.mktemp("offset"), _config(STIFF, motor_offset_rad=OFFSETS), 7, "planar2"
    )
    return _identify(plain), _identify(offset)


@pytest.mark.parametrize("method", [Method.JOINT, Method.REGRESSION, Method.LINK])
def test_encoder_zero_offsets_leave_the_stiffness_unchanged(stiff, method: Method) -> None:  # type: ignore[no-untyped-def]
    plain, offset = stiff
    for clean, shifted, true_c in zip(
        plain.result.estimates[method], offset.result.estimates[method], OFFSETS, strict=True
    ):
        assert clean.stiffness is not None
        assert shifted.stiffness is not None
        assert abs(shifted.stiffness - clean.stiffness) < 1e-3 * clean.stiffness
        c, c_std = estimated(shifted, Unknown.DEFLECTION_OFFSET)
        # The measured deflection q − (θ + offset) is the true one less the offset.
        assert abs(c + true_c) < 4 * c_std + 1e-5
        assert abs(c + true_c) < 1e-4


def test_offsets_reach_the_json_csv_and_table(tmp_path: Path) -> None:
    options = ["--duration", "6", "--motor-offset", "0.013,-0.009", "--link-cpr", "524288"]
    sim = runner.invoke(app, ["simulate", str(tmp_path), *options])
    assert sim.exit_code == 0, sim.stderr
    out, csv = tmp_path / "r.json", tmp_path / "r.csv"
    result = runner.invoke(app, ["identify", str(tmp_path / "log.mcap"), "--robot",
                                 str(tmp_path / "robot.toml"), "--out", str(out),
                                 "--csv", str(csv)])  # fmt: skip
    assert result.exit_code == 0, result.stderr
    assert "q_e offset mrad" in result.stdout
    truth = json.loads((tmp_path / "truth.json").read_text())
    assert truth["deflection_offset_rad"] == [-0.013, 0.009]
    document = json.loads(out.read_text())
    pairs = zip(document["joints"], truth["joints"], truth["deflection_offset_rad"], strict=True)
    for joint, true, true_c in pairs:
        assert abs(joint["deflection_offset_rad"] - true_c) < 1e-4
        assert joint["deflection_offset_std_rad"] > 0
        assert joint["trusted_side"] == "both"
        assert abs(joint["stiffness"] - true["stiffness"]) < 1e-3 * true["stiffness"]
    header = csv.read_text().splitlines()[0].split(",")
    assert {"deflection_offset_rad", "deflection_offset_std_rad", "trusted_side"} <= set(header)


@pytest.fixture(scope="module")
def plain_files(tmp_path_factory: pytest.TempPathFactory) -> SimFiles:
    return write_simulation(tmp_path_factory.mktemp("model"), _config(), 5, "planar2")


def _robot_with(files: SimFiles, tmp: Path, gravity: str | None = None,
                masses: tuple[float, float] | None = None) -> Path:  # fmt: skip
    """A copy of the robot file with a wrong gravity and/or a URDF with wrong masses."""
    text = files.robot.read_text()
    if masses is not None:
        arm = _config().model.arm
        urdf = tmp / "wrong.urdf"
        urdf.write_text(planar_urdf("planar2", replace(arm, link_mass_kg=masses),
                                    ("joint1", "joint2")))  # fmt: skip
        text = text.replace(f'urdf = "{files.urdf.name}"', f'urdf = "{urdf}"')
    else:
        text = text.replace(f'urdf = "{files.urdf.name}"', f'urdf = "{files.urdf}"')
    if gravity is not None:
        text = f"gravity = {gravity}\n" + text
    robot = tmp / "robot.toml"
    robot.write_text(text)
    return robot


@pytest.mark.parametrize(
    ("gravity", "masses"),
    [("[0.0, 0.0, 0.0]", None), (None, (3.0 * 1.3, 2.0 * 0.7)), (None, (3.0 * 0.7, 2.0 * 1.3))],
    ids=["no-gravity", "masses+30-30", "masses-30+30"],
)
def test_a_wrong_model_leaves_the_motor_side_trusted(plain_files, tmp_path: Path,  # type: ignore[no-untyped-def]
                                                     gravity, masses) -> None:  # fmt: skip
    report = _identify(plain_files, _robot_with(plain_files, tmp_path, gravity, masses))
    for joint, link, truth in zip(report.result.joints, report.result.estimates[Method.LINK],
                                  (900.0, 500.0), strict=True):  # fmt: skip
        assert joint.trusted == "motor"
        assert joint.stiffness is not None
        assert abs(joint.stiffness - truth) < 0.01 * truth
        assert joint.sides_agree is False
        assert any("URDF" in w for w in joint.warnings)
        if gravity is not None:  # the wrong link side's own fit rules it out
            assert link.evidence is not None
            assert link.evidence.poor()
    assert any("suspect the URDF" in w for w in report.warnings)


def test_a_scaled_torque_without_a_urdf_is_caught_by_the_robot_files_inertia(
    tmp_path: Path,
) -> None:
    """No URDF, J in the robot file: the motor side fitted with J free gives s_J = sJ/J.
    A torque logged at 1.08 × the acting one makes s_J 1.08: the joint gets no number
    (the torque or J is off, and nothing tells which), exit 1; at 1.0 the number stands,
    with s_J as its torque scale."""
    for scale, good in ((1.0, True), (1.08, False)):
        files = write_simulation(tmp_path / str(scale), _config(torque_scale=scale), 5,
                                 "planar2")  # fmt: skip
        robot = files.robot.parent / "no-urdf.toml"
        robot.write_text(files.robot.read_text().replace(f'urdf = "{files.urdf.name}"\n', ""))
        out = tmp_path / f"{scale}.json"
        result = runner.invoke(app, ["identify", str(files.log), "--robot", str(robot),
                                     "--out", str(out)])  # fmt: skip
        joints = json.loads(out.read_text())["joints"]
        if good:
            assert result.exit_code == 0, result.stderr
            for joint in joints:
                assert joint["stiffness"] is not None
                assert abs(joint["torque_scale"] - 1.0) < 3 * joint["torque_scale_std"]
                assert joint["unchecked"] == ["torque_scale"]  # J resolves only 2 %
        else:
            assert result.exit_code == 1
            assert "rotor inertia is 1.08" in result.stderr
            assert all(joint["stiffness"] is None for joint in joints)


def test_no_torque_with_a_urdf_uses_the_link_side(tmp_path: Path) -> None:
    files = write_simulation(tmp_path, _config(motor_torque=False), 5, "planar2")
    report = _identify(files)
    for joint, truth in zip(report.result.joints, (900.0, 500.0), strict=True):
        assert joint.trusted == "link"
        assert joint.stiffness is not None
        assert abs(joint.stiffness - truth) < 1e-3 * truth
    for method in (Method.REGRESSION, Method.PAPER, Method.PAPER_FULL):
        for estimate in report.result.estimates[method]:
            assert estimate.stiffness is None
            assert set(estimate.quantities) == {Unknown.ROTOR_INERTIA}  # as given, nothing more
            assert any("no motor torque" in w for w in estimate.warnings)
    # One line says it for every method and joint.
    assert sum("no motor torque" in w for w in report.warnings) == 1
    # Nothing else tests the URDF the number rests on, and the number says so.
    assert all(joint.unchecked == (Assumption.URDF,) for joint in report.result.joints)


def test_each_number_names_the_assumptions_nothing_checked(plain_files, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """Motor and link sides agreeing check each other (nothing unchecked); the motor side
    alone rests on the torque's scale, in the JSON, the CSV and the table."""
    import csv

    both = _identify(plain_files)
    for joint in both.result.joints:
        assert joint.trusted == "both"
        assert joint.unchecked == ()
    for estimate in both.result.estimates[Method.REGRESSION]:
        assert estimate.unchecked == (Assumption.TORQUE_SCALE,)
    for estimate in both.result.estimates[Method.PAPER_FULL]:
        assert estimate.unchecked == (Assumption.TORQUE_SCALE, Assumption.URDF)
    robot = tmp_path / "no-urdf.toml"
    robot.write_text(
        plain_files.robot.read_text().replace(f'urdf = "{plain_files.urdf.name}"\n', "")
    )
    out, table = tmp_path / "r.json", tmp_path / "r.csv"
    result = runner.invoke(app, ["identify", str(plain_files.log), "--robot", str(robot),
                                 "--out", str(out), "--csv", str(table)])  # fmt: skip
    assert result.exit_code == 0, result.stderr
    assert "unchecked" in result.stdout
    assert "torque scale" in result.stdout
    for joint in json.loads(out.read_text())["joints"]:
        assert joint["unchecked"] == ["torque_scale"]
    assert [row["unchecked"] for row in csv.DictReader(table.open())] == ["torque_scale"] * 2


def test_no_torque_and_no_urdf_is_one_clear_line(tmp_path: Path) -> None:
    files = write_simulation(tmp_path, _config(motor_torque=False), 5, "planar2")
    robot = tmp_path / "bare.toml"
    robot.write_text(files.robot.read_text().replace(f'urdf = "{files.urdf.name}"\n', ""))
    result = runner.invoke(app, ["identify", str(files.log), "--robot", str(robot)])
    assert result.exit_code == 1
    lines = result.stderr.strip().splitlines()
    errors = [line for line in lines if line.startswith("hgobs: error:")]
    assert len(errors) == 1
    assert str(files.log) in errors[0]
    assert "torque signal or a URDF" in errors[0]
    assert "Traceback" not in result.stderr


@pytest.fixture(scope="module")
def sensed(tmp_path_factory: pytest.TempPathFactory) -> SimFiles:
    """Joint torque sensors on /joint_torques, the drives' torque 0.85 of the acting one."""
    config = _config(spring_torque=True, torque_scale=0.85, motor_offset_rad=(0.02, -0.01))
    return write_simulation(tmp_path_factory.mktemp("sensed"), config, 5, "planar2")


def test_joint_torque_sensors_give_the_stiffness_with_no_model(sensed, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    robot = tmp_path / "bare.toml"
    robot.write_text(sensed.robot.read_text().replace(f'urdf = "{sensed.urdf.name}"\n', ""))
    report = _identify(sensed, robot)
    assert Method.LINK not in report.result.estimates
    for estimate, truth, offset in zip(report.result.estimates[Method.SPRING], (900.0, 500.0),
                                       (0.02, -0.01), strict=True):  # fmt: skip
        assert estimate.stiffness is not None
        assert abs(estimate.stiffness - truth) < 1e-3 * truth
        c, _ = estimated(estimate, Unknown.DEFLECTION_OFFSET)
        assert abs(c + offset) < 1e-4
        damping, damping_std = estimated(estimate, Unknown.SPRING_DAMPING)
        assert abs(damping) < 4 * damping_std  # a pure spring
    for joint in report.result.joints:  # the scaled drive torque disagrees: the sensor wins
        assert joint.trusted == "spring"
        assert any("suspect the torque signal" in w for w in joint.warnings)


def test_all_three_relations_are_solved_together(sensed) -> None:  # type: ignore[no-untyped-def]
    report = _identify(sensed)
    for joint, truth in zip(report.result.joints, (900.0, 500.0), strict=True):
        assert joint.trusted == "link+spring"
        assert joint.stiffness is not None
        assert abs(joint.stiffness - truth) < 1e-3 * truth
        scale, scale_std = estimated(joint, Unknown.TORQUE_SCALE)
        assert abs(scale - 0.85) < max(4 * scale_std, 2e-3)
        link, spring = (report.result.estimates[m][joint_index(report, joint.name)]
                        for m in (Method.LINK, Method.SPRING))  # fmt: skip
        assert link.stiffness_std is not None
        assert spring.stiffness_std is not None
        assert joint.stiffness_std is not None
        assert joint.stiffness_std < min(link.stiffness_std, spring.stiffness_std)


def joint_index(report: Report, name: str) -> int:
    return [j.name for j in report.result.joints].index(name)


def test_the_spring_torque_topic_must_not_be_the_motor_topic(plain_files, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    robot = tmp_path / "robot.toml"
    robot.write_text(_robot_with(plain_files, tmp_path).read_text()
                     + '\n[topics]\nspring_torque = "/motor_states"\n')  # fmt: skip
    result = runner.invoke(app, ["identify", str(plain_files.log), "--robot", str(robot)])
    assert result.exit_code == 2
    assert "the joint torque sensors' source is the motor torque's" in result.stderr


def test_the_recording_shows_the_offset_and_the_trusted_side(tmp_path: Path) -> None:
    """A no-torque log with encoder offsets: the recording's deflection is the true one,
    and its summary names the trusted side, why, and the offset."""
    import numpy as np
    import rerun as rr

    from hgcli.sim.simulate import simulate

    config = _config(motor_torque=False, motor_offset_rad=(0.02, -0.01))
    files = write_simulation(tmp_path, config, 5, "planar2")
    rrd = tmp_path / "fit.rrd"
    result = runner.invoke(app, ["identify", str(files.log), "--robot", str(files.robot),
                                 "--rrd", str(rrd), "-q"])  # fmt: skip
    assert result.exit_code == 0, result.stderr
    texts, deflection = [], []
    for chunk in rr.chunk.RrdReader(rrd).store().stream().to_chunks():
        batch = chunk.to_record_batch()
        if chunk.entity_path == "/summary":
            texts += batch.column("TextDocument:text").to_pylist()
        if chunk.entity_path == "/joints/joint1/deflection_rad" and "stamp" in batch.schema.names:
            column = next(c for c in batch.schema.names if c.endswith(":scalars"))
            deflection += [v[0] for v in batch.column(column).to_pylist()]
    summary = texts[0][0]
    assert "trusted" in summary
    assert "q_e offset mrad" in summary
    assert "joint1: the only usable relation is the link side" in summary
    run = simulate(config, [5])
    true_mean = float(np.mean(run.link_rad[0][:, 0] - run.motor_rad[0][:, 0]))
    assert abs(float(np.mean(deflection)) - true_mean) < 1e-4  # the 0.02 rad offset removed


def test_an_undecidable_joint_gets_no_number_and_exit_1(plain_files, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """Masses 30% off and no rotor inertia in the robot file: a torque-scale error and a
    wrong URDF look alike, so no headline number, and no method's number either (each
    relation's E is what the sides disagree about); the results are still written, with
    the log's excitation and every reason."""
    robot = _robot_with(plain_files, tmp_path, masses=(3.0 * 1.3, 2.0 * 0.7))
    text = "\n".join(line for line in robot.read_text().splitlines()
                     if not line.startswith("rotor_inertia"))  # fmt: skip
    robot.write_text(text + "\n")
    out = tmp_path / "r.json"
    result = runner.invoke(app, ["identify", str(plain_files.log), "--robot", str(robot),
                                 "--out", str(out)])  # fmt: skip
    assert result.exit_code == 1
    errors = [line for line in result.stderr.splitlines() if line.startswith("hgobs: error:")]
    assert [line.split(": ")[3] for line in errors] == ["joint1", "joint2"]
    assert all("add rotor_inertia" in line for line in errors)
    document = json.loads(out.read_text())
    kept = {"name", "method", "identified", "excitation", "warnings", "trusted_side",
            "trust_reason", "sides_agree", "methods", "unchecked", "spring_model",
            "checked_errors"}  # fmt: skip
    for joint in document["joints"]:
        assert joint["trusted_side"] == "none"
        for record in (joint, *joint["methods"].values()):
            assert record["identified"] is False
            numbers = {k: v for k, v in record.items() if k not in kept and v is not None}
            assert numbers == {}, (joint["name"], record["method"])
            assert record["unchecked"] == []  # nothing is said to rest on anything
            assert record["checked_errors"] == []  # nor any check's reading of an error
        assert joint["excitation"]["deflection_std_rad"] > 0  # the log's, not an estimate
        assert joint["warnings"]
    csv_out = tmp_path / "r.csv"
    again = runner.invoke(app, ["identify", str(plain_files.log), "--robot", str(robot),
                                "--csv", str(csv_out)])  # fmt: skip
    assert again.exit_code == 1
    import csv

    for row in csv.DictReader(csv_out.open()):
        estimates = {
            k: v
            for k, v in row.items()
            if k.endswith(("nm_per_rad", "_std", "sigma", "r_squared", "rms_nm")) and v
        }
        assert estimates == {}, row["joint"]
    table = again.stdout
    assert "joint1" in table
    assert "—" in table


def test_an_offset_too_small_to_apply_is_covered_by_sigma(stiff, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """Offsets of 3 µrad (half a motor encoder count) are below what the data separate from
    the model's own mean mismatch, so they are not applied; on these stiff joints they
    still move E by up to 0.1%, and σ is widened to cover that where E moved beyond its
    own noise."""
    plain, _ = stiff
    files = write_simulation(tmp_path, _config(STIFF, motor_offset_rad=(3e-6, -3e-6)), 7,
                             "planar2")  # fmt: skip
    tiny = _identify(files)
    for method in (Method.JOINT, Method.REGRESSION, Method.LINK):
        for clean, shifted in zip(plain.result.estimates[method],
                                  tiny.result.estimates[method], strict=True):  # fmt: skip
            assert clean.stiffness is not None
            assert shifted.stiffness is not None
            assert shifted.stiffness_std is not None
            assert abs(shifted.stiffness - clean.stiffness) < 2e-3 * clean.stiffness
            assert abs(shifted.stiffness - clean.stiffness) < 3 * shifted.stiffness_std
    moved = 0
    for clean, shifted in zip(plain.result.estimates[Method.LINK],
                              tiny.result.estimates[Method.LINK], strict=True):  # fmt: skip
        assert clean.stiffness is not None
        assert shifted.stiffness is not None
        assert shifted.stiffness_std is not None
        spread = shifted.stiffness_offset_spread
        own = math.sqrt(shifted.stiffness_std**2 - spread**2)
        if abs(shifted.stiffness - clean.stiffness) > 3 * own:
            moved += 1
            assert spread > 0
    assert moved > 0  # the premise: some joint's E moves beyond its noise
