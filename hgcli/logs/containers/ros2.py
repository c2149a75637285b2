"""ROS 2 bags: a directory with metadata.yaml and sqlite3 (.db3) or MCAP storage files.

The storage files are read directly (sqlite3 from the standard library, MCAP by
:mod:`hgcli.logs.containers.mcap`) rather than through rosbags' reader, which yields
one message at a time. sqlite3 files are opened read-only and immutable, so
nothing is ever written next to the input; a ``-wal`` journal left by a crash
is applied by copying the database and journal to a temporary directory first.
A corrupt page costs only the rows stored on it: reading resumes after them and
the loss is reported.
"""

from __future__ import annotations

import shutil
import sqlite3
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from hgcli.logs.containers.base import Connection, ContainerReader, RawBatch, Scan, Wanted
from hgcli.util.text import printable

SQLITE_REMEDY = "`sqlite3 FILE .recover | sqlite3 NEW.db3` salvages the readable rows"
REINDEX = "`ros2 bag reindex DIR` recreates metadata.yaml"
FETCH_ROWS = 20_000  # rows per sqlite fetch; bounds memory
RECOVERED_RUN = 1_000  # readable rows in a row after which scanning resumes


MAX_METADATA_BYTES = 4 << 20  # metadata.yaml of a bag of thousands of files: a few 100 KB


def _metadata(directory: Path, scan: Scan) -> dict[str, object] | None:
    """metadata.yaml's ``rosbag2_bagfile_information``, or None (with a note) when it is
    missing, unreadable or beyond the bounds: over MAX_METADATA_BYTES, or with YAML
    aliases (rosbag2 writes none; expanded, 1.5 KB of them become gigabytes)."""
    meta = directory / "metadata.yaml"
    if not meta.is_file():
        return None
    size = meta.stat().st_size
    if size > MAX_METADATA_BYTES:
        scan.notes.append(f"{meta} is {size >> 20} MiB, over hgobs' limit of"
                          f" {MAX_METADATA_BYTES >> 20} MiB; read the storage files")  # fmt: skip
        return None
    import yaml

    try:
        document = yaml.load(meta.read_text(encoding="utf-8"), Loader=_no_alias_loader())
        info = document["rosbag2_bagfile_information"]
    except (yaml.YAMLError, KeyError, TypeError, UnicodeDecodeError, RecursionError) as err:
        scan.notes.append(f"{meta} is unreadable ({type(err).__name__}); read the storage files")
        return None
    return info if isinstance(info, dict) else None


def _no_alias_loader() -> type:
    import yaml

    class Loader(yaml.SafeLoader):  # type: ignore[misc]  # PyYAML ships no types
        """PyYAML's safe loader refusing aliases (``*name``) before it expands any."""

        def compose_node(self, parent: Any, index: Any) -> Any:
            if self.check_event(yaml.AliasEvent):
                event = self.peek_event()
                raise yaml.composer.ComposerError(
                    None, None, "aliases are refused", event.start_mark
                )
            return super().compose_node(parent, index)

    return Loader


def _storage_files(directory: Path) -> list[Path]:
    return sorted(p for p in directory.iterdir() if p.suffix in (".db3", ".mcap") and p.is_file())


def read_directory(
    directory: Path, scan: Scan, want: Wanted
) -> Iterator[tuple[Connection, RawBatch]]:
    """Every storage file of the bag in ``directory``, in the order metadata.yaml lists them."""
    from hgcli.logs.containers import mcap

    scan.container = "ROS 2 bag"
    info = _metadata(directory, scan)
    if info is None:
        files = _storage_files(directory)
        if not files:
            if not any(directory.iterdir()):
                raise scan.fail("is an empty directory, not a ROS 2 bag")
            raise scan.fail("is not a ROS 2 bag (no metadata.yaml, no .db3 or .mcap files)")
        scan.notes.append(
            f"no metadata.yaml; read the storage files {', '.join(f.name for f in files)}"
            f" ({REINDEX})"
        )
    else:
        compression = str(info.get("compression_format") or "")
        if compression:
            raise scan.fail(
                f"is a {compression}-compressed rosbag2 bag (mode"
                f" {info.get('compression_mode')}), which hgobs does not read; decompress it"
                " with `ros2 bag decompress` or `ros2 bag convert`"
            )
        names = info.get("relative_file_paths") or []
        files = [_listed(directory, str(n)) for n in names] if isinstance(names, list) else []
        inside = directory.resolve()
        outside = [f for f in files if not f.resolve().is_relative_to(inside)]
        shown = ", ".join(printable(str(f)) for f in outside[:5])
        if outside:  # a bag is its folder: a path out of it is damage or a trap, not data
            scan.lose(f"metadata.yaml lists storage files outside the bag folder, not read:"
                      f" {shown}{' ...' if len(outside) > 5 else ''}")  # fmt: skip
            files = [f for f in files if f not in outside]
        absent = [f for f in files if not f.is_file()]
        if absent:
            names = ", ".join(f.name for f in absent)
            scan.lose(f"storage files listed in metadata.yaml are missing: {names}")
        files = [f for f in files if f.is_file()] or _storage_files(directory)
        if not files and outside:
            raise scan.fail("metadata.yaml lists only storage files outside the bag folder,"
                            f" not read: {shown}")  # fmt: skip
        if not files:
            raise scan.fail("metadata.yaml lists no storage file that exists")
    for file in files:
        reader: ContainerReader = mcap.read if file.suffix == ".mcap" else read_sqlite
        yield from reader(file, scan, want)
    scan.container = f"ROS 2 bag ({len(files)} {'file' if len(files) == 1 else 'files'})"


def _listed(directory: Path, name: str) -> Path:
    """A storage file metadata.yaml lists. Relative to the bag folder, or (metadata
    version ≤ 3) with the folder's own name in front: ``bag/bag_0.db3``."""
    path = directory / name
    prefixed = Path(name)
    if not path.is_file() and len(prefixed.parts) > 1 and (directory / prefixed.name).is_file():
        return directory / prefixed.name
    return path


def read_storage_file(
    path: Path, scan: Scan, want: Wanted, reader: ContainerReader
) -> Iterator[tuple[Connection, RawBatch]]:
    """One storage file given directly; notes when it is part of a larger bag."""
    info = _metadata(path.parent, scan)
    if info is not None:
        names = info.get("relative_file_paths") or []
        if isinstance(names, list) and len(names) > 1 and path.name in map(str, names):
            scan.notes.append(
                f"{path.name} is 1 of {len(names)} files of the bag {path.parent};"
                " pass the directory to read them all"
            )
    yield from reader(path, scan, want)


def read_sqlite(path: Path, scan: Scan, want: Wanted) -> Iterator[tuple[Connection, RawBatch]]:
    """Messages of the wanted topics from a rosbag2 sqlite3 storage file."""
    size, base = scan.start("ROS 2 bag (sqlite3)", SQLITE_REMEDY, path)
    wal = path.with_name(path.name + "-wal")
    with tempfile.TemporaryDirectory(prefix="hgobs-") as tmp:
        if wal.is_file() and wal.stat().st_size > 0:
            copy = Path(tmp) / path.name
            shutil.copyfile(path, copy)
            shutil.copyfile(wal, Path(tmp) / wal.name)
            db = sqlite3.connect(copy)
            scan.notes.append(
                f"applied the write-ahead journal {wal.name} left by an unclean stop"
                " (read from a copy; the input is untouched)"
            )
        else:
            db = sqlite3.connect(f"{path.resolve().as_uri()}?mode=ro&immutable=1", uri=True)
        try:
            yield from _sqlite_messages(db, scan, want, base, size)
        except sqlite3.DatabaseError as err:
            raise scan.fail(f"is not a readable rosbag2 sqlite3 database ({err})") from err
        finally:
            db.close()
    scan.bytes_done = base + size


def _connections(db: sqlite3.Connection, scan: Scan) -> dict[int, Connection]:
    tables = {r[0] for r in db.execute("SELECT name FROM sqlite_master WHERE type='table'")}
    if not {"topics", "messages"} <= tables:
        raise scan.fail("is an sqlite3 database but not a rosbag2 bag (no topics/messages tables)")
    definitions: dict[str, tuple[str, str]] = {}
    if "message_definitions" in tables:
        for msgtype, fmt, text in db.execute(
            "SELECT topic_type, encoding, encoded_message_definition FROM message_definitions"
        ):
            definitions[msgtype] = (str(text), str(fmt))
    out = {}
    for tid, name, msgtype, fmt in db.execute(
        "SELECT id, name, type, serialization_format FROM topics ORDER BY id"
    ):
        text, def_format = definitions.get(msgtype, ("", ""))
        conn = Connection(f"{scan.path.name}:{tid}", name, msgtype, fmt, text, def_format)
        scan.connections[f"{name} {msgtype}"] = conn
        out[int(tid)] = conn
    return out


def _sqlite_messages(
    db: sqlite3.Connection, scan: Scan, want: Wanted, base: int, size: int
) -> Iterator[tuple[Connection, RawBatch]]:
    connections = _connections(db, scan)
    wanted = {tid: c for tid, c in connections.items() if want(c)}
    if not wanted:
        return
    (last_id,) = db.execute("SELECT max(id) FROM messages").fetchone()
    if last_id is None:
        return
    marks = ",".join("?" * len(wanted))
    query = (
        f"SELECT id, topic_id, timestamp, data FROM messages"
        f" WHERE id > ? AND topic_id IN ({marks}) ORDER BY id"
    )
    after = 0
    while after < last_id:
        try:
            cursor = db.execute(query, (after, *wanted))
            while rows := cursor.fetchmany(FETCH_ROWS):
                after = int(rows[-1][0])
                yield from _batches(rows, wanted)
                scan.bytes_done = base + int(size * after / last_id)
            return
        except sqlite3.DatabaseError as err:
            salvaged, after = _salvage(db, after, int(last_id), wanted, scan, err)
            yield from _batches(salvaged, wanted)


def _salvage(
    db: sqlite3.Connection,
    after: int,
    last_id: int,
    wanted: dict[int, Connection],
    scan: Scan,
    err: sqlite3.DatabaseError,
) -> tuple[list[tuple[int, int, int, bytes]], int]:
    """Rows past ``after`` read one by one until reading works again; unreadable ones reported.

    A corrupt page makes a scan fail somewhere inside the block it was fetching,
    so the rows from ``after`` on are looked up singly by id (a b-tree lookup);
    after ``RECOVERED_RUN`` good rows in a row the caller resumes scanning. Long
    unreadable runs (a corrupt interior page) are skipped with growing strides.
    """
    rows: list[tuple[int, int, int, bytes]] = []
    probe, good, stride = after + 1, 0, 1
    bad_from: int | None = None
    lookup = "SELECT id, topic_id, timestamp, data FROM messages WHERE id = ?"

    def report(upto: int) -> None:
        if bad_from is not None:
            near = [r[2] for r in rows[-1:]]
            scan.lose(
                f"{scan.path.name}: rows {bad_from} to {upto} are unreadable ({err})",
                near[0] if near else None,
                None,
            )

    while probe <= last_id and good < RECOVERED_RUN:
        try:
            row = db.execute(lookup, (probe,)).fetchone()
        except sqlite3.DatabaseError:
            bad_from = probe if bad_from is None else bad_from
            good = 0
            stride = min(stride * 2, 4096) if probe - bad_from > 10_000 else 1
            probe += stride
            continue
        report(probe - 1)
        bad_from, stride = None, 1
        good += 1
        if row is not None and int(row[1]) in wanted:
            rows.append(row)
        probe += 1
    report(min(probe, last_id))
    return rows, probe - 1


def _batches(
    rows: list[tuple[int, int, int, bytes]], wanted: dict[int, Connection]
) -> Iterator[tuple[Connection, RawBatch]]:
    topic_ids = np.fromiter((r[1] for r in rows), dtype=np.int64, count=len(rows))
    for tid, conn in wanted.items():
        pick = np.flatnonzero(topic_ids == tid)
        if pick.size == 0:
            continue
        payloads = [rows[i][3] for i in pick.tolist()]
        lengths = np.fromiter(map(len, payloads), dtype=np.int64, count=len(payloads))
        offsets = np.concatenate([[0], np.cumsum(lengths)[:-1]]).astype(np.int64)
        stamps = np.fromiter((rows[i][2] for i in pick.tolist()), dtype=np.int64, count=pick.size)
        data = np.frombuffer(b"".join(payloads), dtype=np.uint8)
        yield conn, RawBatch(data, offsets, lengths, stamps)
