"""Identification speed against the read bound of the same log, in one run.

Simulated logs (7 links by default, 1 kHz, 2^19 / 2^20 counts/rev link/motor
encoders, torque noise 0.3% of peak, viscous motor friction, URDF: so every method
and every nuisance search runs) of 1, 10 and 60 minutes and of 1, 7 and 14 joints
are written once into benchmarks/.data/ (kept between runs, not committed). The
integrator is a Python loop over samples, about 4x slower than real time for 7 links,
so a long log is simulated as one-minute runs in one vectorized batch (one per seed)
written one after the other with a 1 s gap between them: the log then has one
gap-free segment per minute, and the observer restarts at each, as on a real log
with pauses in its recording.

Timed in this run, each the best of ``--repeat``, each in a fresh process:

* bound: read and zstd-decompress every chunk of the MCAP (nothing decoded);
* identify: ``hgobs identify LOG --robot R`` (default: every method, every nuisance);
* --rrd: the same with ``--rrd`` (the review recording), its time over identify's;
* peak memory (max RSS) of identify.

Prints a Markdown table of times and ratios; ``--write-docs`` puts it into
docs/benchmarks.md between the speed markers.

    python benchmarks/identify_speed.py [--cases 7x1,7x10,7x60,1x10,14x10] [--repeat 2]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numpy as np
from docs_table import publish
from ingest import DATA, floor

from hgcli.logs.contract import TopicContract
from hgcli.logs.writers import LogFormat, write_log
from hgcli.robot import JointSpec, robot_toml
from hgcli.signals import TopicSamples
from hgcli.sim.elastic import ElasticArm
from hgcli.sim.output import joint_names, topics_of
from hgcli.sim.planar import PlanarArm
from hgcli.sim.presets import (
    DEFAULT_LINK_LENGTH_M,
    DEFAULT_LINK_MASS_KG,
    DEFAULT_ROTOR_INERTIA,
    DEFAULT_STIFFNESS,
)
from hgcli.sim.simulate import Sensors, SimConfig, simulate
from hgcli.sim.urdf import planar_urdf

GAP_NS = 1_000_000_000
MINUTE_S = 60.0


def _values(default: tuple[float, ...], joints: int) -> tuple[float, ...]:
    """The 7-link defaults, repeated (and halved per repeat) past 7 joints."""
    return tuple(default[i % 7] * 0.5 ** (i // 7) for i in range(joints))


def arm(joints: int) -> ElasticArm:
    masses, lengths = _values(DEFAULT_LINK_MASS_KG, joints), _values(DEFAULT_LINK_LENGTH_M, joints)
    return ElasticArm(
        arm=PlanarArm(masses, lengths),
        rotor_inertia=_values(DEFAULT_ROTOR_INERTIA, joints),
        stiffness=tuple(max(e, 50.0) for e in _values(DEFAULT_STIFFNESS, joints)),
        viscous_friction=(0.5,) * joints,
        coulomb_friction=(0.0,) * joints,
        cubic_stiffness=(0.0,) * joints,
    )


def case_folder(joints: int, minutes: int) -> Path:
    """benchmarks/.data/speed-<joints>j-<minutes>min/ with log.mcap and robot.toml."""
    folder = DATA / f"speed-{joints}j-{minutes}min"
    log = folder / "log.mcap"
    if log.exists():
        return folder
    folder.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    model = arm(joints)
    config = SimConfig(
        model=model,
        duration_s=MINUTE_S,
        sensors=Sensors(2**19, 2**20, 0.003),
    )
    run = simulate(config, list(range(minutes)))
    names = joint_names(joints)
    parts = []
    for k in range(minutes):
        shift = k * (round(MINUTE_S * 1e9) + GAP_NS)
        written = topics_of(run, k, names, TopicContract())
        parts.append([replace(t, stamps_ns=t.stamps_ns + shift) for t in written])
    topics = [
        TopicSamples(
            topic=parts[0][i].topic,
            names=parts[0][i].names,
            stamps_ns=np.concatenate([p[i].stamps_ns for p in parts]),
            position=np.concatenate([p[i].position for p in parts]),
            effort=np.concatenate([p[i].effort for p in parts]),
        )
        for i in range(len(parts[0]))
    ]
    write_log(log, topics, LogFormat.MCAP)
    urdf = folder / "arm.urdf"
    urdf.write_text(planar_urdf("arm", model.arm, names))
    specs = tuple(JointSpec(j, model.rotor_inertia[i]) for i, j in enumerate(names))
    (folder / "robot.toml").write_text(robot_toml("arm", specs, urdf.name))
    print(f"wrote {log} in {time.perf_counter() - start:.0f} s", file=sys.stderr)
    return folder


def timed(command: list[str]) -> float:
    """Wall time [s] of a fresh process running ``command``."""
    start = time.perf_counter()
    done = subprocess.run(command, capture_output=True, text=True)
    elapsed = time.perf_counter() - start
    if done.returncode not in (0, 1):
        raise SystemExit(f"{' '.join(command)} failed ({done.returncode}): {done.stderr[-2000:]}")
    return elapsed


def peak_of(command: list[str]) -> float:
    """Peak RSS [MiB] of ``command`` alone (GNU time's maximum resident set)."""
    done = subprocess.run(["/usr/bin/time", "-f", "%M", *command], capture_output=True, text=True)
    return float(done.stderr.strip().splitlines()[-1]) / 1024.0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", default="7x1,7x10,1x10,14x10,7x60",
                        help="joints x minutes, comma-separated")  # fmt: skip
    parser.add_argument("--repeat", type=int, default=2)
    parser.add_argument("--write-docs", action="store_true")
    args = parser.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for case in args.cases.split(","):
            joints, minutes = (int(v) for v in case.split("x"))
            folder = case_folder(joints, minutes)
            log, robot = folder / "log.mcap", folder / "robot.toml"
            identify = ["hgobs", "identify", str(log), "--robot", str(robot)]
            rrd = [*identify, "--rrd", str(Path(tmp) / "fit.rrd")]
            bound = min(_seconds(floor, log) for _ in range(args.repeat))
            plain = min(timed(identify) for _ in range(args.repeat))
            review = min(timed(rrd) for _ in range(args.repeat))
            memory = peak_of(identify)
            rows.append(
                (
                    f"{joints}", f"{minutes}", f"{bound:.2f}", f"{plain:.1f}",
                    f"{plain / bound:.1f}x", f"{(review - plain) / bound:.1f}x", f"{memory:.0f}",
                )
            )  # fmt: skip
            print(rows[-1], file=sys.stderr)
    header = ("joints", "minutes", "bound [s]", "identify [s]", "identify / bound",
              "--rrd adds / bound", "peak memory [MiB]")  # fmt: skip
    lines = [
        f"Generated by `python benchmarks/identify_speed.py --cases {args.cases} --repeat"
        f" {args.repeat}` (best of {args.repeat}, each a fresh `hgobs` process). Bound: read"
        " and decompress every chunk of the log.",
        "",
        "| " + " | ".join(header) + " |",
        "|" + "---:|" * len(header),
        *("| " + " | ".join(row) + " |" for row in rows),
    ]
    publish("\n".join(lines), "benchmarks.md", "speed", args.write_docs)
    return 0


def _seconds(run: Callable[[Path], object], path: Path) -> float:
    start = time.perf_counter()
    run(path)
    return time.perf_counter() - start


if __name__ == "__main__":
    raise SystemExit(main())
