"""Write a :class:`~hgcli.app.workflow.Report`'s result document as JSON and CSV, atomically."""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path

from hgcli.app.document import ResultDocument, document_json
from hgcli.app.workflow import Report
from hgcli.identify.methods import METHODS, Method
from hgcli.identify.unknowns import UNKNOWNS, Unknown
from hgcli.util.atomic import write_text
from hgcli.util.text import csv_cell


def write_json(report: Report, path: Path) -> None:
    text = json.dumps(document_json(ResultDocument.of(report)), indent=2, allow_nan=False)
    write_text(path, text + "\n")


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


def csv_text(document: ResultDocument) -> str:
    """One row per joint: the headline method's unknowns, plus every method's E (empty
    where it did not run; the headline's own among them)."""
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(CSV_COLUMNS)
    estimates = document.result.estimates

    def of(method: Method, i: int) -> tuple[float | None, float | None]:
        found = estimates.get(method)
        return (found[i].stiffness, found[i].stiffness_std) if found else (None, None)

    robot_file = None if document.robot_file is None else str(document.robot_file)
    for i, e in enumerate(document.result.joints):
        ci = e.stiffness_ci95 or (None, None)
        quantities = [e.get(u) for u in UNKNOWNS]
        row = [
            e.name, e.method.value,
            *(v for q in quantities for v in ((None, None) if q is None else (q.value, q.std))),
            ci[0], ci[1], e.stiffness_dof, e.side_disagreement_sigma, e.sides_agree, e.trusted,
            e.trust_reason, "; ".join(a.value for a in e.unchecked), e.residual_rms_nm,
            e.r_squared, e.excitation.deflection_std_rad, e.excitation.snr,
            *(v for m in METHODS for v in of(m, i)),
            "; ".join(e.warnings), robot_file, document.robot_source.value,
        ]  # fmt: skip
        writer.writerow([csv_cell(v) for v in row])
    return out.getvalue()


def write_csv(report: Report, path: Path) -> None:
    write_text(path, csv_text(ResultDocument.of(report)))
