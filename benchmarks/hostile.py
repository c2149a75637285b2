"""Peak memory and time of hgobs on small hostile files, against the shipped fixture.

Each crafted file (a few KB to 1 MB: recursive and unbounded message definitions, a
YAML bomb, trailing bytes, huge values; made as tests/test_hostile_files.py makes
them) goes through ``identify``, ``inspect`` and ``robot init`` in a fresh process;
the baseline is the same command on the shipped fixture in the same run. Bound: every
hostile run under 300 MB peak (VmHWM) and 5 s.

    python benchmarks/hostile.py [--write-docs]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

from docs_table import publish

ROOT = Path(__file__).parents[1]
sys.path.insert(0, str(ROOT))

from tests.peak import peak_run  # noqa: E402  (the tests' own helpers)
from tests.test_hostile_files import (  # noqa: E402
    HEADER_TYPES,
    JOINT_STATE,
    RECURSIVE,
    _rewrite,
    _ros1_bag,
    _rosbag2,
)

FIXTURE = ROOT / "fixtures" / "planar2"


def run(args: list[str]) -> tuple[int, float, float]:
    """(exit code, peak resident memory [MiB], wall time [s]) of one fresh hgobs process."""
    done = peak_run(args, timeout_s=600)
    return done.exit_code, done.peak_bytes / 2**20, done.seconds


def crafted(folder: Path) -> dict[str, Path]:
    log = FIXTURE / "log.mcap"
    files = {}
    for case, (definition, _) in RECURSIVE.items():
        edit = lambda _, d=definition: d  # noqa: E731
        files[f"MCAP, {case} definition"] = _rewrite(log, folder / f"{case}.mcap", edit, count=50)
    files["ROS 1 bag, 2^31 empty elements"] = _ros1_bag(folder / "empty.bag",
                                                        RECURSIVE["empty-array"][0],
                                                        [bytes(64)] * 3)  # fmt: skip
    bomb = _rosbag2(folder / "bomb", JOINT_STATE + HEADER_TYPES, [bytes(64)] * 3)
    levels = ["a: &a [x, x, x, x, x, x, x, x, x, x]"]
    levels += [f"{c}: &{c} [{', '.join(['*' + chr(ord(c) - 1)] * 10)}]" for c in "bcdefghi"]
    meta = bomb / "metadata.yaml"
    meta.write_text(meta.read_text() + "\n".join(levels) + "\n")
    files["rosbag2, YAML bomb in metadata.yaml"] = bomb
    files["MCAP, 64 trailing bytes per message"] = _rewrite(
        log, folder / "trailing.mcap", payload=lambda d, i, t: d + bytes(64), count=200
    )
    return files


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--write-docs", action="store_true")
    args = parser.parse_args()
    robot = str(FIXTURE / "robot.toml")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        inputs = {"the shipped fixture (baseline, 0.9 MB)": FIXTURE / "log.mcap"}
        inputs |= crafted(Path(tmp))
        for label, path in inputs.items():
            commands = (["identify", str(path), "--robot", robot, "-q"], ["inspect", str(path)],
                        ["robot", "init", "--log", str(path)])  # fmt: skip
            for command in commands:
                code, peak, seconds = run(command)
                rows.append((label, command[0] if command[0] != "robot" else "robot init",
                             code, peak, seconds))  # fmt: skip
    base = {cmd: (peak, seconds) for label, cmd, _, peak, seconds in rows[:3]}
    lines = ["| input | command | exit | peak [MiB] | vs. fixture | time [s] | vs. fixture |",
             "|---|---|---:|---:|---:|---:|---:|"]  # fmt: skip
    for label, cmd, code, peak, seconds in rows:
        lines.append(f"| {label} | {cmd} | {code} | {peak:.0f} | {peak / base[cmd][0]:.2f}x |"
                     f" {seconds:.2f} | {seconds / base[cmd][1]:.2f}x |")  # fmt: skip
    worst = max(rows[3:], key=lambda r: r[3])
    lines.append(f"\nWorst hostile peak: {worst[3]:.0f} MiB ({worst[0]}, {worst[1]}); bound 300.")
    publish("\n".join(lines), "security.md", "hostile", args.write_docs)


if __name__ == "__main__":
    main()
