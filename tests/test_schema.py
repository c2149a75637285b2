"""The identify document's JSON Schema: committed, made from the types, met by every output."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from typer.testing import CliRunner

from hgcli.app.document import document_json, read_document
from hgcli.app.schema import SCHEMA_VERSION, schema_text
from hgcli.cli.app import app
from hgcli.errors import DocumentError

from .conftest import COMMITTED_SCHEMA, schema_errors

runner = CliRunner()


def test_the_committed_schema_is_the_one_the_types_make() -> None:
    """A renamed, added or removed field changes the schema: regenerate it with
    ``python -m hgcli.app.schema > docs/identify-result.schema.json`` and raise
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
    # read back into the types it was written from, it writes the same document
    typed = read_document(document, out)
    assert document_json(typed) == document
    assert typed.result.method.value == document["method"]
    for joint, estimate in zip(document["joints"], typed.result.joints, strict=True):
        assert estimate.stiffness == joint["stiffness"]
        assert estimate.trusted == joint["trusted_side"]
        assert [a.value for a in estimate.unchecked] == joint["unchecked"]


def test_the_schema_refuses_a_renamed_or_missing_key(planar2_files, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    out = tmp_path / "result.json"
    runner.invoke(app, ["identify", str(planar2_files.log), "--robot", str(planar2_files.robot),
                        "--out", str(out)])  # fmt: skip
    document = json.loads(out.read_text())
    joint = document["joints"][0]
    joint["stiffness_nm_per_rad"] = joint.pop("stiffness")
    assert any("stiffness" in e for e in schema_errors(document))
    with pytest.raises(DocumentError, match=r"result\.json: .*stiffness"):
        read_document(document, out)
    del document["observer"]["torque_hold"]
    assert any("torque_hold" in e for e in schema_errors(document))


def test_reading_back_refuses_what_the_types_do_not_hold(planar2_files, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """A document of another schema version, an unknown key, a wrong type or a trusted
    side no joint solution names is refused with the file named, not read half-way."""
    out = tmp_path / "result.json"
    runner.invoke(app, ["identify", str(planar2_files.log), "--robot", str(planar2_files.robot),
                        "--out", str(out)])  # fmt: skip
    written = out.read_text()
    for change, problem in [
        (lambda d: d.update(schema_version=SCHEMA_VERSION + 1), "schema_version"),
        (lambda d: d.update(extra=1), "extra"),
        (lambda d: d["joints"][0]["methods"]["joint"].update(stiffness="900"), "stiffness"),
        (lambda d: d["joints"][1].update(stiffness=1.0), "differs from joint's in"),
        (
            lambda d: [
                r.update(trusted_side="motor+motor")
                for r in (d["joints"][1], d["joints"][1]["methods"]["joint"])
            ],
            "trusted side",
        ),
        (lambda d: d["log"].update(gaps=[[1, 2, 3]]), "gaps"),
        (lambda d: d["observer"].update(passes="sideways"), "sideways"),
    ]:
        document = json.loads(written)
        change(document)
        with pytest.raises(DocumentError, match=rf"result\.json: not an hgobs .*{problem}"):
            read_document(document, out)
