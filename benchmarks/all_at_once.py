"""Every nuisance at once: do the 95% intervals of E and of each nuisance still cover?

    python benchmarks/all_at_once.py [--seeds 144] [--duration 20] [--workers 2] [--docs]

The 2-link arm with the worst of what real logs bring, all in one log, written as an
MCAP by ``hgobs simulate``'s own writer and identified by ``hgobs identify``'s path
(reading, alignment, every method; a URDF is given): a 3 ms torque delay, logged
torque = 1.08 × acting + 0.3 N·m, the link clock 1.5 ms ahead, motor encoders zeroed
0.02 / −0.01 rad off, 2^16 / 2^18 counts/rev encoders, torque noise 2% of peak, viscous
and Coulomb friction, 0.5% of single messages lost per topic, two 100 ms bursts lost,
and the motor topic listing the joints reversed with an extra joint on the link topic.
The seeds' runs are simulated in vectorized batches, one per worker process.

Per unknown: how often its 95% interval (E: the reported ``stiffness_ci95``; the
nuisances: ±1.96σ) holds the truth, over joints × seeds (calibrated: 0.90-0.99 for
the sample sizes here), and the mean and RMS of z = (estimate − truth)/σ; a nuisance
reported without σ (not identifiable) is counted apart. Also: how many joints were
warned of a nonlinear spring (the spring is linear: every warning is a false alarm).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from compare_methods import configuration
from docs_table import publish

from hgcli.app.workflow import identify_log
from hgcli.identify.settings import IdentifySettings
from hgcli.identify.unknowns import Unknown, header
from hgcli.robot.file import load_robot
from hgcli.sim.output import write_simulation
from hgcli.sim.simulate import SimConfig, simulate
from hgcli.sim.timing import LogTiming, TopicSchedule

DELAY_S = 0.003
SCALE, OFFSET_NM = 1.08, 0.3
CLOCK_S = 0.0015
MOTOR_OFFSET_RAD = (0.02, -0.01)
STIFFER = (3.9e4, 1.0e5)  # k3 [N·m/rad³]: about 20% stiffer at the largest deflection


def scenario(duration_s: float, cubic: bool = False) -> tuple[SimConfig, LogTiming]:
    base = configuration(2, True, duration_s)
    if cubic:
        base = replace(base, model=replace(base.model, cubic_stiffness=STIFFER))
    sensors = replace(base.sensors, link_encoder_cpr=2**16, motor_encoder_cpr=2**18,
                      torque_noise_fraction=0.02, torque_scale=SCALE,
                      torque_offset_nm=OFFSET_NM, motor_offset_rad=MOTOR_OFFSET_RAD)  # fmt: skip
    config = replace(base, sensors=sensors, torque_delay_s=DELAY_S)
    rate = config.sample_rate_hz
    timing = LogTiming(TopicSchedule(rate), TopicSchedule(rate), drop_bursts=2, drop_burst_s=0.1,
                       drop_fraction=0.005)  # fmt: skip
    return config, timing


def truths(config: SimConfig, i: int) -> dict[Unknown, float]:
    return {
        Unknown.STIFFNESS: config.model.stiffness[i],
        Unknown.TORQUE_DELAY: DELAY_S,
        Unknown.TORQUE_SCALE: SCALE,
        Unknown.TORQUE_OFFSET: OFFSET_NM,
        Unknown.LINK_CLOCK_OFFSET: CLOCK_S,
        Unknown.DEFLECTION_OFFSET: -MOTOR_OFFSET_RAD[i],
    }


@dataclass(frozen=True)
class JointOutcome:
    """One joint of one log: per unknown (z, covered) or None (no σ), and what it warned."""

    found: dict[Unknown, tuple[float, bool] | None]
    nonlinear_warning: bool
    used_percent: int


def _outcomes(numbers: list[int], duration_s: float, cubic: bool) -> list[JointOutcome]:
    """The joints of the logs of seeds ``numbers`` (simulated in one batch)."""
    config, timing = scenario(duration_s, cubic)
    run = simulate(config, numbers)
    out = []
    with tempfile.TemporaryDirectory() as tmp:
        for b, seed in enumerate(numbers):
            files = write_simulation(Path(tmp) / str(seed), config, seed, "planar2",
                                     timing=timing, clock_offset_s=CLOCK_S,
                                     simulated=(run, b))  # fmt: skip
            robot = load_robot(files.robot)
            report = identify_log(files.log, robot, IdentifySettings(), robot.topics)
            total = max(report.log.samples.values())
            used = round(100 * report.log.used_samples / total)
            for i, joint in enumerate(report.result.joints):
                found: dict[Unknown, tuple[float, bool] | None] = {}
                for unknown, truth in truths(config, i).items():
                    q = joint.get(unknown)
                    if q is None or q.std is None or not q.std > 0:
                        found[unknown] = None
                        continue
                    if unknown is Unknown.STIFFNESS and joint.stiffness_ci95 is not None:
                        low, high = joint.stiffness_ci95
                        inside = low <= truth <= high
                    else:
                        inside = abs(q.value - truth) <= 1.96 * q.std
                    found[unknown] = ((q.value - truth) / q.std, inside)
                warned = any("nonlinear" in w for w in joint.warnings)
                out.append(JointOutcome(found, warned, used))
    return out


def study(
    seeds: int, duration_s: float, cubic: bool = False, workers: int = 1
) -> tuple[dict[Unknown, dict[str, float]], dict[str, int]]:
    """The table over ``seeds`` logs, their chunks run in ``workers`` processes."""
    numbers = list(range(3000, 3000 + seeds))
    chunks = [numbers[k::workers] for k in range(workers) if numbers[k::workers]]
    with ProcessPoolExecutor(max_workers=workers) as pool:
        parts = pool.map(_outcomes, chunks, [duration_s] * len(chunks), [cubic] * len(chunks))
        joints = [j for part in parts for j in part]
    table = {}
    for unknown in truths(scenario(duration_s)[0], 0):
        pairs = [j.found[unknown] for j in joints]
        z = np.array([p[0] for p in pairs if p is not None])
        covered = [p[1] for p in pairs if p is not None]
        table[unknown] = {
            "n": float(z.size),
            "coverage": float(np.mean(covered)) if z.size else float("nan"),
            "mean z": float(np.mean(z)) if z.size else float("nan"),
            "rms z": float(np.sqrt(np.mean(z**2))) if z.size else float("nan"),
            "no σ": float(sum(p is None for p in pairs)),
        }
    counts = {"joints": len(joints),
              "nonlinear warnings": sum(j.nonlinear_warning for j in joints),
              "used samples min %": min(j.used_percent for j in joints)}  # fmt: skip
    return table, counts


def nonlinear_warnings(seeds: int, duration_s: float, workers: int) -> str:
    """The same logs with a spring about 20% stiffer at its largest deflection."""
    counts = study(seeds, duration_s, cubic=True, workers=workers)[1]
    return (f"With springs about 20% stiffer at the largest deflection (k3 = {STIFFER[0]:g},"
            f" {STIFFER[1]:g} N·m/rad³), the same logs warn of a nonlinear spring on"
            f" {counts['nonlinear warnings']} of {counts['joints']} joints.")  # fmt: skip


def markdown(table: dict[Unknown, dict[str, float]], counts: dict[str, int]) -> str:
    rows = ["| unknown | intervals | 95% coverage | mean z | RMS z | reported without σ |",
            "|---|---:|---:|---:|---:|---:|"]  # fmt: skip
    for unknown, r in table.items():
        rows.append(f"| {header(unknown)} | {r['n']:.0f} | {r['coverage']:.1%} |"
                    f" {r['mean z']:+.2f} | {r['rms z']:.2f} | {r['no σ']:.0f} |")  # fmt: skip
    rows.append("")
    rows.append(f"Nonlinear-spring warnings on these linear springs: {counts['nonlinear warnings']}"
                f" of {counts['joints']} joints. Samples used: at least"
                f" {counts['used samples min %']}% of each log's.")  # fmt: skip
    return "\n".join(rows)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=144)
    parser.add_argument("--duration", type=float, default=20.0)
    parser.add_argument("--workers", type=int, default=2, help="processes (the logs split)")
    parser.add_argument("--docs", action="store_true", help="write the table into docs")
    args = parser.parse_args()
    table, counts = study(args.seeds, args.duration, workers=args.workers)
    command = f"python benchmarks/all_at_once.py --seeds {args.seeds} --duration {args.duration:g}"
    text = f"Generated by `{command}`.\n\n{markdown(table, counts)}"
    text += " " + nonlinear_warnings(args.seeds, args.duration, args.workers)
    publish(text, "nuisances.md", "all-at-once", args.docs)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
