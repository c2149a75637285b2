"""The identification methods, each with what it needs and how tables name it.

One list: the pipeline refuses a headline method by what it lacks, the CLI's choices
and help, the table's columns and the messages for a missing input all come from
:data:`METHODS`. Pure Python (no NumPy), so ``hgobs --help`` imports it at no cost.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from enum import Enum


class Method(Enum):
    """Identification methods (all the robot file allows run; this picks the headline)."""

    JOINT = "joint"  # every relation the log allows, trusted by evidence (else the regression)
    REGRESSION = "regression"  # whole-log least squares on consistently filtered signals
    PAPER = "paper"  # the paper's pointwise inverse of the immersion, aggregated
    LINK = "link-side"  # least squares on the link-side relation (needs a URDF, no torque)
    PAPER_FULL = "paper-full"  # the paper's §4 inverse with the full model (needs a URDF and J)
    SPRING = "spring-torque"  # least squares on joint torque sensor readings (no model)


class Needs(Enum):
    """An input a method cannot do without (its value says where it comes from)."""

    TORQUE = "motor torque in the log"
    URDF = "a URDF in the robot file"
    SENSORS = "joint torque sensors in the log ([topics] or [signals] spring_torque)"
    ROTOR_INERTIA = "the rotor inertia J (rotor_inertia in the robot file)"  # per joint


@dataclass(frozen=True)
class MethodInfo:
    """How a method is named in tables and help, and what it needs."""

    column: str  # table header of its stiffness
    summary: str
    needs: frozenset[Needs] = frozenset()


METHODS: dict[Method, MethodInfo] = {
    Method.JOINT: MethodInfo(
        "joint E", "motor side, link side and sensors solved together, each trusted by its"
        " evidence (the motor-side regression when the log and robot file allow no other)",
    ),
    Method.REGRESSION: MethodInfo(
        "regr. E", "whole-log least squares on the motor side", frozenset({Needs.TORQUE})
    ),
    Method.PAPER: MethodInfo(
        "paper E", "the paper's pointwise estimate, aggregated",
        frozenset({Needs.TORQUE, Needs.ROTOR_INERTIA}),
    ),
    Method.LINK: MethodInfo(
        "link E", "least squares on the link side (URDF dynamics, no torque needed)",
        frozenset({Needs.URDF}),
    ),
    Method.PAPER_FULL: MethodInfo(
        "paper-full E", "the paper's §4 inverse with the full model",
        frozenset({Needs.TORQUE, Needs.URDF, Needs.ROTOR_INERTIA}),
    ),
    Method.SPRING: MethodInfo(
        "sensor E", "least squares on the joint torque sensors", frozenset({Needs.SENSORS})
    ),
}  # fmt: skip


def lacking(method: Method, have: Iterable[Needs]) -> tuple[Needs, ...]:
    """What ``method`` needs of the log and robot file that they do not give (the rotor
    inertia is per joint: each such joint is refused with that reason instead)."""
    missing = METHODS[method].needs - set(have) - {Needs.ROTOR_INERTIA}
    return tuple(n for n in Needs if n in missing)


def described() -> str:
    """'joint: ...; regression: ...' for the CLI's help."""
    return "; ".join(f"{m.value}: {info.summary}" for m, info in METHODS.items())
