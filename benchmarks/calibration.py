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
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from compare_methods import configuration, half_width, signals_of
from docs_table import publish

from hgcli.identify.pipeline import identify
from hgcli.identify.settings import IdentifySettings, Method
from hgcli.identify.unknowns import Unknown
from hgcli.model.dynamics import load_link_dynamics
from hgcli.sim.arm_urdf import planar_urdf
from hgcli.sim.simulate import SimConfig, simulate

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


Z = tuple[float, float, float]  # z, z of σ less the offset allowance, published half-width / σ


def study(
    links: int, case: str, seeds: int, duration_s: float
) -> tuple[dict[Method, list[Z]], dict[Unknown, list[Z]]]:
    """(z, z of σ less the offset allowance, the interval's half-width in σ) of every
    joint and seed, per method; and the same of every nuisance the headline estimates
    with a σ."""
    config = case_config(links, case, duration_s)
    truth = np.asarray(config.model.stiffness)
    names = tuple(f"joint{i + 1}" for i in range(links))
    z: dict[Method, list[Z]] = {m: [] for m in METHODS}
    nuisances: dict[Unknown, list[Z]] = {}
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
                            z[m].append((float("nan"),) * 3)
                            continue
                        own = np.sqrt(est.stiffness_std**2 - est.stiffness_offset_spread**2)
                        error = est.stiffness - t
                        low, high = est.stiffness_ci95 or (math.nan, math.nan)
                        width = (high - low) / (2.0 * est.stiffness_std)
                        z[m].append((error / est.stiffness_std, error / own, width))
                for i, est in enumerate(result.estimates[Method.JOINT]):
                    for unknown, value in truths(config, i).items():
                        found = est.get(unknown)
                        if found is not None and found.std:
                            z_i = (found.value - value) / found.std
                            nuisances.setdefault(unknown, []).append((z_i, z_i, half_width(est)))
    return z, nuisances


@dataclass(frozen=True)
class Summary:
    rms: float  # RMS z
    worst: float  # max |z|
    normal: float  # share with |z| ≤ 1.96
    published: float  # share inside the published 95 % interval (Student's t)
    own: float  # RMS z without the offset allowance
    refused: int  # estimates without a number


def summary(z: list[Z]) -> Summary:
    """RMS z, max |z|, and how often the 95 % interval holds the truth, of ``z``."""
    values = np.asarray(z, dtype=float).reshape(-1, 3)
    ok = values[np.isfinite(values[:, 0])]
    if not ok.size:
        return Summary(*(float("nan"),) * 5, len(values))
    size = np.abs(ok[:, 0])
    return Summary(
        rms=float(np.sqrt(np.mean(ok[:, 0] ** 2))),
        worst=float(size.max()),
        normal=float(np.mean(size <= 1.96)),
        published=float(np.mean(size <= ok[:, 2])),
        own=float(np.sqrt(np.mean(ok[:, 1] ** 2))),
        refused=len(values) - len(ok),
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--intervals", type=int, default=48, help="estimates per arm")
    parser.add_argument("--duration", type=float, default=8.0)
    parser.add_argument("--links", default="1,2,3")
    parser.add_argument("--cases", default=",".join(CASES))
    parser.add_argument("--docs", action="store_true", help="update docs/identification.md")
    args = parser.parse_args()
    lines = [
        "| links | noise | method | intervals | RMS z | max abs z | within ±1.96σ |"
        " within the published 95 % interval | RMS z without the offset allowance |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    others = [
        "| links | noise | nuisance | intervals | RMS z | max abs z | within ±1.96σ |"
        " within ±t σ (the fit's degrees of freedom) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for links in (int(n) for n in args.links.split(",")):
        seeds = 2 * math.ceil(args.intervals / (2 * links))  # held and sampled alike
        for case in args.cases.split(","):
            z, nuisances = study(links, case, seeds, args.duration)
            for unknown, values in nuisances.items():
                s = summary(values)
                others.append(
                    f"| {links} | {case} | {unknown.value} | {len(values)} | {s.rms:.2f} |"
                    f" {s.worst:.1f} | {100 * s.normal:.0f} % | {100 * s.published:.0f} % |"
                )
                print(others[-1], flush=True)
            for m in METHODS:
                s = summary(z[m])
                lines.append(
                    f"| {links} | {case} | {m.value} | {len(z[m]) - s.refused} |"
                    f" {s.rms:.2f} | {s.worst:.1f} | {100 * s.normal:.0f} % |"
                    f" {100 * s.published:.0f} % | {s.own:.2f} |"
                )
                print(lines[-1], flush=True)
    publish("\n".join(lines), "identification.md", "calibration", args.docs)
    publish("\n".join(others), "identification.md", "calibration-nuisances", args.docs)


if __name__ == "__main__":
    main()
