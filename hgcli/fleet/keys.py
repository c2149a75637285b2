"""Which results are done: a content hash per (log, robot, settings), and file stats.

A result is keyed by a BLAKE2b hash of the log's bytes (every file of a ROS 2 bag
directory, by relative path), the robot file and its URDF, the identification options
(:func:`options_digest`) and the hgobs version: change any of them and the log is
identified again. Hashing a fleet of large logs each run would be slow, so the last key
of every log is kept with its files' sizes and modification times; an unchanged stat
reuses the key. As with ``make``, a log whose modification time changed (``touch``) is
identified again.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from pathlib import Path
from typing import Any

from hgcli import __version__
from hgcli.app.document import json_ready

CHUNK = 1 << 20


def _files(path: Path) -> list[tuple[str, Path]]:
    """(name, file) of a log: itself, or every file of a bag directory by relative path."""
    if path.is_dir():
        return [(str(p.relative_to(path)), p) for p in sorted(path.rglob("*")) if p.is_file()]
    return [(path.name, path)]


def stat_signature(path: Path) -> str:
    """Sizes and modification times [ns] of the log's files, as one string."""
    parts = []
    for name, file in _files(path):
        info = file.stat()
        parts.append(f"{name}:{info.st_size}:{info.st_mtime_ns}")
    return "|".join(parts)


def options_digest(options: Any) -> str:
    """32 hex digits naming the identification options (a frozen dataclass tree), as the
    identify document writes values (enums by value, floats by their round-trip text):
    the same in every process and Python version, unlike ``repr``; a field's change or
    rename changes it, a value JSON cannot hold is refused (TypeError)."""
    data = json_ready(dataclasses.asdict(options))
    text = json.dumps(data, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.blake2b(text.encode(), digest_size=16).hexdigest()


def content_key(log: Path, robot: Path | None, urdf: Path | None, options: str) -> str:
    """32 hex digits naming the result of identifying ``log`` with these inputs (``robot``
    None: no robot file, the joints the log names; ``options``: :func:`options_digest`)."""
    digest = hashlib.blake2b(digest_size=16)
    digest.update(f"hgobs {__version__}\n{options}\n".encode())
    inputs = [("log", *f) for f in _files(log)]
    if robot is not None:
        inputs.append(("robot", *_files(robot)[0]))
    if urdf is not None:
        inputs.append(("urdf", *_files(urdf)[0]))
    for role, name, file in inputs:
        digest.update(f"\n{role}:{name}\n".encode())
        with open(file, "rb") as handle:
            while block := handle.read(CHUNK):
                digest.update(block)
    return digest.hexdigest()
