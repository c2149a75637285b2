"""``hgobs fleet report``: report.html (self-contained, matplotlib) and verdict.json."""

from __future__ import annotations

import base64
import html
import io
import json
from dataclasses import asdict
from datetime import datetime
from pathlib import Path
from typing import Any

from hgcli import __version__
from hgcli.fleet.analysis import Verdict
from hgcli.util.atomic import write_text


def verdict_dict(verdict: Verdict, provenance: dict[str, str] | None = None) -> dict[str, Any]:
    """The machine-readable verdict; units: N·m/rad, per week, fractions."""
    return {
        "hgobs_version": __version__,
        "provenance": provenance or {},
        "units": {
            "stiffness": "N*m/rad",
            "slope_per_week": "N*m/rad per week",
            "relative_per_week": "fraction of the stiffness per week",
            "deviation": "fraction of the fleet's centre",
        },
        "thresholds": asdict(verdict.thresholds),
        "passed": verdict.passed,
        "flags": {
            "outlier": [{"robot_id": o.robot_id, "joint": o.joint} for o in verdict.outliers],
            "drift": [
                {"robot_id": d.robot_id, "joint": d.joint} for d in verdict.drifts if d.flagged
            ],
            "failure": [{"robot_id": f.robot_id, "log": f.log} for f in verdict.failures],
            "suspect": [
                {"robot_id": x.robot_id, "joint": x.joint, "log": x.log} for x in verdict.suspects
            ],
        },
        "not_tested": list(verdict.untested),
        "robots": [asdict(r) for r in verdict.robots],
        "suspects": [asdict(x) for x in verdict.suspects],
        "failures": [asdict(f) for f in verdict.failures],
        "joints": [asdict(j) for j in verdict.joints],
        "outliers": [asdict(o) for o in verdict.outliers],
        "drift": [asdict(d) for d in verdict.drifts],
        "levels": [asdict(lv) for lv in verdict.levels],
        "rows_used": verdict.rows_used,
        "rows_excluded": verdict.rows_excluded,
        "notes": list(verdict.notes),
    }


def _png(figure: Any) -> str:
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=90, bbox_inches="tight")
    return base64.b64encode(buffer.getvalue()).decode("ascii")


def _figures(verdict: Verdict) -> list[tuple[str, str]]:
    """(title, base64 PNG) per joint: the fleet's levels, and the stiffness over time."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with matplotlib.rc_context({"text.parse_math": False}):  # robot ids are text, not TeX
        images = []
        for joint, fig in figures(verdict, plt):
            images.append((joint, _png(fig)))
            plt.close(fig)
        return images


def figures(verdict: Verdict, plt: Any) -> list[tuple[str, Any]]:
    """(joint, matplotlib figure) per joint: the robots' levels beside the fleet's median,
    the thresholds and where drifting joints are now; each robot's stiffness over time."""
    import matplotlib.dates as mdates

    flagged_out = {(o.robot_id, o.joint) for o in verdict.outliers}
    drifting = {(d.robot_id, d.joint): d for d in verdict.drifts if d.flagged}
    th = verdict.thresholds
    images = []
    for fleet in verdict.joints:
        levels = [lv for lv in verdict.levels if lv.joint == fleet.joint]
        fig, (left, right) = plt.subplots(1, 2, figsize=(12, 4))
        ends = {(s.robot_id, s.joint): s.weeks[-1] for s in verdict.series}
        for x, lv in enumerate(levels):
            bad = (lv.robot_id, lv.joint) in flagged_out
            colour = "tab:red" if bad else "tab:blue"
            left.errorbar(x, lv.level, yerr=2 * lv.level_std, fmt="o", color=colour)
            trend = drifting.get((lv.robot_id, lv.joint))
            if trend is not None:  # where a drifting joint is now, beside where it began
                now = trend.intercept + trend.slope_per_week * ends[(lv.robot_id, lv.joint)]
                left.plot(x, now, marker="o", mfc="none", color="tab:red", ls="none",
                          label="now (drifting)")  # fmt: skip
        left.axhline(fleet.centre, color="k", lw=1, label="fleet median")
        for sign in (-1, 1):
            left.axhline(fleet.centre * (1 + sign * th.min_deviation), color="grey", ls=":",
                         lw=1, label="± min deviation" if sign > 0 else None)  # fmt: skip
            left.axhline(fleet.centre + sign * th.outlier_sigma * fleet.spread, color="tab:orange",
                         ls="--", lw=1,
                         label=f"± {th.outlier_sigma:g}·spread" if sign > 0 else None)  # fmt: skip
        left.set_xticks(range(len(levels)), [lv.robot_id for lv in levels], rotation=45)
        left.set_ylabel("stiffness [N·m/rad]")
        left.set_title(f"{fleet.joint}: level per robot (±2σ); outliers red")
        handles, labels = left.get_legend_handles_labels()
        unique = dict(zip(labels, handles, strict=True))
        left.legend(unique.values(), unique.keys(), fontsize=8)
        for series in (s for s in verdict.series if s.joint == fleet.joint):
            when = [datetime.fromisoformat(t) for t in series.recorded_at]
            trend = drifting.get((series.robot_id, series.joint))
            style = {"color": "tab:red", "lw": 2} if trend else {"color": "tab:blue", "alpha": 0.4}
            right.plot(when, series.stiffness, marker=".", label=series.robot_id if trend else None,
                       **style)  # fmt: skip
            right.annotate(
                series.robot_id,
                (when[-1], series.stiffness[-1]),
                fontsize=7,
                xytext=(3, 0),
                textcoords="offset points",
            )  # every robot named
        right.set_ylabel("stiffness [N·m/rad]")
        right.set_title(f"{fleet.joint}: stiffness over time; flagged drift red")
        if drifting:
            right.legend(fontsize=8)
        # Dates, or hours where every log is of one day, never a crowd of full stamps.
        locator = mdates.AutoDateLocator(maxticks=8)
        right.xaxis.set_major_locator(locator)
        right.xaxis.set_major_formatter(mdates.ConciseDateFormatter(locator))
        images.append((fleet.joint, fig))
    return images


def _table(headers: list[str], rows: list[list[str]]) -> str:
    head = "".join(f"<th>{html.escape(h)}</th>" for h in headers)
    body = "".join(
        "<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in row) + "</tr>" for row in rows
    )
    return f"<table><tr>{head}</tr>{body}</table>" if rows else "<p>none</p>"


def report_html(verdict: Verdict, provenance: dict[str, str] | None = None) -> str:
    th = verdict.thresholds
    failures = _table(
        ["robot", "log", "kind", "message"],
        [[f.robot_id, f.log, f.kind, f.message] for f in verdict.failures],
    )
    drifting = sum(d.flagged for d in verdict.drifts)
    if not verdict.rows_used:
        banner = "FAIL: nothing to report (no joint of any log was identified)"
    elif verdict.passed:
        banner = "PASS: no outlier, no drift, no failed log, no suspect signal or model"
    else:
        banner = (f"FAIL: {len(verdict.outliers)} outliers, {drifting} drifting joints,"
                  f" {len(verdict.failures)} failed logs, {len(verdict.suspects)} joint logs"
                  " suspecting a signal or model")  # fmt: skip
    if verdict.untested:
        banner += "; not tested: " + "; ".join(verdict.untested)
    colour = "#2a7a2a" if verdict.passed else "#b22222"
    inputs = "".join(f"<li>{html.escape(k)}: {html.escape(v)}</li>"
                     for k, v in (provenance or {}).items())  # fmt: skip
    outliers = _table(
        ["robot", "joint", "level N·m/rad", "±σ", "fleet centre", "deviation", "z"],
        [[o.robot_id, o.joint, f"{o.level:.6g}", f"{o.level_std:.2g}", f"{o.centre:.6g}",
          f"{100 * o.deviation:+.1f}%", f"{o.z:+.1f}"] for o in verdict.outliers],
    )  # fmt: skip
    drifts = _table(
        ["robot", "joint", "logs", "N·m/rad per week", "±σ N·m/rad per week", "%/week", "t",
         "flagged"],
        [[d.robot_id, d.joint, str(d.logs), f"{d.slope_per_week:+.4g}",
          f"{d.slope_std_per_week:.2g}", f"{100 * d.relative_per_week:+.3f}", f"{d.t:+.1f}",
          "DRIFT" if d.flagged else ""] for d in verdict.drifts],
    )  # fmt: skip
    robots = _table(
        ["robot", "joint", "logs", "latest", "E N·m/rad", "±σ", "trusted", "unchecked",
         "warnings"],
        [[r.robot_id, r.joint, str(r.logs), r.recorded_at,
          "—" if r.stiffness is None else f"{r.stiffness:.6g}",
          "—" if r.stiffness_std is None else f"{r.stiffness_std:.2g}",
          r.trusted_side or "—", r.unchecked or "—", "; ".join(r.warnings) or "—"]
         for r in verdict.robots],
    )  # fmt: skip
    suspects = _table(
        ["robot", "joint", "log", "warnings"],
        [[x.robot_id, x.joint, x.log, x.warnings] for x in verdict.suspects],
    )
    joints = _table(
        ["joint", "robots", "centre N·m/rad", "spread N·m/rad"],
        [[j.joint, str(j.robots), f"{j.centre:.6g}", f"{j.spread:.3g}"] for j in verdict.joints],
    )
    figures = "".join(
        f"<h3>{html.escape(title)}</h3><img alt='{html.escape(title)}'"
        f" src='data:image/png;base64,{data}'>"
        for title, data in _figures(verdict)
    )
    notes = "".join(f"<li>{html.escape(n)}</li>" for n in verdict.notes)
    flagged = sum(d.flagged for d in verdict.drifts)
    return f"""<!DOCTYPE html>
<html><head><meta charset="utf-8"><title>hgobs fleet report</title>
<style>body{{font-family:sans-serif;margin:2em}}table{{border-collapse:collapse}}
td,th{{border:1px solid #ccc;padding:2px 8px;text-align:right}}img{{max-width:100%}}
.banner{{font-size:1.4em;color:white;padding:4px 12px}}</style>
</head><body>
<h1>Fleet stiffness report</h1>
<p class="banner" style="background:{colour}">{html.escape(banner)}</p>
<ul>{inputs}</ul>
<p>hgobs {__version__}. {verdict.rows_used} joint estimates used, {verdict.rows_excluded}
without a usable stiffness left out. <b>{len(verdict.outliers)} outliers, {flagged}
drifting joints.</b></p>
<p>Outlier: |level − median| &gt; {th.outlier_sigma:g}·√(spread² + σ²) and &gt;
{100 * th.min_deviation:g}% of the median. Drift: slope significant at
{100 * th.drift_level:g}% (two-sided t) and faster than
{100 * th.min_drift_per_week:g}%/week.</p>
<h2>Per robot (latest log)</h2>{robots}
<h2>Logs that suspect a signal or model</h2>{suspects}
<h2>Per joint</h2>{joints}
<h2>Outliers</h2>{outliers}
<h2>Drift</h2>{drifts}
<h2>Failed logs</h2>{failures}
<ul>{notes}</ul>
<h2>Plots</h2>{figures}
</body></html>
"""


def provenance_of(out_dir: Path) -> dict[str, str]:
    """When, by which hgobs, from which batch folder and tables the report was made."""
    from datetime import timezone

    return {
        "made_at": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "hgobs_version": __version__,
        "batch_folder": str(out_dir.resolve()),
        "inputs": "fleet.parquet, failures.csv",
    }


def write_report(out_dir: Path, verdict: Verdict) -> None:
    """report.html and verdict.json into ``out_dir`` (atomically)."""
    made = provenance_of(out_dir)
    text = json.dumps(verdict_dict(verdict, made), indent=2, allow_nan=False) + "\n"
    write_text(out_dir / "verdict.json", text)
    write_text(out_dir / "report.html", report_html(verdict, made))
