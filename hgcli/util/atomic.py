"""Output files written the way the shell would, and atomically where a file is replaced.

An output path is one of (:func:`target`):

* ``-``: standard output;
* an existing character device or FIFO (``/dev/null``, ``/dev/stdout``, ``>(jq .)``,
  ``mkfifo``): written to directly, never replaced: renaming a file over
  ``/dev/null`` would turn the machine's /dev/null into a regular file;
* a regular file, or a name not yet taken: written to a temporary file beside it, then
  renamed over it, so a reader never sees half a file and a failure leaves the old one;
  a symbolic link is followed and its target written so (the link stays a link).

Anything else (a directory, a block device, a socket, a symlink loop) is refused. A
temporary file is named after its target, this host and this process; one left by a
process that no longer runs (a kill -9) is removed by the next write of that target.
"""

from __future__ import annotations

import contextlib
import errno
import glob
import os
import shutil
import socket
import stat
import sys
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass
from enum import Enum
from pathlib import Path
from typing import BinaryIO

from hgcli.errors import OutputError, UsageError

STDOUT = "-"


class Kind(Enum):
    """How an output path is written."""

    FILE = "file"  # a temporary file renamed over it
    STREAM = "stream"  # opened and written in place: a FIFO or a character device
    STDOUT = "stdout"


@dataclass(frozen=True)
class Target:
    """Where an output goes: the path as given, how, and (for a file) the real path
    the temporary file is renamed to (a symlink's target)."""

    given: Path
    kind: Kind
    real: Path


def target(path: Path | str) -> Target:
    """Classify an output path (raises :class:`UsageError` for one hgobs never writes)."""
    given = Path(path)
    if str(path) == STDOUT:
        return Target(given, Kind.STDOUT, given)
    try:
        info = os.stat(given)
    except (FileNotFoundError, NotADirectoryError):  # new, or under a file (said by the caller)
        info = None
    except OSError as err:
        if err.errno == errno.ELOOP:
            raise UsageError(given, "is a symbolic link loop") from None
        raise UsageError(given, f"cannot be written: {err.strerror or err}") from None
    if info is None:  # a new file; a dangling symlink's target is created
        return Target(given, Kind.FILE, _real(given))
    if stat.S_ISREG(info.st_mode):
        return Target(given, Kind.FILE, _real(given))
    if stat.S_ISCHR(info.st_mode) or stat.S_ISFIFO(info.st_mode):
        return Target(given, Kind.STREAM, given)
    if stat.S_ISDIR(info.st_mode):
        raise UsageError(given, "is a directory, not a file")
    kind = "a block device" if stat.S_ISBLK(info.st_mode) else "a socket or special file"
    raise UsageError(given, f"is {kind}; outputs are files, FIFOs or character devices")


def _real(path: Path) -> Path:
    real = Path(os.path.realpath(path))
    if real.is_symlink():  # realpath stops at a loop it cannot resolve
        raise UsageError(path, "is a symbolic link loop")
    return real


def _prefix(path: Path) -> str:
    return f".{path.name}.{socket.gethostname()}-"


def _sweep(path: Path) -> None:
    """Remove temporary files of ``path`` left by processes of this host that died."""
    prefix = _prefix(path)
    with contextlib.suppress(OSError):
        for stale in path.parent.glob(f"{glob.escape(prefix)}*.tmp"):
            pid = stale.name[len(prefix) :].split("-", 1)[0]
            if pid.isdigit() and int(pid) != os.getpid() and not _alive(int(pid)):
                with contextlib.suppress(OSError):
                    stale.unlink()


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process
        return True
    return True


@contextlib.contextmanager
def atomic_path(path: Path | str) -> Iterator[Path]:
    """Yield a temporary path for a writer that wants a file name; on success its content
    goes to ``path`` as :func:`target` says (renamed over a file, copied into a stream),
    else it vanishes. A failing write (a full disk, a folder that cannot be written, a
    stream that closed) is an :class:`OutputError`."""
    where = target(path)
    if where.kind is Kind.FILE:
        with _file(where) as temporary:
            yield temporary
        return
    with tempfile.TemporaryDirectory(prefix="hgobs-") as folder:
        temporary = Path(folder) / "output"
        try:
            temporary.touch()
            yield temporary
            if where.kind is Kind.STDOUT:
                sys.stdout.flush()
                with open(temporary, "rb") as source:
                    shutil.copyfileobj(source, sys.stdout.buffer)
                sys.stdout.buffer.flush()
            else:
                with open(temporary, "rb") as source, open(where.given, "wb") as sink:
                    shutil.copyfileobj(source, sink)
        except OSError as err:
            raise OutputError(where.given, f"cannot be written: {err.strerror or err}") from None


@contextlib.contextmanager
def _file(where: Target) -> Iterator[Path]:
    real = where.real
    try:
        real.parent.mkdir(parents=True, exist_ok=True)
        _sweep(real)
        fd, name = tempfile.mkstemp(
            prefix=f"{_prefix(real)}{os.getpid()}-", suffix=".tmp", dir=real.parent
        )
    except OSError as err:
        raise OutputError(where.given, f"cannot be written: {err.strerror or err}") from None
    os.close(fd)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(name, 0o666 & ~umask)  # mkstemp makes 0600; give the file normal permissions
    try:
        yield Path(name)
        os.replace(name, real)
    except BaseException as err:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(name)
        if isinstance(err, OSError):
            raise OutputError(where.given, f"cannot be written: {err.strerror or err}") from None
        raise


@contextlib.contextmanager
def atomic_output(path: Path | str) -> Iterator[BinaryIO]:
    """Yield a binary file; on success it goes to ``path`` (:func:`atomic_path`)."""
    with atomic_path(path) as tmp, open(tmp, "r+b") as handle:
        yield handle
        handle.flush()
        os.fsync(handle.fileno())


def write_text(path: Path | str, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` (:func:`atomic_path`)."""
    with atomic_output(path) as handle:
        handle.write(text.encode("utf-8"))
