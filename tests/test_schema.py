"""The identify document's JSON Schema: committed, made from the types, met by every output."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from typer.testing import CliRunner

from hgcli.cli.app import app
from hgcli.schema import SCHEMA_VERSION, schema_text

from .conftest import COMMITTED_SCHEMA, schema_errors

runner = CliRunner()


def test_the_committed_schema_is_the_one_the_types_make() -> None:
    """A renamed, added or removed field changes the schema: regenerate it with
    ``python -m hgcli.schema > docs/identify-result.schema.json`` and raise
    SCHEMA_VERSION, so a reader of the JSON (the fleet too) learns of it."""
    assert COMMITTED_SCHEMA.read_text() == schema_text()
    assert json.loads(COMMITTED_SCHEMA.read_text())["properties"]["schema_version"] == {
        "const": SCHEMA_VERSION
    }


@pytest.mark.parametrize(
    "options",
    [(), ("--method", "regression"), ("--spring", "cubic"), ("--spring", "catalog"), None],
    ids=["default", "regression", "cubic", "catalog", "no-robot-file"],
)
def test_every_identify_document_meets_the_schema(
    planar2_files, tmp_path: Path, options: tuple[str, ...] | None
) -> None:  # type: ignore[no-untyped-def]
    out = tmp_path / "result.json"
    if options is None:  # the log alone: the joints its topics name, the motor side only
        log = tmp_path / "alone" / "log.mcap"
        log.parent.mkdir()
        shutil.copy(planar2_files.log, log)
        args = ["identify", str(log), "--out", str(out)]
    else:
        args = ["identify", str(planar2_files.log), "--robot", str(planar2_files.robot),
                "--out", str(out), *options]  # fmt: skip
    result = runner.invoke(app, args)
    assert out.exists(), result.stderr
    document = json.loads(out.read_text())
    assert document["schema_version"] == SCHEMA_VERSION
    assert schema_errors(document) == []


def test_the_schema_refuses_a_renamed_or_missing_key(planar2_files, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    out = tmp_path / "result.json"
    runner.invoke(app, ["identify", str(planar2_files.log), "--robot", str(planar2_files.robot),
                        "--out", str(out)])  # fmt: skip
    document = json.loads(out.read_text())
    joint = document["joints"][0]
    joint["stiffness_nm_per_rad"] = joint.pop("stiffness")
    assert any("stiffness" in e for e in schema_errors(document))
    del document["observer"]["torque_hold"]
    assert any("torque_hold" in e for e in schema_errors(document))
