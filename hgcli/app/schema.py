"""The JSON Schema of ``hgobs identify --out`` (and of a batch's stored results).

Built from the types that write the document (:func:`hgcli.app.document.document_json`): each
dataclass by its fields' annotations, every unknown of :data:`~hgcli.identify.unknowns.
UNKNOWNS` by its keys, enums by their values. Every object lists all its keys as
required and no others, so a renamed, added or removed field changes the schema; the
committed copy (``docs/identify-result.schema.json``) is tested against this one and
every output against it, and :data:`SCHEMA_VERSION` is raised with each change.
Non-finite floats are written as null, so every number may be null.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import types
import typing
from collections.abc import Mapping
from enum import Enum
from pathlib import Path
from typing import Any

from hgcli.app.workflow import LogSummary
from hgcli.identify.methods import Method
from hgcli.identify.result import JointEstimate, ObserverReport, Relation, side_name
from hgcli.identify.settings import Spring
from hgcli.identify.spring_curve import SpringCurve
from hgcli.identify.unknowns import UNKNOWNS
from hgcli.robot.file import RobotOrigin

SCHEMA_VERSION = 2
SCHEMA_FILE = "identify-result.schema.json"  # in docs/
_NUMBER: dict[str, Any] = {"type": ["number", "null"]}
_STRING: dict[str, Any] = {"type": "string"}
# An estimate's fields the document writes its own way (the joint's name, the record's
# method, the unknowns flattened by the registry).
NOT_WRITTEN = frozenset({"name", "method", "quantities"})
SIDES = sorted({side_name(frozenset(s)) for n in range(len(Relation) + 1)
                for s in itertools.combinations(Relation, n)})  # fmt: skip


def _enum(kind: type[Enum]) -> dict[str, Any]:
    return {"enum": [member.value for member in kind]}


def _nullable(schema: dict[str, Any]) -> dict[str, Any]:
    return {"anyOf": [schema, {"type": "null"}]}


def _closed(properties: Mapping[str, dict[str, Any]]) -> dict[str, Any]:
    """An object with exactly these keys."""
    return {"type": "object", "properties": dict(properties), "required": sorted(properties),
            "additionalProperties": False}  # fmt: skip


def _of_type(annotation: Any) -> dict[str, Any]:
    """The schema of a value annotated ``annotation`` as :func:`hgcli.app.document.json_ready`
    writes it (tuples as arrays, complex as a number or [re, im], paths as strings)."""
    origin, args = typing.get_origin(annotation), typing.get_args(annotation)
    if origin in (typing.Union, types.UnionType):
        kinds = [a for a in args if a is not type(None)]
        inner = _of_type(kinds[0]) if len(kinds) == 1 else {"anyOf": [_of_type(a) for a in kinds]}
        return inner if inner == _NUMBER else _nullable(inner)
    if origin is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            return {"type": "array", "items": _of_type(args[0])}
        return {"type": "array", "prefixItems": [_of_type(a) for a in args],
                "minItems": len(args), "maxItems": len(args)}  # fmt: skip
    if origin is dict:
        return {"type": "object", "additionalProperties": _of_type(args[1])}
    if origin is frozenset and args == (Relation,):  # a trusted side, by its name
        return {"enum": SIDES}
    if isinstance(annotation, type):
        if issubclass(annotation, Enum):
            return _enum(annotation)
        if dataclasses.is_dataclass(annotation):
            return _dataclass(annotation)
        if annotation is bool:
            return {"type": "boolean"}
        if annotation is int:
            return {"type": "integer"}
        if annotation is float:
            return _NUMBER
        if annotation is complex:
            return {"anyOf": [_NUMBER, {"type": "array", "items": _NUMBER, "minItems": 2,
                                        "maxItems": 2}]}  # fmt: skip
        if annotation in (str, Path):
            return _STRING
    raise TypeError(f"no JSON schema for the annotation {annotation!r}")


def _fields(kind: type, leave_out: frozenset[str] = frozenset()) -> dict[str, dict[str, Any]]:
    hints = typing.get_type_hints(kind)
    return {f.name: _of_type(hints[f.name]) for f in dataclasses.fields(kind)
            if f.name not in leave_out}  # fmt: skip


def _dataclass(kind: type) -> dict[str, Any]:
    return _closed(_fields(kind))


def _estimate() -> dict[str, Any]:
    """One method's estimate of one joint (:func:`hgcli.app.document._estimate_json`)."""
    record: dict[str, dict[str, Any]] = {"method": _enum(Method), "identified": {"type": "boolean"}}
    for unknown, info in UNKNOWNS.items():
        record[info.key(unknown)] = _NUMBER
        record[info.std_key(unknown)] = _NUMBER
    return {**record, **_fields(JointEstimate, NOT_WRITTEN)}


def identify_schema() -> dict[str, Any]:
    """The JSON Schema (draft 2020-12) of the document ``hgobs identify --out`` writes."""
    estimate = _estimate()
    joint = _closed(
        {
            "name": _STRING,
            "spring_model": _enum(Spring),
            **estimate,
            "methods": {
                "type": "object",
                "propertyNames": _enum(Method),
                "additionalProperties": _closed(estimate),
            },
            "spring_curve": _nullable(_dataclass(SpringCurve)),
            "predicted_stiffness_std": _NUMBER,
        }
    )
    observer = _fields(ObserverReport)
    poles = {"type": "array", "items": _of_type(complex)}
    document = _closed(
        {
            "schema_version": {"const": SCHEMA_VERSION},
            "hgobs_version": _STRING,
            "robot": _STRING,
            "robot_file": _nullable(_STRING),
            "robot_source": _enum(RobotOrigin),
            "joints_from": _STRING,
            "method": _enum(Method),
            "units": {"type": "object", "additionalProperties": _STRING},
            "log": _dataclass(LogSummary),
            "observer": _closed(
                {**observer, "velocity_poles_per_s": poles, "immersion_poles_per_s": poles}
            ),
            "joints": {"type": "array", "items": joint},
            "warnings": {"type": "array", "items": _STRING},
        }
    )
    # a batch's stored result is this document and its bookkeeping (hgcli.fleet.store)
    document["properties"]["batch"] = {"type": "object"}
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "$id": f"urn:hgobs:identify-result:{SCHEMA_VERSION}",
        "title": f"hgobs identify result, schema version {SCHEMA_VERSION}",
        "description": "hgobs identify --out; units: the document's own 'units' object",
        **document,
    }


def schema_text() -> str:
    """The schema as committed in docs/ (``python -m hgcli.app.schema > docs/...``)."""
    return json.dumps(identify_schema(), indent=1, ensure_ascii=False) + "\n"


if __name__ == "__main__":
    print(schema_text(), end="")
