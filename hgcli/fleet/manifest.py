"""Which logs a batch runs: a manifest CSV, or log paths on the command line.

A manifest has a header row with at least ``log`` and ``robot_id``; optional columns
``start_s``, ``end_s`` (the part of the log to use [s from its start], as ``identify
--start/--end``), ``robot`` (robot file for that row; empty, or no column: ``--robot``,
else as ``identify`` without one: robot.toml beside the log, else the joints the log
names) and ``recorded_at`` (ISO 8601 date or date-time, UTC unless it says otherwise).
Relative paths are relative to the manifest's folder.
Without a manifest, a log's robot id is its file name up to the first ``_`` (or the
whole stem: ``r07_2026-03-02.mcap`` → ``r07``) and ``recorded_at`` is the log's first
sample, filled in once the log has been read.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from datetime import datetime, timezone
from pathlib import Path

from hgcli.app.workflow import IdentifyOptions
from hgcli.errors import UsageError
from hgcli.signals import Window

REQUIRED = ("log", "robot_id")
OPTIONAL = ("robot", "recorded_at", "start_s", "end_s")


@dataclass(frozen=True)
class FleetEntry:
    """One log of the fleet and what identifies it."""

    log: Path
    robot_id: str
    robot: Path | None  # robot file; None: robot.toml beside the log, else the log's joints
    recorded_at: datetime | None  # None: the log's start time, once read
    window: Window = field(default_factory=Window)  # start_s, end_s [s from the log's start]

    def options(self, options: IdentifyOptions) -> IdentifyOptions:
        """The batch's options with this entry's window (the manifest's start_s, end_s)."""
        return options if self.window.whole else replace(options, window=self.window)


def robot_id_from_name(log: Path) -> str:
    """``r07_2026-03-02.mcap`` → ``r07``; a ROS 2 bag directory by its own name."""
    stem = log.name if log.is_dir() else log.stem
    return stem.split("_", 1)[0] or stem


def parse_time(text: str, where: str) -> datetime:
    """An ISO 8601 date or date-time; naive ones are UTC."""
    try:
        moment = datetime.fromisoformat(text.strip().replace("Z", "+00:00"))
    except ValueError:
        raise UsageError(None, f"{where}: recorded_at {text!r} is not an ISO 8601 date") from None
    return moment if moment.tzinfo else moment.replace(tzinfo=timezone.utc)


def from_paths(logs: Sequence[Path], robot: Path | None) -> list[FleetEntry]:
    """Entries for logs named on the command line (all with the one ``--robot``, if any)."""
    robot = None if robot is None else robot.absolute()
    return [FleetEntry(Path(log).absolute(), robot_id_from_name(Path(log)), robot, None)
            for log in logs]  # fmt: skip


def read_manifest(path: Path, robot: Path | None) -> list[FleetEntry]:
    """The manifest's rows; ``robot`` is the default robot file for rows without one."""
    try:
        text = path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise UsageError(path, "no such manifest") from None
    except (OSError, UnicodeDecodeError) as err:
        raise UsageError(path, f"cannot read the manifest: {err}") from None
    reader = csv.DictReader(io.StringIO(text, newline=""))  # a quoted field may hold newlines
    rows = list(reader)
    header = [h.strip() for h in (reader.fieldnames or [])]
    missing = [c for c in REQUIRED if c not in header]
    if missing:
        raise UsageError(path, f"manifest lacks the column(s) {', '.join(missing)}"
                         f" (has: {', '.join(header) or 'none'})")  # fmt: skip
    unknown = [c for c in header if c not in REQUIRED + OPTIONAL]
    if unknown:
        raise UsageError(path, f"manifest has unknown column(s) {', '.join(unknown)}")
    base = path.parent
    entries = []
    for number, row in enumerate(rows, start=2):
        row = {k.strip(): (v or "").strip() for k, v in row.items() if k}
        where = f"{path}: row {number}"
        if not row.get("log") or not row.get("robot_id"):
            raise UsageError(None, f"{where}: log and robot_id must not be empty")
        stamp = row.get("recorded_at")
        window = Window(_seconds(row.get("start_s"), "start_s", where),
                        _seconds(row.get("end_s"), "end_s", where))  # fmt: skip
        entries.append(
            FleetEntry(
                log=_resolve(base, row["log"]),
                robot_id=row["robot_id"],
                robot=_resolve(base, row["robot"])
                if row.get("robot")
                else None
                if robot is None
                else robot.absolute(),
                recorded_at=parse_time(stamp, where) if stamp else None,
                window=window,
            )
        )
    if not entries:
        raise UsageError(path, "manifest has no rows")
    return entries


def _seconds(text: str | None, column: str, where: str) -> float | None:
    """A manifest time [s], or None for an empty cell."""
    if not text:
        return None
    try:
        return float(text)
    except ValueError:
        raise UsageError(None, f"{where}: {column} {text!r} is not a number of seconds") from None


def _resolve(base: Path, text: str) -> Path:
    """An absolute path (relative ones from the manifest's folder): workers may run in
    another working directory."""
    path = Path(text)
    return (path if path.is_absolute() else base / path).absolute()
