"""Input files checked before anything opens them: a regular file of bounded size.

A FIFO would block a read for ever, ``/dev/zero`` would fill memory, a symbolic link
loop raises where no one expects it. Every input file hgobs reads whole (robot file,
URDF) passes :func:`regular_file` first, and its problem is one line.
"""

from __future__ import annotations

import errno
import os
import stat
from pathlib import Path

from hgcli.errors import HgobsError


def regular_file(
    path: Path, error: type[HgobsError], what: str, max_bytes: int | None = None
) -> int:
    """The size [bytes] of the regular file ``path``; else raises ``error`` saying why:
    missing, a directory, a FIFO or device, a symbolic link loop, or over ``max_bytes``.
    ``what`` names the kind of file ("a URDF")."""
    try:
        info = os.stat(path)
    except FileNotFoundError:
        raise error(path, "does not exist") from None
    except OSError as err:
        if err.errno == errno.ELOOP:
            raise error(path, "is a symbolic link loop") from None
        raise error(path, f"cannot be read: {err.strerror or err}") from None
    if stat.S_ISDIR(info.st_mode):
        raise error(path, f"is a directory, not {what}")
    if not stat.S_ISREG(info.st_mode):
        raise error(path, f"is not a regular file (a FIFO or a device), not {what}")
    if max_bytes is not None and info.st_size > max_bytes:
        raise error(path, f"is {info.st_size / 2**20:.0f} MiB; {what} over"
                          f" {max_bytes >> 20} MiB is refused")  # fmt: skip
    return info.st_size
