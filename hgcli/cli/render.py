"""Human-readable output of ``hgobs identify`` (rich tables on stdout)."""

from __future__ import annotations

from rich.console import Console
from rich.table import Table

from hgcli.identify.settings import Method
from hgcli.workflow import Report


def _num(value: float | None, fmt: str = ".5g") -> str:
    return "—" if value is None else format(value, fmt)


def print_report(report: Report, console: Console) -> None:
    """Header lines, one row per joint, then the warnings."""
    result, obs, log = report.result, report.result.observer, report.log
    console.print(
        f"[bold]{report.robot.name}[/bold]  {log.path}  "
        f"{log.duration_s:.3f} s, {log.used_samples} samples at {1.0 / obs.sample_step_s:.6g} Hz"
    )
    auto = "auto" if obs.epsilon_auto else "set"
    console.print(
        f"observer: ε = {obs.epsilon_s * 1e3:.3g} ms ({auto}), poles at "
        f"{-1.0 / obs.epsilon_s:.4g} 1/s, {obs.passes}, torque hold {obs.torque_hold}"
    )
    paper = result.estimates[Method.PAPER]
    table = Table(title=f"joint stiffness — method: {result.method.value}")
    table.add_column("joint")
    for column in ("E N·m/rad", "±1σ", "b N·m·s/rad", "f N·m", "R²", "paper E"):
        table.add_column(column, justify="right")
    for i, e in enumerate(result.joints):
        table.add_row(
            e.name,
            _num(e.stiffness, ".7g"),
            _num(e.stiffness_std, ".2g"),
            _num(e.viscous_friction, ".3g"),
            _num(e.coulomb_friction, ".3g"),
            _num(e.r_squared, ".5f"),
            _num(paper[i].stiffness, ".5g"),
        )
    console.print(table)
    console.print("σ: autocorrelation-consistent 1σ; 95% intervals in the JSON/CSV output")
