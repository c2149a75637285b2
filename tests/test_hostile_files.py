"""Hostile files stay bounded, and an output path is written the way the shell would.

Every file here is crafted by the test with the real libraries (mcap's Writer, rosbags'
bag writers): definitions that include themselves or claim 2^31 elements, payloads
that disagree with their definition, YAML bombs, URDF meshes pointing out of their
folder, outputs onto devices, FIFOs and links.
"""

from __future__ import annotations

import json
import os
import socket
import stat
import subprocess
import sys
import threading
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import tomllib
from typer.testing import CliRunner

from hgcli.cli.app import app
from tests.peak import peak_run

runner = CliRunner()
SEPARATOR = "=" * 80
HEADER_TYPES = f"""
{SEPARATOR}
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
{SEPARATOR}
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
"""
JOINT_STATE = (
    "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\n"
    "float64[] effort\n"
)


def _types(*definitions: tuple[str, str]) -> str:
    return "".join(f"{SEPARATOR}\nMSG: {name}\n{text}" for name, text in definitions)


def _rewrite(
    source: Path,
    target: Path,
    schema: Callable[[str], str] | None = None,
    payload: Callable[[bytes, int, str], bytes] | None = None,
    count: int | None = None,
) -> Path:
    """``source`` (an MCAP) again with each schema's text and each payload (its index in
    the channel, the topic) edited; the first ``count`` messages of each channel."""
    from mcap.reader import make_reader
    from mcap.writer import Writer

    with source.open("rb") as inp, target.open("wb") as out:
        writer = Writer(out)
        writer.start()
        schemas: dict[int, int] = {}
        channels: dict[int, int] = {}
        written: dict[int, int] = {}
        for sch, channel, message in make_reader(inp).iter_messages():
            if sch.id not in schemas:
                text = sch.data.decode()
                text = text if schema is None else schema(text)
                schemas[sch.id] = writer.register_schema(sch.name, sch.encoding, text.encode())
            if channel.id not in channels:
                channels[channel.id] = writer.register_channel(
                    channel.topic, channel.message_encoding, schemas[sch.id]
                )
            n = written.get(channel.id, 0)
            if count is not None and n >= count:
                continue
            written[channel.id] = n + 1
            data = message.data if payload is None else payload(message.data, n, channel.topic)
            writer.add_message(channels[channel.id], message.log_time, data, message.publish_time)
        writer.finish()
    return target


def _one_line(result, code: int) -> str:  # type: ignore[no-untyped-def]
    assert result.exit_code == code, (result.exit_code, result.stderr[-2000:])
    assert "Traceback" not in result.stderr + result.stdout
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr[-2000:]
    return str(lines[0])


def _identify(log: Path, robot: Path, *extra: str):  # type: ignore[no-untyped-def]
    return runner.invoke(app, ["identify", str(log), "--robot", str(robot), "-q", *extra])


# --- 1. outputs: devices, FIFOs, stdout and links are written the way the shell would


def test_devices_and_stdout_are_written_not_replaced(planar2_files, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    before = os.stat("/dev/null")
    result = _identify(planar2_files.log, planar2_files.robot, "--out", "/dev/null",
                       "--csv", "/dev/null")  # fmt: skip
    assert result.exit_code == 0, result.stderr
    after = os.stat("/dev/null")
    assert stat.S_ISCHR(after.st_mode)
    assert (after.st_ino, after.st_rdev) == (before.st_ino, before.st_rdev)
    piped = runner.invoke(app, ["identify", str(planar2_files.log), "--robot",
                                str(planar2_files.robot), "--out", "-"])  # fmt: skip
    assert piped.exit_code == 0, piped.stderr
    document = json.loads(piped.stdout)  # standard output holds the JSON alone
    assert [j["name"] for j in document["joints"]] == ["joint1", "joint2"]
    assert "joint stiffness" in piped.stderr  # the table went to stderr
    assert "wrote" not in piped.stderr


def test_a_fifo_is_written_into_and_stays_a_fifo(planar2_files, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    fifo = tmp_path / "out.csv"
    os.mkfifo(fifo)
    received: list[bytes] = []
    reader = threading.Thread(target=lambda: received.append(fifo.read_bytes()))
    reader.start()
    result = _identify(planar2_files.log, planar2_files.robot, "--csv", str(fifo))
    reader.join(timeout=60)
    assert result.exit_code == 0, result.stderr
    assert stat.S_ISFIFO(os.stat(fifo).st_mode)
    assert received
    assert received[0].startswith(b"joint,")
    assert not [p for p in tmp_path.iterdir() if p.name != "out.csv"]


def test_a_symlink_is_followed_and_a_loop_or_socket_refused(planar2_files, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    real = tmp_path / "real.json"
    real.write_text("{}")
    link = tmp_path / "link.json"
    link.symlink_to(real.name)
    result = _identify(planar2_files.log, planar2_files.robot, "--out", str(link))
    assert result.exit_code == 0, result.stderr
    assert link.is_symlink()
    assert os.readlink(link) == real.name
    assert json.loads(real.read_text())["robot"] == "planar2"
    (tmp_path / "a").symlink_to("b")
    (tmp_path / "b").symlink_to("a")
    line = _one_line(_identify(planar2_files.log, planar2_files.robot, "--rrd",
                               str(tmp_path / "a")), 2)  # fmt: skip
    assert line == f"hgobs: error: {tmp_path / 'a'}: --rrd is a symbolic link loop"
    server = socket.socket(socket.AF_UNIX)
    server.bind(str(tmp_path / "sock"))
    try:
        line = _one_line(_identify(planar2_files.log, planar2_files.robot, "--out",
                                   str(tmp_path / "sock")), 2)  # fmt: skip
    finally:
        server.close()
    assert "is a socket or special file; outputs are files, FIFOs or character devices" in line


def test_temporaries_of_a_killed_run_are_swept(planar2_files, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """A kill -9 leaves `.r.json.<host>-<pid>-*.tmp`; the next write of r.json removes
    it (its process is gone), never one of a live process."""
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    host = socket.gethostname()
    stale = tmp_path / f".r.json.{host}-{dead.pid}-abc.tmp"
    live = tmp_path / f".r.json.{host}-{os.getppid()}-def.tmp"
    stale.write_text("half")
    live.write_text("half")
    result = _identify(planar2_files.log, planar2_files.robot, "--out", str(tmp_path / "r.json"))
    assert result.exit_code == 0, result.stderr
    assert not stale.exists()
    assert live.exists()


def test_a_full_disk_under_the_recording_is_one_line(planar2_files, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """A file-size limit stops Rerun's file writer as a full disk would: one hgobs line,
    none of Rerun's coloured Rust lines, no temporary left."""
    script = (
        "import resource, signal, sys\n"
        "signal.signal(signal.SIGXFSZ, signal.SIG_IGN)\n"
        "resource.setrlimit(resource.RLIMIT_FSIZE, (200000, 200000))\n"
        "from hgcli.cli.app import main\n"
        "sys.argv = ['hgobs'] + sys.argv[1:]\n"
        "main()\n"
    )
    out = tmp_path / "fit.rrd"
    env = {k: v for k, v in os.environ.items() if k != "RUST_LOG"}
    done = subprocess.run([sys.executable, "-c", script, "identify", str(planar2_files.log),
                           "--robot", str(planar2_files.robot), "-q", "--rrd", str(out)],
                          capture_output=True, text=True, env=env, timeout=300)  # fmt: skip
    assert done.returncode == 1, done.stderr
    (line,) = done.stderr.strip().splitlines()
    assert line.startswith(f"hgobs: error: {out}: cannot be written: Rerun's file writer stopped")
    assert not list(tmp_path.iterdir())


# --- 2. a URDF's meshes: only its own folder's (or a package's) regular, bounded files


def test_meshes_outside_the_urdf_folder_are_left_out(planar2_files, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]

    import rerun as rr

    secret = tmp_path / "secret" / "shadow"
    secret.parent.mkdir()
    secret.write_bytes(b"solid SECRET-MARKER\nendsolid\n")
    robot_dir = tmp_path / "robot" / "urdf"
    (robot_dir / "meshes").mkdir(parents=True)
    kept = robot_dir / "meshes" / "kept.stl"
    kept.write_bytes(b"solid KEPT-MARKER\nendsolid\n")
    (robot_dir / "meshes" / "link.stl").symlink_to(secret)
    os.mkfifo(robot_dir / "meshes" / "fifo.stl")
    with (robot_dir / "meshes" / "huge.stl").open("wb") as huge:
        huge.truncate(3 << 30)  # sparse: 3 GB claimed, nothing stored
    meshes = {
        "file://" + str(secret): "outside the URDF's folder and the package paths",
        "../../secret/shadow": "outside the URDF's folder and the package paths",
        "meshes/link.stl": "outside the URDF's folder and the package paths",
        "meshes/fifo.stl": "not a regular file",
        "meshes/huge.stl": "3072 MiB, over the limit of 64 MiB",
        "https://example.invalid/m.stl": "hgobs reads meshes from files, not from other URIs",
        "meshes/kept.stl": "",
    }
    visuals = "".join(f'<visual><geometry><mesh filename="{m}"/></geometry></visual>'
                      for m in meshes)  # fmt: skip
    urdf = planar2_files.urdf.read_text()
    urdf = urdf.replace("<visual>", visuals + "<visual>", 1)  # link1's, beside its own
    (robot_dir / "planar2.urdf").write_text(urdf)
    text = planar2_files.robot.read_text()
    (robot_dir / "robot.toml").write_text(text)
    out = tmp_path / "fit.rrd"
    done = subprocess.run([sys.executable, "-m", "hgcli", "identify", str(planar2_files.log),
                           "--robot", str(robot_dir / "robot.toml"), "-q", "--rrd", str(out)],
                          capture_output=True, text=True, timeout=300)  # fmt: skip
    assert done.returncode == 0, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == len(meshes) - 1, done.stderr
    for line, (mesh, why) in zip(lines, list(meshes.items())[:-1], strict=True):
        assert f"the recording shows link link1 without its mesh {mesh} ({why})" in line
    blobs = b""
    for chunk in rr.chunk.RrdReader(out).store().stream().to_chunks():
        batch = chunk.to_record_batch()
        for name in batch.schema.names:
            if "blob" in name.lower():
                for value in batch.column(name).to_pylist():
                    blobs += bytes(np.asarray(value, dtype=np.uint8).reshape(-1))
    assert b"KEPT-MARKER" in blobs  # a mesh inside the folder is embedded
    assert b"SECRET-MARKER" not in blobs


# --- 3-5. message definitions and payloads


def _small_log(planar2_files, tmp_path: Path, name: str, definition: str) -> Path:  # type: ignore[no-untyped-def]
    """The fixture's first 50 JointState messages under another stored definition."""
    return _rewrite(planar2_files.log, tmp_path / name, schema=lambda _: definition, count=50)


RECURSIVE = {
    "self": (JOINT_STATE + "pkg/A a\n" + HEADER_TYPES + _types(("pkg/A", "pkg/A inner\n")),
             "type pkg/msg/A includes itself (pkg/msg/A → pkg/msg/A)"),
    "pair": (JOINT_STATE + "pkg/A a\n" + HEADER_TYPES
             + _types(("pkg/A", "pkg/B b\n"), ("pkg/B", "pkg/A a\n")),
             "type pkg/msg/A includes itself (pkg/msg/A → pkg/msg/B → pkg/msg/A)"),
    "chain500": (JOINT_STATE + "pkg/C0 c\n" + HEADER_TYPES
                 + _types(*((f"pkg/C{i}", f"pkg/C{i + 1} next\n") for i in range(500)),
                          ("pkg/C500", "int8 x\n")),
                 "nests types more than 32 deep"),
    "chain10000": (JOINT_STATE + "pkg/C0 c\n" + HEADER_TYPES
                   + _types(*((f"pkg/C{i}", f"pkg/C{i + 1} next\n") for i in range(10_000)),
                            ("pkg/C10000", "int8 x\n")),
                   # its text (1.1 MiB) is refused before rosbags' parser spends seconds on it
                   "stored definition of sensor_msgs/msg/JointState is 1.1 MiB; over 1 MiB is"
                   " refused"),
    "empty-array": (JOINT_STATE + "pkg/E[2147483647] big\n" + HEADER_TYPES
                    + _types(("pkg/E", "")),
                    "field big of sensor_msgs/msg/JointState is a fixed array of 2147483647"
                    " pkg/msg/E; more than 1024 are refused"),
}  # fmt: skip


@pytest.mark.parametrize("case", sorted(RECURSIVE))
def test_recursive_and_unbounded_definitions_are_one_line(planar2_files, tmp_path: Path,  # type: ignore[no-untyped-def]
                                                          case: str) -> None:  # fmt: skip
    definition, problem = RECURSIVE[case]
    log = _small_log(planar2_files, tmp_path, "log.mcap", definition)
    signals = tmp_path / "signals.toml"
    plain = planar2_files.robot.read_text().replace('urdf = "planar2.urdf"\n', "")
    signals.write_text(
        plain + '[signals]\nlink_angle = { topic = "/joint_states", field = '
        '"position" }\nmotor_angle = { topic = "/motor_states", field = "position" }\n'
    )
    for args in (["identify", str(log), "--robot", str(planar2_files.robot), "-q"],
                 ["identify", str(log), "--robot", str(signals), "-q"],
                 ["inspect", str(log), "--robot", str(signals)],
                 ["robot", "init", "--log", str(log)]):  # fmt: skip
        line = _one_line(runner.invoke(app, args), 1)
        assert line.startswith(f"hgobs: error: {log}: topic /joint_states: "), (args, line)
        assert problem in line, (args, line)


def _ros1_bag(path: Path, definition: str, payloads: list[bytes]) -> Path:
    from rosbags.rosbag1 import Writer

    with Writer(path) as writer:
        conn = writer.add_connection("/joint_states", "sensor_msgs/msg/JointState",
                                     msgdef=definition, md5sum="0" * 32)  # fmt: skip
        for i, payload in enumerate(payloads):
            writer.write(conn, 1_000_000 * (i + 1), payload)
    return path


def _rosbag2(folder: Path, definition: str, payloads: list[bytes]) -> Path:
    from rosbags.rosbag2 import Writer

    with Writer(folder, version=8) as writer:
        conn = writer.add_connection("/joint_states", "sensor_msgs/msg/JointState",
                                     msgdef=definition, rihs01="RIHS01_" + "0" * 64)  # fmt: skip
        for i, payload in enumerate(payloads):
            writer.write(conn, 1_000_000 * (i + 1), payload)
    return folder


@pytest.mark.parametrize("container", ["ros1", "rosbag2"])
def test_recursive_definitions_in_bags_are_one_line(tmp_path: Path, container: str) -> None:
    definition, problem = RECURSIVE["pair"]
    payloads = [bytes(64)] * 3
    if container == "ros1":
        log = _ros1_bag(tmp_path / "log.bag", definition, payloads)
    else:
        log = _rosbag2(tmp_path / "bag", definition, payloads)
    for args in (["identify", str(log), "-q"], ["robot", "init", "--log", str(log)]):
        line = _one_line(runner.invoke(app, args), 1)
        assert problem in line, (args, line)


def test_tiny_hostile_files_cost_little_memory(planar2_files, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """2^31 elements of an empty type, in MCAP and a ROS 1 bag, and a 1.5 KB YAML bomb in
    a rosbag2 metadata.yaml: each under 300 MB and a few seconds, one line."""
    definition = RECURSIVE["empty-array"][0]
    mcap = _small_log(planar2_files, tmp_path, "empty.mcap", definition)
    bag = _ros1_bag(tmp_path / "empty.bag", definition, [bytes(64)] * 3)
    folder = _rosbag2(tmp_path / "bomb", JOINT_STATE + HEADER_TYPES, [bytes(64)] * 3)
    levels = ["a: &a [x, x, x, x, x, x, x, x, x, x]"]
    levels += [f"{c}: &{c} [{', '.join(['*' + chr(ord(c) - 1)] * 10)}]" for c in "bcdefghi"]
    meta = folder / "metadata.yaml"
    meta.write_text(meta.read_text() + "\n".join(levels) + "\n")
    assert meta.stat().st_size < 4000
    robot = str(planar2_files.robot)
    runs = [["identify", str(mcap), "--robot", robot], ["inspect", str(mcap), "--robot", robot],
            ["robot", "init", "--log", str(mcap)], ["identify", str(bag), "--robot", robot],
            ["inspect", str(folder)]]  # fmt: skip
    for args in runs:
        run = peak_run(args)
        exit_code, peak, stderr = run.exit_code, run.peak_bytes, run.output
        assert peak < 300 * 2**20, f"{args}: peak {peak / 2**20:.0f} MiB"
        assert "Traceback" not in stderr
        if args[0] == "inspect" and args[1] == str(folder):
            assert "metadata.yaml is unreadable (ComposerError)" in stderr
        else:  # a ROS 1 empty type is 0 bytes, a ROS 2 one 1 byte (the IDL's dummy member)
            assert exit_code == 1, (args, stderr)
            assert (
                "more than 1024 are refused" in stderr
                or "an array of pkg/msg/E, a type that holds no data" in stderr
            ), stderr


def test_trailing_bytes_are_malformed_messages(planar2_files, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """64 bytes after the last field of every 10th message: those are lost data (exit 3,
    named); after every message, the log has nothing readable (exit 1)."""
    some = _rewrite(planar2_files.log, tmp_path / "some.mcap",
                    payload=lambda d, i, t: d + bytes(64) if i % 10 == 5 else d)  # fmt: skip
    result = _identify(some, planar2_files.robot)
    assert result.exit_code == 3, result.stderr
    assert "600 malformed messages on /joint_states dropped (the first: payload of" in (
        result.stderr)  # fmt: skip
    assert "has 64 bytes after its last field" in result.stderr
    every = _rewrite(planar2_files.log, tmp_path / "every.mcap",
                     payload=lambda d, i, t: d + bytes(64))  # fmt: skip
    line = _one_line(_identify(every, planar2_files.robot), 1)
    assert "no readable messages" in line
    assert "bytes after its last field" in line


@pytest.fixture(scope="module")
def message_layouts(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """2-s simulations logged as a vendor's state message and as DynamicJointState."""
    out = {}
    for layout in ("vendor-state", "dynamic-joint-states"):
        folder = tmp_path_factory.mktemp(layout)
        result = runner.invoke(app, ["simulate", str(folder), "--duration", "2", "--layout",
                                     layout, "--force"])  # fmt: skip
        assert result.exit_code == 0, result.stderr
        out[layout] = folder
    return out


def test_a_fixed_array_shorter_than_the_payload_is_not_read(message_layouts) -> None:  # type: ignore[no-untyped-def]
    """`float64[1] q` over payloads with two link angles: every later field would shift
    (joint2 read from joint1's data); the payload is not consumed exactly, so no number."""
    folder = message_layouts["vendor-state"]
    log = _rewrite(folder / "log.mcap", folder / "short.mcap",
                   schema=lambda t: t.replace("float64[2] q ", "float64[1] q "))  # fmt: skip
    line = _one_line(_identify(log, folder / "robot.toml"), 1)
    assert "malformed messages on /robot_state dropped" in line
    assert "bytes after its last field" in line


def _edit_dynamic(folder: Path, name: str, edit: Callable[[object], None]) -> Path:
    from mcap.reader import make_reader
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    name_ = "control_msgs/msg/DynamicJointState"
    with (folder / "log.mcap").open("rb") as handle:
        schemas = make_reader(handle).get_summary().schemas.values()
        schema = next(s for s in schemas if s.name == name_)
    store = get_typestore(Stores.EMPTY)  # the log's own definition, dependencies included
    store.register(get_types_from_msg(schema.data.decode(), name_))

    def payload(data: bytes, i: int, topic: str) -> bytes:
        if topic != "/dynamic_joint_states":  # the log's other (JointState) topic
            return data
        message = store.deserialize_cdr(data, "control_msgs/msg/DynamicJointState")
        edit(message)
        return bytes(store.serialize_cdr(message, "control_msgs/msg/DynamicJointState"))

    return _rewrite(folder / "log.mcap", folder / name, payload=payload)


def test_dynamic_joint_state_arrays_must_be_parallel(message_layouts) -> None:  # type: ignore[no-untyped-def]
    folder = message_layouts["dynamic-joint-states"]

    def fewer_names(m: object) -> None:
        m.joint_names = m.joint_names[1:]  # type: ignore[attr-defined]

    def more_interfaces(m: object) -> None:
        entry = m.interface_values[0]  # type: ignore[attr-defined]
        entry.interface_names = [*entry.interface_names, "extra"]

    for name, edit, problem in (
        ("names.mcap", fewer_names, "2 joint_names but 3 interface_values entries"),
        ("interfaces.mcap", more_interfaces, "5 interface_names but 4 values"),
    ):
        log = _edit_dynamic(folder, name, edit)
        line = _one_line(_identify(log, folder / "robot.toml"), 1)
        assert "malformed messages on /dynamic_joint_states dropped" in line, line
        assert problem in line, line


# --- 6-7. batch: duplicates once, ids never markup


def test_a_repeated_manifest_row_is_counted_once(planar2_files, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    import csv

    manifest = tmp_path / "manifest.csv"
    rows = [{"log": str(planar2_files.log), "robot_id": "[/]\x1b[2J\u202e",
             "recorded_at": "2026-01-01"}] * 3  # fmt: skip
    with manifest.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    out = tmp_path / "out"
    result = runner.invoke(app, ["batch", "--manifest", str(manifest), "--robot",
                                 str(planar2_files.robot), "--out-dir", str(out),
                                 "--workers", "1"])  # fmt: skip
    assert result.exit_code == 0, result.stderr
    assert "\x1b" not in result.stderr
    assert "\u202e" not in result.stderr
    assert "[/]\\x1b[2J\\u202e" in result.stderr  # shown escaped, not applied as markup
    assert "1 logs: 0 already done, 1 identified now, 0 failed" in result.stderr
    assert "2 manifest rows repeat an earlier row" in result.stderr
    with (out / "fleet.csv").open() as handle:
        assert len(list(csv.DictReader(handle))) == 2  # one log × two joints


# --- 8-11. robot files, URDFs, drafts, error lengths, huge numbers


def test_urdf_keys_naming_what_is_not_a_urdf_are_one_line(planar2_files, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    os.mkfifo(tmp_path / "fifo.urdf")
    (tmp_path / "folder").mkdir()
    (tmp_path / "a.urdf").symlink_to("b.urdf")
    (tmp_path / "b.urdf").symlink_to("a.urdf")
    cases = {"/dev/zero": "is not a regular file (a FIFO or a device), not a URDF",
             "fifo.urdf": "is not a regular file (a FIFO or a device), not a URDF",
             "folder": "is a directory, not a URDF",
             "a.urdf": "is a symbolic link loop"}  # fmt: skip
    for urdf, problem in cases.items():
        robot = tmp_path / "robot.toml"
        robot.write_text(planar2_files.robot.read_text().replace("planar2.urdf", urdf))
        line = _one_line(_identify(planar2_files.log, robot), 1)
        assert line.startswith(f"hgobs: error: {robot}: urdf '{urdf}' {problem}"), line
    loop = tmp_path / "loop.toml"
    loop.symlink_to(loop.name)
    line = _one_line(_identify(planar2_files.log, loop), 1)
    assert line == f"hgobs: error: {loop}: is a symbolic link loop"


def test_a_draft_is_valid_toml_whatever_the_names_and_paths(planar2_files, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    urdf = planar2_files.urdf.read_text()
    urdf = urdf.replace('"joint1"', '"del\x7f\u009b[2J"').replace('"joint2"', '"del\x7f\u009b[2J"')
    path = tmp_path / "odd.urdf"
    path.write_text(urdf)
    log = tmp_path / "a\nname = 'injected'\nb.mcap"
    log.write_bytes(planar2_files.log.read_bytes())
    result = runner.invoke(app, ["robot", "init", "--urdf", str(path), "--log", str(log)])
    assert result.exit_code == 0, result.stderr
    parsed = tomllib.loads(result.stdout)
    assert parsed["name"] == "planar2"  # the path's newline started no line
    assert list(parsed["joints"]) == ["del\x7f\u009b[2J"]  # once, escaped, exact
    assert "\x7f" not in result.stdout
    assert "\u009b" not in result.stdout


def test_error_lines_are_cut_to_a_readable_length(planar2_files, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """A definition that does not parse, quoted by its parser, and one too large to parse."""
    bad = _small_log(planar2_files, tmp_path, "bad.mcap", JOINT_STATE + "%% ^^ !!\n" * 60_000)
    line = _one_line(_identify(bad, planar2_files.robot), 1)
    assert "stored definition of sensor_msgs/msg/JointState does not parse" in line
    assert len(line) < 700
    big = _small_log(planar2_files, tmp_path, "big.mcap", JOINT_STATE + "#" * (2 << 20))
    line = _one_line(_identify(big, planar2_files.robot), 1)
    assert "stored definition of sensor_msgs/msg/JointState is 2.0 MiB; over 1 MiB is refused" in (
        line)  # fmt: skip


def test_huge_values_are_screened_like_infinities(planar2_files, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    import struct

    def huge(data: bytes, i: int, topic: str) -> bytes:
        if topic == "/motor_states" and 2000 <= i < 2003:  # the last 8 bytes: joint2's effort
            return data[:-8] + struct.pack("<d", 1e308)
        return data

    log = _rewrite(planar2_files.log, tmp_path / "huge.mcap", payload=huge)
    result = _identify(log, planar2_files.robot)
    assert result.exit_code == 0, result.stderr
    assert "RuntimeWarning" not in result.stderr
    assert "overflow" not in result.stderr
    assert "dropped 3 samples with NaN/Inf values or magnitudes over 1e+12" in result.stderr


def test_rosbag2_storage_paths_outside_the_folder_are_not_read(tmp_path: Path) -> None:
    sim = runner.invoke(app, ["simulate", str(tmp_path / "s"), "--duration", "2",
                              "--format", "ros2-sqlite3"])  # fmt: skip
    assert sim.exit_code == 0, sim.stderr
    bag = tmp_path / "s" / "log"
    outside = tmp_path / "elsewhere.db3"
    (bag / next(p.name for p in bag.iterdir() if p.suffix == ".db3")).rename(outside)
    meta = bag / "metadata.yaml"
    import yaml

    info = yaml.safe_load(meta.read_text())
    info["rosbag2_bagfile_information"]["relative_file_paths"] = ["../../elsewhere.db3"]
    meta.write_text(yaml.safe_dump(info))
    result = runner.invoke(app, ["inspect", str(bag)])
    assert result.exit_code != 0
    assert "storage files outside the bag folder, not read: " in result.stderr
    assert "elsewhere.db3" in result.stderr


def test_a_log_of_a_hundred_thousand_joints_is_one_short_line(planar2_files,  # type: ignore[no-untyped-def]
                                                              tmp_path: Path) -> None:  # fmt: skip
    """The robot file's joints are not among 100 000 logged ones: the line that lists the
    log's joints is cut, not megabytes long, and comes in seconds (the names' union was a
    list search per name: 40 000 names took 57 s); a draft refuses so many names."""
    from hgcli.signals import TopicSamples
    from hgcli.sim.writers import write_log

    n, count = 100_000, 3
    stamps = 1_700_000_000_000_000_000 + np.arange(count, dtype=np.int64) * 1_000_000
    names = tuple(f"j{i}" for i in range(n))
    topics = [TopicSamples(t, names, stamps, np.zeros((count, n)), np.zeros((count, n)))
              for t in ("/joint_states", "/motor_states")]  # fmt: skip
    log = tmp_path / "wide.mcap"
    write_log(log, topics)
    line = _one_line(_identify(log, planar2_files.robot), 1)
    assert "joint joint1, joint2 of the robot file is not in" in line
    assert "more characters)" in line
    assert len(line) < 700
    drafted = _one_line(runner.invoke(app, ["robot", "init", "--log", str(log)]), 1)
    assert "names 100000 joints; a draft takes at most 512 (a robot has tens)" in drafted
