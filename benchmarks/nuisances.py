"""hgobs' methods and the baselines on logs with the nuisances real logs have.

    python benchmarks/nuisances.py [--seeds 8] [--duration 8] [--docs]

Each configuration is the 2-link arm with the acceptance noise (2^19 / 2^20 counts/rev
encoders, 0.3% torque noise, viscous and Coulomb friction) plus exactly one nuisance;
``--seeds`` logs per configuration differ in excitation phases and noise. hgobs runs
with a URDF of the arm (so every method runs), with no flags naming the nuisance;
``joint`` is its default. The baselines (``benchmarks/baselines.py``) get the true
rotor inertia J even where the robot file leaves it out. Time is relative to one
``hgobs`` identification (all its methods come from that one run).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from baselines import BaselineEstimate, augmented_ekf, savitzky_golay
from compare_methods import configuration, logged_signals
from docs_table import write_table

from hgcli.identify.pipeline import identify
from hgcli.identify.settings import IdentifySettings, Method, Spring
from hgcli.model.dynamics import load_link_dynamics
from hgcli.signals import JointSignals
from hgcli.sim.arm_urdf import planar_urdf
from hgcli.sim.simulate import SimConfig, simulate

HGOBS = (Method.JOINT, Method.REGRESSION, Method.LINK, Method.SPRING, Method.PAPER_FULL,
         Method.PAPER)  # fmt: skip
CUBIC = (8.0e4, 2.1e5)  # k3 [N·m/rad³]: 41% stiffer at the largest deflection
CLOCK_SAMPLES = 2  # the link topic's clock runs 2 ms ahead (whole samples at 1 kHz)


def nuisances(duration_s: float) -> dict[str, tuple[SimConfig, dict[str, object]]]:
    """name -> (simulation, options): ``known_j``, ``clock``, ``spring``; ``gravity`` and
    ``masses`` (factors per link) make the robot file's model wrong."""
    base = configuration(2, True, duration_s)
    sensors = base.sensors
    heavy = replace(
        sensors, link_encoder_cpr=2**16, motor_encoder_cpr=2**18, torque_noise_fraction=0.02
    )
    return {
        "none": (base, {}),
        "torque delay 3 ms": (replace(base, torque_delay_s=0.003), {}),
        "torque ×0.85 + 0.4 N·m": (
            replace(base, sensors=replace(sensors, torque_scale=0.85, torque_offset_nm=0.4)),
            {},
        ),
        "J not in robot file": (base, {"known_j": False}),
        "200 Hz": (replace(base, sample_rate_hz=200.0), {}),
        "link clock +2 ms": (base, {"clock": True}),
        "heavy noise": (replace(base, sensors=heavy), {}),
        "cubic spring (+41%)": (
            replace(base, model=replace(base.model, cubic_stiffness=CUBIC)),
            {"spring": True},
        ),
        "encoder offsets ±0.05 rad": (
            replace(base, sensors=replace(sensors, motor_offset_rad=(0.05, -0.05))),
            {},
        ),
        "robot file: no gravity": (base, {"gravity": (0.0, 0.0, 0.0)}),
        "URDF masses +30%/−30%": (base, {"masses": (1.3, 0.7)}),
        "no motor torque": (replace(base, sensors=replace(sensors, motor_torque=False)), {}),
        "torque sensors, torque ×0.85": (
            replace(base, sensors=replace(sensors, spring_torque=True, torque_scale=0.85)),
            {},
        ),
    }


def skewed(signals: JointSignals) -> JointSignals:
    """At stamp t_k the link topic shows the angle of t_k − 2 ms (its clock runs ahead)."""
    d = CLOCK_SAMPLES
    torque = None if signals.torque_nm is None else signals.torque_nm[d:]
    return JointSignals(signals.names, signals.stamps_ns[d:], signals.link_rad[:-d],
                        signals.motor_rad[d:], torque)  # fmt: skip


def run_nuisance(
    config: SimConfig, options: dict[str, object], seeds: int, urdf_dir: Path
) -> dict[str, dict[str, float]]:
    run = simulate(config, list(range(2000, 2000 + seeds)))
    truth = np.asarray(config.model.stiffness)
    inertia = np.asarray(config.model.rotor_inertia)
    names = tuple(f"joint{i + 1}" for i in range(2))
    urdf = urdf_dir / "arm.urdf"
    arm = config.model.arm
    factors = options.get("masses", (1.0, 1.0))
    assert isinstance(factors, tuple)
    masses = tuple(m * f for m, f in zip(arm.link_mass_kg, factors, strict=True))
    urdf.write_text(planar_urdf("arm", replace(arm, link_mass_kg=masses), names))
    gravity = options.get("gravity", (0.0, 0.0, -9.81))
    assert isinstance(gravity, tuple)
    dynamics = load_link_dynamics(urdf, names, gravity)
    known = tuple(inertia) if options.get("known_j", True) else (None, None)
    springs = [Spring.LINEAR] + ([Spring.CUBIC] if options.get("spring") else [])
    keys = [m.value for m in HGOBS] + ["joint --spring cubic"] * (len(springs) - 1)
    keys += ["savitzky-golay", "ekf"]
    errors: dict[str, list[float]] = {k: [] for k in keys}
    covered: dict[str, list[bool]] = {k: [] for k in keys}
    seconds = {"hgobs": 0.0, "savitzky-golay": 0.0, "ekf": 0.0}
    sensors = config.sensors
    torque_sigma = sensors.torque_noise_fraction * float(np.max(np.abs(run.torque_nm)))
    angle_sigma = 2 * np.pi / (sensors.motor_encoder_cpr or 2**20) / np.sqrt(12)

    def score(key: str, e: float | None, low: float | None, high: float | None, t: float) -> None:
        errors[key].append(np.nan if e is None else e / t - 1)
        covered[key].append(low is not None and high is not None and low <= t <= high)

    for b in range(seeds):
        signals = logged_signals(run, b, config)
        if options.get("clock"):
            signals = skewed(signals)
        for spring in springs:
            t0 = time.perf_counter()
            result = identify([signals], known, IdentifySettings(spring=spring),
                              dynamics=dynamics)  # fmt: skip
            if spring is Spring.LINEAR:
                seconds["hgobs"] += time.perf_counter() - t0
                picks = [(m.value, result.estimates.get(m)) for m in HGOBS]
            else:
                picks = [("joint --spring cubic", result.estimates[Method.JOINT])]
            for key, estimates in picks:
                if estimates is None:  # not run on this log (no sensors, say)
                    for t in truth:
                        score(key, None, None, None, t)
                    continue
                for est, t in zip(estimates, truth, strict=True):
                    low, high = est.stiffness_ci95 or (None, None)
                    score(key, est.stiffness, low, high, t)
        baselines: dict[str, Callable[[JointSignals], BaselineEstimate]] = {
            "savitzky-golay": lambda s: savitzky_golay(s, inertia),
            "ekf": lambda s: augmented_ekf(
                s, inertia, 1.5 * truth, angle_sigma, torque_sigma + 1e-6
            ),
        }
        for key, baseline in baselines.items():
            if signals.torque_nm is None:  # both baselines need the motor torque
                for t in truth:
                    score(key, None, None, None, t)
                continue
            t0 = time.perf_counter()
            est = baseline(signals)
            seconds[key] += time.perf_counter() - t0
            for e, s, t in zip(est.stiffness, est.stiffness_std, truth, strict=True):
                score(key, float(e), e - 1.96 * s, e + 1.96 * s, t)
    table = {}
    for key in keys:
        err = np.array(errors[key])
        table[key] = {
            "rms_error": float(np.sqrt(np.nanmean(err**2))) if np.isfinite(err).any() else np.nan,
            "max_error": float(np.nanmax(np.abs(err))) if np.isfinite(err).any() else np.nan,
            "refused": float(np.mean(~np.isfinite(err))),
            "coverage": float(np.mean(covered[key])),
            "time_ratio": (seconds.get(key, seconds["hgobs"]) / seconds["hgobs"]) or np.nan,
        }
    return table


def markdown(results: dict[str, dict[str, dict[str, float]]], seeds: int, duration_s: float) -> str:
    lines = [
        f"Generated by `python benchmarks/nuisances.py --seeds {seeds} --duration {duration_s:g}"
        " --docs`. Each row pools",
        f"{seeds} logs × 2 joints ({duration_s:g} s, 1 kHz unless stated, acceptance noise plus",
        "the one nuisance). Coverage: how often the method's own 95% interval holds the truth.",
        "Time: relative to one `hgobs` identification (all its methods come from that run).",
        "",
        "| nuisance | method | RMS error | worst error | no estimate | 95% coverage | time |",
        "|---|---|---|---|---|---|---|",
    ]
    for nuisance, table in results.items():
        for key, row in table.items():

            def pct(v: float) -> str:
                return "—" if not np.isfinite(v) else f"{100 * v:.3f}%"

            def ratio(v: float) -> str:
                return "—" if not np.isfinite(v) else f"{v:.2f}x"

            lines.append(
                f"| {nuisance} | {key} | {pct(row['rms_error'])} | {pct(row['max_error'])} |"
                f" {row['refused']:.2f} | {row['coverage']:.2f} | {ratio(row['time_ratio'])} |"
            )
    return "\n".join(lines)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=8)
    parser.add_argument("--duration", type=float, default=8.0)
    parser.add_argument("--docs", action="store_true", help="write the table into docs")
    args = parser.parse_args()
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, (config, options) in nuisances(args.duration).items():
            results[name] = run_nuisance(config, options, args.seeds, Path(tmp))
            print(f"done: {name}", flush=True)
    text = markdown(results, args.seeds, args.duration)
    print(text)
    if args.docs:
        write_table("nuisances.md", text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
