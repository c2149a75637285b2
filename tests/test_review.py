"""Rerun recordings of a fit, checked with rerun's own tools: ``rerun rrd verify`` and its
chunk API reading the file back."""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
import rerun as rr
from typer.testing import CliRunner

from hgcli.cli.app import app
from hgcli.logs.reader import read_joint_states
from hgcli.signals import TopicSamples
from hgcli.sim.writers import write_log

runner = CliRunner()
JOINTS = ("joint1", "joint2")


def _record(log: Path, robot: Path, out: Path, *extra: str) -> None:
    result = runner.invoke(
        app, ["identify", str(log), "--robot", str(robot), "--rrd", str(out), "-q", *extra]
    )
    assert result.exit_code == 0, result.stderr


def _chunks(path: Path) -> dict[str, list[pa.RecordBatch]]:
    by_entity: dict[str, list[pa.RecordBatch]] = {}
    for chunk in rr.chunk.RrdReader(path).store().stream().to_chunks():
        by_entity.setdefault(chunk.entity_path, []).append(chunk.to_record_batch())
    return by_entity


def _timed(batches: list[pa.RecordBatch], column: str) -> tuple[np.ndarray, list]:  # type: ignore[type-arg]
    """Stamps [ns] and values of ``column`` over the chunks that carry the ``stamp`` index."""
    stamps, values = [], []
    for batch in batches:
        if "stamp" in batch.schema.names and column in batch.schema.names:
            stamps.append(batch.column("stamp").cast(pa.int64()).to_numpy())
            values += batch.column(column).to_pylist()
    return np.concatenate(stamps) if stamps else np.array([], np.int64), values


@pytest.fixture(scope="module")
def recording(planar2_files, tmp_path_factory: pytest.TempPathFactory) -> Path:  # type: ignore[no-untyped-def]
    out = tmp_path_factory.mktemp("rrd") / "fit.rrd"
    _record(planar2_files.log, planar2_files.robot, out)
    return out


def test_rerun_verifies_the_recording(recording: Path) -> None:
    rerun_cli = shutil.which("rerun")
    assert rerun_cli is not None, "the rerun-sdk wheel installs the rerun CLI"
    proc = subprocess.run([rerun_cli, "rrd", "verify", str(recording)], capture_output=True,
                          text=True, check=False)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "verified without error" in proc.stderr + proc.stdout


def test_series_cover_every_sample_with_the_logs_exact_stamps(
    recording: Path, planar2_files
) -> None:  # type: ignore[no-untyped-def]
    stamps = (
        read_joint_states(planar2_files.log, ["/motor_states"]).topics["/motor_states"].stamps_ns
    )
    chunks = _chunks(recording)
    for joint in JOINTS:
        for entity, width in (("angle_rad", 2), ("deflection_rad", 1), ("velocity_rad_per_s", 2),
                              ("acceleration_rad_per_s2", 2), ("torque_nm", 3),
                              ("stiffness_nm_per_rad", 1)):  # fmt: skip
            got, values = _timed(chunks[f"/joints/{joint}/{entity}"], "Scalars:scalars")
            assert np.array_equal(got, stamps), entity  # integer ns, no float round-off
            assert len(values) == stamps.size
            assert all(len(v) == width for v in values[:10])
        _band, values = _timed(
            chunks[f"/joints/{joint}/stiffness_band_nm_per_rad"], "Scalars:scalars"
        )
        estimate, low, high = values[0]
        assert low < estimate < high
        _, paper = _timed(
            chunks[f"/joints/{joint}/stiffness_paper_band_nm_per_rad"], "Scalars:scalars"
        )
        assert paper[0][1] < paper[0][0] < paper[0][2]


def test_recorded_torque_is_the_logged_torque_and_the_model_fits_it(
    recording: Path, planar2_files
) -> None:  # type: ignore[no-untyped-def]
    motor = read_joint_states(planar2_files.log, ["/motor_states"]).topics["/motor_states"]
    chunks = _chunks(recording)
    for joint in JOINTS:
        _, values = _timed(chunks[f"/joints/{joint}/torque_nm"], "Scalars:scalars")
        measured, predicted, residual = (np.array([v[k] for v in values]) for k in range(3))
        assert np.array_equal(measured, motor.effort[:, motor.names.index(joint)])
        assert np.allclose(residual, measured - predicted)
        inner = slice(500, -500)  # away from the observer's start-up transients
        assert np.std(residual[inner]) < 0.05 * np.std(measured[inner])


def test_properties_summary_blueprint_and_id(
    recording: Path, planar2_files, tmp_path: Path
) -> None:  # type: ignore[no-untyped-def]
    from hgcli import __version__

    reader = rr.chunk.RrdReader(recording)
    assert reader.blueprints(), "a default blueprint is stored with the recording"
    (store,) = reader.recordings()
    chunks = _chunks(recording)
    (props,) = chunks["/__properties/hgobs"]
    row = {name: props.column(name).to_pylist()[0] for name in props.schema.names}
    assert row["robot"] == ["planar2"]
    assert row["hgobs_version"] == [__version__]
    assert row["method"] == ["joint"]
    assert row["joint"] == list(JOINTS)
    (summary,) = chunks["/summary"]
    text = summary.column("TextDocument:text").to_pylist()[0][0]
    assert "| joint1 |" in text
    # Same log, same recording id; another log, another id.
    again = tmp_path / "again.rrd"
    _record(planar2_files.log, planar2_files.robot, again)
    assert rr.chunk.RrdReader(again).recordings()[0].recording_id == store.recording_id
    topics = read_joint_states(planar2_files.log, ["/joint_states", "/motor_states"]).topics
    link, motor = topics["/joint_states"], topics["/motor_states"]
    other = tmp_path / "other.mcap"
    half = motor.count // 2
    write_log(other, [link, TopicSamples(motor.topic, motor.names, motor.stamps_ns[:half],
                                         motor.position[:half], motor.effort[:half])])  # fmt: skip
    other_rrd = tmp_path / "other.rrd"
    _record(other, planar2_files.robot, other_rrd)
    assert rr.chunk.RrdReader(other_rrd).recordings()[0].recording_id != store.recording_id


def _blueprint_views(path: Path) -> dict[str, tuple[str, str, list[str]]]:
    """The default blueprint stored in the recording: view id -> (name, origin, query)."""
    reader = rr.chunk.RrdReader(path)
    (blueprint,) = reader.blueprints()
    views: dict[str, dict[str, object]] = {}
    for chunk in reader.stream(store=blueprint).to_chunks():
        entity = chunk.entity_path
        if not entity.startswith("/view/"):
            continue
        batch = chunk.to_record_batch()
        view = views.setdefault(entity.split("/")[2], {})
        for column, key in (("ViewBlueprint:display_name", "name"),
                            ("ViewBlueprint:space_origin", "origin"),
                            ("ViewContents:query", "query")):  # fmt: skip
            if column in batch.schema.names:
                view[key] = batch.column(column).to_pylist()[-1]
    return {k: (v["name"][0], v["origin"][0], list(v["query"]))  # type: ignore[index]
            for k, v in views.items()}  # fmt: skip


def _matches(query: list[str], origin: str, entity: str) -> bool:
    """Whether Rerun's entity filter ``query`` (lines "+ path" / "- path", "+" by default;
    ``$origin`` substituted; a trailing ``/**`` takes the subtree, else the exact path;
    nothing else is a wildcard) includes ``entity``: the most specific matching rule wins."""
    best: tuple[int, bool] | None = None
    for line in query:
        line = line.strip()
        include = not line.startswith("-")
        path = line.lstrip("+-").strip().replace("$origin", origin.rstrip("/"))
        path = "/" + path.strip("/") if path.strip("/") else "/"
        if path.endswith("/**"):
            root = path[: -len("/**")] or "/"
            hit = entity == root or entity.startswith(root.rstrip("/") + "/")
            specificity = 2 * root.count("/")
        else:
            hit, specificity = entity == path, 2 * path.count("/") + 1
        if hit and (best is None or specificity >= best[0]):
            best = (specificity, include)
    return best is not None and best[1]


@pytest.mark.parametrize("robot_file", [True, False])
def test_every_view_of_the_default_blueprint_shows_logged_entities(  # type: ignore[no-untyped-def]
    recording: Path, planar2_files, tmp_path: Path, robot_file: bool
) -> None:
    """Each view's contents, evaluated by Rerun's documented filter rules, match an entity
    the recording logs (the stiffness panel's `/joints/*/...` matched none: `*` inside a
    path is not a wildcard). Also on a log without any robot file (no URDF, no J)."""
    if not robot_file:
        alone = tmp_path / "alone"
        alone.mkdir()
        shutil.copy(planar2_files.log, alone / "log.mcap")
        recording = tmp_path / "alone.rrd"
        result = runner.invoke(app, ["identify", str(alone / "log.mcap"), "--rrd",
                                     str(recording), "-q"])  # fmt: skip
        assert result.exit_code == 0, result.stderr
    logged = [e for e in _chunks(recording) if not e.startswith("/__")]
    views = _blueprint_views(recording)
    names = [name for name, _, _ in views.values()]
    # per joint 3 plots and the spring curve; summary, robot
    assert len(views) == 4 * len(JOINTS) + 1 + robot_file
    assert any("stiffness" in n for n in names)
    assert sum("spring torque" in n and "against deflection" in n for n in names) == len(JOINTS)
    assert any("q_e = q − θ − c" in n for n in names)
    for name, origin, query in views.values():
        assert any(_matches(query, origin, e) for e in logged), (name, query)
    # The rules as evaluated here reject what Rerun's do (so a regression shows):
    assert not any(_matches(["/joints/*/stiffness_nm_per_rad"], "/", e) for e in logged)
    assert not _matches(
        ["$origin/**", "- /joints/joint1/**"], "/joints", "/joints/joint1/torque_nm"
    )


def test_the_urdf_robot_is_replayed(recording: Path, planar2_files) -> None:  # type: ignore[no-untyped-def]
    chunks = _chunks(recording)
    link = read_joint_states(planar2_files.log, ["/joint_states"]).topics["/joint_states"]
    geometry = [e for e in chunks if e.startswith("/robot/") and "visual_geometries" in e]
    assert {"link1", "link2"} <= {part for e in geometry for part in e.split("/")}
    for joint in JOINTS:
        batches = chunks[f"/robot/joint_transforms/{joint}"]
        stamps, rotations = _timed(batches, "Transform3D:quaternion")
        assert np.array_equal(stamps, link.stamps_ns)
        # Revolute joint about the URDF axis (0, -1, 0): the rotation angle is the link angle.
        q = np.array(rotations[1000], dtype=float).reshape(-1)
        angle = 2 * np.arctan2(np.linalg.norm(q[:3]), q[3]) * np.sign(-q[1])
        assert angle == pytest.approx(link.position[1000, link.names.index(joint)], abs=1e-6)


def test_gaps_are_marked(planar2_files, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    topics = read_joint_states(planar2_files.log, ["/joint_states", "/motor_states"]).topics
    link, motor = topics["/joint_states"], topics["/motor_states"]
    keep = np.ones(motor.count, dtype=bool)
    keep[2000:2300] = False
    gappy = tmp_path / "gap.mcap"
    write_log(gappy, [link, TopicSamples(motor.topic, motor.names, motor.stamps_ns[keep],
                                         motor.position[keep], motor.effort[keep])])  # fmt: skip
    out = tmp_path / "gap.rrd"
    _record(gappy, planar2_files.robot, out)
    stamps, texts = _timed(_chunks(out)["/events"], "TextLog:text")
    assert stamps.tolist() == [int(motor.stamps_ns[1999])]
    assert "gap of 0.301 s" in texts[0][0]
    events = [(o, q) for n, o, q in _blueprint_views(out).values() if n.startswith("events")]
    assert events == [("/events", ["$origin/**"])]  # a panel only where there are events


def test_spawn_without_a_display_only_says_so(planar2_files, tmp_path: Path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    out = tmp_path / "s.rrd"
    args = ["identify", str(planar2_files.log), "--robot", str(planar2_files.robot),
            "--rrd", str(out), "--spawn", "-q"]  # fmt: skip
    result = runner.invoke(app, args)
    assert result.exit_code == 0
    assert "no display here" in result.stderr
    assert out.is_file()


def test_pointwise_stiffness_from_shared_observer_runs_is_the_same(planar2_files) -> None:  # type: ignore[no-untyped-def]
    """The review reuses the motor and link observer runs (the chain is linear)."""
    from dataclasses import replace

    from hgcli.app.workflow import identify_log
    from hgcli.identify.paper import pointwise_stiffness
    from hgcli.identify.settings import IdentifySettings
    from hgcli.observer.chain import Chain, Realization
    from hgcli.observer.modes import Hold
    from hgcli.robot.file import load_robot

    robot = load_robot(planar2_files.robot)
    report = identify_log(planar2_files.log, robot, IdentifySettings())
    (segment,) = report.segments
    obs = report.result.observer
    gains = IdentifySettings().observer.immersion_gains
    chain = Chain(gains, obs.epsilon_s, obs.sample_step_s, realization=Realization.OBSERVER)
    inertia = np.array(robot.rotor_inertia, dtype=float)
    direct, q_direct = pointwise_stiffness(segment, inertia, chain, Hold.ZOH)
    observer = replace(chain, hold=Hold.FOH)
    motor, link = observer(segment.motor_rad), observer(segment.link_rad)
    shared, q_shared = pointwise_stiffness(segment, inertia, chain, Hold.ZOH, motor, link)
    assert np.allclose(q_shared, q_direct, rtol=0, atol=1e-12)
    informative = np.abs(q_direct) > 1e-3
    assert np.allclose(shared[informative], direct[informative], rtol=1e-6)


def test_rerun_says_nothing_raw_and_a_missing_mesh_is_one_warning(
    planar2_files, tmp_path: Path
) -> None:  # type: ignore[no-untyped-def]
    """A URDF whose meshes are package:// URIs nobody resolves: Rerun's own coloured
    `WARN re_importer...` line is held back, hgobs says which link lacks which mesh."""
    import re
    import subprocess
    import sys

    urdf = (planar2_files.robot.parent / "planar2.urdf").read_text()
    mesh = '<geometry><mesh filename="package://arm_description/meshes/link.stl"/></geometry>'
    urdf = re.sub(r"<geometry>.*?</geometry>", mesh, urdf, count=1, flags=re.S)
    (tmp_path / "planar2.urdf").write_text(urdf)
    (tmp_path / "robot.toml").write_text(planar2_files.robot.read_text())
    env = {k: v for k, v in os.environ.items()
           if k not in ("RUST_LOG", "ROS_PACKAGE_PATH", "AMENT_PREFIX_PATH")}  # fmt: skip
    done = subprocess.run([sys.executable, "-m", "hgcli", "identify", str(planar2_files.log),
                           "--robot", str(tmp_path / "robot.toml"), "--rrd",
                           str(tmp_path / "f.rrd"), "-q"], capture_output=True, text=True,
                          env=env, timeout=300)  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "re_importer" not in done.stderr
    assert "\x1b[" not in done.stderr
    (line,) = done.stderr.splitlines()
    assert line.startswith(f"hgobs: warning: {tmp_path / 'planar2.urdf'}: the recording shows link")
    assert "without its mesh package://arm_description/meshes/link.stl" in line


@pytest.fixture(scope="module")
def long_log(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, dict[str, int]]:
    """A noisy 1-link 20-s log (over the length a recording keeps whole) with a 0.3-s gap
    and one torque sample 30 N·m off: (log, robot file, the stamps [ns] of both)."""
    from hgcli.sim.output import write_simulation

    from .conftest import arm_config

    out = tmp_path_factory.mktemp("long")
    files = write_simulation(out, arm_config(1, noisy=True, duration_s=20.0), seed=5, name="one")
    topics = read_joint_states(files.log, ["/joint_states", "/motor_states"]).topics
    link, motor = topics["/joint_states"], topics["/motor_states"]
    keep = np.ones(motor.count, dtype=bool)
    keep[12_000:12_300] = False
    effort = motor.effort.copy()
    effort[6_000, 0] += 30.0
    log = out / "edited.mcap"
    write_log(log, [link, TopicSamples(motor.topic, motor.names, motor.stamps_ns[keep],
                                       motor.position[keep], effort[keep])])  # fmt: skip
    marks = {"gap": int(motor.stamps_ns[11_999]), "spike": int(motor.stamps_ns[6_000])}
    return log, files.robot, marks


def test_a_long_log_keeps_its_envelope_and_every_sample_where_it_matters(
    long_log: tuple[Path, Path, dict[str, int]], tmp_path: Path
) -> None:
    """By default each series keeps its min/max envelope (its extremes among them) and
    every sample within 0.5 s of the gap and 0.1 s of the torque spike; --rrd-full keeps
    every sample. Both verify with rerun's own tool."""
    log, robot, marks = long_log
    decimated, full = tmp_path / "default.rrd", tmp_path / "full.rrd"
    _record(log, robot, decimated)
    _record(log, robot, full, "--rrd-full")
    rerun_cli = shutil.which("rerun")
    assert rerun_cli is not None
    for recording in (decimated, full):
        proc = subprocess.run([rerun_cli, "rrd", "verify", str(recording)], capture_output=True,
                              text=True, check=False)  # fmt: skip
        assert proc.returncode == 0, proc.stderr
    assert decimated.stat().st_size < 0.5 * full.stat().st_size
    few, every = _chunks(decimated), _chunks(full)
    for entity in ("angle_rad", "deflection_rad", "velocity_rad_per_s",
                   "acceleration_rad_per_s2", "torque_nm", "stiffness_nm_per_rad"):  # fmt: skip
        path = f"/joints/joint1/{entity}"
        kept, values = _timed(few[path], "Scalars:scalars")
        all_stamps, all_values = _timed(every[path], "Scalars:scalars")
        assert kept.size < all_stamps.size, entity  # (5 samples a bin here: few left out)
        assert np.all(np.isin(kept, all_stamps)), entity  # the log's own stamps
        got, truth = np.array(values, dtype=float), np.array(all_values, dtype=float)
        assert np.array_equal(np.nanmax(got, axis=0), np.nanmax(truth, axis=0)), entity
        assert np.array_equal(np.nanmin(got, axis=0), np.nanmin(truth, axis=0)), entity
        for at, window in ((marks["gap"], 0.5e9), (marks["spike"], 0.1e9)):
            close = all_stamps[np.abs(all_stamps - at) <= window]
            assert close.size > 50, (entity, at)
            assert np.all(np.isin(close, kept)), (entity, at)
    (props,) = few["/__properties/hgobs"]
    assert "min/max envelope" in props.column("series_samples").to_pylist()[0][0]
    (props,) = every["/__properties/hgobs"]
    assert props.column("series_samples").to_pylist()[0] == ["every sample"]


def test_rrd_full_needs_rrd(planar2_files) -> None:  # type: ignore[no-untyped-def]
    result = runner.invoke(app, ["identify", str(planar2_files.log), "--robot",
                                 str(planar2_files.robot), "--rrd-full", "-q"])  # fmt: skip
    assert result.exit_code == 2
    assert "--rrd-full needs --rrd PATH" in result.stderr
