"""The fuzz suite's long run: tests/test_fuzz.py with the ``long`` profile.

CI runs a fixed set of examples (profile ``ci``, derandomized); this runs 10× as many,
randomly, on both cores, and reports per target the examples run and the time, beside
the same targets' CI run in the same session (ratios, not absolute times).

    python benchmarks/fuzz.py [--write-docs]
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import time
from pathlib import Path

from docs_table import publish

ROOT = Path(__file__).parents[1]


def session(profile: str) -> tuple[float, dict[str, int], str]:
    """(wall time [s], examples per test, pytest's summary line) of one fuzz session."""
    env = dict(os.environ, HGOBS_FUZZ_PROFILE=profile)
    start = time.perf_counter()
    done = subprocess.run(
        [sys.executable, "-m", "pytest", "tests/test_fuzz.py", "-q", "-n", "2",
         "-p", "no:cacheprovider", "--hypothesis-show-statistics"],
        cwd=ROOT, env=env, capture_output=True, text=True, check=False,
    )  # fmt: skip
    seconds = time.perf_counter() - start
    counts: dict[str, int] = {}
    test = ""
    for line in done.stdout.splitlines():
        named = re.match(r".*tests/test_fuzz.py::(\w+)", line)
        if named:
            test = named.group(1)
        passing = re.search(r"(\d+) passing examples", line)
        if passing and test:
            counts[test] = counts.get(test, 0) + int(passing.group(1))
    summary = done.stdout.strip().splitlines()[-1] if done.stdout.strip() else done.stderr[-300:]
    return seconds, counts, summary


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--write-docs", action="store_true")
    args = parser.parse_args()
    ci_s, ci_counts, ci_summary = session("ci")
    long_s, long_counts, long_summary = session("long")
    lines = ["| target | CI examples | long-run examples |", "|---|---:|---:|"]
    for test in sorted(set(ci_counts) | set(long_counts)):
        lines.append(f"| {test} | {ci_counts.get(test, 0)} | {long_counts.get(test, 0)} |")
    lines += [
        "",
        f"CI profile: {ci_summary} ({ci_s:.0f} s); long profile: {long_summary}"
        f" ({long_s:.0f} s, {long_s / ci_s:.1f}x the CI run).",
    ]
    publish("\n".join(lines), "security.md", "fuzz", args.write_docs)


if __name__ == "__main__":
    main()
