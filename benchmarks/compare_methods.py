"""Compare hgobs' methods with a Savitzky–Golay and an EKF baseline on simulated logs.

    python benchmarks/compare_methods.py [--seeds 12] [--out docs/benchmarks.md]

For each log configuration (1-3 links, noise-free or with the acceptance noise:
2^19 / 2^20 counts/rev encoders, 0.3% torque noise, viscous and Coulomb
friction), ``--seeds`` runs differ in excitation phases and noise. Reported per
method: RMS and worst relative stiffness error, the mean reported σ, how often the
method's own 95% interval covers the truth, and the run time relative to
``regression`` in the same run (ratios, not absolute times: machines are shared).
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from baselines import augmented_ekf, savitzky_golay

from hgcli.identify.covariance import t_quantile
from hgcli.identify.pipeline import identify
from hgcli.identify.result import JointEstimate
from hgcli.identify.settings import IdentifySettings, Method
from hgcli.signals import JointSignals
from hgcli.sim.presets import build_config
from hgcli.sim.simulate import Sensors, SimConfig, SimRun, simulate

METHODS = ("regression", "paper", "savitzky-golay", "ekf")


def configuration(links: int, noisy: bool, duration_s: float) -> SimConfig:
    config = build_config(links, duration_s, 1000.0)
    if not noisy:
        return config
    model = replace(
        config.model,
        viscous_friction=(0.5, 0.3, *[0.1] * links)[:links],
        coulomb_friction=(0.4, 0.2, *[0.1] * links)[:links],
    )
    return replace(config, model=model, sensors=Sensors(2**19, 2**20, 0.003))


def signals_of(run: SimRun, b: int) -> JointSignals:
    """Run ``b`` of a batch as the measured signals a log would give."""
    names = tuple(f"joint{i + 1}" for i in range(run.link_rad.shape[-1]))
    return JointSignals(names, run.stamps_ns, run.measured_link_rad[b],
                        run.measured_motor_rad[b], run.measured_torque_nm[b])  # fmt: skip


def half_width(estimate: JointEstimate) -> float:
    """The published 95 % interval's half-width in σ: Student's t on the fit's degrees of
    freedom (``stiffness_dof``, those of every σ the covariance gives), 1.96 without."""
    dof = estimate.stiffness_dof
    return 1.96 if dof is None else t_quantile(0.975, dof)


def logged_signals(run: SimRun, b: int, config: SimConfig) -> JointSignals:
    """As :func:`signals_of`, with what the sensors log: no motor torque where the drives
    log none, the joint torque sensors' readings where they are logged."""
    signals = signals_of(run, b)
    sensors = config.sensors
    return replace(
        signals,
        torque_nm=signals.torque_nm if sensors.motor_torque else None,
        spring_nm=run.measured_spring_torque_nm[b] if sensors.spring_torque else None,
    )


def run_configuration(
    links: int, noisy: bool, seeds: int, duration_s: float
) -> dict[str, dict[str, float]]:
    config = configuration(links, noisy, duration_s)
    run = simulate(config, list(range(1000, 1000 + seeds)))
    truth = np.asarray(config.model.stiffness)
    inertia = np.asarray(config.model.rotor_inertia)
    errors: dict[str, list[np.ndarray]] = {m: [] for m in METHODS}
    sigmas: dict[str, list[np.ndarray]] = {m: [] for m in METHODS}
    covered: dict[str, list[np.ndarray]] = {m: [] for m in METHODS}
    seconds = dict.fromkeys(METHODS, 0.0)
    torque_sigma = 0.003 * float(np.max(np.abs(run.torque_nm))) if noisy else 1e-6
    angle_sigma = 2 * np.pi / 2**20 / np.sqrt(12) if noisy else 1e-9
    for b in range(seeds):
        signals = signals_of(run, b)
        t0 = time.perf_counter()
        result = identify([signals], tuple(inertia), IdentifySettings())
        seconds["regression"] += time.perf_counter() - t0
        seconds["paper"] += time.perf_counter() - t0  # both methods come from one run
        for method, key in ((Method.REGRESSION, "regression"), (Method.PAPER, "paper")):
            est = result.estimates[method]
            e = np.array([x.stiffness if x.stiffness is not None else np.nan for x in est])
            s = np.array([x.stiffness_std if x.stiffness_std is not None else np.nan for x in est])
            ci = np.array([x.stiffness_ci95 if x.stiffness_ci95 else (np.nan, np.nan) for x in est])
            errors[key].append(e / truth - 1)
            sigmas[key].append(s / truth)
            covered[key].append((ci[:, 0] <= truth) & (truth <= ci[:, 1]))
        t0 = time.perf_counter()
        sg = savitzky_golay(signals, inertia)
        seconds["savitzky-golay"] += time.perf_counter() - t0
        t0 = time.perf_counter()
        ekf = augmented_ekf(signals, inertia, 1.5 * truth, angle_sigma, torque_sigma)
        seconds["ekf"] += time.perf_counter() - t0
        for key, est in (("savitzky-golay", sg), ("ekf", ekf)):
            errors[key].append(est.stiffness / truth - 1)
            sigmas[key].append(est.stiffness_std / truth)
            covered[key].append(np.abs(est.stiffness - truth) <= 1.96 * est.stiffness_std)
    table = {}
    for m in METHODS:
        err = np.concatenate(errors[m])
        table[m] = {
            "rms_error": float(np.sqrt(np.nanmean(err**2))),
            "max_error": float(np.nanmax(np.abs(err))),
            "mean_sigma": float(np.nanmean(np.concatenate(sigmas[m]))),
            "coverage": float(np.mean(np.concatenate(covered[m]))),
            "time_ratio": seconds[m] / seconds["regression"],
        }
    return table


def markdown(
    results: dict[tuple[int, bool], dict[str, dict[str, float]]], seeds: int, duration_s: float
) -> str:
    lines = [
        "# Benchmarks: hgobs against practitioners' baselines",
        "",
        "Generated by `python benchmarks/compare_methods.py"
        f" --seeds {seeds} --duration {duration_s:g}` (the figures below are its output).",
        f"Each row pools {seeds} simulated logs × N joints, {duration_s:g} s at 1 kHz. *noisy*:",
        "2^19 / 2^20 counts/rev link/motor encoders, torque noise 0.3% of peak, viscous and",
        "Coulomb motor friction. Errors relative to the true stiffness; σ is each method's own",
        "1σ; coverage is how often its own 95% interval holds the truth (calibrated: ≈ 0.95);",
        "time is relative to `regression` in the same run (`paper` comes from the same run).",
        "",
        "| links | log | method | RMS error | worst error | mean σ | 95% coverage | time |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for (links, noisy), table in results.items():
        for m, row in table.items():
            kind = "noisy" if noisy else "noise-free"
            lines.append(
                f"| {links} | {kind} | {m} | {100 * row['rms_error']:.4f}% |"
                f" {100 * row['max_error']:.4f}% | {100 * row['mean_sigma']:.4f}% |"
                f" {row['coverage']:.2f} | {row['time_ratio']:.2f}x |"
            )
    lines += [
        "",
        "Savitzky–Golay: window 31 samples, cubic, the same window smoothing u and q_e",
        "(consistent), textbook σ. EKF: state (θ, θ̇, E, b, f) per joint, started at 1.5× the",
        "true stiffness, σ from its covariance. The EKF is a Python loop over samples.",
        "",
        "The same methods on logs with real-log nuisances (delay, torque scale and offset,",
        "clock offset, 200 Hz, heavy noise, nonlinear spring), with the full-model methods",
        "beside: [nuisances.md](nuisances.md). Fleet throughput: [fleet.md](fleet.md).",
        "",
    ]
    return "\n".join(lines)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=12)
    parser.add_argument("--duration", type=float, default=8.0)
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()
    results = {}
    for noisy in (False, True):
        for links in (1, 2, 3):
            results[(links, noisy)] = run_configuration(links, noisy, args.seeds, args.duration)
            print(f"done: {links} links, {'noisy' if noisy else 'noise-free'}", flush=True)
    text = markdown(results, args.seeds, args.duration)
    print(text)
    if args.out is not None:
        args.out.write_text(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
