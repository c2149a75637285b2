"""Peak memory of the ``hgobs batch`` process: bounded by the logs in flight, not the fleet.

A 2-s simulated log is copied under ``--logs`` names (distinct logs to the batch: one
task each) and batched on 2 local workers, once with a quarter of the copies (the
baseline, in the same run) and once with all; each in a fresh process whose peak
resident memory (VmHWM) is read at its end. Bounded memory: the ratio stays near 1
(before the in-flight bound every task was submitted at once and each finished one
kept its result in the client, ~3 MB a log on a 7-joint fleet).

    python benchmarks/batch_memory.py [--logs 160] [--write-docs]
"""

from __future__ import annotations

import argparse
import csv
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from docs_table import publish

sys.path.insert(0, str(Path(__file__).parents[1]))
from tests.peak import peak_run


def batch(folder: Path, logs: int, source: Path, robot: Path) -> tuple[float, float]:
    """(peak resident memory of the batch process [MiB], wall time [s]) over ``logs``
    copies of ``source``."""
    manifest = folder / f"manifest-{logs}.csv"
    copies = folder / f"logs-{logs}"
    copies.mkdir()
    with manifest.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["log", "robot_id", "recorded_at"])
        for i in range(logs):
            copy = copies / f"r{i:04d}_log.mcap"
            shutil.copyfile(source, copy)
            writer.writerow([copy, f"r{i:04d}", "2026-01-01"])
    done = peak_run(["batch", "--manifest", str(manifest), "--robot", str(robot),
                     "--out-dir", str(folder / f"out-{logs}"), "--workers", "2", "-q"],
                    timeout_s=3600)  # fmt: skip
    if done.exit_code != 0:
        raise SystemExit(f"batch of {logs} logs exited {done.exit_code}: {done.output[-2000:]}")
    return done.peak_bytes / 2**20, done.seconds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--logs", type=int, default=160)
    parser.add_argument("--write-docs", action="store_true")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        subprocess.run([sys.executable, "-m", "hgcli", "simulate", str(folder / "sim"),
                        "--duration", "2"], check=True, capture_output=True)  # fmt: skip
        source, robot = folder / "sim" / "log.mcap", folder / "sim" / "robot.toml"
        runs = [(n, *batch(folder, n, source, robot)) for n in (args.logs // 4, args.logs)]
    (n0, peak0, s0), (n1, peak1, s1) = runs
    lines = ["| logs (2-s, 2 joints) | peak of the batch process [MiB] | vs. baseline | wall [s] |",
             "|---:|---:|---:|---:|",
             f"| {n0} (baseline) | {peak0:.0f} | 1.00x | {s0:.0f} |",
             f"| {n1} | {peak1:.0f} | {peak1 / peak0:.2f}x | {s1:.0f} |"]  # fmt: skip
    publish("\n".join(lines), "fleet.md", "batch-memory", args.write_docs)


if __name__ == "__main__":
    main()
