"""``--spring catalog`` against a Savitzky–Golay + least-squares baseline on harmonic drives.

    python benchmarks/harmonic_drive.py [--links 1,2] [--seeds 8] [--hysteresis-velocity 1e-3]
        [--write-docs]

Each case simulates ``--seeds`` noisy 8-s logs (encoders 2^19 / 2^20 counts/rev, 0.3 %
torque noise, viscous and Coulomb friction) of an arm whose springs are catalog springs:
K1/K2/K3 = 0.55/0.85/1 × the joint's stiffness, T1/T2 at the 20 %/60 % quantiles of a
linear arm's spring torque, internal friction Fh = 1.5 % of its peak, over v_h =
``--hysteresis-velocity`` (the simulator's steps shrink with Fh / v_h: 20 s a 2-link log
at 1 mrad/s). Per method: RMS relative error of K1..K3, T1/T2 and Fh, the RMS z of K1..K3
on the method's own σ (calibrated: ≈ 1), how often ±1.96σ and its published 95 %
interval (Student's t on the fit's degrees of freedom) hold them, and the time relative
to hgobs in the same run.

The baseline is the plain fit the issue describes: Savitzky–Golay derivatives (31
samples, cubic) of θ and q_e, the same window smoothing u and q_e, the three basis
columns and tanh(q̇_e / v) with v = 1 % of the RMS deflection rate, every pair of a grid
of 16 quantiles of |q_e| for the corners (the least residual wins), textbook σ.
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
from scipy import signal

sys.path.insert(0, str(Path(__file__).resolve().parent))

from compare_methods import half_width, signals_of
from docs_table import publish

from hgcli.identify.catalog import CORNER_GRID, CORNER_QUANTILES, Corners, basis
from hgcli.identify.pipeline import identify
from hgcli.identify.settings import IdentifySettings, Method, Spring
from hgcli.identify.unknowns import UNKNOWNS, Unknown
from hgcli.signals import FloatArray, JointSignals
from hgcli.sim.presets import CatalogOptions, build_config
from hgcli.sim.simulate import Sensors, SimConfig, simulate

STIFFNESSES = (Unknown.CATALOG_K1, Unknown.CATALOG_K2, Unknown.CATALOG_K3)


def configuration(links: int, hysteresis_velocity: float) -> SimConfig:
    pilot = build_config(links, 8.0, 1000.0)
    run = simulate(pilot, [0])
    torque = np.abs(np.asarray(pilot.model.stiffness) * (run.link_rad[0] - run.motor_rad[0]))

    def text(values: FloatArray) -> str:
        return ",".join(f"{v:.4g}" for v in values)

    options = CatalogOptions(text(np.quantile(torque, 0.2, axis=0)),
                             text(np.quantile(torque, 0.6, axis=0)),
                             hysteresis_nm=text(0.015 * torque.max(axis=0)))  # fmt: skip
    config = build_config(links, 8.0, 1000.0, catalog=options)
    model = replace(config.model, viscous_friction=(0.5, 0.3, 0.1)[:links],
                    coulomb_friction=(0.4, 0.2, 0.1)[:links])  # fmt: skip
    if model.catalog is not None:
        drive = replace(model.catalog, hysteresis_velocity=hysteresis_velocity)
        model = replace(model, catalog=drive)
    return replace(config, model=model, sensors=Sensors(2**19, 2**20, 0.003))


def savitzky_golay_catalog(
    signals: JointSignals, inertia: FloatArray, window: int = 31
) -> list[dict[Unknown, tuple[float, float, float]]]:
    """The baseline (module docstring): per joint (value, σ, interval half-width / σ) of
    K1..K3, T1, T2, Fh."""
    h = signals.step_s

    def sg(y: FloatArray, deriv: int) -> FloatArray:
        return np.asarray(signal.savgol_filter(y, window, 3, deriv=deriv, delta=h, axis=0))

    acc, vel = sg(signals.motor_rad, 2), sg(signals.motor_rad, 1)
    keep = slice(window, signals.samples - window)
    out = []
    for i in range(len(signals.names)):
        q = sg(signals.deflection_rad[:, i], 0)[keep]
        rate = sg(signals.deflection_rad[:, i], 1)[keep]
        speed = float(np.sqrt(np.mean(rate**2)))
        rest = np.column_stack([-vel[keep, i], -np.sign(vel[keep, i]),
                                np.tanh(rate / (0.01 * speed))])  # fmt: skip
        y = inertia[i] * acc[keep, i] - sg(signals.torque_nm[:, i], 0)[keep]
        size = np.abs(q)
        grid = np.quantile(size, np.linspace(*CORNER_QUANTILES, CORNER_GRID))
        best = None
        for a in range(grid.size):
            for b in range(a + 1, grid.size):
                x = np.column_stack([basis(q, Corners(grid[a], grid[b])), rest])
                coef, *_ = np.linalg.lstsq(x, y, rcond=None)
                ss = float(np.sum((y - x @ coef) ** 2))
                if best is None or ss < best[0]:
                    best = (ss, x, coef, Corners(grid[a], grid[b]))
        assert best is not None
        ss, x, coef, corners = best
        cov = np.linalg.inv(x.T @ x) * ss / (x.shape[0] - x.shape[1])
        std = np.sqrt(np.diag(cov))
        t1 = coef[0] * corners.phi1_rad
        t2 = t1 + coef[1] * (corners.phi2_rad - corners.phi1_rad)
        # (value, σ, the 95 % interval's half-width in σ: a textbook σ with thousands of
        # degrees of freedom, 1.96)
        out.append({u: (float(v), float(e), 1.96) for u, (v, e) in {
            Unknown.CATALOG_K1: (coef[0], std[0]), Unknown.CATALOG_K2: (coef[1], std[1]),
            Unknown.CATALOG_K3: (coef[2], std[2]), Unknown.CATALOG_T1: (t1, float("nan")),
            Unknown.CATALOG_T2: (t2, float("nan")), Unknown.HYSTERESIS_TORQUE: (coef[5], std[5]),
        }.items()})  # fmt: skip
    return out


def truths(config: SimConfig, i: int) -> dict[Unknown, float]:
    drive = config.model.catalog
    assert drive is not None
    return {Unknown.CATALOG_K1: drive.k1[i], Unknown.CATALOG_K2: drive.k2[i],
            Unknown.CATALOG_K3: config.model.stiffness[i], Unknown.CATALOG_T1: drive.t1_nm[i],
            Unknown.CATALOG_T2: drive.t2_nm[i],
            Unknown.HYSTERESIS_TORQUE: drive.hysteresis_nm[i]}  # fmt: skip


NUISANCES = (Unknown.TORQUE_DELAY, Unknown.DEFLECTION_OFFSET, Unknown.VISCOUS_FRICTION,
             Unknown.COULOMB_FRICTION)  # fmt: skip
SPRING_UNKNOWNS = (*STIFFNESSES, Unknown.CATALOG_T1, Unknown.CATALOG_T2,
                   Unknown.HYSTERESIS_TORQUE)  # fmt: skip


def nuisances(config: SimConfig, i: int) -> dict[Unknown, float]:
    """Joint ``i``'s nuisances as simulated: no delay, no offset, the motor's friction
    (its Coulomb law f tanh(θ̇ / 0.01 rad/s))."""
    model = config.model
    return {Unknown.TORQUE_DELAY: 0.0, Unknown.DEFLECTION_OFFSET: 0.0,
            Unknown.VISCOUS_FRICTION: model.viscous_friction[i],
            Unknown.COULOMB_FRICTION: model.coulomb_friction[i]}  # fmt: skip


def _z_cell(values: list[float]) -> str:
    if not values:
        return "—"
    z = np.asarray(values)
    return f"{np.sqrt(np.mean(z**2)):.2f} ({np.abs(z).max():.1f})"


def row(links: int, name: str, found: list[dict[Unknown, tuple[float, float, float]]],
        true: list[dict[Unknown, float]], seconds: float, reference: float) -> str:  # fmt: skip
    def rms_error(unknowns: tuple[Unknown, ...]) -> str:
        errors = [(f[u][0] - t[u]) / t[u] for f, t in zip(found, true, strict=True)
                  for u in unknowns if f.get(u) is not None]  # fmt: skip
        return f"{100 * np.sqrt(np.mean(np.square(errors))):.2f}%" if errors else "—"

    zs = np.array([(f[u][0] - t[u]) / f[u][1] for f, t in zip(found, true, strict=True)
                   for u in STIFFNESSES if f.get(u) is not None])  # fmt: skip
    widths = np.array([f[u][2] for f in found for u in STIFFNESSES if f.get(u) is not None])
    rms_z = float(np.sqrt(np.mean(zs**2)))
    covered = float(np.mean(np.abs(zs) <= 1.96))
    published = float(np.mean(np.abs(zs) <= widths))
    return (f"| {links} | {name} | {rms_error(STIFFNESSES)} |"
            f" {rms_error((Unknown.CATALOG_T1, Unknown.CATALOG_T2))} |"
            f" {rms_error((Unknown.HYSTERESIS_TORQUE,))} | {rms_z:.2f} | {covered:.2f} |"
            f" {published:.2f} |"
            f" {seconds / reference:.2f}x |")  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--links", default="1,2")
    parser.add_argument("--seeds", type=int, default=8)
    parser.add_argument("--hysteresis-velocity", type=float, default=1e-3)
    parser.add_argument("--write-docs", action="store_true")
    args = parser.parse_args()
    lines = [
        f"Generated by `python benchmarks/harmonic_drive.py --links {args.links}"
        f" --seeds {args.seeds} --hysteresis-velocity {args.hysteresis_velocity:g}`: each row"
        f" pools {args.seeds} noisy 8-s logs × N joints.",
        "",
        "| links | method | K1..K3 RMS error | T1/T2 RMS error | Fh RMS error |"
        " K1..K3 RMS z | within ±1.96σ | within the published 95% interval | time |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    shown = (*SPRING_UNKNOWNS, *NUISANCES)
    per_unknown = [
        f"RMS z (max |z|) of every unknown on hgobs' own σ, per joint, over the same {args.seeds}"
        " logs:",
        "",
        "| links | joint | " + " | ".join(UNKNOWNS[u].label for u in shown) + " |",
        "|---|---|" + "---|" * len(shown),
    ]
    settings = IdentifySettings(spring=Spring.CATALOG)
    for links in (int(v) for v in args.links.split(",")):
        config = configuration(links, args.hysteresis_velocity)
        run = simulate(config, list(range(100, 100 + args.seeds)))
        inertia = np.asarray(config.model.rotor_inertia, dtype=float)
        true = [truths(config, i) for _ in range(args.seeds) for i in range(links)]
        ours, theirs, spent = [], [], [0.0, 0.0]
        z: dict[tuple[int, Unknown], list[float]] = {}
        for b in range(args.seeds):
            signals = signals_of(run, b)
            start = time.perf_counter()
            result = identify([signals], config.model.rotor_inertia, settings)
            spent[0] += time.perf_counter() - start
            for i, e in enumerate(result.estimates[Method.REGRESSION]):
                width = half_width(e)
                ours.append({u: (q.value, q.std or float("nan"), width) for u in truths(config, 0)
                             if (q := e.get(u)) is not None})  # fmt: skip
                for u, t in {**truths(config, i), **nuisances(config, i)}.items():
                    if (q := e.get(u)) is not None and q.std:
                        z.setdefault((i, u), []).append((q.value - t) / q.std)
            start = time.perf_counter()
            theirs += savitzky_golay_catalog(signals, inertia)
            spent[1] += time.perf_counter() - start
        lines.append(row(links, "hgobs --spring catalog", ours, true, spent[0], spent[0]))
        lines.append(row(links, "savitzky-golay + grid", theirs, true, spent[1], spent[0]))
        for i in range(links):
            cells = [_z_cell(z.get((i, u), [])) for u in shown]
            per_unknown.append(f"| {links} | {i + 1} | " + " | ".join(cells) + " |")
    publish("\n".join(lines), "harmonic-drives.md", "benchmark", args.write_docs)
    publish("\n".join(per_unknown), "harmonic-drives.md", "benchmark-unknowns", args.write_docs)


if __name__ == "__main__":
    main()
