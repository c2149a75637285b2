"""hgobs plan: an excitation designed for the stiffness σ, stated beforehand and checked
after, on simulated planar arms (real MCAP logs, the real simulator and identification)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from hgcli.app.plan import read_plan
from hgcli.cli.app import app
from hgcli.identify.pipeline import identify
from hgcli.identify.settings import IdentifySettings
from hgcli.plan.synthesis import Drive, motion
from hgcli.sim.presets import build_config
from hgcli.sim.simulate import simulate

from .conftest import measured, planar_dynamics

runner = CliRunner()
DURATION_S = 20.0
NOISE = ["--link-cpr", "524288", "--motor-cpr", "1048576", "--torque-noise", "0.003"]
FRICTION = ["--viscous", "0.5,0.3", "--coulomb", "0.4,0.2"]


def _default_run(links: int):  # type: ignore[no-untyped-def]
    """``hgobs simulate``'s default excitation on the acceptance-noise arm: its config and
    the run of seed 5."""
    config = build_config(links, DURATION_S, 1000.0, link_cpr=2**19, motor_cpr=2**20,
                          torque_noise=0.003, viscous="0.5,0.3", coulomb="0.4,0.2")  # fmt: skip
    return config, simulate(config, [5])


@pytest.fixture(scope="module")
def planned(tmp_path_factory: pytest.TempPathFactory):  # type: ignore[no-untyped-def]
    """A 2-link plan at the default excitation's duration and peak velocity and torque,
    the default's σ of E, and the folder (robot file, URDF, plan, the default's log)."""
    from hgcli.sim.output import write_simulation

    folder = tmp_path_factory.mktemp("plan")
    config, run = _default_run(2)
    write_simulation(folder / "default", config, 5, "planar2", simulated=(run, 0))
    dynamics = planar_dynamics(folder, 2)
    default = identify([measured(run, 0)], config.model.rotor_inertia, IdentifySettings(),
                       dynamics=dynamics)  # fmt: skip
    velocity = np.abs(np.gradient(run.link_rad[0], 1e-3, axis=0)).max(axis=0)
    torque = np.abs(run.measured_torque_nm[0]).max(axis=0)
    result = runner.invoke(app, ["simulate", str(folder / "robot"), "--links", "2",
                                 "--duration", "2"])  # fmt: skip
    assert result.exit_code == 0, result.output
    offsets = ",".join(f"{v:.17g}" for v in config.offset())
    result = runner.invoke(app, [
        "plan", "--robot", str(folder / "robot" / "robot.toml"), "--duration", str(DURATION_S),
        "--out", str(folder / "plan"), "--stiffness", "900,500",
        "--max-velocity", ",".join(f"{v:.17g}" for v in velocity),
        "--max-torque", ",".join(f"{v:.17g}" for v in torque), f"--offset={offsets}", *NOISE,
    ])  # fmt: skip
    assert result.exit_code == 0, result.output
    return folder, [e.stiffness_std for e in default.joints], velocity, torque


def test_the_plan_keeps_every_limit_it_was_given_at_the_logs_rate(planned) -> None:  # type: ignore[no-untyped-def]
    """The reference, read back from plan.json and run through the model at the log's rate,
    stays within the velocity and torque it was given (the torque the motion asks for,
    gravity included, recomputed here, not the plan's own peaks) and within the URDF's
    position bounds; plan.csv holds the same motion."""
    folder, _, velocity, torque = planned
    plan = read_plan(folder / "plan" / "plan.json").reference
    document = json.loads((folder / "plan" / "plan.json").read_text())
    config = build_config(2, DURATION_S, 1000.0)
    drive = Drive(config.model.rotor_inertia, (900.0, 500.0), (0.0, 0.0), (0.0, 0.0))
    m = motion(plan, document["sample_rate_hz"], planar_dynamics(folder, 2), drive)
    assert np.all(np.abs(m.link_rate).max(axis=0) <= velocity)
    assert np.all(np.abs(m.torque_nm).max(axis=0) <= torque)
    assert np.all(np.abs(m.link_rad) <= 2.0 * math.pi)  # the planar URDF's bounds
    # it uses what it is given: one limit binds each joint within 1 %
    used = np.maximum(np.abs(m.link_rate).max(axis=0) / velocity,
                      np.abs(m.torque_nm).max(axis=0) / torque)  # fmt: skip
    assert np.all(used > 0.99), used
    table = np.loadtxt(folder / "plan" / "plan.csv", delimiter=",", skiprows=1)
    assert table.shape == (len(m.t_s), 1 + 3 * 2)
    np.testing.assert_allclose(table[:, 1::3], m.link_rad, atol=1e-12)
    np.testing.assert_allclose(table[:, 2::3], m.link_rate, atol=1e-12)
    for joint, limit in zip(document["joints"], velocity, strict=True):
        assert joint["limits"]["max_velocity_rad_per_s"] == pytest.approx(limit)
        assert joint["peaks"]["velocity_rad_per_s"] <= limit


def test_acceleration_and_position_limits_hold_at_the_logs_rate(planned, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """--max-acceleration and --min/--max-position (tighter than the URDF's ±2π): the
    motion read back from plan.json stays within them at every sample of the log's rate,
    and each joint's binding limit is used to within 1 %."""
    folder, *_ = planned
    out = tmp_path / "plan"
    low, high, acceleration = (-1.6, -0.2), (-0.5, 1.0), (3.0, 6.0)
    result = runner.invoke(app, [
        "plan", "--robot", str(folder / "robot" / "robot.toml"), "--duration", "12", "--out",
        str(out), "--stiffness", "900,500", "--max-velocity", "5", "--max-torque", "100",
        "--max-acceleration", "3,6", "--min-position=-1.6,-0.2", "--max-position=-0.5,1.0",
        "--offset=-1.05,0.4", *NOISE,
    ])  # fmt: skip
    assert result.exit_code == 0, result.output
    plan = read_plan(out / "plan.json").reference
    t = np.arange(round(plan.duration_s * 1000.0) + 1) / 1000.0
    q, dq, ddq = plan.derivatives(t)[:3]
    assert np.all(q.min(axis=0) >= low)
    assert np.all(q.max(axis=0) <= high)
    assert np.all(np.abs(ddq).max(axis=0) <= acceleration)
    assert np.all(np.abs(dq).max(axis=0) <= 5.0)
    offsets = np.array([-1.05, 0.4])
    used = np.maximum.reduce([np.abs(ddq).max(axis=0) / acceleration,
                              (q.max(axis=0) - offsets) / (np.array(high) - offsets),
                              (offsets - q.min(axis=0)) / (offsets - np.array(low))])  # fmt: skip
    assert np.all(used > 0.99), used
    limits = json.loads((out / "plan.json").read_text())["joints"][0]["limits"]
    assert limits["max_acceleration_rad_per_s2"] == 3.0
    assert limits["position_rad"] == [-1.6, -0.5]


def test_the_trajectory_is_a_ros2_joint_trajectory_of_the_plan(planned) -> None:  # type: ignore[no-untyped-def]
    """plan.mcap, read with mcap's reader and its ROS 2 decoder: one JointTrajectory with
    the joints' names and a point per sample, positions and velocities those of plan.csv,
    time_from_start the sample times."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    folder, *_ = planned
    with (folder / "plan" / "plan.mcap").open("rb") as handle:
        reader = make_reader(handle, decoder_factories=[DecoderFactory()])
        messages = list(reader.iter_decoded_messages())
    assert len(messages) == 1
    schema, channel, _, trajectory = messages[0]
    assert (schema.name, channel.topic) == ("trajectory_msgs/msg/JointTrajectory",
                                            "/joint_trajectory")  # fmt: skip
    assert list(trajectory.joint_names) == ["joint1", "joint2"]
    table = np.loadtxt(folder / "plan" / "plan.csv", delimiter=",", skiprows=1)
    assert len(trajectory.points) == len(table)
    for k in (0, len(table) // 3, len(table) - 1):
        point = trajectory.points[k]
        np.testing.assert_array_equal(point.positions, table[k, 1::3])
        np.testing.assert_array_equal(point.velocities, table[k, 2::3])
        t = point.time_from_start.sec + point.time_from_start.nanosec * 1e-9
        assert t == pytest.approx(table[k, 0], abs=1e-9)


def test_the_achieved_sigma_is_the_predicted_and_half_the_defaults(planned) -> None:  # type: ignore[no-untyped-def]
    """``hgobs simulate --plan`` runs the plan (the simulator's own PD tracking, friction
    the plan did not know of), ``hgobs identify --plan`` puts the plan's σ beside the
    achieved: within 0.5-2x of the prediction for every joint, and at most half the σ of
    the default excitation at the same duration and peak velocity and torque."""
    folder, default_std, _, _ = planned
    plan = folder / "plan" / "plan.json"
    run = folder / "run"
    result = runner.invoke(app, ["simulate", str(run), "--links", "2", "--plan", str(plan),
                                 "--seed", "9", *NOISE, *FRICTION])  # fmt: skip
    assert result.exit_code == 0, result.output
    out = folder / "run.json"
    result = runner.invoke(app, ["identify", str(run / "log.mcap"), "--plan", str(plan),
                                 "--out", str(out)])  # fmt: skip
    assert result.exit_code == 0, result.output
    assert "times what the plan" not in result.stderr
    document = json.loads(out.read_text())
    predicted = [j["predicted"]["stiffness_std"] for j in json.loads(plan.read_text())["joints"]]
    for joint, planned_std, default in zip(document["joints"], predicted, default_std,
                                           strict=True):  # fmt: skip
        assert joint["predicted_stiffness_std"] == planned_std
        ratio = joint["stiffness_std"] / planned_std
        assert 0.5 <= ratio <= 2.0, (joint["name"], ratio)
        assert joint["stiffness_std"] <= 0.5 * default, (joint["name"], joint["stiffness_std"])
        assert abs(joint["stiffness"] - {"joint1": 900.0, "joint2": 500.0}[joint["name"]]) <= (
            3.0 * joint["stiffness_std"])  # fmt: skip


def test_a_log_that_did_not_follow_the_plan_is_told(planned) -> None:  # type: ignore[no-untyped-def]
    """The default excitation's log against the plan: its σ is over twice the plan's on
    joint 1, and identify says so (the robot did not follow the plan)."""
    folder, *_ = planned
    log = folder / "default"
    result = runner.invoke(app, ["identify", str(log / "log.mcap"), "--plan",
                                 str(folder / "plan" / "plan.json"), "-q"])  # fmt: skip
    assert result.exit_code == 0, result.output
    said = [line for line in result.stderr.splitlines() if "times what the plan" in line]
    assert said
    assert said[0].startswith(f"hgobs: warning: {log / 'log.mcap'}: joint1: σ of E")


@pytest.mark.parametrize(
    ("options", "message"),
    [
        (["--max-torque", "5"], r"joint1: holding its offset already breaks a limit"),
        (["--duration", "2"], r"under two periods of 0\.2 Hz"),
        (["--stiffness", "0.001,0.001"], r"no band above 0\.2 Hz is left"),
        (["--stiffness", "900,500,300"], r"--stiffness has 3 values for 2 joints"),
        (
            ["--spring", "catalog", "--catalog-t1", "2", "--catalog-t2", "400"],
            r"joint1: within these limits its spring torque stays within \S+ to \S+ N·m \(T1 = 2,"
            r" T2 = 400 N·m\), so no plan loads it beyond T2 on both sides",
        ),
        (["--catalog-t1", "2"], r"--catalog-\* options need --spring catalog"),
        (["--min-position", "1", "--max-position", "0"], r"the position bounds need min < max"),
        (["--max-acceleration", "0"], r"--max-acceleration must be positive"),
    ],
)
def test_a_plan_that_cannot_be_made_is_one_line(planned, tmp_path: Path, options, message) -> None:  # type: ignore[no-untyped-def]
    """Limits no excitation can keep, a duration under two periods of the slowest useful
    frequency, a stiffness whose resonance leaves no band, a list of the wrong length: one
    line naming what to change, a non-zero exit, no traceback, nothing written."""
    import re

    folder, *_ = planned
    args = {"--duration": "20", "--stiffness": "900,500", "--max-velocity": "2",
            "--max-torque": "100"}  # fmt: skip
    for k in range(0, len(options), 2):
        args[options[k]] = options[k + 1]
    flat = [v for item in args.items() for v in item]
    out = tmp_path / "plan"
    result = runner.invoke(app, ["plan", "--robot", str(folder / "robot" / "robot.toml"),
                                 "--out", str(out), "--offset=-1.0472,0.4", *flat])  # fmt: skip
    assert result.exit_code != 0
    assert result.exception is None or isinstance(result.exception, SystemExit)
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("hgobs: error:"), result.stderr
    assert re.search(message, lines[0]), lines[0]
    assert not out.exists()


def test_simulate_refuses_a_plan_for_another_arm(planned, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    folder, *_ = planned
    plan = folder / "plan" / "plan.json"
    result = runner.invoke(app, ["simulate", str(tmp_path / "x"), "--links", "3", "--plan",
                                 str(plan)])  # fmt: skip
    assert result.exit_code == 1
    assert result.stderr.strip() == f"hgobs: error: {plan}: plans 2 joints, not the 3 of --links"


def test_like_takes_the_noise_and_rate_of_an_earlier_log(tmp_path: Path) -> None:
    """``--like LOG``: the deflection's and torque's noise per joint and the sample rate are
    the log's, as ``hgobs inspect --robot`` measures them (the fixture: its 1 kHz and its
    encoders' and drive's noise), and the plan's σ is predicted with them."""
    from hgcli.app.preflight import preflight
    from hgcli.robot.file import load_robot

    fixture = Path(__file__).parents[1] / "fixtures" / "planar2"
    out = tmp_path / "plan"
    like = ["--like", str(fixture / "log.mcap")]
    result = runner.invoke(app, ["plan", "--robot", str(fixture / "robot.toml"), "--duration",
                                 "12", "--out", str(out), "--stiffness", "900,500",
                                 "--max-velocity", "2", "--max-torque", "40,12",
                                 "--offset=-1.05,0.4", *like])  # fmt: skip
    assert result.exit_code == 0, result.output
    document = json.loads((out / "plan.json").read_text())
    found = preflight(fixture / "log.mcap", load_robot(fixture / "robot.toml"))
    assert document["sample_rate_hz"] == pytest.approx(1000.0)
    assert document["noise"] == {
        "measured": True,
        "deflection_std_rad": [j.deflection_noise_rad for j in found.joints],
        "torque_std_nm": [j.torque_noise_nm for j in found.joints],
    }
    assert all(j["predicted"]["stiffness_std"] > 0 for j in document["joints"])


def test_a_plan_never_overwrites_an_input(tmp_path: Path) -> None:
    """An output onto an input (here the --like log, named as the trajectory the plan would
    write) is refused before any work, exit 2, the input untouched."""
    import shutil

    fixture = Path(__file__).parents[1] / "fixtures" / "planar2"
    out = tmp_path / "plan"
    out.mkdir()
    log = out / "plan.mcap"
    shutil.copy(fixture / "log.mcap", log)
    before = log.read_bytes()
    result = runner.invoke(app, ["plan", "--robot", str(fixture / "robot.toml"), "--duration",
                                 "12", "--out", str(out), "--stiffness", "900,500",
                                 "--max-velocity", "2", "--like", str(log)])  # fmt: skip
    assert result.exit_code == 2
    assert result.stderr.strip() == (f"hgobs: error: {log}: --out (plan.mcap) would overwrite"
                                     " an input; choose another path")  # fmt: skip
    assert log.read_bytes() == before
    assert not (out / "plan.json").exists()


def test_a_catalog_plan_loads_every_segment_on_both_sides(tmp_path: Path) -> None:
    """``--spring catalog``: the plan read back and run through the URDF's dynamics at the
    log's rate loads the spring beyond T2 and between T1 and T2 on both sides and below T1,
    each on 4 % of the samples or more, with reversals of its torque in each outer region;
    plan.json says so and predicts σ of K1, K2, K3 (= E), T1 and T2."""
    from hgcli.plan.design import REVERSALS, SEGMENT_SHARE

    result = runner.invoke(app, ["simulate", str(tmp_path / "robot"), "--links", "1",
                                 "--duration", "2"])  # fmt: skip
    assert result.exit_code == 0, result.output
    out = tmp_path / "plan"
    t1, t2 = 2.0, 5.0
    result = runner.invoke(app, [
        "plan", "--robot", str(tmp_path / "robot" / "robot.toml"), "--duration", "14",
        "--out", str(out), "--stiffness", "900", "--max-velocity", "3", "--max-torque", "20",
        "--offset=-1.5708", "--spring", "catalog", "--catalog-t1", str(t1),
        "--catalog-t2", str(t2), *NOISE,
    ])  # fmt: skip
    assert result.exit_code == 0, result.output
    document = json.loads((out / "plan.json").read_text())
    (joint,) = document["joints"]
    assert joint["spring_model"] == "catalog"
    assert joint["nominal_catalog"] == {"catalog_k1": 495.00000000000006, "catalog_k2": 765.0,
                                        "catalog_k3": 900.0, "catalog_t1_nm": t1,
                                        "catalog_t2_nm": t2}  # fmt: skip
    for key in ("catalog_k1_std", "catalog_k2_std", "catalog_k3_std", "catalog_t1_std_nm",
                "catalog_t2_std_nm"):  # fmt: skip
        assert joint["predicted"][key] > 0, key
    assert joint["predicted"]["catalog_k3_std"] == joint["predicted"]["stiffness_std"]
    plan = read_plan(out / "plan.json").reference
    t = np.arange(round(plan.duration_s * document["sample_rate_hz"]) + 1) / 1000.0
    q, dq, ddq = plan.derivatives(t)[:3]
    spring = -planar_dynamics(tmp_path, 1).inverse_dynamics(q, dq, ddq)[:, 0]
    regions = {"beyond -T2": spring < -t2, "between -T2, -T1": (spring >= -t2) & (spring < -t1),
               "below T1": np.abs(spring) <= t1, "between T1, T2": (spring > t1) & (spring <= t2),
               "beyond T2": spring > t2}  # fmt: skip
    rate = np.diff(spring)
    turns = np.flatnonzero(rate[1:] * rate[:-1] < 0) + 1
    for name, inside in regions.items():
        assert np.mean(inside) >= SEGMENT_SHARE, (name, np.mean(inside))
        if name != "below T1":
            assert np.count_nonzero(inside[turns]) >= REVERSALS, name
    cover = joint["coverage"]
    assert cover["share_beyond_t2"] == pytest.approx(
        [np.mean(regions["beyond -T2"]), np.mean(regions["beyond T2"])], abs=1e-3
    )
