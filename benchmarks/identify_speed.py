"""Identification speed against the read bound of the same log, in one run.

Simulated logs (the simulator's default arm, 1 kHz, 2^19 / 2^20 counts/rev link/motor
encoders, torque noise 0.3% of peak, viscous motor friction, URDF: so every method
and every nuisance search runs) of 1, 10 and 60 minutes and of 1, 7 and 14 joints
(two 7-link arms on one base) are written once into benchmarks/.data/ (kept between
runs, not committed). The integrator is a Python loop over samples, about 4x slower
than real time for 7 links, so a long log is simulated as one-minute runs in one
vectorized batch (one per seed) written one after the other with a 1 s gap between
them: the log then has one gap-free segment per minute, and the observer restarts at
each, as on a real log with pauses in its recording.

Timed in this run, each the best of ``--repeat``, each in a fresh process:

* bound: a fresh Python process reading the log with the ``mcap`` library's
  ``StreamReader`` (``emit_chunks=True``) and zstd-decompressing every chunk, nothing
  decoded: what any Python tool that reads an MCAP pays (:data:`BOUND`);
* identify: ``hgobs identify LOG --robot R`` (default: every method, every nuisance);
* --rrd: the same with ``--out`` and ``--rrd`` (the review recording): what the
  recording adds is the time from the JSON's last write to the recording's (the files'
  modification times), median of ``--repeat``. (The difference of two whole runs, 30 s
  and more on the 10-minute log, has a spread of seconds: larger than what is measured.)
  rerun's import, started in a background thread when identify begins, is inside the
  identification's time, as it is for a user;
* peak memory (max RSS) of identify.

Prints a Markdown table of times and ratios; ``--write-docs`` puts it into
docs/benchmarks.md between the speed markers.

    python benchmarks/identify_speed.py [--cases 7x1,7x10,7x60,1x10,14x10] [--repeat 2]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from docs_table import publish
from ingest import DATA
from installed import compile_package

from hgcli.logs.contract import TopicContract
from hgcli.robot.file import JointSpec, robot_toml
from hgcli.signals import TopicSamples
from hgcli.sim.arm_urdf import planar_urdf
from hgcli.sim.elastic import ElasticArm
from hgcli.sim.formats import LogFormat
from hgcli.sim.output import joint_names
from hgcli.sim.planar import PlanarArm
from hgcli.sim.presets import (
    DEFAULT_LINK_LENGTH_M,
    DEFAULT_LINK_MASS_KG,
    DEFAULT_ROTOR_INERTIA,
    DEFAULT_STIFFNESS,
)
from hgcli.sim.simulate import Sensors, SimConfig, simulate
from hgcli.sim.writers import write_log

GAP_NS = 1_000_000_000
BOUND = """\
import sys
import zstandard
from mcap.records import Chunk
from mcap.stream_reader import StreamReader
decompressor, total = zstandard.ZstdDecompressor(), 0
with open(sys.argv[1], "rb") as stream:
    for record in StreamReader(stream, emit_chunks=True).records:
        if isinstance(record, Chunk):
            total += len(decompressor.decompress(record.data, record.uncompressed_size))
print(total)
"""
MINUTE_S = 60.0


def arm(joints: int) -> ElasticArm:
    """The simulator's default arm of ``joints`` links (at most 7), viscous friction."""
    return ElasticArm(
        arm=PlanarArm(DEFAULT_LINK_MASS_KG[:joints], DEFAULT_LINK_LENGTH_M[:joints]),
        rotor_inertia=DEFAULT_ROTOR_INERTIA[:joints],
        stiffness=DEFAULT_STIFFNESS[:joints],
        viscous_friction=(0.5,) * joints,
        coulomb_friction=(0.0,) * joints,
        cubic_stiffness=(0.0,) * joints,
    )


def _urdf(model: ElasticArm, arms: int) -> str:
    """One URDF of ``arms`` copies of the arm on one base (joints joint1..joint{7·arms})."""
    n = model.dof
    texts = []
    for k in range(arms):
        names = tuple(f"joint{k * n + i + 1}" for i in range(n))
        text = planar_urdf("arm", model.arm, names)
        if k:
            text = text.replace('name="link', f'name="arm{k}_link')
            text = text.replace('link="link', f'link="arm{k}_link')
        texts.append(text)
    body = "".join(t.split('<link name="base_link"/>\n', 1)[1].rsplit("</robot>", 1)[0]
                   for t in texts)  # fmt: skip
    return (
        texts[0].split('<link name="base_link"/>\n', 1)[0]
        + '<link name="base_link"/>\n'
        + body
        + "</robot>\n"
    )


def case_folder(joints: int, minutes: int) -> Path:
    """benchmarks/.data/speed-<joints>j-<minutes>min/ with log.mcap and robot.toml; more
    than 7 joints are two (or more) arms of the same kind on one base, simulated in the
    same batch."""
    folder = DATA / f"speed-{joints}j-{minutes}min"
    log = folder / "log.mcap"
    if log.exists():
        return folder
    folder.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    arms = -(-joints // 7)
    model = arm(joints // arms)
    config = SimConfig(model=model, duration_s=MINUTE_S, sensors=Sensors(2**19, 2**20, 0.003))
    run = simulate(config, list(range(minutes * arms)))
    names = joint_names(arms * model.dof)
    link, motor = TopicContract().link, TopicContract().motor
    stamps, link_rad, motor_rad, torque = [], [], [], []
    for k in range(minutes):
        runs = range(k * arms, (k + 1) * arms)
        stamps.append(run.stamps_ns + k * (round(MINUTE_S * 1e9) + GAP_NS))
        link_rad.append(np.hstack([run.measured_link_rad[r] for r in runs]))
        motor_rad.append(np.hstack([run.measured_motor_rad[r] for r in runs]))
        torque.append(np.hstack([run.measured_torque_nm[r] for r in runs]))
    stamps_ns = np.concatenate(stamps)
    topics = [
        TopicSamples(link, names, stamps_ns, np.concatenate(link_rad),
                     np.full((stamps_ns.size, len(names)), np.nan)),
        TopicSamples(motor, names, stamps_ns, np.concatenate(motor_rad), np.concatenate(torque)),
    ]  # fmt: skip
    write_log(log, topics, LogFormat.MCAP)
    urdf = folder / "arm.urdf"
    urdf.write_text(_urdf(model, arms))
    inertia = model.rotor_inertia * arms
    specs = tuple(JointSpec(j, inertia[i]) for i, j in enumerate(names))
    (folder / "robot.toml").write_text(robot_toml("arm", specs, urdf.name))
    print(f"wrote {log} in {time.perf_counter() - start:.0f} s", file=sys.stderr)
    return folder


def timed(command: list[str], environment: dict[str, str] | None = None) -> float:
    """Wall time [s] of a fresh process running ``command`` (with ``environment`` added)."""
    start = time.perf_counter()
    done = subprocess.run(
        command,
        capture_output=True,
        text=True,
        env=None if environment is None else {**os.environ, **environment},
    )
    elapsed = time.perf_counter() - start
    if done.returncode not in (0, 1):
        raise SystemExit(f"{' '.join(command)} failed ({done.returncode}): {done.stderr[-2000:]}")
    return elapsed


def recording_step(command: list[str], out: Path, rrd: Path) -> float:
    """Wall time [s] from ``command``'s JSON (``out``) to its recording (``rrd``) written."""
    timed(command)
    return (rrd.stat().st_mtime_ns - out.stat().st_mtime_ns) * 1e-9


def peak_of(command: list[str]) -> float:
    """Peak RSS [MiB] of ``command`` alone (GNU time's maximum resident set)."""
    done = subprocess.run(["/usr/bin/time", "-f", "%M", *command], capture_output=True, text=True)
    return float(done.stderr.strip().splitlines()[-1]) / 1024.0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", default="7x1,7x10,7x60,1x10,14x10",
                        help="joints x minutes, comma-separated")  # fmt: skip
    parser.add_argument("--repeat", type=int, default=2)
    parser.add_argument("--rrd-cases", default="7x1,7x10",
                        help="cases also timed with --rrd (the recording of 60 minutes"
                             " holds 5 GB)")  # fmt: skip
    parser.add_argument("--write-docs", action="store_true")
    args = parser.parse_args()
    compile_package()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for case in args.cases.split(","):
            joints, minutes = (int(v) for v in case.split("x"))
            folder = case_folder(joints, minutes)
            log, robot = folder / "log.mcap", folder / "robot.toml"
            identify = ["hgobs", "identify", str(log), "--robot", str(robot)]
            out, fit = Path(tmp) / "fit.json", Path(tmp) / "fit.rrd"
            rrd = [*identify, "--out", str(out), "--rrd", str(fit)]
            bound = min(timed([sys.executable, "-c", BOUND, str(log)]) for _ in range(args.repeat))
            plain = min(timed(identify) for _ in range(args.repeat))
            with_rrd = case in args.rrd_cases.split(",")
            steps = [recording_step(rrd, out, fit) for _ in range(args.repeat)] if with_rrd else []
            review = float(np.median(steps)) if steps else None
            memory = peak_of(identify)
            rows.append(
                (
                    f"{joints}", f"{minutes}", f"{bound:.2f}", f"{plain:.1f}",
                    f"{plain / bound:.1f}x",
                    "" if review is None else f"{review / bound:.2f}x", f"{memory:.0f}",
                )
            )  # fmt: skip
            print(rows[-1], file=sys.stderr)
    header = ("joints", "minutes", "bound [s]", "identify [s]", "identify / bound",
              "--rrd adds / bound", "peak memory [MiB]")  # fmt: skip
    lines = [
        f"Generated by `python benchmarks/identify_speed.py --cases {args.cases} --repeat"
        f" {args.repeat}` (best of {args.repeat}, each a fresh process). Bound: a Python"
        " process reading the log with mcap's `StreamReader` (`emit_chunks=True`) and"
        " zstd-decompressing every chunk. --rrd adds: from the JSON written to the recording"
        " written, median.",
        "",
        "| " + " | ".join(header) + " |",
        "|" + "---:|" * len(header),
        *("| " + " | ".join(row) + " |" for row in rows),
    ]
    publish("\n".join(lines), "benchmarks.md", "speed", args.write_docs)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
