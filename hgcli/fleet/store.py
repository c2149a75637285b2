"""The batch output folder: per-log results, the index of what is done, fleet tables.

    DIR/results/<robot_id>/<log name>-<key[:12]>.json   one per log (+ .rrd with --rrd)
    DIR/index.json                                      log -> stat signature, key
    DIR/fleet.csv, DIR/fleet.parquet                    one row per robot × log × joint
    DIR/failures.csv                                    robot_id, log, kind, message

A per-log result is the document ``hgobs identify --out`` writes, plus a ``batch``
section (robot id, recorded_at, key, the log's stat signature, and the failure if
any); a log that failed outright has only the ``batch`` section. Everything is
written atomically, each result as soon as its task finishes.
"""

from __future__ import annotations

import contextlib
import csv
import hashlib
import io
import json
import re
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hgcli.app.document import read_document
from hgcli.errors import DocumentError
from hgcli.fleet.analysis import Failure
from hgcli.fleet.manifest import FleetEntry
from hgcli.fleet.table import FLEET_COLUMNS, FleetRow
from hgcli.fleet.task import Outcome
from hgcli.util.atomic import atomic_path, write_text
from hgcli.util.text import csv_cell

INDEX = "index.json"

FAILURE_COLUMNS = ("robot_id", "log", "kind", "message")


def result_path(out_dir: Path, entry: FleetEntry, key: str) -> Path:
    """Where the result of ``entry`` under ``key`` lives: a folder per robot, named by its
    id where that is a safe file name, else by the id made safe plus a hash of it (so
    that ``r/1``, ``r?1`` and ``r_1`` stay apart)."""
    robot = re.sub(r"[^A-Za-z0-9._-]", "_", entry.robot_id) or "_"
    if robot != entry.robot_id or robot in (".", ".."):
        digest = hashlib.blake2b(entry.robot_id.encode(), digest_size=4).hexdigest()
        robot = f"{robot}-{digest}"
    return out_dir / "results" / robot / f"{entry.log.name}-{key[:12]}.json"


def relabelled(document: dict[str, Any], entry: FleetEntry) -> dict[str, Any]:
    """A stored result under the manifest's current robot_id and recorded_at (edits of
    the manifest are honoured without identifying the log again)."""
    batch = dict(document["batch"], robot_id=entry.robot_id)
    if entry.recorded_at is not None:
        batch["recorded_at"] = entry.recorded_at.isoformat()
    return {**document, "batch": batch}


def document_of(outcome: Outcome, signature: str) -> dict[str, Any]:
    """The result document of one outcome: the identify document (if any) + ``batch``."""
    document = dict(outcome.document or {})
    batch = dict(document.get("batch", {}))
    batch.update(
        robot_id=outcome.entry.robot_id,
        log=str(outcome.entry.log),
        key=outcome.key,
        signature=signature,
        seconds=outcome.seconds,
        failure=None
        if outcome.failure is None
        else {"kind": outcome.failure[0].value, "message": outcome.failure[1]},
    )
    batch.setdefault(
        "recorded_at", outcome.entry.recorded_at.isoformat() if outcome.entry.recorded_at else None
    )
    document["batch"] = batch
    return document


def save(out_dir: Path, outcome: Outcome, signature: str) -> dict[str, Any]:
    """Write one task's outcome (atomically); returns the document written."""
    document = document_of(outcome, signature)
    path = result_path(out_dir, outcome.entry, outcome.key)
    write_text(path, json.dumps(document, indent=2, allow_nan=False) + "\n")
    return document


@contextlib.contextmanager
def locked(out_dir: Path) -> Iterator[None]:
    """The batch folder to this process alone while it runs: a second batch on it would
    lose index updates. The lock is the OS's (flock), so it goes with a killed process."""
    import fcntl

    handle = open(out_dir / ".hgobs-batch.lock", "a+b")  # noqa: SIM115 (held while running)
    try:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            from hgcli.errors import UsageError

            raise UsageError(out_dir, "another hgobs batch is writing this folder; wait for"
                                      " it to finish") from None  # fmt: skip
        yield
    finally:
        handle.close()


def load_index(out_dir: Path) -> dict[str, dict[str, str]]:
    """log (+ robot file, options) -> {"signature", "key"}; empty when absent or unreadable."""
    try:
        index = json.loads((out_dir / INDEX).read_text())
    except (FileNotFoundError, json.JSONDecodeError):
        return {}
    return index if isinstance(index, dict) else {}


def save_index(out_dir: Path, index: dict[str, dict[str, str]]) -> None:
    write_text(out_dir / INDEX, json.dumps(index, indent=1, sort_keys=True) + "\n")


def load_result(path: Path) -> dict[str, Any] | None:
    """A stored result, or None when missing, damaged or not one the result types read
    (it is then re-done)."""
    try:
        document = json.loads(path.read_text())
    except (FileNotFoundError, json.JSONDecodeError):
        return None
    if not isinstance(document, dict) or "batch" not in document:
        return None
    if "joints" in document:
        try:
            read_document(document, path)
        except DocumentError:
            return None
    return document


def fleet_rows(documents: Iterable[dict[str, Any]]) -> list[FleetRow]:
    """One row per robot × log × joint (logs that failed outright have none), each from
    the stored result read back into its types."""
    rows = []
    for document in documents:
        if "joints" not in document:  # failed outright: its batch part alone
            continue
        typed = read_document(document, Path(document["batch"]["log"]))
        rows += [FleetRow.of(e, typed, document["batch"]) for e in typed.result.joints]
    return rows


def failure_rows(documents: Iterable[dict[str, Any]]) -> list[dict[str, str]]:
    rows = []
    for document in documents:
        batch = document["batch"]
        if batch.get("failure"):
            rows.append({"robot_id": batch["robot_id"], "log": batch["log"],
                         "kind": batch["failure"]["kind"],
                         "message": batch["failure"]["message"]})  # fmt: skip
    return rows


def _csv(rows: Sequence[dict[str, Any]], columns: Sequence[str]) -> str:
    out = io.StringIO()
    writer = csv.DictWriter(out, fieldnames=list(columns), lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({c: csv_cell(row.get(c)) for c in columns})
    return out.getvalue()


@dataclass
class Tables:
    """The fleet tables' rows, gathered one result document at a time (a document is let
    go once its rows are taken: a batch's memory grows by rows, not by results)."""

    rows: list[FleetRow] = field(default_factory=list)
    failures: list[dict[str, str]] = field(default_factory=list)

    def add(self, document: dict[str, Any]) -> None:
        self.rows += fleet_rows([document])
        self.failures += failure_rows([document])

    @property
    def failed_logs(self) -> int:
        return len(self.failures)


def write_tables(out_dir: Path, tables: Tables) -> None:
    """fleet.csv, fleet.parquet and failures.csv from the current entries' results, in the
    same order whatever order the workers finished in: by robot, then time, then log (a
    log's joints in the robot's order)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    ordered = sorted(tables.rows, key=lambda r: (r.robot_id, r.recorded_at or "", r.log))
    rows = [row.columns() for row in ordered]
    names = [c for c, _ in FLEET_COLUMNS]
    write_text(out_dir / "fleet.csv", _csv(rows, names))
    schema = pa.schema([(c, getattr(pa, t)()) for c, t in FLEET_COLUMNS])
    table = pa.Table.from_pylist(rows, schema=schema)
    with atomic_path(out_dir / "fleet.parquet") as tmp:
        pq.write_table(table, tmp)
    failures = sorted(tables.failures, key=lambda f: (f["robot_id"], f["log"]))
    write_text(out_dir / "failures.csv", _csv(failures, FAILURE_COLUMNS))


def read_failures(out_dir: Path) -> list[Failure]:
    """The failed logs of DIR/failures.csv (none if the file is absent)."""
    path = out_dir / "failures.csv"
    if not path.is_file():
        return []
    with open(path, newline="", encoding="utf-8") as stream:
        return [Failure(r["robot_id"], r["log"], r["kind"], r["message"])
                for r in csv.DictReader(stream)]  # fmt: skip


def read_fleet(out_dir: Path) -> list[FleetRow]:
    """The rows of DIR/fleet.parquet (written by ``hgobs batch``)."""
    import pyarrow.parquet as pq

    from hgcli.errors import UsageError

    path = out_dir / "fleet.parquet"
    if not path.is_file():
        raise UsageError(out_dir, "no fleet.parquet here: run `hgobs batch --out-dir` first")
    try:
        table = pq.read_table(path).to_pylist()
    except (OSError, ValueError) as err:  # pyarrow's ArrowIOError / ArrowInvalid
        raise UsageError(path, f"cannot read the fleet table: {err}") from None
    try:
        return [FleetRow.from_columns(row) for row in table]
    except (KeyError, ValueError) as err:
        raise UsageError(path, f"not a fleet table of this hgobs version ({err!r}): run"
                               " `hgobs batch` again") from None  # fmt: skip
