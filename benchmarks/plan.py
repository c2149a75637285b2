"""hgobs plan: predicted against achieved σ of E, and against the default excitation.

    python benchmarks/plan.py [--links 1,2,3] [--duration 20] [--docs]

Per arm (planar, the acceptance noise: encoders 2^19/2^20 counts/rev, 0.3 % torque noise,
motor friction): ``hgobs simulate``'s default excitation (seed 5) gives the σ of E and the
peak link velocity and motor torque; ``hgobs plan`` designs for those peaks and the same
duration (its σ predicted from the logs the plan would give); ``hgobs simulate --plan``
runs it (the simulator's PD tracking; friction the plan was not told of; another seed)
and ``hgobs identify --plan`` gives the achieved σ. Then the time of ``hgobs plan`` for a
3-link arm and a 60-s plan, a fresh process, against issue 29's 30 s.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from docs_table import publish
from typer.testing import CliRunner

from hgcli.cli.app import app
from hgcli.identify.pipeline import identify
from hgcli.identify.settings import IdentifySettings
from hgcli.model.dynamics import load_link_dynamics
from hgcli.signals import JointSignals
from hgcli.sim.presets import build_config
from hgcli.sim.simulate import simulate

NOISE = ["--link-cpr", "524288", "--motor-cpr", "1048576", "--torque-noise", "0.003"]
VISCOUS, COULOMB = (0.5, 0.3, 0.1), (0.4, 0.2, 0.1)
runner = CliRunner()


def listed(values: np.ndarray | tuple[float, ...]) -> str:
    return ",".join(f"{v:.17g}" for v in values)


def run(args: list[str]) -> None:
    result = runner.invoke(app, args)
    if result.exit_code != 0:
        raise SystemExit(f"hgobs {' '.join(args)}: {result.output}")


def arm(links: int, duration_s: float, folder: Path) -> list[str]:
    """Table rows of one arm."""
    friction = ["--viscous", listed(VISCOUS[:links]), "--coulomb", listed(COULOMB[:links])]
    config = build_config(links, duration_s, 1000.0, link_cpr=2**19, motor_cpr=2**20,
                          torque_noise=0.003, viscous=listed(VISCOUS[:links]),
                          coulomb=listed(COULOMB[:links]))  # fmt: skip
    default = simulate(config, [5])
    names = tuple(f"joint{i + 1}" for i in range(links))
    run(["simulate", str(folder / "robot"), "--links", str(links), "--duration", "2"])
    dynamics = load_link_dynamics(folder / "robot" / f"planar{links}.urdf", names)
    signals = JointSignals(names, default.stamps_ns, default.measured_link_rad[0],
                           default.measured_motor_rad[0],
                           default.measured_torque_nm[0])  # fmt: skip
    baseline = identify([signals], config.model.rotor_inertia, IdentifySettings(),
                        dynamics=dynamics).joints  # fmt: skip
    velocity = np.abs(np.gradient(default.link_rad[0], 1e-3, axis=0)).max(axis=0)
    torque = np.abs(default.measured_torque_nm[0]).max(axis=0)
    plan = folder / "plan"
    started = time.perf_counter()
    run(["plan", "--robot", str(folder / "robot" / "robot.toml"), "--duration", str(duration_s),
         "--out", str(plan), "--stiffness", listed(config.model.stiffness),
         "--max-velocity", listed(velocity), "--max-torque", listed(torque),
         f"--offset={listed(config.offset())}", *NOISE])  # fmt: skip
    planning = time.perf_counter() - started
    run(["simulate", str(folder / "run"), "--links", str(links), "--plan",
         str(plan / "plan.json"), "--seed", "9", *NOISE, *friction])  # fmt: skip
    out = folder / "run.json"
    run(["identify", str(folder / "run" / "log.mcap"), "--plan", str(plan / "plan.json"),
         "--out", str(out), "-q"])  # fmt: skip
    achieved = json.loads(out.read_text())["joints"]
    rows = []
    for joint, base, truth in zip(achieved, baseline, config.model.stiffness, strict=True):
        predicted = joint["predicted_stiffness_std"]
        std = joint["stiffness_std"]
        rows.append(
            f"| {links} | {joint['name']} | {base.stiffness_std:.3g} | {predicted:.3g} |"
            f" {std:.3g} | {std / predicted:.2f} | {std / base.stiffness_std:.2f} |"
            f" {(joint['stiffness'] - truth) / std:+.2f} | {planning:.1f} |"
        )  # fmt: skip
        print(rows[-1], flush=True)
    return rows


def speed(folder: Path) -> float:
    """Seconds of ``hgobs plan`` in a fresh process: 3 links, a 60-s plan."""
    run(["simulate", str(folder / "robot3"), "--links", "3", "--duration", "2"])
    started = time.perf_counter()
    subprocess.run([sys.executable, "-m", "hgcli", "plan", "--robot",
                    str(folder / "robot3" / "robot.toml"), "--duration", "60", "--out",
                    str(folder / "plan3"), "--stiffness", "900,500,300", "--max-velocity", "2",
                    "--max-torque", "60,20,8", "-q"], check=True)  # fmt: skip
    return time.perf_counter() - started


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--links", default="1,2,3")
    parser.add_argument("--duration", type=float, default=20.0)
    parser.add_argument("--docs", action="store_true", help="update docs/plan.md")
    args = parser.parse_args()
    lines = [
        f"Generated by `python benchmarks/plan.py --links {args.links} --duration"
        f" {args.duration:g}`: {args.duration:g}-s logs, the acceptance noise and friction.",
        "",
        "| links | joint | default σ | predicted σ | achieved σ | achieved / predicted |"
        " achieved / default | z of E | plan [s] |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    with tempfile.TemporaryDirectory() as tmp:
        # first, while this process is idle (after the arms its pinocchio threads may still
        # spin: the same plan read 35 s after them, 23 s alone)
        seconds = speed(Path(tmp))
        for links in (int(n) for n in args.links.split(",")):
            lines += arm(links, args.duration, Path(tmp) / f"arm{links}")
    lines += ["", f"`hgobs plan` for a 3-link arm and a 60-s plan, a fresh process: {seconds:.1f} s"
              " (issue 29's bound: 30 s)."]  # fmt: skip
    publish("\n".join(lines), "plan.md", "benchmark", args.docs)


if __name__ == "__main__":
    main()
