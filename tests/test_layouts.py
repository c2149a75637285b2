"""Signals as real stacks log them (the motors' own JointState in rotor units, a vendor's
state message, ros2_control's DynamicJointState, signals spread over topics): the same
trajectory gives the same stiffness as in the JointState contract, in every container."""

from __future__ import annotations

import os
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from hgcli.app.workflow import identify_log
from hgcli.cli.app import app
from hgcli.identify.settings import IdentifySettings, Method
from hgcli.identify.unknowns import Unknown
from hgcli.logs.contract import Signal, Source, TopicContract
from hgcli.robot.file import load_robot
from hgcli.sim.formats import Layout, LogFormat
from hgcli.sim.output import SimFiles, write_simulation

from .conftest import arm_config, estimated

runner = CliRunner()


_NOISY = arm_config(2, noisy=True, duration_s=6.0)
LAYOUT_CONFIG = replace(_NOISY, sensors=replace(_NOISY.sensors, motor_offset_rad=(0.01, -0.02)))


@pytest.fixture(scope="module")
def both(tmp_path_factory: pytest.TempPathFactory):  # type: ignore[no-untyped-def]
    """One trajectory (encoder offsets included) logged in each layout (MCAP)."""
    return {
        layout: write_simulation(
            tmp_path_factory.mktemp(layout.value), LAYOUT_CONFIG, 4, "planar2", layout=layout
        )
        for layout in Layout
    }


@pytest.fixture(scope="module")
def contract(both):  # type: ignore[no-untyped-def]
    """The identification of the JointState contract's log."""
    files = both[Layout.JOINT_STATES]
    return identify_log(files.log, load_robot(files.robot), IdentifySettings())


def _same_stiffness(reference, files) -> None:  # type: ignore[no-untyped-def]
    """Each joint's stiffness within 0.1% of the contract's, the offsets found alike."""
    report = identify_log(files.log, load_robot(files.robot), IdentifySettings())
    for a, b, offset in zip(reference.result.joints, report.result.joints, (0.01, -0.02),
                            strict=True):  # fmt: skip
        assert a.stiffness is not None
        assert b.stiffness is not None
        assert abs(b.stiffness - a.stiffness) < 1e-3 * a.stiffness
        c, _ = estimated(b, Unknown.DEFLECTION_OFFSET)  # the encoders' zero, link side
        assert abs(c + offset) < 1e-4


@pytest.mark.parametrize("layout", [x for x in Layout if x is not Layout.JOINT_STATES])
def test_every_layout_gives_the_stiffness_of_the_joint_state_contract(  # type: ignore[no-untyped-def]
    both, contract, layout: Layout
) -> None:
    text = both[layout].robot.read_text()
    assert ("gear_ratio" in text) == (layout is Layout.ROTOR_UNITS)
    assert ("[signals]" in text) == layout.one_message
    _same_stiffness(contract, both[layout])


def _applies(layout: Layout, fmt: LogFormat) -> bool:
    """Whether ``simulate`` writes ``layout`` in ``fmt`` (Layout.check)."""
    ros1 = fmt.value.startswith("ros1") or fmt is LogFormat.MCAP_ROS1
    if layout.one_message and fmt is LogFormat.MCAP_JSON:
        return False
    return not (layout is Layout.DYNAMIC_JOINT_STATES and ros1)


@pytest.mark.parametrize(
    ("layout", "fmt"),
    [(layout, fmt) for layout in Layout if layout is not Layout.JOINT_STATES
     for fmt in LogFormat if fmt is not LogFormat.MCAP and _applies(layout, fmt)],
    ids=lambda x: x.value,
)  # fmt: skip
def test_layouts_in_every_container(  # type: ignore[no-untyped-def]
    tmp_path: Path, contract, layout: Layout, fmt: LogFormat
) -> None:
    files = write_simulation(tmp_path, LAYOUT_CONFIG, 4, "planar2", fmt=fmt, layout=layout)
    _same_stiffness(contract, files)
    if fmt not in (LogFormat.MCAP_ROS1, LogFormat.MCAP_JSON):  # rosbags reads it as hgobs does
        from rosbags.highlevel import AnyReader

        from hgcli.logs.reader import read_signals

        robot = load_robot(files.robot)
        link = robot.topics.sources()[Signal.LINK_ANGLE]
        with AnyReader([files.log]) as reader:
            conn = next(c for c in reader.connections if c.topic == link.topic)
            _, _, raw = next(iter(reader.messages(connections=[conn])))
            first = reader.deserialize(raw, conn.msgtype)
        ours = read_signals(files.log, {Signal.LINK_ANGLE: link}).signals[Signal.LINK_ANGLE]
        if layout is Layout.VENDOR_STATE:
            assert list(first.q) == ours.values[0].tolist()
        elif layout is Layout.DYNAMIC_JOINT_STATES:
            theirs = {n: v.values[0] for n, v in zip(first.joint_names, first.interface_values,
                                                     strict=True)}  # fmt: skip
            assert ours.names is not None
            assert [theirs[n] for n in ours.names] == ours.values[0].tolist()


def test_signals_spread_over_topics(tmp_path: Path, contract) -> None:  # type: ignore[no-untyped-def]
    """Link and motor angles from a vendor state topic, the torque from a JointState."""
    from hgcli.robot.file import JointSpec, robot_toml
    from hgcli.sim.arm_urdf import planar_urdf
    from hgcli.sim.output import joint_names, topics_of
    from hgcli.sim.simulate import simulate
    from hgcli.sim.vendor_messages import vendor_state
    from hgcli.sim.writers import write_log

    run = simulate(LAYOUT_CONFIG, [4])
    names = joint_names(2)
    link, motor = topics_of(run, 0, names, TopicContract())
    state, signals = vendor_state([link, replace(motor, effort=motor.effort * np.nan)], names)
    drive = replace(motor, topic="/drive_torques", position=motor.position * np.nan)
    write_log(tmp_path / "log.mcap", [*state, drive])
    (tmp_path / "planar2.urdf").write_text(planar_urdf("planar2", LAYOUT_CONFIG.model.arm, names))
    spread = (*signals[:2], (Signal.MOTOR_TORQUE, Source("/drive_torques", "effort")))
    specs = tuple(JointSpec(n, LAYOUT_CONFIG.model.rotor_inertia[i]) for i, n in enumerate(names))
    (tmp_path / "robot.toml").write_text(robot_toml("planar2", specs, "planar2.urdf",
                                                    signals=spread))  # fmt: skip
    files = SimFiles(tmp_path / "log.mcap", tmp_path / "robot.toml", tmp_path / "planar2.urdf",
                     tmp_path / "truth.json")  # fmt: skip
    _same_stiffness(contract, files)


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
    from hgcli.app.workflow import IdentifyOptions
    from hgcli.fleet.manifest import read_manifest
    from hgcli.signals import Window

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


VENDOR_FIELDS = (
    "header (std_msgs/msg/Header), cartesian_collision (float64[6]), q (float64[2]),"
    " q_d (float64[2]), dq (float64[2]), theta (float64[2]), dtheta (float64[2]),"
    " tau_j (float64[2]), tau_m (float64[2]), o_t_ee (float64[16]), m_total (float64),"
    " robot_mode (uint8), errors (hgobs_sim_msgs/msg/ArmErrors)"
)


@pytest.mark.parametrize(
    ("layout", "old", "new", "problem"),
    [
        (Layout.VENDOR_STATE, 'field = "tau_m"', 'field = "tau_x"',
         "[signals] motor_torque: topic /robot_state: hgobs_sim_msgs/msg/ArmState has no field"
         f" tau_x (its fields: {VENDOR_FIELDS})"),
        (Layout.VENDOR_STATE, 'field = "tau_m"', 'field = "errors.bogus"',
         "has no field errors.bogus (its fields: joint_position_limits_violation (bool),"
         " communication_constraints_violation (bool))"),
        (Layout.VENDOR_STATE, 'field = "tau_m"', 'field = "q", names = "q"',
         "names = 'q' is not a string array of hgobs_sim_msgs/msg/ArmState"),
        (Layout.VENDOR_STATE, 'topic = "/robot_state", field = "tau_m"',
         'topic = "/robot_states", field = "tau_m"',
         "no topic /robot_states (topics in the log: /robot_state [hgobs_sim_msgs/msg/ArmState])"),
        (Layout.VENDOR_STATE, "[joints.joint2]", "[joints.joint3]\n[joints.joint2]",
         "[signals] link_angle: /robot_state q has 2 values per message but the robot file"
         " has 3 joints (joint1, joint3, joint2)"),
        (Layout.DYNAMIC_JOINT_STATES, '"motor_position"', '"motor_pos"',
         "no joint has interface motor_pos (interfaces: effort, motor_position, position,"
         " velocity)"),
        (Layout.DYNAMIC_JOINT_STATES, "[joints.joint2]", "[joints.elbow]",
         "joint elbow of the robot file is not in /dynamic_joint_states position"
         " (it has joint2, joint1, gripper)"),
        (Layout.JOINT_STATES, "[joints.joint1]", '[signals]\nspring_torque = { topic ='
         ' "/motor_states", field = "effort" }\n[joints.joint1]',
         "the joint torque sensors' source is the motor torque's (/motor_states effort)"),
    ],
)  # fmt: skip
def test_bad_signal_specs_are_one_line(  # type: ignore[no-untyped-def]
    both, tmp_path: Path, layout: Layout, old: str, new: str, problem: str
) -> None:
    files = both[layout]
    text = files.robot.read_text()
    assert old in text
    robot = tmp_path / "robot.toml"
    urdf = "" if "elbow" in new else f'urdf = "{files.urdf}"'  # a joint the URDF lacks
    robot.write_text(text.replace(old, new, 1).replace('urdf = "planar2.urdf"', urdf))
    result = runner.invoke(app, ["identify", str(files.log), "--robot", str(robot)])
    assert result.exit_code in (1, 2), result.stderr
    assert result.stderr.count("\n") == 1, result.stderr
    assert problem in result.stderr


@pytest.mark.parametrize("layout", list(Layout))
def test_robot_init_drafts_a_valid_robot_file(both, tmp_path: Path, layout: Layout) -> None:  # type: ignore[no-untyped-def]
    files = both[layout]
    result = runner.invoke(app, ["robot", "init", "--urdf", str(files.urdf), "--log",
                                 str(files.log)])  # fmt: skip
    assert result.exit_code == 0, result.stderr
    draft = tmp_path / "robot.toml"
    draft.write_text(result.stdout)
    drafted, simulated = load_robot(draft), load_robot(files.robot)
    assert drafted.joint_names == simulated.joint_names
    guessed, truth = drafted.topics.sources(), simulated.topics.sources()
    assert {k: v for k, v in guessed.items() if k in truth} == truth
    # The vendor state's type has joint torque sensors (all zero in this log): the draft
    # offers them; identification then has to rule that relation out by itself.
    assert set(guessed) - set(truth) <= ({Signal.SPRING_TORQUE}
                                         if layout is Layout.VENDOR_STATE else set())  # fmt: skip
    assert [j.motor_entry for j in drafted.joints] == [j.motor_entry for j in simulated.joints]
    if layout is Layout.ROTOR_UNITS:  # gear ratio and sign from the log; the torque constant
        # only the user knows (a current is not a torque until it is given)
        truth = {j.name: j.units for j in simulated.joints}
        for joint in drafted.joints:
            ratio = joint.units.gear_ratio
            assert abs(ratio - truth[joint.name].gear_ratio) < 0.03 * truth[joint.name].gear_ratio
            assert joint.units.sign == truth[joint.name].sign
        assert "# torque_constant = 1.0" in result.stdout
        assert "estimated from the log: the motor angle moves" in result.stdout
        return
    out = tmp_path / "result.json"
    identified = runner.invoke(app, ["identify", str(files.log), "--robot", str(draft), "-q",
                                     "--out", str(out)])  # fmt: skip
    assert identified.exit_code == 0, identified.stderr
    warnings = identified.stderr.splitlines()  # the draft has no rotor inertia: paper warns
    assert any("the paper method needs the rotor inertia" in w for w in warnings)
    assert all(w.startswith(f"hgobs: warning: {files.log}: ") for w in warnings), warnings


def test_robot_init_out_names_the_urdf_relative_to_the_file(both, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """``--out`` writes the draft (never over an input) with the URDF's path relative to
    it, so the folder of both can move; printed, the path is absolute."""
    files = both[Layout.JOINT_STATES]
    draft = tmp_path / "configs" / "robot.toml"
    draft.parent.mkdir()
    args = ["robot", "init", "--urdf", str(files.urdf), "--log", str(files.log)]
    result = runner.invoke(app, [*args, "--out", str(draft)])
    assert result.exit_code == 0, result.stderr
    expected = os.path.relpath(files.urdf.resolve(), draft.parent.resolve())
    assert f'urdf = "{expected}"  # relative to this file' in draft.read_text()
    assert load_robot(draft).urdf == files.urdf.resolve()
    printed = runner.invoke(app, args).stdout
    assert f'urdf = "{files.urdf.resolve()}"' in printed
    refused = runner.invoke(app, [*args, "--out", str(files.urdf)])
    assert refused.exit_code == 2
    assert "would overwrite an input" in refused.stderr


def test_robot_init_from_a_log_alone_takes_the_joints_both_sides_carry(both) -> None:  # type: ignore[no-untyped-def]
    for layout, joints in ((Layout.JOINT_STATES, "joint1, joint2"),
                           (Layout.DYNAMIC_JOINT_STATES, "joint2, joint1")):  # fmt: skip
        result = runner.invoke(app, ["robot", "init", "--log", str(both[layout].log)])
        assert result.exit_code == 0, result.stderr
        assert [line for line in result.stdout.splitlines() if line.startswith("[joints.")] == [
            f"[joints.{j}]" for j in joints.split(", ")
        ]
    refused = runner.invoke(app, ["robot", "init", "--log", str(both[Layout.VENDOR_STATE].log)])
    assert refused.exit_code == 1
    assert "no joint names in the log's JointState or DynamicJointState" in refused.stderr


@pytest.mark.parametrize("layout", [Layout.VENDOR_STATE, Layout.ROTOR_UNITS])
def test_inspect_with_a_robot_file_says_whether_the_log_fits(both, layout: Layout) -> None:  # type: ignore[no-untyped-def]
    import json

    files = both[layout]
    result = runner.invoke(app, ["inspect", str(files.log), "--robot", str(files.robot), "--json"])
    assert result.exit_code == 0, result.stderr
    fit = json.loads(result.stdout)["robot_fit"]
    assert [s["signal"] for s in fit["signals"]] == ["link_angle", "motor_angle", "motor_torque"]
    assert all(s["rate_hz"] == pytest.approx(1000.0) for s in fit["signals"])
    if layout is Layout.ROTOR_UNITS:
        assert fit["signals"][2]["units"].startswith("A, × torque_constant")
    report = identify_log(files.log, load_robot(files.robot), IdentifySettings())
    motor_side = report.result.estimates[Method.REGRESSION]
    for joint, estimate in zip(fit["joints"], motor_side, strict=True):
        assert joint["excitation"] > 100
        assert estimate.stiffness_std is not None
        # a lower bound of the motor side's calibrated σ, and not a vacuous one
        bound = joint["motor_side_stiffness_std_lower_bound"]
        assert estimate.stiffness_std / 3 < bound <= estimate.stiffness_std
    assert fit["warnings"] == []


def test_inspect_lists_no_signal_without_data(tmp_path: Path) -> None:
    """Drives that log no torque (empty effort): the table lists the angles only and says
    which signal was read without data; the JSON likewise."""
    import json

    config = arm_config(2, noisy=True, duration_s=2.0)
    files = write_simulation(tmp_path, replace(config, sensors=replace(
        config.sensors, motor_torque=False)), 1, "planar2")  # fmt: skip
    args = ["inspect", str(files.log), "--robot", str(files.robot)]
    table = runner.invoke(app, args)
    assert table.exit_code == 0, table.stderr
    assert "no data (every value empty): motor_torque (/motor_states effort)" in table.stdout
    assert "│ motor_torque" not in table.stdout
    fit = json.loads(runner.invoke(app, [*args, "--json"]).stdout)["robot_fit"]
    assert [s["signal"] for s in fit["signals"]] == ["link_angle", "motor_angle"]
    assert fit["signals_without_data"] == [{"signal": "motor_torque",
                                            "source": "/motor_states effort"}]  # fmt: skip


def test_inspect_with_a_robot_file_warns_of_a_still_robot(tmp_path: Path) -> None:
    config = arm_config(2, noisy=True, duration_s=3.0)
    still = replace(config, excitation=replace(config.excitation, amplitude_rad=0.0))
    files = write_simulation(tmp_path, still, 1, "planar2")
    result = runner.invoke(app, ["inspect", str(files.log), "--robot", str(files.robot)])
    assert result.exit_code == 0, result.stderr
    for joint in ("joint1", "joint2"):
        assert f"{joint}: the deflection's RMS" in result.stderr
    assert "too little excitation for a stiffness" in result.stderr


def test_a_standard_type_without_a_stored_definition(tmp_path: Path, contract) -> None:  # type: ignore[no-untyped-def]
    """Link angles in a std_msgs/msg/Float64MultiArray whose MCAP schema is empty: the
    type comes from rosbags' standard typestore (and a MultiArrayLayout precedes the data)."""
    from mcap.writer import Writer
    from rosbags.typesys import Stores, get_typestore

    from hgcli.logs.decode.jointstate import Encoding
    from hgcli.robot.file import JointSpec, robot_toml
    from hgcli.sim.arm_urdf import planar_urdf
    from hgcli.sim.output import joint_names, topics_of
    from hgcli.sim.simulate import simulate
    from hgcli.sim.writers import payloads

    run = simulate(LAYOUT_CONFIG, [4])
    names = joint_names(2)
    link, motor = topics_of(run, 0, names, TopicContract())
    store = get_typestore(Stores.ROS2_HUMBLE)
    t = store.types
    array = t["std_msgs/msg/Float64MultiArray"]
    layout = t["std_msgs/msg/MultiArrayLayout"](
        dim=[t["std_msgs/msg/MultiArrayDimension"](label="joints", size=2, stride=2)],
        data_offset=0,
    )
    angles = link.position[:, :2]
    with open(tmp_path / "log.mcap", "wb") as stream:
        writer = Writer(stream)
        writer.start(profile="ros2", library="test")
        bare = writer.register_schema("std_msgs/msg/Float64MultiArray", "ros2msg", b"")
        joint_state = writer.register_schema("sensor_msgs/msg/JointState", "ros2msg", b"")
        link_channel = writer.register_channel("/link_angles", "cdr", bare)
        motor_channel = writer.register_channel("/motor_states", "cdr", joint_state)
        motor_payloads = payloads(motor, Encoding.CDR)
        for k, stamp in enumerate(link.stamps_ns.tolist()):
            raw = store.serialize_cdr(array(layout=layout, data=angles[k]), array.__msgtype__)
            writer.add_message(link_channel, stamp, bytes(raw), stamp)
            writer.add_message(motor_channel, stamp, motor_payloads[k], stamp)
        writer.finish()
    (tmp_path / "planar2.urdf").write_text(planar_urdf("planar2", LAYOUT_CONFIG.model.arm, names))
    specs = tuple(JointSpec(n, LAYOUT_CONFIG.model.rotor_inertia[i]) for i, n in enumerate(names))
    spread = ((Signal.LINK_ANGLE, Source("/link_angles", "data")),)
    (tmp_path / "robot.toml").write_text(robot_toml("planar2", specs, "planar2.urdf",
                                                    signals=spread))  # fmt: skip
    files = SimFiles(tmp_path / "log.mcap", tmp_path / "robot.toml", tmp_path / "planar2.urdf",
                     tmp_path / "truth.json")  # fmt: skip
    _same_stiffness(contract, files)
    report = identify_log(files.log, load_robot(files.robot), IdentifySettings())
    assert any("no message definition stored" in w for w in report.warnings)


def test_layouts_that_cannot_be_written_are_refused(tmp_path: Path) -> None:
    for args, problem in (
        (["--layout", "dynamic-joint-states", "--format", "ros1"],
         "DynamicJointState is a ROS 2 (ros2_control) message; --format ros1 is ROS 1"),
        (["--layout", "vendor-state", "--format", "mcap-json"], "not JSON"),
        (["--layout", "vendor-state", "--link-rate", "500"], "no separate rates"),
    ):  # fmt: skip
        result = runner.invoke(app, ["simulate", str(tmp_path / "x"), "--duration", "2", *args])
        assert result.exit_code == 2, result.stderr
        assert problem in result.stderr
        assert not (tmp_path / "x").exists()


def test_topic_options_move_the_signals_of_the_robot_file(both) -> None:  # type: ignore[no-untyped-def]
    from hgcli.app.workflow import IdentifyOptions

    robot = load_robot(both[Layout.VENDOR_STATE].robot)
    moved = IdentifyOptions(link_topic="/left/state", motor_topic="/left/state").contract(robot)
    sources = moved.sources()
    assert sources[Signal.LINK_ANGLE] == Source("/left/state", "q")
    assert sources[Signal.MOTOR_ANGLE] == Source("/left/state", "theta")
    assert sources[Signal.MOTOR_TORQUE] == Source("/left/state", "tau_m")
    assert IdentifyOptions().contract(robot).sources() == robot.topics.sources()


def _without(key: str, text: str) -> str:
    return "\n".join(line for line in text.splitlines() if not line.startswith(key)) + "\n"


@pytest.mark.parametrize(
    ("edit", "every_joint", "problem"),
    [
        (lambda t: _without("gear_ratio", t), True,
         "a gear ratio is missing; if the motor angle is the rotor's, set gear_ratio to the"
         " gearbox's exact ratio"),
        (lambda t: t.replace("motor_sign = -1", "motor_sign = 1"), False,
         "set motor_sign = -1 in [joints.joint2] (the motor turns against the joint)"),
    ],
    ids=["gear-ratio", "motor-sign"],
)  # fmt: skip
def test_a_missing_gear_ratio_or_sign_is_named(  # type: ignore[no-untyped-def]
    both, tmp_path: Path, edit, every_joint: bool, problem: str
) -> None:
    """Rotor-unit motor angles read without their gear ratio (a q_e RMS of radians) or
    sign: identify gives such a joint no number, inspect --robot exits 1 with a verdict,
    each naming the robot-file key; never "nonlinear spring" or "too little excitation"."""
    files = both[Layout.ROTOR_UNITS]
    robot = tmp_path / "robot.toml"
    text = edit(files.robot.read_text())
    robot.write_text(text.replace('urdf = "', f'urdf = "{files.log.parent}/'))
    signs = {j.name: j.units.sign for j in load_robot(files.robot).joints}
    wrong = [name for name, sign in signs.items() if every_joint or sign < 0]
    identified = runner.invoke(app, ["identify", str(files.log), "--robot", str(robot), "-q"])
    assert identified.exit_code == 1, identified.stderr
    errors = [line for line in identified.stderr.splitlines() if "no stiffness" in line]
    assert len(errors) == len(wrong), identified.stderr
    for line, name in zip(errors, wrong, strict=True):
        assert f"{name}: no stiffness: the deflection q − θ has an RMS of" in line
        assert problem in line
    assert "nonlinear spring" not in identified.stderr
    assert "too little excitation" not in identified.stderr
    inspected = runner.invoke(app, ["inspect", str(files.log), "--robot", str(robot)])
    assert inspected.exit_code == 1, inspected.stderr
    assert "verdict: the log does not fit the robot file" in inspected.stdout
    assert sum("hgobs: error:" in line for line in inspected.stderr.splitlines()) == len(wrong)
    fits = runner.invoke(app, ["inspect", str(files.log), "--robot", str(files.robot)])
    assert fits.exit_code == 0, fits.stderr
    assert "verdict: the log fits the robot file" in fits.stdout
