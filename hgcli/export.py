"""Turn a :class:`~hgcli.workflow.Report` into JSON and CSV (written atomically)."""

from __future__ import annotations

import csv
import io
import json
import math
from dataclasses import asdict
from enum import Enum
from pathlib import Path
from typing import Any

from hgcli import __version__
from hgcli.atomic import write_text
from hgcli.identify.methods import METHODS, Method
from hgcli.identify.result import JointEstimate
from hgcli.identify.unknowns import UNKNOWNS, Unknown
from hgcli.schema import SCHEMA_FILE, SCHEMA_VERSION
from hgcli.text import csv_cell
from hgcli.workflow import Report

UNITS = {
    "schema_version": f"1 (the document's JSON Schema: docs/{SCHEMA_FILE}, its version)",
    **{UNKNOWNS[u].key(u): f"{UNKNOWNS[u].unit_ascii} ({UNKNOWNS[u].meaning})" for u in Unknown},
    "stiffness_ci95": "N*m/rad (95% interval)",
    "stiffness_dof": "1 (degrees of freedom of every sigma of this estimate, its nuisances'"
    " too: a 95% interval is value +- t(0.975, dof) sigma, Student's t, as stiffness_ci95)",
    "spring_model": "the spring law fitted: linear (stiffness E), cubic (stiffness k1 of"
    " k1 q_e + k3 q_e^3) or catalog (stiffness is catalog_k3, the stiffness above"
    " catalog_t2_nm)",
    "side_disagreement_sigma": "1 (|torque_scale - 1| / its sigma)",
    "stiffness_offset_spread": "N*m/rad (the part of stiffness_std, in quadrature, that a"
    " deflection offset too small to apply could move E by)",
    "unchecked": "assumptions E rests on that nothing in the log or robot file could check:"
    " torque_scale (the logged torque acts as logged), urdf (its masses and inertias),"
    " sensor_scale (the joint torque sensors' calibration)",
    "stiffness_systematic": "N*m/rad (the part of stiffness_std, in quadrature, that the"
    " epsilon check shows the discretization leaves)",
    "epsilon_check": "N*m/rad (moved: E at epsilon minus E at 2 epsilon on the same rows;"
    " noise: the sigma of that move; half_rate_moved, link side: E at half the sample rate"
    " minus E)",
    "stiffness_pooling_scale": "1 (joint: S = sqrt(chi2 / (N - 1)) >= 1 that the pooled"
    " relations' sigma was scaled by where they differ beyond their sigma)",
    "residual_rms_nm": "N*m",
    "spring_curve": "the spring torque measured without a spring model (J, b, f and delay"
    " fitted: u minus the motor's inertia and friction) binned by the deflection about the"
    " fitted zero [rad]: mean and spread [N*m] where the deflection grows (loading) and"
    " shrinks (unloading), the fitted law at the same deflections, samples per bin",
    "deflection_*_rad": "rad",
    "epsilon_s": "s",
    "poles_per_s": "1/s",
    "*_std*": "1 sigma, in the unit of its value (null: given, not estimated)",
}


def json_ready(value: Any) -> Any:
    """JSON-safe: non-finite floats become null, tuples lists, complex [re, im]."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, complex):
        return value.real if value.imag == 0 else [value.real, value.imag]
    if isinstance(value, dict):
        return {str(k): json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_ready(v) for v in value]
    if isinstance(value, Enum):  # a method, an assumption: its JSON name
        return value.value
    if isinstance(value, Path):
        return str(value)
    return value


def _estimate(estimate: JointEstimate) -> dict[str, Any]:
    """One method's estimate: every unknown of the registry (null where it has none)."""
    record: dict[str, Any] = {"method": estimate.method.value, "identified": estimate.identified}
    for unknown, info in UNKNOWNS.items():
        found = estimate.get(unknown)
        record[info.key(unknown)] = None if found is None else found.value
        record[info.std_key(unknown)] = None if found is None else found.std
        if unknown is Unknown.STIFFNESS:
            record["stiffness_ci95"] = estimate.stiffness_ci95
    details = asdict(estimate)
    for name in ("name", "method", "quantities"):
        del details[name]
    return {**record, **details}


def report_dict(report: Report) -> dict[str, Any]:
    """The JSON document of ``hgobs identify``."""
    result, obs = report.result, report.result.observer
    joints = []
    for i, headline in enumerate(result.joints):
        record: dict[str, Any] = {"name": headline.name, "spring_model": result.spring,
                                  **_estimate(headline)}  # fmt: skip
        record["methods"] = {m.value: _estimate(est[i]) for m, est in result.estimates.items()}
        # (an unidentified joint gets no numbers, and a curve is numbers)
        curve = result.spring_curves[i] if i < len(result.spring_curves) else None
        record["spring_curve"] = asdict(curve) if curve and headline.identified else None
        joints.append(record)
    observer = asdict(obs)
    observer["velocity_poles_per_s"] = [p / obs.epsilon_s for p in obs.velocity_poles]
    observer["immersion_poles_per_s"] = [p / obs.epsilon_s for p in obs.immersion_poles]
    document = {
        "schema_version": SCHEMA_VERSION,
        "hgobs_version": __version__,
        "robot": report.robot.name,
        "robot_file": report.robot.path,
        "robot_source": report.robot.origin.value,
        "joints_from": report.robot.origin.joints_from,
        "method": result.method.value,
        "units": UNITS,
        "log": asdict(report.log),
        "observer": observer,
        "joints": joints,
        "warnings": list(report.warnings),
    }
    return dict(json_ready(document))


def write_json(report: Report, path: Path) -> None:
    write_text(path, json.dumps(report_dict(report), indent=2, allow_nan=False) + "\n")


CSV_COLUMNS = (
    "joint",
    "method",
    *(c for u, info in UNKNOWNS.items() for c in info.csv_columns(u)),
    "stiffness_ci95_low_nm_per_rad",
    "stiffness_ci95_high_nm_per_rad",
    "stiffness_dof",
    "side_disagreement_sigma",
    "sides_agree",
    "trusted_side",
    "trust_reason",
    "unchecked",
    "residual_rms_nm",
    "r_squared",
    "deflection_std_rad",
    "excitation_snr",
    *(f"{m.value.replace('-', '_')}_{c}" for m in METHODS  # every method's E, where it ran
      for c in UNKNOWNS[Unknown.STIFFNESS].csv_columns(Unknown.STIFFNESS)),
    "warnings",
    "robot_file",
    "robot_source",
)  # fmt: skip


def csv_text(report: Report) -> str:
    """One row per joint: the headline method's unknowns, plus every method's E (empty
    where it did not run; the headline's own among them)."""
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(CSV_COLUMNS)
    estimates = report.result.estimates

    def of(method: Method, i: int) -> tuple[float | None, float | None]:
        found = estimates.get(method)
        return (found[i].stiffness, found[i].stiffness_std) if found else (None, None)

    for i, e in enumerate(report.result.joints):
        ci = e.stiffness_ci95 or (None, None)
        quantities = [e.get(u) for u in UNKNOWNS]
        row = [
            e.name, e.method.value,
            *(v for q in quantities for v in ((None, None) if q is None else (q.value, q.std))),
            ci[0], ci[1], e.stiffness_dof, e.side_disagreement_sigma, e.sides_agree, e.trusted_side,
            e.trust_reason, "; ".join(a.value for a in e.unchecked), e.residual_rms_nm,
            e.r_squared, e.excitation.deflection_std_rad, e.excitation.snr,
            *(v for m in METHODS for v in of(m, i)),
            "; ".join(e.warnings), None if report.robot.path is None else str(report.robot.path),
            report.robot.origin.value,
        ]  # fmt: skip
        writer.writerow([csv_cell(v) for v in row])
    return out.getvalue()


def write_csv(report: Report, path: Path) -> None:
    write_text(path, csv_text(report))
