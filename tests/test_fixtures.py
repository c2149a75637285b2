"""The shipped fixtures are what their script writes: byte for byte, except the log.

NumPy's vectorized math (sin, exp) takes different code paths on different CPUs, so
the simulated torques agree to round-off (seen: 2e-12 N·m) rather than bit for bit,
and zstd compresses them to other bytes. The log is compared decoded: the same
topics, schemas, stamps and names, the same quantized angles, torques within 1e-9 of
their peak."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np

FIXTURES = Path(__file__).resolve().parent.parent / "fixtures"


def test_regenerate_reproduces_the_shipped_fixtures(tmp_path: Path) -> None:
    copy = tmp_path / "fixtures"
    shutil.copytree(FIXTURES, copy)
    for path in (copy / "planar2").iterdir():
        path.unlink()  # the script must write every file, not find it there
    done = subprocess.run([sys.executable, str(copy / "regenerate.py")], capture_output=True,
                          text=True, check=False)  # fmt: skip
    assert done.returncode == 0, done.stderr
    shipped = sorted(p.name for p in (FIXTURES / "planar2").iterdir())
    assert sorted(p.name for p in (copy / "planar2").iterdir()) == shipped
    for name in shipped:
        got, want = copy / "planar2" / name, FIXTURES / "planar2" / name
        if name.endswith(".mcap"):
            _assert_same_log(got, want)
        else:
            assert got.read_bytes() == want.read_bytes(), name


def _decoded(path: Path) -> tuple[tuple[object, ...], dict[str, dict[str, np.ndarray]]]:  # type: ignore[type-arg]
    """(header, schemas and channels; per topic its stamps, names, angles and torques)."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    topics: dict[str, dict[str, list[object]]] = {}
    with path.open("rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        header, summary = reader.get_header(), reader.get_summary()
        assert summary is not None
        for _, channel, message, ros in reader.iter_decoded_messages(log_time_order=False):
            one = topics.setdefault(channel.topic, {"stamps": [], "names": [],
                                                    "position": [], "effort": []})  # fmt: skip
            one["stamps"].append((message.log_time, message.publish_time, message.sequence,
                                  ros.header.stamp.sec, ros.header.stamp.nanosec))  # fmt: skip
            one["names"].append(tuple(ros.name))
            one["position"].append(list(ros.position))
            one["effort"].append(list(ros.effort))
    schemas = sorted((s.name, s.encoding, s.data) for s in summary.schemas.values())
    channels = sorted((c.topic, c.message_encoding, tuple(sorted(c.metadata.items())))
                      for c in summary.channels.values())  # fmt: skip
    described = (header.profile, header.library, tuple(schemas), tuple(channels))
    arrays = {t: {k: np.array(v, dtype=object if k == "names" else float) for k, v in one.items()}
              for t, one in topics.items()}  # fmt: skip
    return described, arrays


def _assert_same_log(got: Path, want: Path) -> None:
    described, topics = _decoded(got)
    described_want, topics_want = _decoded(want)
    assert described == described_want
    assert topics.keys() == topics_want.keys()
    for topic, one in topics.items():
        other = topics_want[topic]
        assert np.array_equal(one["stamps"], other["stamps"]), topic
        assert np.array_equal(one["names"], other["names"]), topic
        assert np.array_equal(one["position"], other["position"], equal_nan=True), topic
        effort, reference = one["effort"], other["effort"]
        assert effort.shape == reference.shape, topic
        if reference.size:
            peak = float(np.nanmax(np.abs(reference)))
            assert np.array_equal(np.isnan(effort), np.isnan(reference)), topic
            assert np.nanmax(np.abs(effort - reference)) <= 1e-9 * peak, topic


def _same(got: object, want: object, where: str = "") -> None:
    """Equal documents: the same keys, strings and flags; numbers to 1e-9 of their size
    (the last bits may differ on another CPU, as the log's torques do)."""
    if isinstance(want, dict):
        assert isinstance(got, dict), where
        assert sorted(got) == sorted(want), where
        for key in want:
            _same(got[key], want[key], f"{where}.{key}")
    elif isinstance(want, list):
        assert isinstance(got, list), where
        assert len(got) == len(want), where
        for i, (a, b) in enumerate(zip(got, want, strict=True)):
            _same(a, b, f"{where}[{i}]")
    elif isinstance(want, float) and not isinstance(got, bool):
        assert isinstance(got, (int, float)), where
        assert abs(got - want) <= 1e-9 * max(abs(want), 1e-300) + 1e-300, where
    else:
        assert got == want, where


def test_identify_gives_the_committed_result_of_the_fixture(tmp_path: Path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """The fixture's JSON and CSV as fixtures/results holds them: a change of any output
    (a key, a warning, a number beyond round-off) fails here until it is meant and the
    results regenerated (python fixtures/regenerate.py), its diff the change."""
    import csv
    import json

    from typer.testing import CliRunner

    from hgcli.cli.app import app

    monkeypatch.chdir(FIXTURES.parent)  # the paths the results hold are the root's
    out, table = tmp_path / "result.json", tmp_path / "result.csv"
    result = CliRunner().invoke(app, ["identify", "fixtures/planar2/log.mcap", "-q", "--out",
                                      str(out), "--csv", str(table)])  # fmt: skip
    assert result.exit_code == 0, result.stderr
    committed = FIXTURES / "results"
    _same(json.loads(out.read_text()), json.loads((committed / "planar2.json").read_text()))

    def rows(path: Path) -> list[dict[str, object]]:
        with path.open(newline="") as stream:
            return [{k: _number(v) for k, v in row.items()} for row in csv.DictReader(stream)]

    _same(rows(table), rows(committed / "planar2.csv"))


def _number(cell: str) -> object:
    try:
        return float(cell)
    except ValueError:
        return cell


def test_the_fleet_row_of_the_fixture_is_its_committed_result(tmp_path: Path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """``hgobs batch`` on the fixture (a real LocalCluster): each joint's row of fleet.csv
    holds the committed result's headline numbers (fixtures/results), value for value (to
    round-off: a Dask worker's BLAS runs one thread, which sums in another order, 1e-13)."""
    import csv
    import json

    from typer.testing import CliRunner

    from hgcli.cli.app import app
    from hgcli.fleet.table import FLEET_COLUMNS

    monkeypatch.chdir(FIXTURES.parent)
    out = tmp_path / "fleet"
    result = CliRunner().invoke(app, ["batch", "fixtures/planar2/log.mcap", "--out-dir", str(out),
                                      "--workers", "1", "-q"])  # fmt: skip
    assert result.exit_code == 0, result.stderr
    with (out / "fleet.csv").open(newline="") as stream:
        rows = list(csv.DictReader(stream))
    committed = json.loads((FIXTURES / "results" / "planar2.json").read_text())
    assert [r["joint"] for r in rows] == [j["name"] for j in committed["joints"]]
    numbers = {c for c, kind in FLEET_COLUMNS if kind == "float64"} - {
        "epsilon_s", "excitation_snr", "stiffness_ci95_low", "stiffness_ci95_high"}  # fmt: skip
    for row, joint in zip(rows, committed["joints"], strict=True):
        assert row["status"] == "ok"
        assert row["method"] == joint["method"]
        assert row["trusted_side"] == joint["trusted_side"]
        assert row["unchecked"] == "; ".join(joint["unchecked"])
        low, high = joint["stiffness_ci95"]
        wanted = {column: joint[column] for column in numbers}
        wanted.update(epsilon_s=committed["observer"]["epsilon_s"], stiffness_ci95_low=low,
                      stiffness_ci95_high=high,
                      excitation_snr=joint["excitation"]["snr"])  # fmt: skip
        for column, want in wanted.items():
            if want is None:
                assert row[column] == "", column
            else:
                _same(float(row[column]), float(want), column)
