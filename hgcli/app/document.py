"""The result document of ``hgobs identify --out``: its typed form, JSON and read-back.

:class:`ResultDocument` is what every written output is made from (the JSON, the CSV,
a batch's stored result and its fleet rows); :func:`document_json` writes it as the JSON
Schema of :mod:`hgcli.app.schema` describes, and :func:`read_document` reads such a JSON back
into the same types (``read_document(document_json(d)) == d`` up to non-finite floats,
which JSON writes as null).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import types
import typing
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from enum import Enum
from pathlib import Path
from typing import Any

from hgcli import __version__
from hgcli.app.schema import NOT_WRITTEN, SCHEMA_FILE, SCHEMA_VERSION
from hgcli.app.workflow import LogSummary, Report
from hgcli.errors import DocumentError
from hgcli.identify.methods import Method
from hgcli.identify.result import (
    CheckedError,
    EpsilonCheck,
    Evidence,
    Excitation,
    Identification,
    JointEstimate,
    NuisanceMove,
    ObserverReport,
    Relation,
    parse_side,
)
from hgcli.identify.settings import Spring
from hgcli.identify.spring_curve import SpringCurve
from hgcli.identify.unknowns import UNKNOWNS, Quantity, Unknown
from hgcli.robot.file import RobotOrigin

UNITS = {
    "schema_version": f"{SCHEMA_VERSION} (the document's JSON Schema: docs/{SCHEMA_FILE},"
    " its version)",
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
    " minus E; nuisances: the same of each other coefficient, in its unit)",
    "predicted_stiffness_std": "N*m/rad (the sigma of E hgobs plan predicted for this joint,"
    " identify --plan; null without)",
    "checked_errors": "each nuisance's error at epsilon as its epsilon check reads it, signed,"
    " and the part of its sigma (in quadrature) that reading accounts for, in its unit",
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
_KEYS = frozenset({
    "schema_version", "hgobs_version", "robot", "robot_file", "robot_source", "joints_from",
    "method", "units", "log", "observer", "joints", "warnings",
})  # fmt: skip
_JOINT_KEYS = frozenset(
    {"name", "spring_model", "methods", "spring_curve", "predicted_stiffness_std"}
)  # besides its record


@dataclass(frozen=True)
class ResultDocument:
    """What ``hgobs identify`` writes: the robot it used, what was read, every method's
    estimates and the warnings (a :class:`~hgcli.app.workflow.Report` without its signals)."""

    robot: str
    robot_file: Path | None
    robot_source: RobotOrigin
    log: LogSummary
    result: Identification
    warnings: tuple[str, ...]
    hgobs_version: str = __version__
    predicted_stiffness_std: tuple[float | None, ...] = ()  # per joint (--plan); () without

    @classmethod
    def of(cls, report: Report) -> ResultDocument:
        robot = report.robot
        return cls(robot.name, robot.path, robot.origin, report.log, report.result,
                   report.warnings,
                   predicted_stiffness_std=report.predicted_stiffness_std)  # fmt: skip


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


def _estimate_json(estimate: JointEstimate) -> dict[str, Any]:
    """One method's estimate: every unknown of the registry (null where it has none)."""
    record: dict[str, Any] = {"method": estimate.method.value, "identified": estimate.identified}
    for unknown, info in UNKNOWNS.items():
        found = estimate.get(unknown)
        record[info.key(unknown)] = None if found is None else found.value
        record[info.std_key(unknown)] = None if found is None else found.std
        if unknown is Unknown.STIFFNESS:
            record["stiffness_ci95"] = estimate.stiffness_ci95
    details = asdict(estimate)
    for name in NOT_WRITTEN:
        del details[name]
    details["trusted_side"] = estimate.trusted
    return {**record, **details}


def document_json(document: ResultDocument) -> dict[str, Any]:
    """The JSON of ``hgobs identify --out``."""
    result, obs = document.result, document.result.observer
    joints = []
    for i, headline in enumerate(result.joints):
        record: dict[str, Any] = {"name": headline.name, "spring_model": result.spring,
                                  **_estimate_json(headline)}  # fmt: skip
        record["methods"] = {m.value: _estimate_json(e[i]) for m, e in result.estimates.items()}
        # (an unidentified joint gets no numbers, and a curve is numbers)
        curve = result.spring_curves[i] if i < len(result.spring_curves) else None
        record["spring_curve"] = asdict(curve) if curve and headline.identified else None
        predicted = document.predicted_stiffness_std
        record["predicted_stiffness_std"] = predicted[i] if predicted else None
        joints.append(record)
    observer = asdict(obs)
    observer["velocity_poles_per_s"] = [p / obs.epsilon_s for p in obs.velocity_poles]
    observer["immersion_poles_per_s"] = [p / obs.epsilon_s for p in obs.immersion_poles]
    written = {
        "schema_version": SCHEMA_VERSION,
        "hgobs_version": document.hgobs_version,
        "robot": document.robot,
        "robot_file": document.robot_file,
        "robot_source": document.robot_source.value,
        "joints_from": document.robot_source.joints_from,
        "method": result.method.value,
        "units": UNITS,
        "log": asdict(document.log),
        "observer": observer,
        "joints": joints,
        "warnings": list(document.warnings),
    }
    return dict(json_ready(written))


def report_dict(report: Report) -> dict[str, Any]:
    """The JSON document of ``hgobs identify`` for ``report``."""
    return document_json(ResultDocument.of(report))


def read_document(data: Any, path: Path | None = None) -> ResultDocument:
    """A document :func:`document_json` wrote, read back into its types (DocumentError,
    naming ``path``, where it is not one of this schema version). Keys of a batch's
    bookkeeping (``batch``) are left to the batch."""
    try:
        return _read(data)
    except (KeyError, TypeError, ValueError) as err:
        raise DocumentError(path, f"not an hgobs identify result (schema version"
                                  f" {SCHEMA_VERSION}): {err}") from None  # fmt: skip


def _read(data: Any) -> ResultDocument:
    document = _mapping(data, "the document")
    if document.get("schema_version") != SCHEMA_VERSION:
        raise ValueError(f"schema_version {document.get('schema_version')!r}")
    if extra := set(document) - _KEYS - {"batch"}:  # (a batch's bookkeeping is the batch's)
        raise ValueError(f"unknown keys {sorted(extra)}")
    method = Method(document["method"])
    spring = _one({Spring(j["spring_model"]) for j in document["joints"]} or {Spring.LINEAR})
    observer = _dataclass(ObserverReport, document["observer"], derived={
        "velocity_poles_per_s", "immersion_poles_per_s"})  # fmt: skip
    joints = [_mapping(j, "a joint") for j in document["joints"]]
    methods = _one({tuple(j["methods"]) for j in joints} or {(method.value,)})
    estimates = {Method(m): tuple(_estimate(j["methods"][m], j["name"]) for j in joints)
                 for m in methods}  # fmt: skip
    if method not in estimates:
        raise ValueError(f"the headline method {method.value} has no estimates")
    for joint in joints:  # the headline record is its method's, written twice
        headline = {k: v for k, v in joint.items() if k not in _JOINT_KEYS}
        own = joint["methods"][method.value]
        if differ := sorted(k for k in {*headline, *own} if headline.get(k) != own.get(k)):
            raise ValueError(f"{joint['name']}: the headline record differs from"
                             f" {method.value}'s in {differ}")  # fmt: skip
    curves = tuple(None if j["spring_curve"] is None else _dataclass(SpringCurve,
                   j["spring_curve"]) for j in joints)  # fmt: skip
    predicted = tuple(_typed(float | None, j["predicted_stiffness_std"], "predicted_stiffness_std")
                      for j in joints)  # fmt: skip
    result = Identification(method, observer, estimates, spring, curves)
    return ResultDocument(
        robot=_typed(str, document["robot"], "robot"),
        robot_file=_typed(Path | None, document["robot_file"], "robot_file"),
        robot_source=RobotOrigin(document["robot_source"]),
        log=_dataclass(LogSummary, document["log"]),
        result=result,
        warnings=_typed(tuple[str, ...], document["warnings"], "warnings"),
        hgobs_version=_typed(str, document["hgobs_version"], "hgobs_version"),
        predicted_stiffness_std=predicted if any(p is not None for p in predicted) else (),
    )


def _one(values: set[Any]) -> Any:
    """The one value every joint has (a document has one spring law and method list)."""
    if len(values) != 1:
        raise ValueError(f"the joints differ in what they share: {sorted(map(str, values))}")
    return next(iter(values))


def _mapping(value: Any, what: str) -> Mapping[str, Any]:
    if not isinstance(value, Mapping):
        raise TypeError(f"{what} is not an object")
    return value


def _estimate(data: Any, name: str) -> JointEstimate:
    """One method's estimate of joint ``name`` from its record (:func:`_estimate_json`)."""
    record = dict(_mapping(data, f"{name}'s estimate"))
    quantities = {}
    for unknown, info in UNKNOWNS.items():
        value, std = record.pop(info.key(unknown)), record.pop(info.std_key(unknown))
        if value is not None:
            std = _typed(float | None, std, info.std_key(unknown))
            quantities[unknown] = Quantity(_typed(float, value, info.key(unknown)), std)
    method = Method(record.pop("method"))
    record.pop("identified")
    given = {"name": name, "method": method, "quantities": quantities}
    estimate: JointEstimate = _dataclass(JointEstimate, record, given)
    return estimate


def _dataclass(
    kind: type,
    data: Any,
    given: Mapping[str, Any] | None = None,
    derived: set[str] | frozenset[str] = frozenset(),
) -> Any:
    """``kind`` from its fields' JSON (``given``: fields set by the caller; ``derived``:
    keys written from other fields, left out). Every field must be there, no other key."""
    record = _mapping(data, kind.__name__)
    given = dict(given or {})
    hints = _hints(kind)
    names = set(hints)
    extra = set(record) - names - derived
    missing = names - set(record) - set(given)
    if extra or missing:
        raise ValueError(
            f"{kind.__name__}: unknown keys {sorted(extra)}, missing {sorted(missing)}"
        )
    values = {n: _typed(hints[n], record[n], n) for n in names - set(given)}
    return kind(**values, **given)


@functools.cache
def _hints(kind: type) -> dict[str, Any]:
    """Each field's annotation, evaluated once per class (a fleet reads many documents)."""
    hints = typing.get_type_hints(kind)
    return {f.name: hints[f.name] for f in dataclasses.fields(kind)}


_STRUCTURED = (Excitation, EpsilonCheck, NuisanceMove, CheckedError, Evidence, SpringCurve)


def _typed(annotation: Any, value: Any, where: str) -> Any:
    """``value`` (as :func:`json_ready` wrote it) as the type ``annotation`` names; the
    inverse of that walk, as :mod:`hgcli.app.schema` is its description."""
    origin, args = typing.get_origin(annotation), typing.get_args(annotation)
    if origin in (typing.Union, types.UnionType):
        kinds = [a for a in args if a is not type(None)]
        if value is None and len(kinds) < len(args):
            return None
        (kind,) = kinds
        return _typed(kind, value, where)
    if origin is tuple:
        if not isinstance(value, list):
            raise TypeError(f"{where}: {value!r} is not an array")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_typed(args[0], v, where) for v in value)
        if len(value) != len(args):
            raise ValueError(f"{where}: {len(value)} items, not {len(args)}")
        return tuple(_typed(a, v, where) for a, v in zip(args, value, strict=True))
    if origin is frozenset and args == (Relation,):  # a trusted side, by its name
        return parse_side(_typed(str, value, where))
    if origin is dict:
        return {_typed(args[0], k, where): _typed(args[1], v, where)
                for k, v in _mapping(value, where).items()}  # fmt: skip
    if annotation is float:
        if value is None:  # a non-finite float, as JSON holds it
            return math.nan
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise TypeError(f"{where}: {value!r} is not a number")
        return float(value)
    if annotation is complex:
        if isinstance(value, list):
            real, imag = (_typed(float, v, where) for v in value)
            return complex(real, imag)
        return complex(_typed(float, value, where))
    if annotation is int and isinstance(value, int) and not isinstance(value, bool):
        return value
    if annotation in (str, bool) and isinstance(value, annotation):
        return value
    if annotation is Path and isinstance(value, str):
        return Path(value)
    if isinstance(annotation, type) and issubclass(annotation, Enum):
        return annotation(value)
    if annotation in _STRUCTURED:
        return _dataclass(annotation, value)
    raise TypeError(f"{where}: {value!r} is not a {getattr(annotation, '__name__', annotation)}")
