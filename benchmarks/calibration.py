"""Is E's σ calibrated, arm by arm? RMS z and coverage over many simulated logs.

    python benchmarks/calibration.py [--intervals 48] [--duration 8] [--links 1,2,3] [--docs]

Per arm size (planar arms, URDF given so every relation runs) and noise case — noise-free,
the acceptance noise (encoders 2^19/2^20 counts/rev, 0.3 % torque noise, friction) and 1 %
torque noise — and per method (the default ``joint``, the motor-side ``regression``, the
``link-side``): the normalized error z = (Ê − E)/σ over every joint and seed, its RMS
(calibrated: 1; the acceptance band 0.75-1.3), the largest |z|, and how often the 95 %
interval holds the truth; and the RMS z of σ less its allowance for an offset too small
to apply (``stiffness_offset_spread``: wide on these offset-free logs by design,
docs/identification.md). Held and sampled torques alternate over the seeds; each arm
gets enough seeds for ``--intervals`` joints' estimates (RMS z of 16 has a 1σ
uncertainty of 18 %, of 48 of 10 %).

A second table does the same for every nuisance the headline (``joint``) estimates
with a σ, against the simulation's truth: no delay, offsets or spring damping, unit
torque scale, the motor's viscous and Coulomb friction (the simulator's Coulomb law is
f tanh(θ̇ / 0.01 rad/s), hgobs fits f sign(θ̇)).
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from compare_methods import configuration, signals_of
from docs_table import publish

from hgcli.identify.pipeline import identify
from hgcli.identify.settings import IdentifySettings, Method
from hgcli.identify.unknowns import Unknown
from hgcli.model.dynamics import load_link_dynamics
from hgcli.sim.simulate import SimConfig, simulate
from hgcli.sim.urdf import planar_urdf

METHODS = (Method.JOINT, Method.REGRESSION, Method.LINK)
CASES = ("noise-free", "acceptance noise", "1 % torque noise")
ZERO = (Unknown.DEFLECTION_OFFSET, Unknown.TORQUE_DELAY, Unknown.LINK_CLOCK_OFFSET,
        Unknown.TORQUE_OFFSET, Unknown.SPRING_DAMPING)  # fmt: skip


def truths(config: SimConfig, i: int) -> dict[Unknown, float]:
    """Joint ``i``'s nuisances as simulated."""
    model = config.model
    return {
        **dict.fromkeys(ZERO, 0.0),
        Unknown.TORQUE_SCALE: 1.0,
        Unknown.VISCOUS_FRICTION: model.viscous_friction[i],
        Unknown.COULOMB_FRICTION: model.coulomb_friction[i],
        Unknown.ROTOR_INERTIA: model.rotor_inertia[i],
    }


def case_config(links: int, case: str, duration_s: float) -> SimConfig:
    config = configuration(links, case != "noise-free", duration_s)
    if case == "1 % torque noise":
        config = replace(config, sensors=replace(config.sensors, torque_noise_fraction=0.01))
    return config


def study(
    links: int, case: str, seeds: int, duration_s: float
) -> tuple[dict[Method, list[tuple[float, float]]], dict[Unknown, list[float]]]:
    """(z, z of σ less the offset allowance) of every joint and seed, per method; and the
    z of every nuisance the headline estimates with a σ."""
    config = case_config(links, case, duration_s)
    truth = np.asarray(config.model.stiffness)
    names = tuple(f"joint{i + 1}" for i in range(links))
    z: dict[Method, list[tuple[float, float]]] = {m: [] for m in METHODS}
    nuisances: dict[Unknown, list[float]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        urdf = Path(tmp) / "arm.urdf"
        urdf.write_text(planar_urdf("arm", config.model.arm, names))
        dynamics = load_link_dynamics(urdf, names)
        for sampled in (False, True):
            batch = [7000 + 2 * k + sampled for k in range(seeds // 2)]
            run = simulate(replace(config, torque_sampled=sampled), batch)
            for b in range(len(batch)):
                result = identify([signals_of(run, b)], config.model.rotor_inertia,
                                  IdentifySettings(), dynamics=dynamics)  # fmt: skip
                for m in METHODS:
                    for est, t in zip(result.estimates[m], truth, strict=True):
                        if est.stiffness is None or not est.stiffness_std:
                            z[m].append((float("nan"), float("nan")))
                            continue
                        own = np.sqrt(est.stiffness_std**2 - est.stiffness_offset_spread**2)
                        error = est.stiffness - t
                        z[m].append((error / est.stiffness_std, error / own))
                for i, est in enumerate(result.estimates[Method.JOINT]):
                    for unknown, value in truths(config, i).items():
                        found = est.get(unknown)
                        if found is not None and found.std:
                            z_i = (found.value - value) / found.std
                            nuisances.setdefault(unknown, []).append(z_i)
    return z, nuisances


def summary(z: list[tuple[float, float]]) -> tuple[float, float, float, float, int]:
    """(RMS z, max |z|, share with |z| ≤ 1.96, RMS z without the offset allowance, refused)."""
    values = np.asarray(z)
    ok = values[np.isfinite(values[:, 0])]
    if not ok.size:
        return float("nan"), float("nan"), float("nan"), float("nan"), len(values)
    rms = float(np.sqrt(np.mean(ok[:, 0] ** 2)))
    own = float(np.sqrt(np.mean(ok[:, 1] ** 2)))
    coverage = float(np.mean(np.abs(ok[:, 0]) <= 1.96))
    return rms, float(np.abs(ok[:, 0]).max()), coverage, own, len(values) - len(ok)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--intervals", type=int, default=48, help="estimates per arm")
    parser.add_argument("--duration", type=float, default=8.0)
    parser.add_argument("--links", default="1,2,3")
    parser.add_argument("--cases", default=",".join(CASES))
    parser.add_argument("--docs", action="store_true", help="update docs/identification.md")
    args = parser.parse_args()
    lines = [
        "| links | noise | method | intervals | RMS z | max abs z | coverage 95 % |"
        " RMS z without the offset allowance |",
        "|---|---|---|---|---|---|---|---|",
    ]
    others = [
        "| links | noise | nuisance | intervals | RMS z | max abs z | coverage 95 % |",
        "|---|---|---|---|---|---|---|",
    ]
    for links in (int(n) for n in args.links.split(",")):
        seeds = 2 * math.ceil(args.intervals / (2 * links))  # held and sampled alike
        for case in args.cases.split(","):
            z, nuisances = study(links, case, seeds, args.duration)
            for unknown, values in nuisances.items():
                rms, worst, coverage, _, _ = summary([(v, v) for v in values])
                others.append(
                    f"| {links} | {case} | {unknown.value} | {len(values)} | {rms:.2f} |"
                    f" {worst:.1f} | {100 * coverage:.0f} % |"
                )
                print(others[-1], flush=True)
            for m in METHODS:
                rms, worst, coverage, own, refused = summary(z[m])
                lines.append(
                    f"| {links} | {case} | {m.value} | {len(z[m]) - refused} |"
                    f" {rms:.2f} | {worst:.1f} | {100 * coverage:.0f} % | {own:.2f} |"
                )
                print(lines[-1], flush=True)
    publish("\n".join(lines), "identification.md", "calibration", args.docs)
    publish("\n".join(others), "identification.md", "calibration-nuisances", args.docs)


if __name__ == "__main__":
    main()
