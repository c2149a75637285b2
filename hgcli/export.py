"""Turn a :class:`~hgcli.workflow.Report` into JSON and CSV (written atomically)."""

from __future__ import annotations

import csv
import io
import json
import math
from dataclasses import asdict
from pathlib import Path
from typing import Any

from hgcli import __version__
from hgcli.atomic import write_text
from hgcli.identify.result import JointEstimate
from hgcli.identify.settings import Method
from hgcli.workflow import Report

UNITS = {
    "stiffness": "N*m/rad",
    "stiffness_std": "N*m/rad (1 sigma)",
    "stiffness_ci95": "N*m/rad",
    "viscous_friction": "N*m*s/rad",
    "coulomb_friction": "N*m",
    "rotor_inertia": "kg*m^2 (link side)",
    "torque_delay_s": "s (the logged torque acts this much later)",
    "link_clock_offset_s": "s (link stamps minus motor stamps of one instant)",
    "torque_scale": "1 (logged torque / acting torque)",
    "torque_offset_nm": "N*m (logged torque minus scale x acting torque)",
    "side_disagreement_sigma": "1 (|torque_scale - 1| / its sigma)",
    "cubic_stiffness": "N*m/rad^3 (k3 of tau = E q_e + k3 q_e^3)",
    "residual_rms_nm": "N*m",
    "deflection_*_rad": "rad",
    "epsilon_s": "s",
    "poles_per_s": "1/s",
}


def _clean(value: Any) -> Any:
    """JSON-safe: non-finite floats become null, tuples lists, complex [re, im]."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, complex):
        return value.real if value.imag == 0 else [value.real, value.imag]
    if isinstance(value, dict):
        return {str(k): _clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    if isinstance(value, Method):
        return value.value
    if isinstance(value, Path):
        return str(value)
    return value


def _estimate(estimate: JointEstimate) -> dict[str, Any]:
    record = asdict(estimate)
    record["method"] = estimate.method.value
    record["identified"] = estimate.identified
    del record["name"]
    return record


def report_dict(report: Report) -> dict[str, Any]:
    """The JSON document of ``hgobs identify``."""
    result, obs = report.result, report.result.observer
    joints = []
    for i, headline in enumerate(result.joints):
        record: dict[str, Any] = {"name": headline.name, **_estimate(headline)}
        record["methods"] = {m.value: _estimate(est[i]) for m, est in result.estimates.items()}
        joints.append(record)
    observer = asdict(obs)
    observer["velocity_poles_per_s"] = [p / obs.epsilon_s for p in obs.velocity_poles]
    observer["immersion_poles_per_s"] = [p / obs.epsilon_s for p in obs.immersion_poles]
    document = {
        "hgobs_version": __version__,
        "robot": report.robot.name,
        "robot_file": report.robot.path,
        "method": result.method.value,
        "units": UNITS,
        "log": asdict(report.log),
        "observer": observer,
        "joints": joints,
        "warnings": list(report.warnings),
    }
    return dict(_clean(document))


def write_json(report: Report, path: Path) -> None:
    write_text(path, json.dumps(report_dict(report), indent=2, allow_nan=False) + "\n")


CSV_COLUMNS = (
    "joint",
    "method",
    "stiffness_nm_per_rad",
    "stiffness_std_nm_per_rad",
    "stiffness_ci95_low_nm_per_rad",
    "stiffness_ci95_high_nm_per_rad",
    "viscous_friction_nms_per_rad",
    "coulomb_friction_nm",
    "rotor_inertia_kgm2",
    "rotor_inertia_std_kgm2",
    "torque_delay_s",
    "torque_delay_std_s",
    "link_clock_offset_s",
    "link_clock_offset_std_s",
    "torque_scale",
    "torque_scale_std",
    "torque_offset_nm",
    "torque_offset_std_nm",
    "side_disagreement_sigma",
    "sides_agree",
    "cubic_stiffness_nm_per_rad3",
    "cubic_stiffness_std_nm_per_rad3",
    "residual_rms_nm",
    "r_squared",
    "deflection_std_rad",
    "excitation_snr",
    "paper_stiffness_nm_per_rad",
    "paper_stiffness_std_nm_per_rad",
    "link_side_stiffness_nm_per_rad",
    "link_side_stiffness_std_nm_per_rad",
    "paper_full_stiffness_nm_per_rad",
    "paper_full_stiffness_std_nm_per_rad",
    "warnings",
)


def csv_text(report: Report) -> str:
    """One row per joint (the headline method, plus the paper, link-side and paper-full E)."""
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(CSV_COLUMNS)
    estimates = report.result.estimates

    def other(method: Method, i: int) -> tuple[float | None, float | None]:
        found = estimates.get(method)
        return (found[i].stiffness, found[i].stiffness_std) if found else (None, None)

    for i, e in enumerate(report.result.joints):
        ci = e.stiffness_ci95 or (None, None)
        row = [
            e.name, e.method.value, e.stiffness, e.stiffness_std, ci[0], ci[1],
            e.viscous_friction, e.coulomb_friction, e.rotor_inertia, e.rotor_inertia_std,
            e.torque_delay_s, e.torque_delay_std_s, e.link_clock_offset_s,
            e.link_clock_offset_std_s, e.torque_scale, e.torque_scale_std, e.torque_offset_nm,
            e.torque_offset_std_nm, e.side_disagreement_sigma, e.sides_agree, e.cubic_stiffness,
            e.cubic_stiffness_std, e.residual_rms_nm,
            e.r_squared, e.excitation.deflection_std_rad, e.excitation.snr,
            *other(Method.PAPER, i), *other(Method.LINK, i), *other(Method.PAPER_FULL, i),
            "; ".join(e.warnings),
        ]  # fmt: skip
        writer.writerow(
            ["" if v is None else _clean(v) if isinstance(v, float) else v for v in row]
        )
    return out.getvalue()


def write_csv(report: Report, path: Path) -> None:
    write_text(path, csv_text(report))
