"""One row of the fleet tables (fleet.csv, fleet.parquet): a robot's log's joint, typed.

A row is made from a stored result read back into its types
(:func:`hgcli.app.document.read_document`), never from the JSON's keys, and the fleet's
analysis reads the table back into rows: renaming a field of the result is a type error
here, not a column gone quiet.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from hgcli.app.document import ResultDocument
from hgcli.identify.methods import Method
from hgcli.identify.result import Assumption, JointEstimate, Relation, parse_side, side_name
from hgcli.identify.unknowns import UNKNOWNS, Quantity, Unknown

OK = "ok"  # a row's status: a number the fleet uses
NO_ESTIMATE = "no-estimate"  # the headline method gave this joint no number
# (else the log's failure kind: data-loss, unidentifiable, ...)

# A harmonic drive's segments' stiffnesses: with their σ, for the fleet's outlier tests.
SPRING_STDS = (Unknown.CATALOG_K1, Unknown.CATALOG_K2)
_OTHERS = tuple(u for u in UNKNOWNS if u is not Unknown.STIFFNESS)
FLEET_COLUMNS: tuple[tuple[str, str], ...] = (  # (column, pyarrow type)
    ("robot_id", "string"),
    ("log", "string"),
    ("recorded_at", "string"),
    ("joint", "string"),
    ("method", "string"),
    ("status", "string"),
    ("stiffness", "float64"),  # N·m/rad
    ("stiffness_std", "float64"),
    ("stiffness_ci95_low", "float64"),
    ("stiffness_ci95_high", "float64"),
    *((UNKNOWNS[u].key(u), "float64") for u in _OTHERS),  # units: the identify document's
    *((UNKNOWNS[u].std_key(u), "float64") for u in SPRING_STDS),  # the fleet tests them too
    ("sides_agree", "bool_"),
    ("trusted_side", "string"),
    ("unchecked", "string"),  # assumptions the number rests on unchecked, "; "-joined
    ("residual_rms_nm", "float64"),
    ("r_squared", "float64"),
    ("excitation_snr", "float64"),
    ("epsilon_s", "float64"),
    ("key", "string"),
    ("warnings", "string"),
)


@dataclass(frozen=True)
class FleetRow:
    """One robot × log × joint: the headline method's numbers (None where it has none)."""

    robot_id: str
    log: str
    joint: str
    recorded_at: str | None = None  # ISO 8601
    method: Method | None = None
    status: str = OK  # OK, NO_ESTIMATE or the log's failure kind
    stiffness: float | None = None  # N·m/rad
    stiffness_std: float | None = None
    stiffness_ci95: tuple[float, float] | None = None
    # every other unknown it has; a σ only for SPRING_STDS (the table holds no other)
    quantities: Mapping[Unknown, Quantity] = field(default_factory=dict)
    sides_agree: bool | None = None
    trusted_side: frozenset[Relation] | None = None
    unchecked: tuple[Assumption, ...] = ()
    residual_rms_nm: float | None = None
    r_squared: float | None = None
    excitation_snr: float | None = None
    epsilon_s: float | None = None
    key: str = ""
    warnings: str = ""  # the estimate's warnings, "; "-joined as the table holds them

    @classmethod
    def of(
        cls, estimate: JointEstimate, document: ResultDocument, batch: Mapping[str, Any]
    ) -> FleetRow:
        """The row of ``estimate`` (a headline) of a stored result and its ``batch`` part."""
        failure = batch.get("failure")
        status = NO_ESTIMATE if not estimate.identified else failure["kind"] if failure else OK
        return cls(
            robot_id=batch["robot_id"], log=batch["log"], joint=estimate.name,
            recorded_at=batch.get("recorded_at"), method=estimate.method, status=status,
            stiffness=estimate.stiffness, stiffness_std=estimate.stiffness_std,
            stiffness_ci95=estimate.stiffness_ci95,
            quantities={u: Quantity(q.value, q.std if u in SPRING_STDS else None)
                        for u in _OTHERS if (q := estimate.get(u)) is not None},
            sides_agree=estimate.sides_agree, trusted_side=estimate.trusted_side,
            unchecked=estimate.unchecked, residual_rms_nm=_finite(estimate.residual_rms_nm),
            r_squared=_finite(estimate.r_squared), excitation_snr=_finite(estimate.excitation.snr),
            epsilon_s=document.result.observer.epsilon_s, key=batch["key"],
            warnings="; ".join(estimate.warnings),
        )  # fmt: skip

    def columns(self) -> dict[str, Any]:
        """The row as the tables hold it (FLEET_COLUMNS)."""
        low, high = self.stiffness_ci95 or (None, None)
        quantities = {}
        for unknown in _OTHERS:
            found, info = self.quantities.get(unknown), UNKNOWNS[unknown]
            quantities[info.key(unknown)] = None if found is None else found.value
            if unknown in SPRING_STDS:
                quantities[info.std_key(unknown)] = None if found is None else found.std
        return {
            "robot_id": self.robot_id, "log": self.log, "recorded_at": self.recorded_at,
            "joint": self.joint, "method": None if self.method is None else self.method.value,
            "status": self.status, "stiffness": self.stiffness, "stiffness_std": self.stiffness_std,
            "stiffness_ci95_low": low, "stiffness_ci95_high": high, **quantities,
            "sides_agree": self.sides_agree,
            "trusted_side": None if self.trusted_side is None else side_name(self.trusted_side),
            "unchecked": "; ".join(a.value for a in self.unchecked),
            "residual_rms_nm": self.residual_rms_nm, "r_squared": self.r_squared,
            "excitation_snr": self.excitation_snr, "epsilon_s": self.epsilon_s, "key": self.key,
            "warnings": self.warnings,
        }  # fmt: skip

    @classmethod
    def from_columns(cls, row: Mapping[str, Any]) -> FleetRow:
        """A row of the tables (:meth:`columns`) read back (KeyError, ValueError if not)."""
        low, high = row["stiffness_ci95_low"], row["stiffness_ci95_high"]
        quantities: dict[Unknown, Quantity] = {}
        for unknown in _OTHERS:
            info = UNKNOWNS[unknown]
            if (value := row[info.key(unknown)]) is not None:
                std = row[info.std_key(unknown)] if unknown in SPRING_STDS else None
                quantities[unknown] = Quantity(value, std)
        side, unchecked = row["trusted_side"], row["unchecked"]
        return cls(
            robot_id=row["robot_id"], log=row["log"], joint=row["joint"],
            recorded_at=row["recorded_at"],
            method=None if row["method"] is None else Method(row["method"]),
            status=row["status"], stiffness=row["stiffness"], stiffness_std=row["stiffness_std"],
            stiffness_ci95=None if low is None or high is None else (low, high),
            quantities=quantities, sides_agree=row["sides_agree"],
            trusted_side=None if side is None else parse_side(side),
            unchecked=tuple(Assumption(a) for a in unchecked.split("; ") if a),
            residual_rms_nm=row["residual_rms_nm"], r_squared=row["r_squared"],
            excitation_snr=row["excitation_snr"], epsilon_s=row["epsilon_s"], key=row["key"],
            warnings=row["warnings"],
        )  # fmt: skip

    @property
    def trusted(self) -> str:
        """The trusted relations' name, "" for a single method."""
        return "" if self.trusted_side is None else side_name(self.trusted_side)


def _finite(value: float) -> float | None:
    """A float as the JSON held it: None where it was not finite."""
    return value if math.isfinite(value) else None
