"""Cost of the Rerun recording relative to the identification it reviews, in one run.

A 10-minute, 7-joint, 1 kHz log is made analytically (multi-sine motor angles and
deflections, torque from the motor-side relation u = J θ̈ + b θ̇ − E q_e, so every
joint identifies), written as MCAP with a 7-link URDF. Timed, best of ``--repeat``:

* identify: ``identify_log`` (read, align, observer, every method; the URDF brings in
  the link side);
* recording: building the review series and writing the .rrd (send_columns, URDF,
  joint transforms, blueprint) — what ``--rrd`` adds: by default each series' envelope
  and every sample near events and large residuals (hgcli.review.decimate), and with
  ``--rrd-full`` every sample.

    python benchmarks/recording.py [--minutes 10] [--repeat 2] [--write-docs]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from docs_table import write_table

from hgcli.app.workflow import identify_log
from hgcli.identify.settings import IdentifySettings
from hgcli.review.recording import write_recording
from hgcli.robot.file import JointSpec, load_robot, robot_toml
from hgcli.signals import TopicSamples
from hgcli.sim.arm_urdf import planar_urdf
from hgcli.sim.presets import build_config
from hgcli.sim.writers import write_log

DATA = Path(__file__).parent / ".data"
JOINTS = tuple(f"joint{i + 1}" for i in range(7))
STIFFNESS = np.linspace(400.0, 1600.0, 7)  # N·m/rad
INERTIA = np.linspace(0.9, 0.3, 7)  # kg·m², link side
VISCOUS = 0.2  # N·m·s/rad


def make_log(minutes: float, out: Path) -> tuple[Path, Path]:
    """(log, robot file) of an analytic 7-joint log."""
    n = int(minutes * 60 * 1000)
    t = np.arange(n) * 1e-3
    rng = np.random.default_rng(0)
    theta = np.zeros((n, 7))
    d_theta, dd_theta, q_e = (np.zeros((n, 7)) for _ in range(3))
    for _ in range(4):
        w = 2 * np.pi * rng.uniform(0.2, 4.0, 7)
        phase = rng.uniform(0, 2 * np.pi, 7)
        a = rng.uniform(0.05, 0.3, 7)
        theta += a * np.sin(w * t[:, None] + phase)
        d_theta += a * w * np.cos(w * t[:, None] + phase)
        dd_theta -= a * w**2 * np.sin(w * t[:, None] + phase)
        q_e += 0.002 * np.sin(1.3 * w * t[:, None] + 2 * phase)
    u = INERTIA * dd_theta + VISCOUS * d_theta - STIFFNESS * q_e
    stamps = 1_767_225_600_000_000_000 + np.arange(n, dtype=np.int64) * 1_000_000
    link = TopicSamples("/joint_states", JOINTS, stamps, theta + q_e, np.full((n, 7), np.nan))
    motor = TopicSamples("/motor_states", JOINTS, stamps, theta, u)
    log = out / "log.mcap"
    write_log(log, [link, motor])
    arm = build_config(7, 2.0, 1000.0).model.arm
    (out / "arm7.urdf").write_text(planar_urdf("arm7", arm, JOINTS))
    specs = tuple(JointSpec(j, float(i)) for j, i in zip(JOINTS, INERTIA, strict=True))
    from hgcli.observer.modes import Hold

    robot = out / "robot.toml"
    robot.write_text(robot_toml("arm7", specs, "arm7.urdf", Hold.FOH))
    return log, robot


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=10.0)
    parser.add_argument("--repeat", type=int, default=2)
    parser.add_argument("--write-docs", action="store_true")
    args = parser.parse_args()
    out = DATA / f"recording-{args.minutes:g}min"
    out.mkdir(parents=True, exist_ok=True)
    log, robot_path = (out / "log.mcap", out / "robot.toml")
    if not log.exists():
        make_log(args.minutes, out)
    robot = load_robot(robot_path)
    settings = IdentifySettings()
    t_identify: list[float] = []
    t_record: dict[bool, list[float]] = {False: [], True: []}
    size = {False: 0, True: 0}
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(args.repeat):
            start = time.perf_counter()
            report = identify_log(log, robot, settings)
            t_identify.append(time.perf_counter() - start)
            for full in (False, True):
                start = time.perf_counter()
                write_recording(Path(tmp) / "fit.rrd", report, full=full)
                t_record[full].append(time.perf_counter() - start)
                size[full] = (Path(tmp) / "fit.rrd").stat().st_size
    errors = [abs(e.stiffness - s) / s for e, s in zip(report.result.joints, STIFFNESS, strict=True)
              if e.stiffness is not None]  # fmt: skip
    a = min(t_identify)
    b, c = min(t_record[False]), min(t_record[True])
    table = "\n".join(
        [
            f"{args.minutes:g}-minute log, 7 joints, 1 kHz ({report.log.used_samples} samples per"
            f" joint), with a 7-link URDF.",
            "",
            "| step | time [s] | ratio to identify | recording [MB] |",
            "|---|---:|---:|---:|",
            f"| identify (read, align, observer; every method the URDF allows) | {a:.2f} | 1 | |",
            f"| `--rrd`: review series + recording (envelope) | {b:.2f} | {b / a:.2f}x |"
            f" {size[False] / 1e6:.0f} |",
            f"| `--rrd --rrd-full`: every sample | {c:.2f} | {c / a:.2f}x |"
            f" {size[True] / 1e6:.0f} |",
            "",
            f"(identification of this analytic log: worst stiffness error {max(errors):.1e})",
        ]
    )
    print(table)
    if args.write_docs:
        write_table("review.md", table)
    sys.exit(0)


if __name__ == "__main__":
    main()
