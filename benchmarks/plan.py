"""hgobs plan: predicted against achieved σ of E, and against the default excitation.

    python benchmarks/plan.py [--links 1,2,3] [--duration 20] [--docs]

Per arm (planar, the acceptance noise: encoders 2^19/2^20 counts/rev, 0.3 % torque noise,
motor friction): ``hgobs simulate``'s default excitation (seed 5) gives the σ of E and the
peak link velocity and motor torque; ``hgobs plan`` designs for those peaks and the same
duration (its σ predicted from the logs the plan would give); ``hgobs simulate --plan``
runs it (the simulator's PD tracking; friction the plan was not told of; another seed)
and ``hgobs identify --plan`` gives the achieved σ. Then the time of ``hgobs plan`` for a
3-link arm and a 60-s plan, a fresh process, against issue 29's 30 s.

With ``--catalog`` instead a harmonic drive's catalog spring on 1 and 2 links (hanging, so
gravity leaves both directions to the plan): ``hgobs plan --spring catalog`` against the
run of ``hgobs simulate --plan --spring catalog`` with internal friction the plan does not
model, per segment K1, K2, K3 and the corners T1, T2: predicted and achieved σ, and the
achieved error in σ.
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


CATALOG = {1: ("900", "2", "5", "0.2", "20", "-1.5708"),
           2: ("900,500", "4,1", "10,3", "0.2,0.05", "40,12", "-1.5708,0")}  # fmt: skip
CATALOG_KEYS = (("catalog_k1", "K1"), ("catalog_k2", "K2"), ("catalog_k3", "K3"),
                ("catalog_t1_nm", "T1"), ("catalog_t2_nm", "T2"))  # fmt: skip


def catalog_arm(links: int, duration_s: float, folder: Path) -> list[str]:
    """Table rows of one arm with a catalog spring: per joint and segment unknown."""
    stiffness, t1, t2, hysteresis, torque, offset = CATALOG[links]
    spring = ["--spring", "catalog", "--catalog-t1", t1, "--catalog-t2", t2]
    run(["simulate", str(folder / "robot"), "--links", str(links), "--duration", "2"])
    plan = folder / "plan"
    started = time.perf_counter()
    run(["plan", "--robot", str(folder / "robot" / "robot.toml"), "--duration", str(duration_s),
         "--out", str(plan), "--stiffness", stiffness, "--max-velocity", "3", "--max-torque",
         torque, f"--offset={offset}", *spring, *NOISE])  # fmt: skip
    planning = time.perf_counter() - started
    friction = ["--viscous", listed(VISCOUS[:links]), "--coulomb", listed(COULOMB[:links])]
    run(["simulate", str(folder / "run"), "--links", str(links), "--plan", str(plan / "plan.json"),
         "--seed", "9", "--stiffness", stiffness, *spring, "--hysteresis", hysteresis, *NOISE,
         *friction])  # fmt: skip
    out = folder / "run.json"
    run(["identify", str(folder / "run" / "log.mcap"), "--spring", "catalog", "--out", str(out),
         "-q"])  # fmt: skip
    achieved = json.loads(out.read_text())["joints"]
    truth = json.loads((folder / "run" / "truth.json").read_text())["joints"]
    planned = json.loads((plan / "plan.json").read_text())["joints"]
    rows = []
    for joint, true, ahead in zip(achieved, truth, planned, strict=True):
        for key, label in CATALOG_KEYS:
            std_key = key.replace("_nm", "_std_nm") if key.endswith("_nm") else f"{key}_std"
            predicted, std = ahead["predicted"][std_key], joint.get(std_key)
            cells = "not identified | |"
            if std is not None:
                z = (joint[key] - true[key]) / std
                cells = f"{std:.3g} | {std / predicted:.2f} | {z:+.2f}"
            rows.append(f"| {links} | {joint['name']} | {label} | {predicted:.3g} | {cells} |"
                        f" {planning:.0f} |")  # fmt: skip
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


def linear_table(links: str, duration_s: float) -> str:
    lines = [
        f"Generated by `python benchmarks/plan.py --links {links} --duration"
        f" {duration_s:g}`: {duration_s:g}-s logs, the acceptance noise and friction.",
        "",
        "| links | joint | default σ | predicted σ | achieved σ | achieved / predicted |"
        " achieved / default | z of E | plan [s] |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    with tempfile.TemporaryDirectory() as tmp:
        # first, while this process is idle (after the arms its pinocchio threads may still
        # spin: the same plan read 35 s after them, 23 s alone)
        seconds = speed(Path(tmp))
        for n in (int(n) for n in links.split(",")):
            lines += arm(n, duration_s, Path(tmp) / f"arm{n}")
    lines += ["", f"`hgobs plan` for a 3-link arm and a 60-s plan, a fresh process:"
              f" {seconds:.1f} s (issue 29's bound: 30 s)."]  # fmt: skip
    return "\n".join(lines)


def catalog_table(duration_s: float) -> str:
    lines = [
        f"Generated by `python benchmarks/plan.py --catalog --duration {duration_s:g}`:"
        f" {duration_s:g}-s logs, the acceptance noise and friction, internal friction Fh "
        + "; ".join(f"{CATALOG[n][3]} N·m ({n} link{'s' * (n > 1)})" for n in CATALOG)
        + " in the run.",
        "",
        "| links | joint | unknown | predicted σ | achieved σ | achieved / predicted |"
        " z of the estimate | plan [s] |",
        "|---|---|---|---|---|---|---|---|",
    ]
    with tempfile.TemporaryDirectory() as tmp:
        for n in CATALOG:
            lines += catalog_arm(n, duration_s, Path(tmp) / f"catalog{n}")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--links", default="1,2,3")
    parser.add_argument("--duration", type=float, default=20.0)
    parser.add_argument("--docs", action="store_true", help="update docs/plan.md")
    parser.add_argument("--catalog", action="store_true", help="the catalog-spring table instead")
    args = parser.parse_args()
    if args.catalog:
        publish(catalog_table(args.duration), "plan.md", "catalog", args.docs)
    else:
        publish(linear_table(args.links, args.duration), "plan.md", "benchmark", args.docs)


if __name__ == "__main__":
    main()
