"""Outputs never touch an input and never crash: checked before the work, one line each."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from hgcli.cli.app import app

runner = CliRunner()


def _identify(files, *options: str):  # type: ignore[no-untyped-def]
    return runner.invoke(app, ["identify", str(files.log), "--robot", str(files.robot), *options])


@pytest.mark.parametrize("option", ["--out", "--csv", "--rrd"])
@pytest.mark.parametrize("which", ["log", "robot", "urdf"])
def test_an_output_onto_an_input_is_refused_before_any_work(planar2_files, option: str,  # type: ignore[no-untyped-def]
                                                            which: str) -> None:  # fmt: skip
    target = {"log": planar2_files.log, "robot": planar2_files.robot,
              "urdf": planar2_files.urdf}[which]  # fmt: skip
    before = target.read_bytes()
    result = _identify(planar2_files, option, str(target))
    assert result.exit_code == 2
    assert f"{target}: {option} would overwrite an input" in result.stderr
    assert "Traceback" not in result.stderr
    assert result.stdout == ""  # refused before the work: nothing identified
    assert target.read_bytes() == before


def test_a_file_of_a_bag_folder_is_an_input(tmp_path: Path) -> None:
    sim = runner.invoke(app, ["simulate", str(tmp_path / "s"), "--duration", "3",
                              "--format", "ros2-sqlite3"])  # fmt: skip
    assert sim.exit_code == 0, sim.stderr
    bag = tmp_path / "s" / "log"
    inside = next(p for p in bag.iterdir() if p.suffix == ".db3")
    before = inside.read_bytes()
    robot = tmp_path / "s" / "robot.toml"
    result = runner.invoke(app, ["identify", str(bag), "--robot", str(robot), "--out", str(inside)])
    assert result.exit_code == 2
    assert "would overwrite an input" in result.stderr
    assert inside.read_bytes() == before


def test_unwritable_output_paths_are_one_line_before_the_work(
    planar2_files, tmp_path: Path
) -> None:  # type: ignore[no-untyped-def]
    a_file = tmp_path / "plain.txt"
    a_file.write_text("x")
    cases = {
        str(tmp_path): "is a directory",
        str(a_file / "r.json"): "is a file, not a folder",
    }
    for target, problem in cases.items():
        result = _identify(planar2_files, "--out", target)
        assert result.exit_code == 2, target
        assert problem in result.stderr
        assert len(result.stderr.strip().splitlines()) == 1
        assert result.stdout == ""
    same = _identify(planar2_files, "--out", str(tmp_path / "r"), "--csv", str(tmp_path / "r"))
    assert same.exit_code == 2
    assert "--csv and --out name the same file" in same.stderr


def test_a_failing_write_is_one_line_after_the_results(planar2_files, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """A file-size limit makes the JSON write fail as a full disk would (EFBIG/ENOSPC)."""
    script = (
        "import resource, signal, sys\n"
        "signal.signal(signal.SIGXFSZ, signal.SIG_IGN)\n"
        "resource.setrlimit(resource.RLIMIT_FSIZE, (512, 512))\n"
        "from hgcli.cli.app import main\n"
        "sys.argv = ['hgobs'] + sys.argv[1:]\n"
        "main()\n"
    )
    out = tmp_path / "result.json"
    done = subprocess.run(
        [sys.executable, "-c", script, "identify", str(planar2_files.log), "--robot",
         str(planar2_files.robot), "--out", str(out)],
        capture_output=True, text=True, check=False,
    )  # fmt: skip
    assert done.returncode == 1, done.stderr
    lines = done.stderr.strip().splitlines()
    assert lines[-1].startswith(f"hgobs: error: {out}: cannot be written: File too large")
    assert "Traceback" not in done.stderr
    assert "joint stiffness" in done.stdout  # the table came first
    assert not out.exists()
    assert not list(tmp_path.glob(".result.json.*"))  # no temporary left behind


def test_simulate_refuses_to_overwrite_a_simulation_without_force(tmp_path: Path) -> None:
    first = runner.invoke(app, ["simulate", str(tmp_path), "--duration", "2",
                                "--format", "ros1-lz4"])  # fmt: skip
    assert first.exit_code == 0, first.stderr
    again = runner.invoke(app, ["simulate", str(tmp_path), "--duration", "2"])
    assert again.exit_code == 2
    assert "already holds a simulation (truth.json, robot.toml, log.bag)" in again.stderr
    forced = runner.invoke(app, ["simulate", str(tmp_path), "--duration", "2", "--force"])
    assert forced.exit_code == 0, forced.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "log.mcap",
        "planar2.urdf",
        "robot.toml",
        "truth.json",
    ]  # no stale log.bag
    a_file = tmp_path / "robot.toml"
    onto_file = runner.invoke(app, ["simulate", str(a_file), "--duration", "2"])
    assert onto_file.exit_code == 2
    assert "is a file, not a folder" in onto_file.stderr


def test_each_output_written_is_said(planar2_files, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    out, csv = tmp_path / "r.json", tmp_path / "r.csv"
    result = _identify(planar2_files, "--out", str(out), "--csv", str(csv))
    assert result.exit_code == 0, result.stderr
    assert f"hgobs: wrote {out}\n" in result.stderr
    assert f"hgobs: wrote {csv}\n" in result.stderr
    assert "hgobs: wrote" not in result.stdout
    quiet = _identify(planar2_files, "--out", str(out), "-q")
    assert "wrote" not in quiet.stderr
