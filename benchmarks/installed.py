"""Run hgobs as `pip install .` leaves it: with its modules' bytecode compiled.

An editable install in an environment with ``PYTHONDONTWRITEBYTECODE`` set (as on the
project's machines) compiles every hgcli module from source at each start: 0.1-0.3 s a
fresh process would not pay after a regular install, which compiles at install time.
"""

from __future__ import annotations

import compileall
from pathlib import Path

import hgcli


def compile_package() -> None:
    """Write hgcli's bytecode next to its sources (no-op where it is current)."""
    compileall.compile_dir(str(Path(hgcli.__file__).parent), quiet=1)
