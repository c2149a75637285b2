"""Write a fit's review series as a Rerun recording (.rrd) with a default blueprint.

Every series is sent with ``send_columns`` (one Arrow chunk per entity, no per-sample
``log`` calls) on the timeline ``stamp``: the samples' own integer nanosecond stamps,
exactly. A long log's series keep their min/max envelope and every sample near events
and large residuals (:mod:`hgcli.review.decimate`); ``full`` keeps every sample. Entity
paths (docs/review.md):

    /summary                                  results and settings (Markdown)
    /events                                   gaps, dropped samples, data loss
    /joints/<joint>/angle_rad                 link, motor
    /joints/<joint>/deflection_rad            q_e = q − θ − c (the estimated zero offset removed)
    /joints/<joint>/velocity_rad_per_s        motor, link (observer estimates)
    /joints/<joint>/acceleration_rad_per_s2   motor, link (observer estimates)
    /joints/<joint>/torque_nm                 measured, predicted by the model, residual
    /joints/<joint>/stiffness_nm_per_rad      paper Ê(t) (pointwise)
    /joints/<joint>/stiffness_band_nm_per_rad estimate, −2σ, +2σ (headline method)
    /joints/<joint>/stiffness_paper_band_nm_per_rad   the same for the paper method
    /robot/...                                the URDF (rerun's URDF support), when given
    /robot/joint_transforms/<joint>           per-sample joint transforms from the link angles
"""

from __future__ import annotations

import contextlib
import functools
import json
import os
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hgcli import __version__
from hgcli.app.workflow import Report
from hgcli.errors import OutputError, RecordingError
from hgcli.identify.result import Assumption, JointEstimate
from hgcli.identify.spring_curve import SpringCurve
from hgcli.identify.unknowns import UNKNOWNS, Unknown, cell, header
from hgcli.review import decimate
from hgcli.review.meshes import vet
from hgcli.review.series import ReviewSeries, build, recording_id
from hgcli.signals import BoolArray, FloatArray, IntArray
from hgcli.util.atomic import atomic_path

TIMELINE = "stamp"
APPLICATION_ID = "hgobs"


def _summary_markdown(report: Report) -> str:
    """What the JSON's headline says, in narrow tables (the panel is a third of the window
    wide; a column per joint): E ± σ, the trusted side and whether the sides agree, every
    method's E ± σ, the nuisances with their units, the warnings."""
    obs, result, log = report.result.observer, report.result, report.log
    joints = result.joints
    names = " | ".join(e.name for e in joints)
    rule = "|---|" + "---:|" * len(joints)

    def stiffness(e: JointEstimate) -> str:
        if e.stiffness is None:
            return "—"
        return f"{e.stiffness:.7g}" + (
            "" if e.stiffness_std is None else f" ± {e.stiffness_std:.2g}"
        )

    def agree(e: JointEstimate) -> str:
        return "—" if e.sides_agree is None else ("yes" if e.sides_agree else "no")

    lines = [
        f"# {report.robot.name}: {log.path.name}",
        "",
        f"{report.robot.description}; {log.container}, {log.duration_s:.3f} s, {log.used_samples}"
        f" samples at {1.0 / obs.sample_step_s:.6g} Hz, {log.segments} segment(s); ε ="
        f" {obs.epsilon_s * 1e3:.3g} ms ({'auto' if obs.epsilon_auto else 'set'}),"
        f" {obs.passes.value}, torque hold {obs.torque_hold.value} ({obs.torque_hold_basis}).",
        "",
        f"| method `{result.method.value}` | {names} |",
        rule,
        "| E ± 1σ [N·m/rad] | " + " | ".join(stiffness(e) for e in joints) + " |",
        "| trusted side | " + " | ".join(e.trusted or "—" for e in joints) + " |",
        "| sides agree | " + " | ".join(agree(e) for e in joints) + " |",
        "| unchecked | " + " | ".join(Assumption.listed(e.unchecked) for e in joints) + " |",
        "",
    ]
    lines += [f"- {e.name}: {e.trust_reason}" for e in joints if e.trust_reason]
    lines += ["", f"| E ± 1σ [N·m/rad] | {names} |", rule]
    lines += [f"| {m.value} | " + " | ".join(stiffness(e) for e in found) + " |"
              for m, found in result.estimates.items() if m is not result.method]  # fmt: skip
    present = {u for e in joints for u in e.quantities}
    nuisances = [u for u in UNKNOWNS if u in present and u is not Unknown.STIFFNESS]
    if nuisances:
        lines += ["", f"| method `{result.method.value}` | {names} |", rule]
        lines += [f"| {header(u)} | " + " | ".join(cell(e.get(u), u) for e in joints) + " |"
                  for u in nuisances]  # fmt: skip
    if report.warnings:
        lines += ["", "**Warnings**", "", *[f"- {w}" for w in report.warnings]]
    return "\n".join(lines) + "\n"


def _properties(report: Report) -> dict[str, Any]:
    obs = report.result.observer
    joints = report.result.joints
    return {
        "robot": report.robot.name,
        "robot_file": "" if report.robot.path is None else str(report.robot.path),
        "robot_source": report.robot.origin.value,
        "log_path": str(report.log.path),
        "hgobs_version": __version__,
        "method": report.result.method.value,
        "epsilon_s": obs.epsilon_s,
        "passes": obs.passes.value,
        "torque_hold": obs.torque_hold.value,
        "torque_hold_basis": obs.torque_hold_basis,
        "sample_step_s": obs.sample_step_s,
        "joint": [e.name for e in joints],
        "stiffness_nm_per_rad": [np.nan if e.stiffness is None else e.stiffness for e in joints],
        "stiffness_std_nm_per_rad": [
            np.nan if e.stiffness_std is None else e.stiffness_std for e in joints
        ],
        "results_json": json.dumps(
            [
                {
                    "joint": e.name,
                    "stiffness_nm_per_rad": e.stiffness,
                    "stiffness_std_nm_per_rad": e.stiffness_std,
                }
                for e in joints
            ]
        ),
    }


def _band(
    estimate: float | None, std: float | None, series: ReviewSeries
) -> tuple[IntArray, FloatArray] | None:
    """(stamps, values (k, 3)) of an estimate and its ±2σ at each segment's ends."""
    if estimate is None or std is None:
        return None
    ends = [series.stamps_ns[i] for a, b in series.segments for i in (a, b - 1)]
    row = [estimate, estimate - 2 * std, estimate + 2 * std]
    return np.asarray(ends, dtype=np.int64), np.tile(row, (len(ends), 1))


DEFLECTION_TITLE = "deflection q_e = q − θ − c [rad] (link − motor: > 0 when the link leads)"
STIFFNESS_RANGE = 0.1  # the stiffness panel shows E (1 ± this): the pointwise Ê(t) spikes


@dataclass(frozen=True)
class ReviewLayout:
    """What the default blueprint shows: per joint its name and headline E [N·m/rad]
    (None: not identified), the robot's reach [m] (None: no URDF), events or not, and
    the joints that have a measured spring curve."""

    joints: tuple[tuple[str, float | None], ...]
    reach_m: float | None
    events: bool
    curves: frozenset[str] = frozenset()


def _blueprint(layout: ReviewLayout) -> Any:
    """A tab per joint (torque, deflection, stiffness); beside them the summary, the robot
    framed by its reach and the events. Every view's contents name logged entities
    exactly (a ``*`` inside a path is no wildcard in Rerun's filters); side panels are
    collapsed so that the plots have the window."""
    import rerun.blueprint as rrb

    tabs = []
    for name, stiffness in layout.joints:
        base = f"/joints/{name}"
        axis = (
            None
            if stiffness is None
            else rrb.ScalarAxis(range=(stiffness * (1 - STIFFNESS_RANGE),
                                       stiffness * (1 + STIFFNESS_RANGE)))
        )  # fmt: skip
        stiffness_view = rrb.TimeSeriesView(
            name=f"{name}: stiffness [N·m/rad]: pointwise Ê(t), estimate ± 2σ",
            origin=base,
            contents=[
                f"{base}/stiffness_nm_per_rad",
                f"{base}/stiffness_band_nm_per_rad",
                f"{base}/stiffness_paper_band_nm_per_rad",
            ],
            axis_y=axis,
        )
        bottom: Any = stiffness_view
        if name in layout.curves:  # the spring's characteristic beside its stiffness
            curve = rrb.Spatial2DView(name=f"{name}: {CURVE_TITLE}", origin=f"{base}/spring_curve",
                                      background=[255, 255, 255])  # fmt: skip
            bottom = rrb.Horizontal(stiffness_view, curve, column_shares=[3, 2])
        tabs.append(
            rrb.Vertical(
                rrb.TimeSeriesView(
                    name=f"{name}: torque measured, predicted, residual [N·m]",
                    origin=base,
                    contents=[f"{base}/torque_nm"],
                ),
                rrb.TimeSeriesView(
                    name=f"{name}: {DEFLECTION_TITLE}",
                    origin=base,
                    contents=[f"{base}/deflection_rad"],
                ),
                bottom,
                name=name,
            )
        )
    side: list[Any] = [rrb.TextDocumentView(name="summary", origin="/summary")]
    shares = [3.0]
    if layout.reach_m is not None:
        r = layout.reach_m
        eye = rrb.EyeControls3D(position=(0.25 * r, -1.7 * r, 0.2 * r),
                                look_target=(0, 0, -0.2 * r), eye_up=(0, 0, 1))  # fmt: skip
        side.append(rrb.Spatial3DView(name="robot", origin="/", contents=["/robot/**"],
                                      eye_controls=eye, background=[48, 52, 58]))  # fmt: skip
        shares.append(1.5)
    if layout.events:
        side.append(rrb.TextLogView(name="events: gaps, dropped samples", origin="/events"))
        shares.append(1.0)
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Tabs(*tabs), rrb.Vertical(*side, row_shares=shares), column_shares=[3, 2]
        ),
        collapse_panels=True,
    )


def reach_m(tree: Any) -> float:
    """How far the robot of ``tree`` (rerun's ``UrdfTree``) reaches from its base [m],
    about: twice the sum of the joint origins' distances (the last link's length is not a
    joint's), at least 0.2 m."""
    total = sum(float(np.linalg.norm(j.origin_xyz)) for j in tree.joints())
    return max(2.0 * total, 0.2)


@contextlib.contextmanager
def _rerun_quiet() -> Iterator[None]:
    """Rerun's own log lines (Rust, coloured, on stderr: "WARN re_importer::importer_urdf:
    Could not resolve package URI ...") held back unless the user set RUST_LOG; what they
    would say about the URDF or a failed write, hgobs says itself (:mod:`.meshes`, an
    :class:`OutputError`)."""
    undo = _quiet_rust_log()
    try:
        yield
    finally:
        undo()


def _quiet_rust_log() -> Callable[[], None]:
    """RUST_LOG=off unless the user set it; returns what undoes that."""
    set_here = "RUST_LOG" not in os.environ
    os.environ.setdefault("RUST_LOG", "off")

    def undo() -> None:
        if set_here:
            os.environ.pop("RUST_LOG", None)

    return undo


def prefetch() -> None:
    """Start importing rerun in a background thread, to overlap the identification.

    ``import rerun`` takes 0.6-1 s of a fresh process, as long as reading a 10-minute log
    (docs/benchmarks.md); the identification's NumPy and SciPy work releases the GIL, so
    on a second core the import is nearly free, and :func:`write_recording`'s own import
    then finds it done (Python's import lock makes it wait for an unfinished one). A
    failing import is left to that one to report.

    Rerun's Rust logger reads RUST_LOG when the module is imported, so the import runs
    under :func:`_rerun_quiet`'s setting, set here before the thread starts and undone
    by the thread when the import is over.
    """
    import threading

    undo = _quiet_rust_log()

    def load() -> None:
        try:
            import rerun  # noqa: F401
        except Exception:  # write_recording's own import says what failed
            pass
        finally:
            undo()

    threading.Thread(target=load, name="hgobs-import-rerun", daemon=True).start()


@dataclass(frozen=True)
class Recorded:
    """What :func:`write_recording` made: the recording's id, and what it could not show."""

    recording_id: str
    warnings: tuple[str, ...]


FLUSH_TIMEOUT_S = 120.0  # what the file writer may take after the last entity [s]


def write_recording(path: Path, report: Report, full: bool = False) -> Recorded:
    """Write the review recording of ``report`` to ``path`` atomically; with ``full``
    every sample of every series, else a long log's envelope (:mod:`~hgcli.review.decimate`).

    The observer-based series are computed in a worker thread while the robot's joint
    transforms go out, so rerun's encoder (a native thread) works while NumPy does.
    """
    with _rerun_quiet():
        return _write_recording(path, report, full)


def _write_recording(path: Path, report: Report, full: bool) -> Recorded:
    import tempfile

    import rerun as rr

    with ThreadPoolExecutor(max_workers=1) as pool, \
            tempfile.TemporaryDirectory(prefix="hgobs-urdf-") as folder:  # fmt: skip
        # The series first: the longest part, while the log's id is hashed (hashlib
        # releases the GIL), the URDF read and the robot's transforms sent.
        pending = pool.submit(build, report)
        identifier = recording_id(report.segments)
        urdf = report.robot.urdf
        vetted = None if urdf is None else vet(urdf)
        names = report.robot.joint_names
        stamps = np.concatenate([s.stamps_ns for s in report.segments])
        tree = None
        if urdf is not None and vetted is not None:  # rerun reads the vetted copy only
            copy = Path(folder) / urdf.name
            copy.write_text(vetted.text, encoding="utf-8")
            try:
                tree = rr.urdf.UrdfTree.from_file_path(copy, entity_path_prefix="robot")
            except RuntimeError as err:  # its own parser is stricter than pinocchio's
                raise RecordingError(urdf, f"Rerun cannot read the URDF: {err}") from None
        try:
            _send(path, report, pending, identifier, urdf, tree, names, stamps, full)
        except RuntimeError as err:  # rerun's file writer stopped: a full disk, a size limit
            said = str(err).lower()
            if "writer" not in said and "flush timed out" not in said:  # not the sink's: a
                raise  # bug, keep its traceback
            raise OutputError(path, f"cannot be written: Rerun's file writer stopped ({err})"
                              " — is the disk full?") from None  # fmt: skip
    return Recorded(identifier, () if vetted is None else vetted.warnings)


def _send(
    path: Path,
    report: Report,
    pending: Future[ReviewSeries],
    identifier: str,
    urdf: Path | None,
    tree: Any,
    names: Sequence[str],
    stamps: IntArray,
    full: bool,
) -> None:
    """Every entity of the recording, into ``path`` (atomically); the review series from
    ``pending`` (built in a worker thread meanwhile)."""
    import rerun as rr

    with atomic_path(path) as temporary, ThreadPoolExecutor(max_workers=2) as decimator:
        rec = rr.RecordingStream(APPLICATION_ID, recording_id=identifier, send_properties=True)
        curves = {e.name: c for e, c in zip(report.result.joints, report.result.spring_curves,
                                            strict=False) if e.identified}  # fmt: skip
        layout = ReviewLayout(tuple((e.name, e.stiffness) for e in report.result.joints),
                              None if tree is None else reach_m(tree), bool(report.events),
                              frozenset(n for n, c in curves.items() if c is not None))  # fmt: skip
        rec.save(temporary, default_blueprint=_blueprint(layout))
        rec.send_recording_name(f"{report.robot.name}: {report.log.path.name}")
        rec.send_recording_start_time_nanos(int(stamps[0]))
        whole = full or decimate.whole(stamps.size)
        bins = None if whole else decimate.Bins.of(stamps)
        properties = {**_properties(report), "series_samples": decimate.described(whole)}
        rec.send_property("hgobs", rr.AnyValues(**properties))
        rec.log(
            "summary",
            rr.TextDocument(_summary_markdown(report), media_type=rr.MediaType.MARKDOWN),
            static=True,
        )
        # (every sample near an event: a gap, dropped or lost samples)
        at = np.array([t for e in report.events for t in (e.start_ns, e.end_ns)], np.int64)
        events = decimate.near(stamps, at, decimate.EVENT_WINDOW_S)

        every = rr.TimeColumn(TIMELINE, timestamp=stamps.astype("datetime64[ns]"))

        def timed(rows: IntArray | None) -> Any:
            if rows is None:
                return every
            return rr.TimeColumn(TIMELINE, timestamp=stamps[rows].astype("datetime64[ns]"))

        if urdf is not None:
            link = np.concatenate([s.link_rad for s in report.segments])
            shown = None if whole else decimate.even(stamps, decimate.ROBOT_RATE_HZ, events)
            _send_robot(rec, urdf, tree, names, link if shown is None else link[shown],
                        timed(shown))  # fmt: skip
        series = pending.result()

        queued: list[tuple[str, list[str], FloatArray, Future[IntArray] | None]] = []

        def send(entity: str, values: FloatArray, names: list[str], kept: BoolArray) -> None:
            column = values.reshape(values.shape[0], -1)
            rows = None if bins is None else decimator.submit(bins.rows, column, kept)
            queued.append((entity, names, column, rows))

        def sent(upto: int) -> None:
            """Send the first ``upto`` queued series, in order."""
            for entity, names, column, rows in queued[:upto]:
                rec.log(entity, rr.SeriesLines(names=names), static=True)
                chosen = None if rows is None else rows.result()
                rec.send_columns(entity, indexes=[timed(chosen)], columns=rr.Scalars.columns(
                    scalars=column if chosen is None else column[chosen]))  # fmt: skip
            del queued[:upto]

        for joint in series.joints:
            # A joint's series are decimated on two threads while the next joint's are
            # stacked, and sent in order (0.1-0.2 s less on the 10-minute 7-joint log).
            earlier = len(queued)
            base = f"joints/{joint.name}"
            kept = events | decimate.large_residual(stamps, joint.residual_nm)
            emit = functools.partial(send, kept=kept)
            emit(f"{base}/angle_rad", np.column_stack([joint.link_rad, joint.motor_rad]),
                 ["link", "motor"])  # fmt: skip
            emit(f"{base}/deflection_rad", joint.deflection_rad, ["q_e = q − θ − c (link − motor)"])
            emit(f"{base}/velocity_rad_per_s",
                 np.column_stack([joint.motor_velocity, joint.link_velocity]),
                 ["motor (observer)", "link (observer)"])  # fmt: skip
            emit(f"{base}/acceleration_rad_per_s2",
                 np.column_stack([joint.motor_acceleration, joint.link_acceleration]),
                 ["motor (observer)", "link (observer)"])  # fmt: skip
            if joint.predicted_torque_nm is None or joint.residual_nm is None:
                emit(f"{base}/torque_nm", joint.torque_nm, ["measured"])
            else:
                emit(f"{base}/torque_nm",
                     np.column_stack([joint.torque_nm, joint.predicted_torque_nm,
                                      joint.residual_nm]),
                     ["measured", "predicted (identified model)", "residual"])  # fmt: skip
            emit(f"{base}/stiffness_nm_per_rad", joint.pointwise_stiffness, ["paper Ê(t)"])
            sent(earlier)  # the previous joint's, while this one's are decimated
            for entity, label, estimate, std in (
                ("stiffness_band_nm_per_rad", report.result.method.value,
                 joint.stiffness, joint.stiffness_std),
                ("stiffness_paper_band_nm_per_rad", "paper",
                 joint.paper_stiffness, joint.paper_stiffness_std),
            ):  # fmt: skip
                band = _band(estimate, std, series)
                if band is None:
                    continue
                band_time = rr.TimeColumn(TIMELINE, timestamp=band[0].astype("datetime64[ns]"))
                lines = [f"{label} estimate", f"{label} −2σ", f"{label} +2σ"]
                rec.log(f"{base}/{entity}", rr.SeriesLines(names=lines), static=True)
                rec.send_columns(f"{base}/{entity}", indexes=[band_time],
                                 columns=rr.Scalars.columns(scalars=band[1]))  # fmt: skip
        sent(len(queued))
        for name, curve in curves.items():
            if curve is not None:
                _send_curve(rec, f"joints/{name}/spring_curve", curve)
        _send_events(rec, series)
        # Bounded: where the file writer died (a full disk) the flush could wait for ever
        # (seen once: the size-limit test hung for 300 s on a loaded CI machine).
        rec.flush(timeout_sec=FLUSH_TIMEOUT_S)
        rec.disconnect()


CURVE_TITLE = (
    "spring torque [N·m, up] against deflection [mrad]: loading red, unloading blue,"
    " fitted black (thin: ± spread)"
)
CURVE_COLORS = {"loading": (214, 39, 40), "unloading": (31, 119, 180), "fitted": (40, 40, 40)}


def _send_curve(rec: Any, entity: str, curve: SpringCurve) -> None:
    """The measured spring curve as lines in a 2D view: torque up (the view's y axis
    points down, so −τ is drawn), deflection in mrad (the two ranges then compare on
    screen), each branch's band as its mean ± spread."""
    import rerun as rr

    deflection = np.asarray(curve.deflection_rad) * 1e3
    branches = (("loading", curve.loading_nm, curve.loading_spread_nm),
                ("unloading", curve.unloading_nm, curve.unloading_spread_nm),
                ("fitted", curve.fitted_nm, None))  # fmt: skip
    for label, means, spreads in branches:
        kept = [k for k, v in enumerate(means) if v is not None]
        if len(kept) < 2:
            continue
        mean = np.array([means[k] for k in kept], dtype=float)
        strips = [np.column_stack([deflection[kept], -mean])]
        if spreads is not None:
            spread = np.array([spreads[k] or 0.0 for k in kept])
            strips += [np.column_stack([deflection[kept], -(mean + sign * spread)])
                       for sign in (1.0, -1.0)]  # fmt: skip
        # (negative radii are UI points, rerun's convention: rr.Radius.ui_points)
        radii = [-2.0] + [-0.7] * (len(strips) - 1)
        # (no labels: rerun puts them at the lines' middles, where all three cross)
        lines = rr.LineStrips2D(strips, radii=radii, colors=CURVE_COLORS[label])
        rec.log(f"{entity}/{label}", lines, static=True)


def _send_events(rec: Any, series: ReviewSeries) -> None:
    import rerun as rr

    if not series.events:
        return
    stamps = np.array([e.start_ns for e in series.events], dtype=np.int64)
    time = rr.TimeColumn(TIMELINE, timestamp=stamps.astype("datetime64[ns]"))
    texts = [
        f"{e.text} (until {(e.end_ns - e.start_ns) * 1e-9:.3f} s later)" for e in series.events
    ]
    rec.send_columns(
        "events", indexes=[time],
        columns=rr.TextLog.columns(text=texts, level=["WARN"] * len(texts)),
    )  # fmt: skip


def joint_quaternions(
    axis: tuple[float, float, float], origin_rpy: tuple[float, float, float], angle: FloatArray
) -> FloatArray:
    """Quaternions (x, y, z, w), (T, 4), of a revolute joint at ``angle`` [rad]: the joint
    origin's roll-pitch-yaw rotation followed by the rotation about ``axis`` (URDF).

    Vectorized here because rerun's ``compute_transform_columns`` takes 10 µs a sample.
    """
    roll, pitch, yaw = (0.5 * v for v in origin_rpy)
    cr, sr, cp, sp, cy, sy = (np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch),
                              np.cos(yaw), np.sin(yaw))  # fmt: skip
    origin = np.array(
        [  # R = Rz(yaw) Ry(pitch) Rx(roll)
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
            cr * cp * cy + sr * sp * sy,
        ]
    )
    unit = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    half = 0.5 * np.asarray(angle, dtype=float)
    spin = np.column_stack([np.outer(np.sin(half), unit), np.cos(half)])
    x1, y1, z1, w1 = origin
    x2, y2, z2, w2 = spin.T
    return np.column_stack(
        [  # Hamilton product origin ⊗ spin
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
        ]
    )


def _send_robot(
    rec: Any, urdf: Path, tree: Any, names: Sequence[str], link_rad: FloatArray, time: Any
) -> None:
    """The URDF's links (``tree``, parsed from ``urdf``) and, per sample, each joint's
    transform from the link angle [rad]."""
    import pyarrow as pa
    import rerun as rr

    missing = [name for name in names if tree.get_joint_by_name(name) is None]
    if missing:
        listed = ", ".join(missing)
        raise RecordingError(urdf, f"joints {listed} of the robot file are not in the URDF")
    tree.log_to_recording(rec)
    n = link_rad.shape[0]
    for i, name in enumerate(names):
        urdf_joint = tree.get_joint_by_name(name)
        assert urdf_joint is not None  # checked above
        if urdf_joint.joint_type not in ("revolute", "continuous"):
            raise RecordingError(urdf, f"joint {name} is {urdf_joint.joint_type}, not revolute")
        columns = rr.Transform3D.columns(
            translation=np.tile(np.asarray(urdf_joint.origin_xyz, dtype=np.float32), (n, 1)),
            quaternion=joint_quaternions(urdf_joint.axis, urdf_joint.origin_rpy, link_rad[:, i]),
            parent_frame=pa.repeat(pa.scalar(urdf_joint.parent_link), n),
            child_frame=pa.repeat(pa.scalar(urdf_joint.child_link), n),
        )
        rec.send_columns(f"robot/joint_transforms/{name}", indexes=[time], columns=columns)
