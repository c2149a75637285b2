"""Human-readable output of ``hgobs identify`` (rich tables on stdout)."""

from __future__ import annotations

import math
from collections.abc import Callable

from rich.console import Console
from rich.table import Table

from hgcli.app.workflow import Report
from hgcli.identify.methods import METHODS, Method
from hgcli.identify.result import Assumption, JointEstimate
from hgcli.identify.unknowns import UNKNOWNS, Group, Unknown, cell, header
from hgcli.util.text import shown


def _num(value: float | None, fmt: str = ".5g") -> str:
    return "—" if value is None or not math.isfinite(value) else format(value, fmt)


Cell = tuple[str, Callable[[JointEstimate], str], bool]  # header, value, shown


def _other(estimates: tuple[JointEstimate, ...]) -> Callable[[JointEstimate], str]:
    """Another method's E for the same joint."""
    by_name = {e.name: e.stiffness for e in estimates}
    return lambda e: _num(by_name[e.name], ".5g")


SHORT = {method: info.column for method, info in METHODS.items()}


def _unknown_cells(joints: tuple[JointEstimate, ...], group: Group) -> list[Cell]:
    """One column per unknown of ``group`` that some joint has an estimate (a σ) of."""

    def column(unknown: Unknown) -> Cell:
        shown = any(e.std(unknown) is not None for e in joints)
        return header(unknown), lambda e: cell(e.get(unknown), unknown), shown

    return [column(u) for u, info in UNKNOWNS.items()
            if info.group is group and u is not Unknown.STIFFNESS]  # fmt: skip


def print_report(report: Report, console: Console) -> None:
    """Header lines, one row per joint, then the warnings."""
    result, obs, log = report.result, report.result.observer, report.log
    pieces = f", {log.segments} segments" if log.segments > 1 else ""
    bridged = sum(log.bridged_samples.values())
    pieces += f", {bridged} bridged" if bridged else ""
    grid = ", resampled" if obs.resampled else ""
    start, end = log.window_s
    if (start, end) != (None, None):
        grid += f", window {start or 0.0:g} to {'end' if end is None else f'{end:g} s'}"
    console.print(
        f"[bold]{shown(report.robot.name)}[/bold] ({shown(report.robot.description)})  "
        f"{shown(str(log.path))} ({log.container})  {log.duration_s:.3f} s, {log.used_samples}"
        f" samples at {1.0 / obs.sample_step_s:.6g} Hz{grid}{pieces}"
    )
    auto = "auto" if obs.epsilon_auto else "set"
    console.print(
        f"observer: ε = {obs.epsilon_s * 1e3:.3g} ms ({auto}), poles at "
        f"{-1.0 / obs.epsilon_s:.4g} 1/s, {obs.passes.value}, torque hold {obs.torque_hold.value}"
    )
    console.print(f"torque hold {obs.torque_hold.value}: {shown(obs.torque_hold_basis)}")
    others = [m for m in Method if m in result.estimates and m is not result.method]
    joints = result.joints
    planned = dict(zip((e.name for e in joints), report.predicted_stiffness_std, strict=False))
    stiffness: list[Cell] = [
        ("E N·m/rad", lambda e: _num(e.stiffness, ".7g"), True),
        ("±1σ", lambda e: _num(e.stiffness_std, ".2g"), True),
        ("plan σ", lambda e: _num(planned.get(e.name), ".2g"), bool(planned)),
        *_unknown_cells(joints, Group.STIFFNESS),
        ("trusted", lambda e: e.trusted or "—", any(e.trusted for e in joints)),
        ("unchecked", lambda e: Assumption.listed(e.unchecked), any(e.unchecked for e in joints)),
        *((SHORT[m], _other(result.estimates[m]), True) for m in others),
    ]
    nuisances: list[Cell] = [
        *_unknown_cells(joints, Group.NUISANCE),
        ("R²", lambda e: _num(e.r_squared, ".5f"), True),
    ]
    tables = [(f"joint stiffness — method: {result.method.value}", stiffness)]
    if any(show for _, _, show in nuisances[:-1]):  # not for stiffness-only methods
        tables.append(
            (f"friction, inertia and log nuisances — method: {result.method.value}", nuisances)
        )
    for title, cells in tables:
        table = Table(title=title)
        cells_shown = [(title, text) for title, text, show in cells if show]
        table.add_column("joint")
        for title, _ in cells_shown:
            table.add_column(title, justify="right")
        for e in joints:
            table.add_row(shown(e.name), *(text(e) for _, text in cells_shown))
        console.print(table)
    console.print(
        "σ: 1σ of the noise (autocorrelation-consistent) and of what the ε check finds the"
        " discretization leaves; 95% intervals in the JSON/CSV output"
    )
