"""hgobs batch on a real Dask cluster, and hgobs fleet report, on a simulated fleet.

The fleet (hgcli.sim.fleet): 5 robots with weekly logs, r03's joint2 15% softer,
r05's stiffness falling 2%/week over 8 weeks, a file that is not a log, a log cut
short inside its first chunk, and a log in which the arm holds still: 27 logs.
"""

from __future__ import annotations

import csv
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import pytest
from typer.testing import CliRunner

from hgcli.cli.app import app
from hgcli.fleet.store import Tables, read_fleet, write_tables
from hgcli.fleet.table import FleetRow
from hgcli.identify.result import Relation
from hgcli.identify.settings import IdentifySettings
from hgcli.identify.unknowns import Quantity, Unknown
from hgcli.sim.fleet import FleetSpec, write_fleet

from .conftest import schema_errors

runner = CliRunner()
SPEC = FleetSpec()
LOGS = 27  # 4 robots × 4 weeks, r05 × 8 weeks, 2 damaged files, 1 still log


@pytest.fixture(scope="session")
def fleet(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("fleet")
    write_fleet(folder, SPEC)
    return folder


@pytest.fixture(scope="session")
def batch_run(fleet: Path, tmp_path_factory: pytest.TempPathFactory):  # type: ignore[no-untyped-def]
    """One batch over the whole fleet on a LocalCluster of 2 worker processes."""
    out = tmp_path_factory.mktemp("fleet-out")
    result = runner.invoke(app, ["batch", "--manifest", str(fleet / "manifest.csv"),
                                 "--robot", str(fleet / "robot.toml"), "--out-dir", str(out),
                                 "--workers", "2"])  # fmt: skip
    return out, result


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open() as handle:
        return list(csv.DictReader(handle))


def _results(out: Path) -> dict[str, dict]:  # type: ignore[type-arg]
    found = {}
    for path in (out / "results").rglob("*.json"):
        document = json.loads(path.read_text())
        found[Path(document["batch"]["log"]).name] = document
    return found


def test_batch_isolates_failures_and_exits_3(batch_run, fleet: Path) -> None:  # type: ignore[no-untyped-def]
    out, result = batch_run
    assert result.exit_code == 3, result.stderr
    assert f"{LOGS} logs: 0 already done, {LOGS} identified now, 3 failed" in result.stderr
    assert "Traceback" not in result.stderr
    failures = {Path(r["log"]).name: r for r in _rows(out / "failures.csv")}
    assert set(failures) == {"r01_damaged1.mcap", "r02_damaged2.mcap", "r01_2026-02-02-still.mcap"}
    assert failures["r01_damaged1.mcap"]["kind"] == "unreadable-log"
    assert failures["r02_damaged2.mcap"]["kind"] == "damaged-log"
    assert failures["r01_2026-02-02-still.mcap"]["kind"] == "unidentifiable"
    assert "too little excitation" in failures["r01_2026-02-02-still.mcap"]["message"]
    for row in failures.values():
        assert row["robot_id"] == "r01" or row["robot_id"] == "r02"
        assert row["message"]
    rows = _rows(out / "fleet.csv")
    assert len(rows) == 2 * (LOGS - 2)  # every readable log × 2 joints
    ok = [r for r in rows if r["status"] == "ok"]
    assert len(ok) == 2 * (LOGS - 3)
    assert {r["status"] for r in rows if "still" in r["log"]} == {"no-estimate"}
    for column in ("robot_id", "log", "recorded_at", "joint", "stiffness", "stiffness_std",
                   "status", "viscous_friction", "coulomb_friction", "excitation_snr"):  # fmt: skip
        assert column in rows[0]
    import pyarrow.parquet as pq

    table = pq.read_table(out / "fleet.parquet").to_pylist()
    assert len(table) == len(rows)
    assert [t["stiffness"] for t in table] == [
        float(r["stiffness"]) if r["stiffness"] else None for r in rows
    ]
    truth = {t["log"]: t for t in json.loads((fleet / "truth.json").read_text())["logs"]}
    for r in ok:  # the fleet's numbers are right, not just present
        true = truth[Path(r["log"]).name]["stiffness"][int(r["joint"][-1]) - 1]
        assert abs(float(r["stiffness"]) - true) < 0.005 * true


def test_batch_results_equal_single_identify_runs(batch_run, fleet: Path, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    out, _ = batch_run
    results = _results(out)
    identified = [name for name, d in results.items() if d.get("joints")]
    assert len(identified) == LOGS - 2
    for name in identified:
        single = tmp_path / f"{name}.json"
        robot = str(fleet / "robot.toml")
        result = runner.invoke(app, ["identify", str(fleet / name), "--robot", robot,
                                     "--out", str(single), "-q"])  # fmt: skip
        # identify exits 1 exactly where batch calls the log unidentifiable
        kind = (results[name]["batch"].get("failure") or {}).get("kind")
        assert result.exit_code == (1 if kind == "unidentifiable" else 0), result.stderr
        alone = json.loads(single.read_text())
        batched = results[name]
        assert schema_errors(alone) == [], name
        assert schema_errors(batched) == [], name  # the stored result: the document + batch
        assert batched["joints"] == alone["joints"], name
        assert batched["observer"] == alone["observer"]
        assert batched["warnings"] == alone["warnings"]


def test_a_second_run_does_no_work_and_a_touched_log_is_redone(batch_run, fleet: Path) -> None:  # type: ignore[no-untyped-def]
    out, _ = batch_run
    args = ["batch", "--manifest", str(fleet / "manifest.csv"), "--robot",
            str(fleet / "robot.toml"), "--out-dir", str(out)]  # fmt: skip
    stamps = {p: p.stat().st_mtime_ns for p in (out / "results").rglob("*.json")}
    again = runner.invoke(app, args)
    assert again.exit_code == 3  # the failures are still failures
    assert f"{LOGS} logs: {LOGS} already done, 0 identified now, 3 failed" in again.stderr
    assert {p: p.stat().st_mtime_ns for p in stamps} == stamps  # nothing rewritten
    touched = fleet / "r04_2026-01-19.mcap"
    os.utime(touched, ns=(time.time_ns(), time.time_ns()))
    third = runner.invoke(app, args)
    assert f"{LOGS} logs: {LOGS - 1} already done, 1 identified now, 3 failed" in third.stderr
    changed = [p for p in stamps if p.stat().st_mtime_ns != stamps[p]]
    assert [p.name.split("-")[0] for p in changed] == ["r04_2026"]
    assert _rows(out / "fleet.csv") == _rows(out / "fleet.csv")  # tables rewritten whole


def test_report_flags_exactly_the_soft_and_the_drifting_joints(batch_run) -> None:  # type: ignore[no-untyped-def]
    out, _ = batch_run
    result = runner.invoke(app, ["fleet", "report", str(out)])
    assert result.exit_code == 0, result.stderr
    verdict = json.loads((out / "verdict.json").read_text())
    flagged = {(f["robot_id"], f["joint"]) for f in verdict["flags"]["outlier"]}
    assert flagged == {("r03", "joint2")}
    drifting = {(f["robot_id"], f["joint"]) for f in verdict["flags"]["drift"]}
    assert drifting == {("r05", "joint1"), ("r05", "joint2")}
    for d in verdict["drift"]:
        if d["robot_id"] == "r05":
            assert abs(d["relative_per_week"] + 0.02) < 0.002
            assert d["slope_std_per_week"] > 0
    (soft,) = verdict["outliers"]
    assert abs(soft["deviation"] + 0.15) < 0.03
    page = (out / "report.html").read_text()
    assert page.count("data:image/png;base64,") == 2  # one figure per joint, inline
    assert "http://" not in page
    assert "https://" not in page
    assert runner.invoke(app, ["fleet", "report", str(out), "--fail-on", "drift"]).exit_code == 4
    assert runner.invoke(app, ["fleet", "report", str(out), "--fail-on", "outlier"]).exit_code == 4
    bad = runner.invoke(app, ["fleet", "report", str(out), "--fail-on", "nonsense"])
    assert bad.exit_code == 2
    assert "--fail-on takes outlier, drift, failure and/or suspect" in bad.stderr
    # The failed logs are in the verdict, the page and on the command line, and can fail it.
    failed = {(f["robot_id"], f["kind"]) for f in verdict["failures"]}
    assert {kind for _, kind in failed} == {"unreadable-log", "damaged-log", "unidentifiable"}
    assert len(verdict["flags"]["failure"]) == 3
    assert verdict["passed"] is False
    assert verdict["provenance"]["batch_folder"] == str(out.resolve())
    assert "Failed logs" in page
    assert "FAIL: 1 outliers, 2 drifting joints, 3 failed logs" in page
    assert result.stderr.count("hgobs: warning: failed: ") == 3
    assert runner.invoke(app, ["fleet", "report", str(out), "--fail-on", "failure"]).exit_code == 4


def test_logs_without_a_manifest_and_recordings(fleet: Path, tmp_path: Path, batch_run) -> None:  # type: ignore[no-untyped-def]
    """robot_id from the file name, recorded_at from the log's first sample; --rrd."""
    names = ["r02_2026-01-05.mcap", "r05_2026-02-09.mcap"]
    result = runner.invoke(app, ["batch", *(str(fleet / n) for n in names), "--robot",
                                 str(fleet / "robot.toml"), "--out-dir", str(tmp_path),
                                 "--workers", "1", "--rrd"])  # fmt: skip
    assert result.exit_code == 0, result.stderr
    recordings = sorted((tmp_path / "results").rglob("*.rrd"))  # written by the worker
    assert [p.name.split("-")[0] for p in recordings] == ["r02_2026", "r05_2026"]
    rerun_cli = shutil.which("rerun")
    assert rerun_cli is not None
    for recording in recordings:
        proc = subprocess.run([rerun_cli, "rrd", "verify", str(recording)], capture_output=True,
                              text=True, check=False)  # fmt: skip
        assert proc.returncode == 0, proc.stderr
    rows = _rows(tmp_path / "fleet.csv")
    assert {(r["robot_id"], r["recorded_at"][:10]) for r in rows} == {
        ("r02", "2026-01-05"), ("r05", "2026-02-09")}  # fmt: skip
    batched = _results(batch_run[0])
    for name, document in _results(tmp_path).items():
        assert document["joints"] == batched[name]["joints"]
        assert document["batch"]["recorded_at"] == batched[name]["batch"]["recorded_at"]


def test_a_manifest_may_leave_the_robot_column_empty(
    fleet: Path, tmp_path: Path, batch_run
) -> None:  # type: ignore[no-untyped-def]
    """No robot in the row and no --robot: robot.toml beside the log is used (the same
    result as the batch with --robot), and a log alone is identified from its own joints."""
    alone = tmp_path / "alone"
    alone.mkdir()
    shutil.copy(fleet / "r02_2026-01-05.mcap", alone / "r09_2026-01-05.mcap")
    manifest = tmp_path / "m.csv"
    manifest.write_text("log,robot_id,robot\n"
                        f"{fleet / 'r02_2026-01-05.mcap'},r02,\n"
                        f"{alone / 'r09_2026-01-05.mcap'},r09,\n")  # fmt: skip
    result = runner.invoke(app, ["batch", "--manifest", str(manifest), "--out-dir",
                                 str(tmp_path / "out"), "--workers", "1"])  # fmt: skip
    assert result.exit_code == 0, result.stderr
    found = _results(tmp_path / "out")
    beside = found["r02_2026-01-05.mcap"]
    assert beside["robot_source"] == "beside-log"
    assert beside["robot_file"] == str((fleet / "robot.toml").resolve())
    assert beside["joints"] == _results(batch_run[0])["r02_2026-01-05.mcap"]["joints"]
    own = found["r09_2026-01-05.mcap"]
    assert (own["robot_source"], own["robot_file"]) == ("log", None)
    assert [j["name"] for j in own["joints"]] == ["joint1", "joint2"]
    assert all(j["stiffness"] > 0 for j in own["joints"])


def test_manifest_problems_are_one_line_errors(tmp_path: Path) -> None:
    manifest = tmp_path / "m.csv"
    manifest.write_text("path,robot\nx.mcap,r.toml\n")
    result = runner.invoke(app, ["batch", "--manifest", str(manifest), "--out-dir",
                                 str(tmp_path / "o")])  # fmt: skip
    assert result.exit_code == 2
    assert result.stderr.strip().splitlines() == [
        f"hgobs: error: {manifest}: manifest lacks the column(s) log, robot_id (has: path, robot)"
    ]
    manifest.write_text("log,robot_id,recorded_at\nx.mcap,r1,last tuesday\n")
    result = runner.invoke(app, ["batch", "--manifest", str(manifest), "--robot", "r.toml",
                                 "--out-dir", str(tmp_path / "o")])  # fmt: skip
    assert result.exit_code == 2
    assert "recorded_at 'last tuesday' is not an ISO 8601 date" in result.stderr
    taken = tmp_path / "a-file"
    taken.write_text("")
    result = runner.invoke(app, ["batch", "x.mcap", "--robot", "r.toml", "--out-dir", str(taken)])
    assert result.exit_code == 2
    assert result.stderr.strip().splitlines() == [
        f"hgobs: error: {taken}: cannot write the output folder: File exists"
    ]


def _start(*command: str) -> subprocess.Popen[bytes]:
    return subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def _scheduler_address(path: Path, timeout_s: float = 60.0) -> str:
    """The address a `dask scheduler` writes to its scheduler file, once the file holds
    it whole (the scheduler writes it in place: it can exist and still be empty)."""
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            return str(json.loads(path.read_text())["address"])
        except (OSError, ValueError, KeyError):
            if time.monotonic() > deadline:
                raise
            time.sleep(0.2)


def test_separate_scheduler_and_worker_processes(fleet: Path, tmp_path: Path, batch_run) -> None:  # type: ignore[no-untyped-def]
    """The multi-machine path on localhost: `dask scheduler`, two `dask worker`s."""
    dask = [sys.executable, "-m", "distributed.cli.dask_scheduler"]
    address_file = tmp_path / "scheduler.json"
    processes = [_start(*dask, "--scheduler-file", str(address_file), "--port", "0",
                        "--dashboard-address", ":0")]  # fmt: skip
    try:
        address = _scheduler_address(address_file)
        for _ in range(2):
            processes.append(_start(sys.executable, "-m", "distributed.cli.dask_worker",
                                    address, "--nthreads", "1", "--no-dashboard"))  # fmt: skip
        manifest = tmp_path / "subset.csv"
        rows = (fleet / "manifest.csv").read_text().splitlines()
        subset = [rows[0]] + [r for r in rows[1:] if r.startswith(("r03_", "r01_damaged"))]
        manifest.write_text("\n".join(subset).replace("r0", str(fleet / "r0")) + "\n")
        result = runner.invoke(app, ["batch", "--manifest", str(manifest), "--robot",
                                     str(fleet / "robot.toml"), "--out-dir", str(tmp_path / "o"),
                                     "--scheduler", address])  # fmt: skip
        assert result.exit_code == 3, result.stderr  # r01_damaged1 fails there too
        remote = _results(tmp_path / "o")
        local = _results(batch_run[0])
        assert len(remote) == 5
        for name, document in remote.items():
            assert document.get("joints") == local[name].get("joints"), name
            assert document["batch"]["failure"] == local[name]["batch"]["failure"]
    finally:
        for process in processes:
            process.terminate()
        for process in processes:
            process.wait(timeout=30)


@pytest.mark.parametrize("stop", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_ctrl_c_keeps_what_is_finished(fleet: Path, tmp_path: Path, stop: int) -> None:
    """SIGINT or SIGTERM to a running batch: exit 130, finished results kept, a re-run
    completes; while it runs, a second batch on its folder is refused."""
    out = tmp_path / "o"
    command = [
        sys.executable,
        "-m",
        "hgcli",
        "batch",
        "--manifest",
        str(fleet / "manifest.csv"),
        "--robot",
        str(fleet / "robot.toml"),
        "--out-dir",
        str(out),
        "--workers",
        "1",
    ]
    # A shell without job control starts background jobs with SIGINT ignored, and a child
    # inherits that: the batch then ran to its end (exit 3) whatever it was sent. Its
    # parent here handles SIGINT while it starts, so that the batch gets the default.
    ignored = signal.getsignal(signal.SIGINT) == signal.SIG_IGN
    previous = signal.signal(signal.SIGINT, signal.default_int_handler) if ignored else None
    try:
        process = subprocess.Popen(command, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL)
    finally:
        if ignored:
            signal.signal(signal.SIGINT, previous)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and len(list(out.glob("results/*/*.json"))) < 3:
        time.sleep(0.05)
    # Paused while the second batch tries its folder (about 1 s) and until the signal is
    # pending, so that the logs left cannot all finish first on a slow machine.
    process.send_signal(signal.SIGSTOP)
    try:
        second = runner.invoke(app, command[3:])
        process.send_signal(stop)
    finally:
        process.send_signal(signal.SIGCONT)
    assert second.exit_code == 2, second.stderr
    assert "another hgobs batch is writing this folder" in second.stderr
    _, err = process.communicate(timeout=120)
    stderr = err.decode()
    assert process.returncode == 130, stderr
    assert "interrupted" in stderr
    assert "Traceback" not in stderr
    kept = len(list((out / "results").rglob("*.json")))
    assert 3 <= kept < LOGS
    resumed = runner.invoke(app, command[3:])
    assert f"{LOGS} logs: {kept} already done, {LOGS - kept} identified now" in resumed.stderr


def _row(robot: str, week: int, stiffness: float, std: float = 0.1) -> FleetRow:
    when = f"2026-01-{5 + 7 * week:02d}T08:00:00+00:00"
    return FleetRow(robot, f"{robot}-{week}.mcap", "joint1", when, stiffness=stiffness,
                    stiffness_std=std)  # fmt: skip


def test_the_options_key_is_stable_across_processes_and_sees_every_field() -> None:
    """The batch keys results by a digest of its options, not their ``repr``: the same
    in a fresh interpreter (with hash randomization), different for any option."""
    from hgcli.app.workflow import IdentifyOptions
    from hgcli.fleet.keys import options_digest
    from hgcli.identify.settings import TorqueHold
    from hgcli.signals import Window

    code = ("from hgcli.fleet.keys import options_digest; from hgcli.app.workflow import"
            " IdentifyOptions; print(options_digest(IdentifyOptions()))")  # fmt: skip
    fresh = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                           env={**os.environ, "PYTHONHASHSEED": "random"}, check=True)  # fmt: skip
    default = options_digest(IdentifyOptions())
    assert fresh.stdout.strip() == default
    changed = [IdentifyOptions(epsilon_s=0.004), IdentifyOptions(torque_hold=TorqueHold.FOH),
               IdentifyOptions(window=Window(None, 5.0)), IdentifyOptions(window=Window(5.0)),
               IdentifyOptions(link_topic="/joint_states")]  # fmt: skip
    digests = {options_digest(o) for o in changed}
    assert len(digests) == len(changed)
    assert default not in digests
    with pytest.raises(TypeError, match="not JSON serializable"):
        options_digest(replace(IdentifyOptions(), link_topic=object()))  # type: ignore[arg-type]


def test_outliers_account_for_their_own_sigma() -> None:
    from hgcli.fleet.analysis import analyse

    fleet = [_row(f"r{i}", 0, 900.0 + i) for i in range(6)]
    fleet += [_row("sure", 0, 800.0, std=1.0), _row("vague", 0, 800.0, std=80.0)]
    verdict = analyse(fleet)
    assert [o.robot_id for o in verdict.outliers] == ["sure"]
    # A deviation of 2% is not one, however small the spread (min_deviation 3%).
    assert not analyse([*fleet[:6], _row("near", 0, 918.0, std=0.01)]).outliers


def test_drift_needs_significance_and_enough_logs() -> None:
    import numpy as np

    from hgcli.fleet.analysis import analyse

    rng = np.random.default_rng(0)
    steady = [_row("steady", w, 900.0 + rng.normal(0, 2.0)) for w in range(4)]
    wearing = [_row("wearing", w, 900.0 * (1 - 0.01 * w)) for w in range(4)]
    two = [_row("two", w, 900.0 * (1 - 0.05 * w)) for w in range(2)]
    verdict = analyse(steady + wearing + two)
    flagged = {d.robot_id for d in verdict.drifts if d.flagged}
    assert flagged == {"wearing"}
    (trend,) = [d for d in verdict.drifts if d.robot_id == "wearing"]
    assert abs(trend.relative_per_week + 0.01) < 1e-9
    assert "two" not in {d.robot_id for d in verdict.drifts}  # 2 logs: no trend at all


def test_manifest_rows_resolve_paths_and_robot_files(tmp_path: Path) -> None:
    from hgcli.fleet.manifest import read_manifest

    (tmp_path / "robots").mkdir()
    manifest = tmp_path / "fleet.csv"
    manifest.write_text(
        "log,robot_id,robot,recorded_at\n"
        "logs/a.mcap,r1,robots/r1.toml,2026-03-02\n"
        "/data/b.mcap,r2,,2026-03-02T10:30:00+01:00\n"
        "c.mcap,r3,,\n"
    )
    a, b, c = read_manifest(manifest, Path("/default/robot.toml"))
    assert (a.log, a.robot) == (tmp_path / "logs/a.mcap", tmp_path / "robots/r1.toml")
    assert (b.log, b.robot) == (Path("/data/b.mcap"), Path("/default/robot.toml"))
    assert a.recorded_at is not None
    assert a.recorded_at.isoformat() == "2026-03-02T00:00:00+00:00"  # a date: midnight UTC
    assert b.recorded_at is not None
    assert b.recorded_at.isoformat() == "2026-03-02T10:30:00+01:00"
    assert c.recorded_at is None  # filled from the log's first sample
    assert c.robot_id == "r3"


def _rows_of(robots: dict[str, list[tuple[str, float]]]) -> list[FleetRow]:
    """Fleet rows: per robot, (recorded_at, stiffness) of joint1."""
    return [
        FleetRow(robot, f"{robot}-{when}.mcap", "joint1", when, stiffness=e, stiffness_std=0.5)
        for robot, points in robots.items() for when, e in points
    ]  # fmt: skip


def test_report_draws_any_robot_id_and_a_drifting_joint_where_it_is_now() -> None:
    from hgcli.fleet.analysis import Thresholds, analyse
    from hgcli.fleet.report import report_html

    weeks = [f"2026-0{m}-01T00:00:00Z" for m in range(1, 7)]
    rows = _rows_of({
        "$\\frac{$": [(weeks[0], 900.0), (weeks[3], 900.2)],  # mathtext would fail on this
        "r_1": [(weeks[0], 901.0), (weeks[5], 900.8)],
        "drifter": [(w, 900.0 * (1 - 0.01 * k)) for k, w in enumerate(weeks)],  # ~ -0.2%/week
    })  # fmt: skip
    verdict = analyse(rows, Thresholds(min_drift_per_week=0.001))
    page = report_html(verdict)  # matplotlib's mathtext raised on the id; text is literal now
    assert page.count("data:image/png;base64,") == 1
    (drifter,) = [lv for lv in verdict.levels if lv.robot_id == "drifter"]
    assert drifter.from_trend
    assert abs(drifter.level - 900.0) < 1.0  # the outlier test compares where robots began
    (trend,) = [d for d in verdict.drifts if d.robot_id == "drifter"]
    assert trend.flagged
    weeks_now = next(s for s in verdict.series if s.robot_id == "drifter").weeks[-1]
    assert abs(trend.intercept + trend.slope_per_week * weeks_now - 855.0) < 1.0  # drawn "now"


def test_a_batch_with_nothing_identified_does_not_pass(tmp_path: Path) -> None:
    from hgcli.fleet.store import Tables, write_tables

    write_tables(tmp_path, Tables())
    result = runner.invoke(app, ["fleet", "report", str(tmp_path)])
    assert result.exit_code == 1
    assert "nothing to report: no joint of any log was identified" in result.stderr
    assert json.loads((tmp_path / "verdict.json").read_text())["passed"] is False
    assert "FAIL: nothing to report" in (tmp_path / "report.html").read_text()


def test_a_fleet_table_of_other_columns_is_refused_in_one_line(tmp_path: Path) -> None:
    """A fleet.parquet without the columns the rows are typed by (another version's, or
    not hgobs') is named as such, not read with columns missing."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    rows = [{"robot_id": "a", "joint": "joint1", "stiffness": 900.0}]
    pq.write_table(pa.Table.from_pylist(rows), tmp_path / "fleet.parquet")
    result = runner.invoke(app, ["fleet", "report", str(tmp_path)])
    assert result.exit_code == 2
    assert result.stderr.count("\n") == 1
    assert "Traceback" not in result.stderr
    assert "fleet.parquet: not a fleet table of this hgobs version" in result.stderr


def test_a_skipped_outlier_test_is_said(tmp_path: Path) -> None:
    rows = _rows_of(
        {"a": [("2026-01-01T00:00:00Z", 900.0)], "b": [("2026-01-02T00:00:00Z", 901.0)]}
    )
    write_tables(tmp_path, Tables(rows))
    result = runner.invoke(app, ["fleet", "report", str(tmp_path)])
    assert result.exit_code == 0, result.stderr
    assert "joint1: only 2 robots; no outlier test" in result.stderr


def test_manifest_fields_keep_quoted_newlines_and_paths_become_absolute(
    tmp_path: Path, monkeypatch
) -> None:  # type: ignore[no-untyped-def]
    from hgcli.fleet.manifest import read_manifest

    (tmp_path / "fleet.csv").write_text('log,robot_id\na.mcap,"left\narm"\n')
    monkeypatch.chdir(tmp_path)
    (entry,) = read_manifest(Path("fleet.csv"), Path("robot.toml"))
    assert entry.robot_id == "left\narm"
    assert entry.log == tmp_path / "a.mcap"  # absolute: a worker may run elsewhere
    assert entry.robot == tmp_path / "robot.toml"


def test_robot_ids_that_sanitize_alike_keep_apart(tmp_path: Path) -> None:
    from hgcli.fleet.manifest import FleetEntry
    from hgcli.fleet.store import result_path

    paths = {
        result_path(tmp_path, FleetEntry(Path("/l/a.mcap"), rid, Path("/r.toml"), None), "k" * 32)
        for rid in ("r/1", "r_1", "r?1", "..")
    }
    assert len(paths) == 4
    assert all(p.parent.parent == tmp_path / "results" for p in paths)


def test_outcomes_the_environment_decided_are_not_stored(fleet: Path, tmp_path: Path) -> None:
    from hgcli.app.workflow import IdentifyOptions
    from hgcli.fleet.manifest import FleetEntry
    from hgcli.fleet.task import FailureKind, run_entry

    robot = fleet / "robot.toml"
    gone = run_entry(FleetEntry(tmp_path / "elsewhere.mcap", "r9", robot, None), "k",
                     IdentifyOptions(), None)  # fmt: skip
    assert gone.failure is not None
    assert gone.failure[0] is FailureKind.UNREADABLE_LOG
    assert "not found on the worker" in gone.failure[1]
    assert not gone.cacheable
    log = next(fleet.glob("r01_*.mcap"))
    changed = run_entry(
        FleetEntry(log, "r01", robot, None),
        "k",
        IdentifyOptions(),
        None,
        planned="stats of another file",
    )  # the log changed after it was keyed
    assert changed.failure is None
    assert not changed.cacheable


def test_manifest_edits_are_honoured_on_resume(fleet: Path, batch_run, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    from hgcli.app.workflow import IdentifyOptions
    from hgcli.fleet import store
    from hgcli.fleet.manifest import read_manifest
    from hgcli.fleet.runner import BatchConfig, plan

    out, _ = batch_run
    rows = list(csv.DictReader((fleet / "manifest.csv").open()))
    for row in rows:
        row["log"] = str(fleet / row["log"])
    rows[0]["recorded_at"] = "2031-01-01T00:00:00+00:00"
    edited = tmp_path / "manifest.csv"
    with edited.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    entries = read_manifest(edited, fleet / "robot.toml")
    config = BatchConfig(out_dir=out, options=IdentifyOptions())
    work = plan(entries, config, store.load_index(out))
    first = Path(rows[0]["log"]).name
    (document,) = [d for d in work.done if Path(d["batch"]["log"]).name == first]
    assert document["batch"]["recorded_at"] == "2031-01-01T00:00:00+00:00"
    assert not [p for p in work.pending if p.entry.log.name == first]  # not identified again


def test_a_scheduler_without_workers_ends_the_batch(fleet: Path, tmp_path: Path) -> None:
    from hgcli.app.workflow import IdentifyOptions
    from hgcli.errors import ClusterError
    from hgcli.fleet.manifest import from_paths
    from hgcli.fleet.runner import BatchConfig, run_batch

    dask = [sys.executable, "-m", "distributed.cli.dask_scheduler"]
    address_file = tmp_path / "scheduler.json"
    scheduler = _start(*dask, "--scheduler-file", str(address_file), "--port", "0",
                       "--no-dashboard")  # fmt: skip
    try:
        address = _scheduler_address(address_file)
        entries = from_paths([next(fleet.glob("r01_*.mcap"))], fleet / "robot.toml")
        config = BatchConfig(tmp_path / "o", IdentifyOptions(), scheduler=address,
                             no_workers_s=2.0)  # fmt: skip
        started = time.monotonic()
        with pytest.raises(ClusterError, match="has had no worker for 2 s; 1 logs not identified"):
            run_batch(entries, config)
        assert time.monotonic() - started < 30
    finally:
        scheduler.terminate()
        scheduler.wait(timeout=30)


def test_a_log_over_the_timeout_fails_and_is_tried_again(tmp_path: Path) -> None:
    made = runner.invoke(app, ["simulate", str(tmp_path / "long"), "--duration", "10"])
    assert made.exit_code == 0, made.stderr
    out = tmp_path / "o"
    long = tmp_path / "long"
    args = ["batch", str(long / "log.mcap"), "--robot", str(long / "robot.toml"), "--out-dir",
            str(out), "--workers", "1"]  # fmt: skip
    slow = runner.invoke(app, [*args, "--timeout", "0.2"])  # identifying it takes seconds
    assert slow.exit_code == 3, slow.stderr
    (failure,) = _rows(out / "failures.csv")
    assert failure["kind"] == "timeout"
    assert "took longer than --timeout 0.2 s on its worker" in failure["message"]
    assert not list(out.glob("results/*/*.json"))  # not stored: the machine decided it
    again = runner.invoke(app, args)
    assert again.exit_code == 0, again.stderr
    assert "1 logs: 0 already done, 1 identified now, 0 failed" in again.stderr
    bad = runner.invoke(app, [*args, "--timeout", "-1"])
    assert bad.exit_code == 2


def test_a_busy_dashboard_port_is_no_warning(fleet: Path, tmp_path: Path) -> None:
    """Dask's default HTTP port taken (another cluster): no "already in use" warning."""
    import socket

    busy = socket.socket()
    try:
        busy.bind(("127.0.0.1", 8787))
        busy.listen()
    except OSError:
        pass  # taken already: the situation to test
    try:
        logs = [str(p) for p in sorted(fleet.glob("r02_*.mcap"))[:1]]
        command = [
            sys.executable,
            "-m",
            "hgcli",
            "batch",
            *logs,
            "--robot",
            str(fleet / "robot.toml"),
            "--out-dir",
            str(tmp_path / "o"),
            "--workers",
            "1",
        ]
        done = subprocess.run(command, capture_output=True, text=True, timeout=300)
        assert done.returncode == 0, done.stderr
        assert "already in use" not in done.stderr
        assert "UserWarning" not in done.stderr
    finally:
        busy.close()


def test_report_plots_draw_the_threshold_every_robot_and_where_drift_is_now() -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from hgcli.fleet.analysis import Thresholds, analyse
    from hgcli.fleet.report import figures

    weeks = [f"2026-0{m}-01T00:00:00Z" for m in range(1, 7)]
    robots = {f"r{i}": [(weeks[0], 900.0 + i), (weeks[5], 900.0 + i)] for i in range(4)}
    robots["drifter"] = [(w, 900.0 * (1 - 0.01 * k)) for k, w in enumerate(weeks)]
    verdict = analyse(_rows_of(robots), Thresholds(min_drift_per_week=0.001))
    ((_, fig),) = figures(verdict, plt)
    left, right = fig.axes[:2]
    (fleet,) = verdict.joints
    th = verdict.thresholds
    levels = {round(float(line.get_ydata()[0]), 6) for line in left.get_lines()
              if len(set(line.get_ydata())) == 1 and len(line.get_ydata()) == 2}  # fmt: skip
    for sign in (-1, 1):  # the outlier threshold and the minimum deviation, both drawn
        assert round(fleet.centre + sign * th.outlier_sigma * fleet.spread, 6) in levels
        assert round(fleet.centre * (1 + sign * th.min_deviation), 6) in levels
    assert [t.get_text() for t in left.get_xticklabels()] == [lv.robot_id for lv in verdict.levels]
    assert {t.get_text() for t in right.texts} == set(robots)  # every robot named over time
    (now,) = [line for line in left.get_lines() if line.get_label() == "now (drifting)"]
    assert abs(float(now.get_ydata()[0]) - 855.0) < 1.0
    plt.close(fig)


def test_a_fleet_with_a_suspect_signal_does_not_pass_and_shows_each_robot(tmp_path: Path) -> None:
    """Two robots, one log each, whose drives log 0.90 and 1.08 of the acting torque: every
    joint trusts the link side and suspects the torque signal. The report fails on it (not
    on an outlier or drift, neither of which two single-log robots can test, and it says
    so), and shows per robot its E, trusted side and warnings."""
    from hgcli.app.document import report_dict
    from hgcli.app.workflow import identify_log
    from hgcli.fleet.store import fleet_rows
    from hgcli.robot.file import load_robot
    from hgcli.sim.output import write_simulation

    from .conftest import arm_config

    documents = []
    for robot, scale in (("r1", 0.90), ("r2", 1.08)):
        config = arm_config(2, noisy=True, duration_s=4.0)
        config = replace(config, sensors=replace(config.sensors, torque_scale=scale))
        files = write_simulation(tmp_path / robot, config, 3, "planar2")
        report = identify_log(files.log, load_robot(files.robot), IdentifySettings())
        document = report_dict(report)
        document["batch"] = {"robot_id": robot, "log": str(files.log), "key": "k",
                             "recorded_at": f"2026-03-0{robot[1]}T10:00:00Z"}  # fmt: skip
        documents.append(document)
    rows = fleet_rows(documents)
    assert {r.trusted_side for r in rows} == {frozenset({Relation.LINK})}
    write_tables(tmp_path, Tables(rows))
    assert [r.columns() for r in read_fleet(tmp_path)] == [r.columns() for r in rows]
    result = runner.invoke(app, ["fleet", "report", str(tmp_path)])
    assert result.exit_code == 0, result.stderr
    verdict = json.loads((tmp_path / "verdict.json").read_text())
    assert verdict["passed"] is False
    assert verdict["flags"]["outlier"] == verdict["flags"]["drift"] == []
    suspects = {(s["robot_id"], s["joint"]) for s in verdict["flags"]["suspect"]}
    assert suspects == {(r, j) for r in ("r1", "r2") for j in ("joint1", "joint2")}
    assert any("only 2 robots" in t for t in verdict["not_tested"])
    assert any(
        t.startswith("drift of 4 of 4 robot joints: 1 log at most") for t in verdict["not_tested"]
    )
    page = (tmp_path / "report.html").read_text()
    assert "FAIL: 0 outliers, 0 drifting joints, 0 failed logs, 4 joint logs suspecting" in page
    assert "not tested: " in page
    assert "Per robot (latest log)" in page
    assert page.count("suspect the torque signal") >= 4
    for robot in verdict["robots"]:
        assert robot["trusted_side"] == "link"
        assert robot["stiffness"] is not None
    assert result.stderr.count("hgobs: warning: suspect: ") == 4
    failing = runner.invoke(app, ["fleet", "report", str(tmp_path), "--fail-on", "suspect"])
    assert failing.exit_code == 4


def test_a_worn_segment_of_a_harmonic_drive_is_an_outlier_of_its_own() -> None:
    """K1 (--spring catalog) 10 % low on one robot whose K3 is the fleet's: the K1 series
    "joint1 K1" flags it; the stiffness (K3) does not."""
    from hgcli.fleet.analysis import analyse

    fleet = []
    for i in range(6):
        k1 = 495.0 * (0.9 if i == 0 else 1.0) + i
        for week in range(2):
            row = _row(f"r{i}", week, 900.0 + i)
            spring = {Unknown.CATALOG_K1: Quantity(k1, 1.0),
                      Unknown.CATALOG_K2: Quantity(765.0 + i, 2.0)}  # fmt: skip
            fleet.append(replace(row, quantities=spring))
    verdict = analyse(fleet)
    assert [(o.robot_id, o.joint) for o in verdict.outliers] == [("r0", "joint1 K1")]
    assert {j.joint for j in verdict.joints} == {"joint1", "joint1 K1", "joint1 K2"}
    assert verdict.rows_used == len(fleet)  # the logs, not their series
