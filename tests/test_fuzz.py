"""Fuzzing what a user's files may hold: message definitions with their payloads (MCAP,
ROS 1 bags), rosbag2 metadata, robot files and URDFs.

Every generated input must end in one of the documented exits (0 ok, 1 failure, 2
usage error, 3 partial data loss) with no traceback, each example within 5 s (the
deadline) and 300 MB of traced allocations. CI runs the ``ci`` profile (a fixed set of
examples, so a landing does not depend on luck); ``benchmarks/fuzz.py`` runs ``long``
(random, many more).
"""

from __future__ import annotations

import os
import tempfile
import tracemalloc
from collections.abc import Callable, Iterator
from contextlib import contextmanager, suppress
from datetime import timedelta
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from hgcli.cli.app import app

PROFILE = os.environ.get("HGOBS_FUZZ_PROFILE", "ci")
SCALE = {"ci": 1, "long": 10}[PROFILE]  # examples per test: the figure below times this
settings.register_profile(
    "ci", derandomize=True, deadline=timedelta(seconds=5),
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)  # fmt: skip
settings.register_profile(
    "long", deadline=timedelta(seconds=5),
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)  # fmt: skip
settings.load_profile(PROFILE)


def examples(n: int) -> settings:
    """``n`` examples in CI (each command on a file costs ~0.3 s), SCALE × n in the long run."""
    return settings(max_examples=n * SCALE)


runner = CliRunner()
DOCUMENTED_EXITS = {0, 1, 2, 3}
MAX_TRACED_BYTES = 300 * 2**20
SEPARATOR = "=" * 80
PRIMITIVES = ["bool", "byte", "char", "int8", "uint8", "int16", "uint16", "int32", "uint32",
              "int64", "uint64", "float32", "float64", "string"]  # fmt: skip
NESTED = ["pkg/A", "pkg/B", "pkg/C"]
SIZES = [0, 1, 2, 3, 7, 1025, 2**31 - 1]
STANDARD_FIELDS = ["std_msgs/Header header", "string[] name", "float64[] position",
                   "float64[] velocity", "float64[] effort"]  # fmt: skip
HEADER_TYPES = (f"{SEPARATOR}\nMSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\n"
                f"string frame_id\n{SEPARATOR}\nMSG: builtin_interfaces/Time\nint32 sec\n"
                "uint32 nanosec\n")  # fmt: skip
# The shipped fixture's first link-side JointState message (CDR: joint1, joint2, gripper;
# positions, no velocity, no effort), to mutate.
TEMPLATE = bytes.fromhex(
    "0001000000b9556900000000010000000000000003000000070000006a6f696e74310000070000006a6f"
    "696e7432000008000000677269707065720003000000000000005ae5d8074ec1f0bf77190b028f99d93f"
    "00000000000000000000000000000000"
)
ROBOT = """name = "fuzz"
[joints.joint1]
rotor_inertia = 0.8
[joints.joint2]
rotor_inertia = 0.3
"""


@contextmanager
def bounded() -> Iterator[None]:
    """Fail an example whose traced allocations peak over MAX_TRACED_BYTES."""
    tracemalloc.start()
    try:
        yield
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < MAX_TRACED_BYTES, f"peak {peak / 2**20:.0f} MiB"


def documented(args: list[str]) -> Any:
    """Run hgobs; the run must end in a documented exit, with no traceback."""
    with bounded():
        result = runner.invoke(app, args)
    code = result.exit_code
    unexpected = result.exception is not None and not isinstance(result.exception, SystemExit)
    assert not unexpected, f"{args}: {result.exception!r}\n{result.stderr[-3000:]}"
    assert code in DOCUMENTED_EXITS, (args, code, result.stderr[-3000:])
    assert "Traceback" not in result.stderr + result.stdout
    for line in result.stderr.splitlines():
        assert len(line) < 1000, line[:200]
    return result


# --- message definitions and payloads


@st.composite
def field_lines(draw: st.DrawFn, names: list[str]) -> list[str]:
    lines = []
    for i in range(draw(st.integers(0, 4))):
        element = draw(st.sampled_from(PRIMITIVES + names))
        kind = draw(st.sampled_from(["", "", "[]", "fixed"]))
        suffix = f"[{draw(st.sampled_from(SIZES))}]" if kind == "fixed" else kind
        lines.append(f"{element}{suffix} f{i}")
    return lines


@st.composite
def definitions(draw: st.DrawFn) -> str:
    """A JointState definition, standard fields kept, dropped or retyped, extra fields of
    primitives, arrays and nested types (which may include themselves or each other)."""
    top = [line for line in STANDARD_FIELDS if draw(st.booleans()) or draw(st.booleans())]
    if draw(st.booleans()):
        top = [line.replace("float64", draw(st.sampled_from(PRIMITIVES))) for line in top]
    top += draw(field_lines(NESTED))
    text = "\n".join(top) + "\n"
    for name in NESTED:
        if draw(st.booleans()):
            text += f"{SEPARATOR}\nMSG: {name}\n" + "\n".join(draw(field_lines(NESTED))) + "\n"
    if draw(st.booleans()):
        text += HEADER_TYPES
    return text


@st.composite
def payloads(draw: st.DrawFn) -> list[bytes]:
    """Random bytes, or the real template with bytes flipped, cut or inserted."""
    out = []
    for _ in range(draw(st.integers(1, 4))):
        if draw(st.booleans()):
            out.append(draw(st.binary(max_size=256)))
            continue
        data = bytearray(TEMPLATE)
        for _ in range(draw(st.integers(0, 4))):
            at = draw(st.integers(0, len(data)))
            action = draw(st.sampled_from(["flip", "cut", "insert"]))
            if action == "flip" and at < len(data):
                data[at] = draw(st.integers(0, 255))
            elif action == "cut":
                del data[at : at + draw(st.integers(1, 16))]
            else:
                data[at:at] = draw(st.binary(min_size=1, max_size=16))
        out.append(bytes(data))
    return out


def _mcap(path: Path, definition: str, messages: list[bytes], encoding: str) -> None:
    from mcap.writer import Writer

    with path.open("wb") as handle:
        writer = Writer(handle)
        writer.start()
        fmt = "ros2msg" if encoding == "cdr" else "ros1msg"
        schema = writer.register_schema("sensor_msgs/msg/JointState", fmt, definition.encode())
        for topic in ("/joint_states", "/motor_states"):
            channel = writer.register_channel(topic, encoding, schema)
            for i, data in enumerate(messages):
                writer.add_message(channel, 1_000_000 * (i + 1), data, 1_000_000 * (i + 1))
        writer.finish()


def _robots(folder: Path, field: str) -> tuple[Path, Path]:
    plain = folder / "robot.toml"
    plain.write_text(ROBOT)
    signals = folder / "signals.toml"
    signals.write_text(ROBOT + f'[signals]\nlink_angle = {{ topic = "/joint_states", field = '
                       f'"{field}" }}\nmotor_angle = {{ topic = "/motor_states", field = '
                       f'"{field}" }}\n')  # fmt: skip
    return plain, signals


def _every_command(log: Path, plain: Path, signals: Path) -> None:
    for args in (["identify", str(log), "--robot", str(plain), "-q"],
                 ["identify", str(log), "--robot", str(signals), "-q"],
                 ["inspect", str(log), "--robot", str(signals)],
                 ["robot", "init", "--log", str(log)]):  # fmt: skip
        documented(args)


@pytest.fixture(scope="module", autouse=True)
def _imported() -> None:
    """Every library the commands import lazily, imported once before the first example
    (the deadline bounds an example, not the interpreter's first import of SciPy)."""
    with tempfile.TemporaryDirectory() as folder:
        log = Path(folder) / "log.mcap"
        _mcap(log, "\n".join(STANDARD_FIELDS) + "\n" + HEADER_TYPES, [TEMPLATE] * 3, "cdr")
        plain, signals = _robots(Path(folder), "position")
        _every_command(log, plain, signals)
        runner.invoke(app, ["inspect", str(_bag_folder(Path(folder)))])


@examples(30)
@given(definitions(), payloads(), st.sampled_from(["cdr", "ros1"]),
       st.sampled_from(["position", "f0", "f1", "f0.f0"]))  # fmt: skip
def test_definitions_and_payloads_in_mcap(definition: str, messages: list[bytes],
                                          encoding: str, field: str) -> None:  # fmt: skip
    with tempfile.TemporaryDirectory() as folder:
        log = Path(folder) / "log.mcap"
        _mcap(log, definition, messages, encoding)
        _every_command(log, *_robots(Path(folder), field))


@examples(15)
@given(definitions(), payloads())
def test_definitions_and_payloads_in_ros1_bags(definition: str, messages: list[bytes]) -> None:
    from rosbags.rosbag1 import Writer

    with tempfile.TemporaryDirectory() as folder:
        log = Path(folder) / "log.bag"
        with Writer(log) as writer:
            for topic in ("/joint_states", "/motor_states"):
                conn = writer.add_connection(topic, "sensor_msgs/msg/JointState",
                                             msgdef=definition, md5sum="0" * 32)  # fmt: skip
                for i, data in enumerate(messages):
                    writer.write(conn, 1_000_000 * (i + 1), data)
        _every_command(log, *_robots(Path(folder), "position"))


# --- rosbag2 metadata


yaml_scalars = st.one_of(st.none(), st.booleans(), st.integers(), st.floats(),
                         st.text(max_size=20))  # fmt: skip
yaml_values = st.recursive(
    yaml_scalars,
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=12), inner,
                                                                max_size=4),
    max_leaves=12,
)  # fmt: skip


@st.composite
def metadata_texts(draw: st.DrawFn) -> str:
    """metadata.yaml: the real keys with odd values, or odd YAML (anchors, tags, junk)."""
    import yaml

    choice = draw(st.integers(0, 2))
    if choice == 0:
        info = {"version": draw(yaml_values), "storage_identifier": draw(yaml_values),
                "relative_file_paths": draw(st.one_of(yaml_values, st.lists(
                    st.sampled_from(["bag_0.db3", "../x.db3", "/etc/passwd", "", "a/b.mcap"])))),
                "compression_format": draw(st.sampled_from(["", "zstd", None])),
                "topics_with_message_count": draw(yaml_values)}  # fmt: skip
        return str(yaml.safe_dump({"rosbag2_bagfile_information": info}))
    if choice == 1:
        return draw(st.text(max_size=400))
    anchors = "a: &a [" + ", ".join(["x"] * draw(st.integers(1, 9))) + "]\n"
    anchors += "".join(f"l{i}: &l{i} [*a, *a, *a]\n" for i in range(draw(st.integers(0, 6))))
    tags = ["", "!!python/object:os.system {}\n", "x: !!binary AA\n"]
    return anchors + draw(st.sampled_from(tags))


def _bag_folder(folder: Path) -> Path:
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_typestore

    bag = folder / "bag"
    store = get_typestore(Stores.ROS2_HUMBLE)
    with Writer(bag, version=8) as writer:
        conn = writer.add_connection("/joint_states", "sensor_msgs/msg/JointState",
                                     typestore=store)  # fmt: skip
        writer.write(conn, 1_000_000, TEMPLATE)
    return bag


@examples(30)
@given(metadata_texts())
def test_rosbag2_metadata(text: str) -> None:
    with tempfile.TemporaryDirectory() as folder:
        bag = _bag_folder(Path(folder))
        (bag / "metadata.yaml").write_text(text)
        documented(["inspect", str(bag)])
        documented(["identify", str(bag), "-q"])


# --- robot files


toml_values = st.recursive(
    st.one_of(st.booleans(), st.integers(), st.floats(), st.text(max_size=12)),
    lambda inner: st.lists(inner, max_size=3),
    max_leaves=6,
)
KEYS = ["rotor_inertia", "motor_name", "gear_ratio", "motor_sign", "torque_constant", "x"]


@st.composite
def robot_files(draw: st.DrawFn) -> str:
    import json

    def value(v: Any) -> str:
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, float):
            return {"nan": "nan", "inf": "inf", "-inf": "-inf"}.get(str(v), repr(v))
        if isinstance(v, list):
            return "[" + ", ".join(value(i) for i in v) + "]"
        return json.dumps(v) if isinstance(v, str) else str(v)

    lines = [f"name = {value(draw(toml_values))}"] if draw(st.booleans()) else []
    for key in ("urdf", "gravity", "epsilon_s", "spring"):
        if draw(st.booleans()):
            lines.append(f"{key} = {value(draw(toml_values))}")
    for section in ("signals", "topics", "observer"):
        if draw(st.booleans()):
            lines.append(f"[{section}]")
            lines += [f"{k} = {value(draw(toml_values))}" for k in
                      draw(st.lists(st.sampled_from(["link", "motor", "link_angle", "epsilon_s"]),
                                    max_size=3, unique=True))]  # fmt: skip
    for joint in draw(st.lists(st.text(min_size=1, max_size=8), max_size=3, unique=True)):
        lines.append(f"[joints.{json.dumps(joint)}]")
        lines += [
            f"{k} = {value(draw(toml_values))}"
            for k in draw(st.lists(st.sampled_from(KEYS), max_size=3, unique=True))
        ]
    if draw(st.booleans()):
        lines.append(draw(st.text(max_size=40)))  # junk
    return "\n".join(lines) + "\n"


@examples(200)
@given(robot_files())
def test_robot_files(text: str) -> None:
    from hgcli.errors import RobotFileError
    from hgcli.robot.file import load_robot

    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "robot.toml"
        path.write_text(text)
        problem = ""
        with bounded():
            try:
                load_robot(path)
            except RobotFileError as err:
                problem = err.message
        assert "\n" not in problem
        assert len(problem) < 2000


# --- URDFs


@st.composite
def urdfs(draw: st.DrawFn) -> str:
    """Small URDF trees with odd structure: missing or repeated names, unknown parents,
    cycles, odd joint types, axes, limits and mesh filenames."""
    links = draw(st.lists(st.sampled_from(["a", "b", "c", "d", ""]), min_size=0, max_size=5))
    meshes = ["meshes/x.stl", "/etc/passwd", "../../x.stl", "package://p/x.stl", "http://h/x",
              "file:///dev/zero", ""]  # fmt: skip
    parts = []
    for name in links:
        visual = ""
        if draw(st.booleans()):
            visual = (f'<visual><geometry><mesh filename="{draw(st.sampled_from(meshes))}"/>'
                      "</geometry></visual>")  # fmt: skip
        parts.append(f'<link name="{name}">{visual}</link>')
    numbers = st.sampled_from(["0", "1", "-1", "nan", "inf", "1e308", "x", "0 0", "0 0 1"])
    for _ in range(draw(st.integers(0, 5))):
        kind = draw(st.sampled_from(["revolute", "continuous", "prismatic", "fixed", "floating",
                                     "planar", "bogus"]))  # fmt: skip
        parent, child = draw(st.sampled_from(links or ["a"])), draw(st.sampled_from(links or ["b"]))
        parts.append(
            f'<joint name="j{draw(st.integers(0, 2))}" type="{kind}"><parent link="{parent}"/>'
            f'<child link="{child}"/><axis xyz="{draw(numbers)}"/>'
            f'<limit effort="{draw(numbers)}" velocity="1" lower="-1" upper="1"/></joint>'
        )
    return f'<robot name="fuzz">{"".join(parts)}</robot>'


@examples(150)
@given(urdfs())
def test_urdfs(text: str) -> None:
    """The URDF checks, the draft, the mesh vetting and pinocchio's model of the joints
    the draft finds: each fails with an hgobs error, never otherwise."""
    from hgcli.errors import HgobsError
    from hgcli.model.dynamics import load_link_dynamics
    from hgcli.review.meshes import vet
    from hgcli.robot.urdf import movable_joints

    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "robot.urdf"
        path.write_text(text)
        (Path(folder) / "meshes").mkdir()
        (Path(folder) / "meshes" / "x.stl").write_bytes(b"solid x\nendsolid\n")
        steps: list[Callable[[], object]] = [lambda: movable_joints(path), lambda: vet(path)]
        with bounded():
            for step in steps:
                with suppress(HgobsError):
                    step()
            try:
                _, joints = movable_joints(path)
                if joints:
                    load_link_dynamics(path, tuple(dict.fromkeys(joints)))
            except HgobsError:
                pass
