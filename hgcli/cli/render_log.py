"""What ``hgobs inspect`` prints: a log's topics, and whether it fits a robot file.

Kept apart from :mod:`hgcli.cli.render` so that ``inspect`` imports nothing of the
estimator (0.6 s of SciPy).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from rich.console import Console
from rich.table import Table

from hgcli.logs.align import BRIDGE_MAX_SAMPLES, TopicTiming
from hgcli.logs.inventory import Inventory
from hgcli.util.text import shown

if TYPE_CHECKING:  # imported by `inspect --robot` only
    from hgcli.app.preflight import Preflight


def _rate(timing: TopicTiming | None) -> tuple[str, str]:
    if timing is None or timing.period_s != timing.period_s:  # NaN: under 2 samples
        return "—", "—"
    return f"{1.0 / timing.period_s:.6g}", f"{100 * timing.jitter:.3g}%"


def _order(timing: TopicTiming | None) -> str:
    if timing is None:
        return "—"
    problems = []
    if timing.out_of_order:
        problems.append(f"{timing.out_of_order} out of order")
    if timing.duplicates:
        problems.append(f"{timing.duplicates} duplicated")
    return ", ".join(problems) or "ok"


def print_inventory(found: Inventory, console: Console) -> None:
    """One row per topic, then the joint names and gaps of JointState topics."""
    starts = [t.start_ns for t in found.topics if t.start_ns is not None]
    ends = [t.end_ns for t in found.topics if t.end_ns is not None]
    total = sum(t.count for t in found.topics)
    span = f", {(max(ends) - min(starts)) * 1e-9:.3f} s" if starts else ""
    console.print(
        f"[bold]{shown(str(found.path))}[/bold]  {found.container}, {len(found.topics)} topics,"
        f" {total} messages{span}"
    )
    if starts:
        console.print(f"log time {_iso(min(starts))} to {_iso(max(ends))}")
    table = Table()
    columns = ("topic", "type", "encoding", "messages", "rate Hz", "jitter", "gaps", "dropouts",
               "order")  # fmt: skip
    for column in columns:
        table.add_column(column, justify="right" if column in ("messages", "rate Hz") else "left")
    for t in found.topics:
        timing = t.header_timing or t.log_timing
        rate, jitter = _rate(timing)
        table.add_row(
            shown(t.topic), shown(t.msgtype or "(no schema)"), shown(t.encoding), str(t.count),
            rate, jitter,
            str(len(timing.gaps)), str(len(timing.dropouts)), _order(timing),
        )  # fmt: skip
    console.print(table)
    log_origin = min(starts) if starts else 0
    headers = [t.header_start_ns for t in found.topics if t.header_start_ns is not None]
    header_origin = min(headers) if headers else 0
    for t in found.topics:
        if t.joint_names:
            console.print(f"{shown(t.topic)} joints: {shown(', '.join(t.joint_names))}")
        timing = t.header_timing or t.log_timing
        origin = header_origin if t.header_timing is not None else log_origin
        for a, b in timing.gaps[:5]:
            console.print(
                f"{shown(t.topic)} gap: {(b - a) * 1e-9:.3f} s"
                f" after t = {(a - origin) * 1e-9:.3f} s"
            )
        if len(timing.gaps) > 5:
            console.print(f"{shown(t.topic)}: {len(timing.gaps) - 5} more gaps (see --json)")
        if t.undecodable:
            console.print(f"{shown(t.topic)}: {t.undecodable} messages do not decode as JointState")
    for note in found.notes:
        console.print(f"note: {shown(note)}")
    if any(t.header_timing is not None for t in found.topics):
        console.print("rates, jitter, gaps and order of JointState topics are from header.stamp")
    if any((t.header_timing or t.log_timing).dropouts for t in found.topics):
        console.print(f"dropouts: at most {BRIDGE_MAX_SAMPLES} missing samples, which identify"
                      " bridges; gaps: longer, where the observer restarts")  # fmt: skip


def _iso(stamp_ns: int) -> str:
    from datetime import datetime, timezone

    moment = datetime.fromtimestamp(stamp_ns // 1_000_000_000, tz=timezone.utc)
    return f"{moment:%Y-%m-%dT%H:%M:%S}.{stamp_ns % 1_000_000_000:09d}Z"


def print_preflight(checked: Preflight, console: Console) -> None:
    """Each signal found, then per joint its excitation and predicted stiffness σ."""
    console.print(f"[bold]robot file fit[/bold]: {checked.used_samples} samples usable,"
                  f" {checked.duration_s:.3f} s")  # fmt: skip
    table = Table()
    for column in ("signal", "source", "samples", "rate Hz", "units"):
        table.add_column(column, justify="right" if column in ("samples", "rate Hz") else "left")
    for s in checked.signals:
        table.add_row(s.signal.value, shown(s.label), str(s.samples), f"{s.rate_hz:.1f}", s.units)
    console.print(table)
    if checked.empty:
        said = ", ".join(f"{s.signal.value} ({shown(s.label)})" for s in checked.empty)
        console.print(f"no data (every value empty): {said}")
    joints = Table()
    for column in ("joint", "q_e RMS mrad", "q_e noise mrad", "excitation", "u noise N·m",
                   "motor-side σ_E N·m/rad"):  # fmt: skip
        joints.add_column(column, justify="left" if column == "joint" else "right")
    for j in checked.joints:
        joints.add_row(
            shown(j.name), f"{j.deflection_rms_rad * 1e3:.4g}",
            f"{j.deflection_noise_rad * 1e3:.3g}", f"{j.excitation:.3g}x",
            "-" if j.torque_noise_nm is None else f"{j.torque_noise_nm:.3g}",
            "-" if j.predicted_stiffness_std is None else f"≥ {j.predicted_stiffness_std:.3g}",
        )  # fmt: skip
    console.print(joints)
    console.print(
        "motor-side σ_E: least squares with white torque noise, a lower bound;"
        " `hgobs identify` reports the calibrated σ (the link side may do better)"
    )
    console.print(shown(checked.verdict))


def _preflight_json(checked: Preflight) -> dict[str, object]:
    return {
        "duration_s": checked.duration_s,
        "used_samples": checked.used_samples,
        "signals": [{"signal": s.signal.value, "source": s.label, "samples": s.samples,
                     "rate_hz": s.rate_hz, "units": s.units} for s in checked.signals],
        "signals_without_data": [{"signal": s.signal.value, "source": s.label}
                                 for s in checked.empty],
        "joints": [{"name": j.name, "deflection_rms_rad": j.deflection_rms_rad,
                    "deflection_noise_rad": j.deflection_noise_rad,
                    "excitation": j.excitation, "torque_noise_nm": j.torque_noise_nm,
                    "motor_side_stiffness_std_lower_bound": j.predicted_stiffness_std}
                   for j in checked.joints],
        "warnings": list(checked.warnings),
        "problems": list(checked.problems),
        "verdict": checked.verdict,
    }  # fmt: skip


def inventory_json(found: Inventory, checked: Preflight | None = None) -> str:
    """The inventory as a JSON document (units in the keys)."""
    import json

    def timing(t: TopicTiming | None) -> dict[str, object] | None:
        if t is None:
            return None
        finite = t.period_s == t.period_s
        return {
            "period_s": t.period_s if finite else None,
            "rate_hz": 1.0 / t.period_s if finite else None,
            "jitter_fraction": t.jitter if finite else None,
            "out_of_order": t.out_of_order,
            "duplicates": t.duplicates,
            "gaps_ns": [list(g) for g in t.gaps],
            "dropouts_ns": [list(g) for g in t.dropouts],
        }

    document: dict[str, object] = {
        "path": str(found.path),
        "container": found.container,
        "topics": [
            {
                "topic": t.topic,
                "type": t.msgtype,
                "encoding": t.encoding,
                "definition_format": t.definition_format,
                "messages": t.count,
                "start_log_time_ns": t.start_ns,
                "end_log_time_ns": t.end_ns,
                "log_time": timing(t.log_timing),
                "header_stamp": timing(t.header_timing),
                "joint_names": list(t.joint_names),
                "undecodable": t.undecodable,
            }
            for t in found.topics
        ],
        "data_loss": list(found.data_loss),
        "notes": list(found.notes),
    }
    if checked is not None:
        document["robot_fit"] = _preflight_json(checked)
    return json.dumps(document, indent=2)
