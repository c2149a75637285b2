"""One hgobs run in a fresh process, with its peak resident memory (the kernel's VmHWM)."""

from __future__ import annotations

import subprocess
import sys
import time
from dataclasses import dataclass

_SCRIPT = (
    "import sys\nfrom hgcli.cli.app import main\n"
    "sys.argv = ['hgobs', *sys.argv[1:]]\n"
    "try:\n    main()\nexcept SystemExit as done:\n    code = done.code\n"
    "hwm = [l for l in open('/proc/self/status') if l.startswith('VmHWM')][0]\n"
    "print('PEAK', code, int(hwm.split()[1]) * 1024, file=sys.stderr)\n"
)


@dataclass(frozen=True)
class Run:
    exit_code: int
    peak_bytes: int
    seconds: float  # wall time, interpreter start included
    output: str  # stdout, then stderr without the PEAK line


def peak_run(args: list[str], timeout_s: float = 120.0) -> Run:
    """``hgobs ARGS`` in its own interpreter: exit code, peak memory, time, output."""
    start = time.perf_counter()
    done = subprocess.run([sys.executable, "-c", _SCRIPT, *args], capture_output=True,
                          text=True, timeout=timeout_s, check=False)  # fmt: skip
    seconds = time.perf_counter() - start
    lines = done.stderr.splitlines()
    _, code, peak = next(line for line in reversed(lines) if line.startswith("PEAK")).split()
    rest = "\n".join(line for line in lines if not line.startswith("PEAK"))
    return Run(int(code), int(peak), seconds, done.stdout + rest)
