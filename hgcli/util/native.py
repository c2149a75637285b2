"""What native libraries print on the process' stderr, caught and said our way.

urdfdom (inside pinocchio) writes its parse errors straight to file descriptor 2
("Error:   Failed to find root link ...  at line 274 in .../model.cpp"), past
Python's ``sys.stderr``. :func:`captured_stderr` points descriptor 2 at a temporary
file around such a call, so that the text can become part of one hgobs line.
"""

from __future__ import annotations

import contextlib
import os
import sys
import tempfile
from collections.abc import Iterator


class Captured:
    """The text a block wrote to descriptor 2 (filled when the block ends)."""

    def __init__(self) -> None:
        self.text = ""

    def lines(self) -> list[str]:
        """Its lines without the libraries' source locations ("at line N in file.cpp")."""
        kept = []
        for line in self.text.splitlines():
            line = line.strip()
            if line and not (line.startswith("at line ") and " in " in line):
                kept.append(line.removeprefix("Error:").strip())
        return kept


@contextlib.contextmanager
def captured_stderr() -> Iterator[Captured]:
    """Descriptor 2 into a buffer for the block (Python's sys.stderr flushed first)."""
    captured = Captured()
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile(mode="w+b") as sink:
        os.dup2(sink.fileno(), 2)
        try:
            yield captured
        finally:
            sys.stderr.flush()
            os.dup2(saved, 2)
            os.close(saved)
            sink.seek(0)
            captured.text = sink.read().decode("utf-8", errors="replace")
