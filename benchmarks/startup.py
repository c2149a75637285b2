"""Start-up cost of the quick commands against a bare typer command, in one run.

Times (best of ``--repeat`` fresh processes): ``hgobs --help``, ``hgobs inspect`` on a
ROS 1 bag of a few KB, and the floor: a typer command with one Path argument that
imports numpy and rich and prints an empty table. Target: ``inspect`` ≤ 0.35 s here
(typer is kept below 0.29, which imports pydantic at start-up: pyproject.toml).

    python benchmarks/startup.py [--repeat 10] [--write-docs]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from docs_table import publish
from installed import compile_package

from hgcli.signals import TopicSamples
from hgcli.sim.formats import LogFormat
from hgcli.sim.writers import write_log

FLOOR = """\
from pathlib import Path
from typing import Annotated
import numpy, rich.console, rich.table, typer
app = typer.Typer()
@app.command()
def f(log: Annotated[Path, typer.Argument()], j: bool = False) -> None:
    rich.console.Console().print(rich.table.Table())
@app.command()
def g() -> None: ...
app()
"""


def best(command: list[str], repeat: int) -> float:
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        subprocess.run(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=True)
        times.append(time.perf_counter() - start)
    return min(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=10)
    parser.add_argument("--write-docs", action="store_true")
    args = parser.parse_args()
    compile_package()
    with tempfile.TemporaryDirectory() as tmp:
        n = 6
        stamps = 1_700_000_000_000_000_000 + np.arange(n, dtype=np.int64) * 1_000_000
        bag = Path(tmp) / "small.bag"
        topic = TopicSamples("/joint_states", ("a",), stamps, np.zeros((n, 1)), np.zeros((n, 1)))
        write_log(bag, [topic], LogFormat.ROS1)
        floor_script = Path(tmp) / "floor.py"
        floor_script.write_text(FLOOR)
        hgobs = [sys.executable, "-m", "hgcli"]
        rows = [
            ("typer + numpy + rich, one Path argument (floor)",
             best([sys.executable, str(floor_script), "f", str(bag)], args.repeat)),
            ("hgobs --help", best([*hgobs, "--help"], args.repeat)),
            (f"hgobs inspect ({bag.stat().st_size / 1e3:.1f} KB ROS 1 bag)",
             best([*hgobs, "inspect", str(bag)], args.repeat)),
        ]  # fmt: skip
    floor = rows[0][1]
    lines = [f"| command | best of {args.repeat} [s] | vs. floor |", "|---|---:|---:|"]
    lines += [f"| {label} | {t:.3f} | {t / floor:.2f}x |" for label, t in rows]
    publish("\n".join(lines), "ingestion.md", "startup", args.write_docs)


if __name__ == "__main__":
    main()
