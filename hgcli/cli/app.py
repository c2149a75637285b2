"""The ``hgobs`` command line: parse, build settings, call the library, export.

Errors of the :class:`~hgcli.errors.HgobsError` family are caught here and only
here: one line on stderr, exit code 1 (2 for usage errors), no traceback.
"""

# No `from __future__ import annotations`: typer would then evaluate every command's
# annotations (their typer.Option calls) from strings each time it builds the command
# line, 68 against 11 ms per process and per test invocation.
import contextlib
import math
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Annotated

import typer

from hgcli import __version__
from hgcli.errors import HgobsError, UsageError
from hgcli.identify.choices import Spring, TorqueHold  # pure Python: --help stays quick
from hgcli.identify.methods import Method, described
from hgcli.logs.contract import TimeSource
from hgcli.observer.modes import Passes
from hgcli.sim.formats import Layout, LogFormat, SpringLaw
from hgcli.util.text import clipped, printable, shown

EXIT_DATA_LOSS = 3  # finished, but part of the input was unreadable (as the mcap CLI)

app = typer.Typer(
    name="hgobs",
    help="Identify the joint stiffness of elastic-joint robots from their logs "
    "with high-gain observers (Nicosia & Tornambè 1989).",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    add_completion=False,
    rich_markup_mode=None,  # help texts are plain: "[s]", "[kg·m²]" are units, not markup
    context_settings={"help_option_names": ["-h", "--help"]},
)


def _error(message: str) -> None:
    sys.stderr.write(f"hgobs: error: {clipped(printable(message))}\n")


def _wrote(path: Path, quiet: bool) -> None:
    """Say where an output went (on stderr: stdout holds the results, or is the output)."""
    from hgcli.util.atomic import STDOUT

    if not quiet and str(path) != STDOUT:
        sys.stderr.write(f"hgobs: wrote {printable(str(path))}\n")


def _say(message: str, quiet: bool = False) -> None:
    """A line for the user on stderr (stdout holds results), not with -q."""
    if not quiet:
        sys.stderr.write(f"hgobs: {clipped(printable(message))}\n")


def _warn(message: str) -> None:
    sys.stderr.write(f"hgobs: warning: {clipped(printable(message))}\n")


@contextlib.contextmanager
def _terminate_as_interrupt() -> Iterator[None]:
    """SIGTERM (a job scheduler's stop) ends a batch as Ctrl-C does: what is finished
    is kept, exit 130."""
    import signal

    def interrupt(signum: int, frame: object) -> None:
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


@contextlib.contextmanager
def _reporting_errors() -> Iterator[None]:
    try:
        yield
    except HgobsError as err:
        _error(err.message)
        raise typer.Exit(err.exit_code) from None


def _version(value: bool) -> None:
    if value:
        typer.echo(f"hgobs {__version__}")
        raise typer.Exit()


@app.callback()
def _main(
    version: Annotated[
        bool, typer.Option("--version", callback=_version, is_eager=True, help="Show the version.")
    ] = False,
) -> None:
    """hgobs: elastic-joint calibration from robot logs."""


@app.command()
def identify(
    log: Annotated[
        Path,
        typer.Argument(
            help="The log: MCAP file, ROS 2 bag directory (or its .db3/.mcap), ROS 1 .bag.",
            show_default=False,
        ),
    ],
    robot: Annotated[
        Path | None,
        typer.Option(
            "--robot",
            "-r",
            help="Robot description (TOML); default: robot.toml beside the log, else the"
            " joints the log's topics share (motor side only, every rotor inertia estimated).",
            show_default=False,
        ),
    ] = None,
    out: Annotated[
        Path | None, typer.Option(help="Write results as JSON here (- : standard output).")
    ] = None,
    csv: Annotated[
        Path | None, typer.Option(help="Write one CSV row per joint here (- : standard output).")
    ] = None,
    method: Annotated[
        Method,
        typer.Option(
            help="Headline method (all that the log and robot file allow are reported). "
            + described()
            + "."
        ),
    ] = Method.JOINT,
    spring: Annotated[
        Spring,
        typer.Option(
            help="Spring law: linear; cubic τ = k1 q_e + k3 q_e³; or catalog, a harmonic"
            " drive's K1/K2/K3 with corners T1/T2 and internal friction."
        ),
    ] = Spring.LINEAR,
    epsilon: Annotated[
        float | None,
        typer.Option(help="Observer high gain ε [s]; default: robot file, else chosen from data."),
    ] = None,
    passes: Annotated[
        Passes, typer.Option(help="Causal (forward) or zero-phase (forward-backward).")
    ] = Passes.FORWARD_BACKWARD,
    torque_hold: Annotated[
        TorqueHold | None,
        typer.Option(
            help="How the logged torque acted between samples: zoh (a held command), foh (a"
            " sampled measurement), auto (decided from the log); default: robot file, else auto."
        ),
    ] = None,
    link_topic: Annotated[str | None, typer.Option(help="Link-angle JointState topic.")] = None,
    motor_topic: Annotated[
        str | None, typer.Option(help="Motor angle/torque JointState topic.")
    ] = None,
    time_source: Annotated[
        TimeSource | None, typer.Option(help="Sample time: header.stamp or MCAP log time.")
    ] = None,
    start: Annotated[
        float | None, typer.Option(help="Use the log from this time on [s from its start].")
    ] = None,
    end: Annotated[
        float | None, typer.Option(help="Use the log up to this time [s from its start].")
    ] = None,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No table, no progress.")] = False,
    rrd: Annotated[
        Path | None, typer.Option(help="Write a Rerun recording (.rrd) to review the fit.")
    ] = None,
    rrd_full: Annotated[
        bool,
        typer.Option(
            "--rrd-full",
            help="Keep every sample in the recording (by default a log over 16 000 samples"
            " keeps each series' min/max envelope and every sample near events and large"
            " residuals).",
        ),
    ] = False,
    spawn: Annotated[
        bool, typer.Option(help="Open the recording in the Rerun viewer, if one can run here.")
    ] = False,
    plan_file: Annotated[
        Path | None,
        typer.Option(
            "--plan",
            help="The plan.json this log followed (hgobs plan): its"
            " predicted σ beside the achieved, a warning where over 2x.",
        ),
    ] = None,
) -> None:
    """Estimate every joint's stiffness [N·m/rad] with its uncertainty from a log."""
    from rich.console import Console

    from hgcli.app.export import write_csv, write_json
    from hgcli.app.outputs import writes_stdout
    from hgcli.app.workflow import IdentifyOptions, identify_file
    from hgcli.signals import Window

    from .progress import identify_progress, working
    from .render import print_report

    with _reporting_errors():
        options = IdentifyOptions(
            method=method,
            spring=spring,
            passes=passes,
            epsilon_s=epsilon,
            torque_hold=torque_hold,
            link_topic=link_topic,
            motor_topic=motor_topic,
            time_source=time_source,
            window=Window(start, end),
        )
        if spawn and rrd is None:
            raise UsageError(None, "--spawn needs --rrd PATH (the recording to open)")
        if rrd_full and rrd is None:
            raise UsageError(None, "--rrd-full needs --rrd PATH (the recording to write)")
        outputs = {"--out": out, "--csv": csv, "--rrd": rrd}
        if rrd is not None:
            from hgcli.review.recording import prefetch

            prefetch()
        predicted = None
        if plan_file is not None:  # read first: a bad plan costs no identification
            from hgcli.app.plan import against_plan, read_plan

            predicted = read_plan(plan_file).predicted_std
        with identify_progress(enabled=not quiet) as (progress, stage):
            report = identify_file(log, robot, options, progress, outputs, stage)
        if plan_file is not None and predicted is not None:
            report = against_plan(report, predicted, plan_file)
        for warning in report.warnings:  # each names the log, as batch's and inspect's do
            _warn(f"{log}: {warning}")
        if not quiet:  # first, so that a failing write at the end loses no result
            # on stderr when an output is standard output (`--out - | jq`)
            screen = sys.stderr if writes_stdout(outputs) else sys.stdout
            width = None if screen.isatty() else 160
            print_report(report, Console(highlight=False, width=width, file=screen))
        if out is not None:
            write_json(report, out)
            _wrote(out, quiet)
        if csv is not None:
            write_csv(report, csv)
            _wrote(csv, quiet)
        if rrd is not None:
            from hgcli.review.recording import write_recording

            with working("writing the recording", enabled=not quiet):
                recorded = write_recording(rrd, report, full=rrd_full)
            for warning in recorded.warnings:
                _warn(warning)
            _wrote(rrd, quiet)
            if spawn:
                _open_viewer(rrd)
        for joint, why in report.unidentified:  # results are written; the run did not succeed
            _error(f"{log}: {joint}: no stiffness: {why}")
        if report.lost_data:  # the likelier cause, and its repair was named: exit 3 first
            raise typer.Exit(EXIT_DATA_LOSS)
        if report.unidentified:
            raise typer.Exit(1)


def _open_viewer(recording: Path) -> None:
    """Start the Rerun viewer on ``recording``, or say why not (never an error)."""
    import os
    import shutil
    import subprocess

    viewer = shutil.which("rerun")
    if viewer is None:
        _warn("no Rerun viewer installed; open the recording elsewhere with `rerun FILE.rrd`")
    elif not (
        os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    ) and sys.platform.startswith("linux"):
        _warn(f"no display here; open the recording on a desktop with `rerun {recording}`")
    else:
        subprocess.Popen([viewer, str(recording)], start_new_session=True)


@app.command()
def inspect(
    log: Annotated[
        Path, typer.Argument(help="The log (any container hgobs reads).", show_default=False)
    ],
    as_json: Annotated[bool, typer.Option("--json", help="Machine-readable JSON.")] = False,
    robot: Annotated[
        Path | None,
        typer.Option(
            help="A robot file: also say whether the log fits it (each signal found, per"
            " joint the excitation and the predicted σ of the stiffness).",
            show_default=False,
        ),
    ] = None,
) -> None:
    """List a log's topics: types, encodings, counts, rates, jitter, gaps, order, joints."""
    from rich.console import Console

    from hgcli.logs.inventory import inventory
    from hgcli.robot.source import beside

    from .progress import reading_progress
    from .render_log import inventory_json, print_inventory, print_preflight

    with _reporting_errors():
        if not log.exists():
            raise UsageError(log, "no such log file or directory")
        checked = None
        if robot is not None:
            from hgcli.app.preflight import preflight
            from hgcli.robot.file import load_robot

            checked = preflight(log, load_robot(robot))
        with reading_progress(enabled=not as_json) as progress:
            found = inventory(log, progress)
        if as_json:
            typer.echo(inventory_json(found, checked))
        else:
            wide = None if sys.stdout.isatty() else 140
            console = Console(highlight=False, width=wide)
            print_inventory(found, console)
            if checked is not None:
                print_preflight(checked, console)
            elif (found_robot := beside(log)) is not None:
                console.print(f"robot file beside the log: {shown(str(found_robot))} (identify"
                              " uses it; --robot FILE also checks the log against it)")  # fmt: skip
        for warning in checked.warnings if checked is not None else ():
            _warn(f"{log}: {printable(warning)}")
        for loss in found.data_loss:
            _warn(f"{log}: data loss: {loss}")
        for problem in checked.problems if checked is not None else ():
            _error(f"{log}: {problem}")
        if checked is not None and checked.problems:  # the robot file must change first
            raise typer.Exit(1)
        if found.data_loss:
            raise typer.Exit(EXIT_DATA_LOSS)


@app.command()
def simulate(
    out_dir: Annotated[Path, typer.Argument(help="Folder to write into.", show_default=False)],
    links: Annotated[int, typer.Option(min=1, max=7, help="Number of links N.")] = 2,
    duration: Annotated[float, typer.Option(help="Log duration [s].")] = 10.0,
    rate: Annotated[float, typer.Option(help="Sample rate [Hz].")] = 1000.0,
    seed: Annotated[int, typer.Option(help="Seed of phases and sensor noise.")] = 0,
    name: Annotated[str | None, typer.Option(help="Robot name; default planar<N>.")] = None,
    stiffness: Annotated[
        str | None, typer.Option(help="E per joint [N·m/rad], comma-separated.")
    ] = None,
    rotor_inertia: Annotated[
        str | None, typer.Option(help="J per joint [kg·m²], link side, comma-separated.")
    ] = None,
    link_mass: Annotated[
        str | None, typer.Option(help="Link masses [kg], comma-separated.")
    ] = None,
    link_length: Annotated[
        str | None, typer.Option(help="Link lengths [m], comma-separated.")
    ] = None,
    viscous: Annotated[
        str | None, typer.Option(help="Motor viscous friction b [N·m·s/rad] per joint.")
    ] = None,
    coulomb: Annotated[
        str | None, typer.Option(help="Motor Coulomb friction f [N·m] per joint.")
    ] = None,
    link_cpr: Annotated[int, typer.Option(help="Link encoder counts/rev (0: ideal).")] = 0,
    motor_cpr: Annotated[
        int, typer.Option(help="Motor encoder counts/rev, link side (0: ideal).")
    ] = 0,
    torque_noise: Annotated[
        float, typer.Option(help="Torque noise σ as a fraction of peak |u|.")
    ] = 0.0,
    amplitude: Annotated[float, typer.Option(help="Multi-sine amplitude per joint [rad].")] = 0.5,
    omit_rotor_inertia: Annotated[
        bool, typer.Option(help="Leave rotor_inertia out of robot.toml (J is then identified).")
    ] = False,
    log_format: Annotated[
        LogFormat, typer.Option("--format", help="Container and encoding of the log.")
    ] = LogFormat.MCAP,
    link_rate: Annotated[
        float | None, typer.Option(help="Publish the link topic at this rate [Hz] instead.")
    ] = None,
    motor_rate: Annotated[
        float | None, typer.Option(help="Publish the motor topic at this rate [Hz] instead.")
    ] = None,
    jitter: Annotated[
        float, typer.Option(help="Stamp jitter, uniform ± this fraction of each topic's period.")
    ] = 0.0,
    drop_bursts: Annotated[
        int, typer.Option(help="Bursts of dropped messages per topic (--drop-burst s each).")
    ] = 0,
    drop_burst: Annotated[
        float, typer.Option(help="Length of each burst of dropped messages [s].")
    ] = 0.05,
    drop_fraction: Annotated[
        float, typer.Option(help="Fraction of single messages lost at random, per topic.")
    ] = 0.0,
    torque_delay: Annotated[
        float, typer.Option(help="The drive applies the logged torque this much later [s].")
    ] = 0.0,
    sampled_torque: Annotated[
        bool,
        typer.Option(
            "--sampled-torque",
            help="Log samples of a continuous torque (a measured current or sensor) instead"
            " of the held command a digital drive applies.",
        ),
    ] = False,
    clock_offset: Annotated[
        float, typer.Option(help="The link topic's clock runs this much ahead [s].")
    ] = 0.0,
    torque_scale: Annotated[
        float, typer.Option(help="Logged / acting torque (a torque-constant error).")
    ] = 1.0,
    torque_offset: Annotated[
        float, typer.Option(help="Added to the logged torque (a sensor offset) [N·m].")
    ] = 0.0,
    cubic_stiffness: Annotated[
        str | None,
        typer.Option(help="k3 of a stiffening spring τ = E q_e + k3 q_e³ [N·m/rad³], per joint."),
    ] = None,
    spring: Annotated[
        SpringLaw,
        typer.Option(
            help="Spring law: linear (τ = E q_e, with --cubic-stiffness E q_e + k3 q_e³), or a"
            " harmonic drive's catalog spring: K1 below T1, K2 to T2, K3 = --stiffness above,"
            " plus internal friction Fh tanh(q̇_e / 1e-3 rad/s)."
        ),
    ] = SpringLaw.LINEAR,
    catalog_t1: Annotated[
        str | None, typer.Option(help="Catalog spring: the torque T1 [N·m], per joint.")
    ] = None,
    catalog_t2: Annotated[
        str | None, typer.Option(help="Catalog spring: the torque T2 > T1 [N·m], per joint.")
    ] = None,
    catalog_k1: Annotated[
        str | None,
        typer.Option(help="Catalog spring: K1 [N·m/rad], per joint (default 0.55 × stiffness)."),
    ] = None,
    catalog_k2: Annotated[
        str | None,
        typer.Option(help="Catalog spring: K2 [N·m/rad], per joint (default 0.85 × stiffness)."),
    ] = None,
    hysteresis: Annotated[
        str | None,
        typer.Option(help="Catalog spring: internal friction Fh [N·m], per joint (default 0)."),
    ] = None,
    hysteresis_velocity: Annotated[
        float,
        typer.Option(
            help="Catalog spring: the internal friction's rate scale v_h of Fh tanh(rate / v_h)"
            " [rad/s]; larger simulates faster (its damping Fh / v_h sets the step)."
        ),
    ] = 1e-3,  # hgcli.sim.spring.DEFAULT_HYSTERESIS_VELOCITY (numpy stays out of --help)
    motor_offset: Annotated[
        str | None,
        typer.Option(help="Motor encoder zero offsets, link side [rad], per joint."),
    ] = None,
    no_torque: Annotated[
        bool, typer.Option("--no-torque", help="The drives log no torque (empty effort).")
    ] = False,
    spring_torque: Annotated[
        bool,
        typer.Option(
            "--spring-torque", help="Also log joint torque sensors on /joint_torques [N·m]."
        ),
    ] = False,
    force: Annotated[
        bool, typer.Option("--force", help="Replace a simulation already in the folder.")
    ] = False,
    layout: Annotated[
        Layout,
        typer.Option(
            help="How the stack logs: the JointState contract, the motors' own"
            " JointState in rotor units (gear, sign, current), one vendor state message"
            " per sample, or ros2_control's DynamicJointState."
        ),
    ] = Layout.JOINT_STATES,
    plan_file: Annotated[
        Path | None,
        typer.Option(
            "--plan",
            help="Follow this plan.json's reference (hgobs plan) instead;"
            " its duration and offsets replace --duration's and the default's.",
        ),
    ] = None,
) -> None:
    """Simulate an N-link planar elastic-joint arm; write log.mcap, robot.toml, URDF, truth.json."""
    from dataclasses import replace

    from hgcli.sim.output import prepare_folder, write_simulation
    from hgcli.sim.presets import CatalogOptions, build_config, parse_values
    from hgcli.sim.timing import LogTiming, TopicSchedule

    from .progress import stages

    with _reporting_errors():
        timing = None
        if link_rate or motor_rate or jitter or drop_bursts or drop_fraction:
            if not 0.0 <= jitter < 0.5:
                raise UsageError(None, f"--jitter must be in [0, 0.5), not {jitter}")
            if not 0.0 <= drop_fraction < 0.5:
                raise UsageError(None, f"--drop-fraction must be in [0, 0.5), not {drop_fraction}")
            if not drop_burst > 0:
                raise UsageError(None, f"--drop-burst must be positive, not {drop_burst}")
            timing = LogTiming(
                TopicSchedule(link_rate or rate, jitter),
                TopicSchedule(motor_rate or rate, jitter),
                drop_bursts=drop_bursts,
                drop_burst_s=drop_burst,
                drop_fraction=drop_fraction,
            )
        config = build_config(
            links=links, duration_s=duration, rate_hz=rate, stiffness=stiffness,
            rotor_inertia=rotor_inertia, link_mass=link_mass, link_length=link_length,
            viscous=viscous, coulomb=coulomb, link_cpr=link_cpr, motor_cpr=motor_cpr,
            torque_noise=torque_noise, amplitude=amplitude, cubic_stiffness=cubic_stiffness,
            catalog=CatalogOptions(catalog_t1, catalog_t2, catalog_k1, catalog_k2, hysteresis,
                                   hysteresis_velocity)
            if spring is SpringLaw.CATALOG else None,
        )  # fmt: skip
        if not torque_scale > 0:
            raise UsageError(None, f"--torque-scale must be positive, not {torque_scale}")
        if torque_delay < 0:
            raise UsageError(None, f"--torque-delay must not be negative, not {torque_delay}")
        offsets = parse_values(motor_offset, links, (0.0,) * links, "motor-offset")
        sensors = replace(config.sensors, torque_scale=torque_scale,
                          torque_offset_nm=torque_offset, motor_offset_rad=offsets,
                          motor_torque=not no_torque, spring_torque=spring_torque)  # fmt: skip
        config = replace(config, torque_delay_s=torque_delay, sensors=sensors,
                         torque_sampled=sampled_torque)  # fmt: skip
        if plan_file is not None:
            from hgcli.app.plan import read_plan
            from hgcli.errors import PlanError

            planned = read_plan(plan_file).reference
            if len(planned.joints) != links:
                raise PlanError(plan_file, f"plans {len(planned.joints)} joints, not the"
                                           f" {links} of --links")  # fmt: skip
            offsets = tuple(j.offset_rad for j in planned.joints)
            config = replace(config, excitation=planned, duration_s=planned.duration_s,
                             start_offset_rad=offsets)  # fmt: skip
        prepare_folder(out_dir, force)
        with stages() as stage:
            files = write_simulation(
                out_dir, config, seed, name or f"planar{links}", not omit_rotor_inertia,
                log_format, timing, clock_offset, layout, stage,
            )  # fmt: skip
        typer.echo(f"wrote {files.log}, {files.robot}, {files.urdf}, {files.truth}")


EXIT_INTERRUPTED = 130
EXIT_FLAGGED = 4  # hgobs fleet report --fail-on: a flag was raised


@app.command()
def batch(
    out_dir: Annotated[
        Path, typer.Option("--out-dir", help="Results, fleet tables and failures go here.")
    ],
    logs: Annotated[
        list[Path] | None,
        typer.Argument(help="Logs to identify (or give --manifest).", show_default=False),
    ] = None,
    manifest: Annotated[
        Path | None,
        typer.Option(help="CSV with columns log, robot_id[, robot, recorded_at]."),
    ] = None,
    robot: Annotated[
        Path | None,
        typer.Option(
            "--robot",
            "-r",
            help="Robot file for logs / rows without one (default: robot.toml beside each log,"
            " else the joints the log names).",
        ),
    ] = None,
    workers: Annotated[int, typer.Option(help="Worker processes of the local Dask cluster.")] = 2,
    scheduler: Annotated[
        str | None,
        typer.Option(help="Submit to this Dask scheduler (tcp://host:8786) instead."),
    ] = None,
    method: Annotated[Method, typer.Option(help="Headline method, as for identify.")] = (
        Method.JOINT
    ),
    spring: Annotated[Spring, typer.Option(help="Spring law.")] = Spring.LINEAR,
    rrd: Annotated[bool, typer.Option(help="Also write each log's Rerun recording.")] = False,
    timeout: Annotated[
        float | None,
        typer.Option(help="A log still running after this long on its worker fails [s]."),
    ] = None,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress output.")] = False,
) -> None:
    """Identify a fleet's logs on Dask; write per-log results and fleet tables to --out-dir.

    Exit code 3 when any log failed (see failures.csv), 0 when none did.
    """
    from hgcli.app.workflow import IdentifyOptions
    from hgcli.fleet.manifest import from_paths, read_manifest
    from hgcli.fleet.runner import BatchConfig, run_batch

    from .progress import batch_progress

    with _reporting_errors():
        if manifest is not None and logs:
            raise UsageError(None, "give logs or --manifest, not both")
        if manifest is None and not logs:
            raise UsageError(None, "no logs: give LOG ... or --manifest fleet.csv")
        if workers < 1:
            raise UsageError(None, f"--workers must be at least 1, not {workers}")
        entries = read_manifest(manifest, robot) if manifest else from_paths(logs or [], robot)
        options = IdentifyOptions(method=method, spring=spring)
        if timeout is not None and not 0 < timeout < math.inf:
            raise UsageError(None, f"--timeout must be a positive number of seconds, not {timeout}")

        def dashboard(link: str) -> None:
            _say(f"Dask dashboard: {link}", quiet)

        config = BatchConfig(out_dir, options, workers, scheduler, rrd, timeout,
                             on_cluster=dashboard)  # fmt: skip
        with batch_progress(enabled=not quiet) as (on_plan, on_result), _terminate_as_interrupt():
            summary = run_batch(entries, config, on_plan, on_result)
        line = (
            f"{summary.total} logs: {summary.skipped} already done, {summary.done} identified"
            f" now, {summary.failed} failed; results in {out_dir}"
        )
        typer.echo(line, err=True)
        if summary.duplicates:
            _warn(f"{summary.duplicates} manifest rows repeat an earlier row (the same robot id,"
                  " log, robot file and window): identified and counted once")  # fmt: skip
        if summary.interrupted:
            _error(f"interrupted: the {summary.done} logs finished are kept; run again to resume")
            raise typer.Exit(EXIT_INTERRUPTED)
        if summary.failed:
            raise typer.Exit(EXIT_DATA_LOSS)


@app.command()
def plan(
    robot: Annotated[
        Path, typer.Option("--robot", help="Robot file (its URDF and rotor inertias).")
    ],
    duration: Annotated[float, typer.Option(help="Length of the experiment [s].")],
    out: Annotated[
        Path, typer.Option("--out", help="Folder for plan.json, plan.csv and plan.mcap.")
    ],
    stiffness: Annotated[
        str | None, typer.Option(help="Nominal E per joint [N·m/rad], comma-separated.")
    ] = None,
    from_result: Annotated[
        Path | None,
        typer.Option("--from", help="An earlier result.json: E, b, f from it."),
    ] = None,
    like: Annotated[
        Path | None,
        typer.Option(
            help="An earlier log of the robot: its noise and sample rate are assumed"
            " (as inspect --robot measures them) instead of the sensor options."
        ),
    ] = None,
    rate: Annotated[
        float | None,
        typer.Option(help="Sample rate of the log to record [Hz] (default: --like's, or 1000)."),
    ] = None,
    max_velocity: Annotated[
        str | None, typer.Option(help="Peak |q̇| per joint [rad/s] (default: the URDF's).")
    ] = None,
    max_torque: Annotated[
        str | None, typer.Option(help="Peak motor |u| per joint [N·m] (default: the URDF's).")
    ] = None,
    max_acceleration: Annotated[
        str | None, typer.Option(help="Peak |q̈| per joint [rad/s²] (default: unlimited).")
    ] = None,
    max_deflection: Annotated[
        str | None, typer.Option(help="Peak |q_e| per joint [rad] (default: unlimited).")
    ] = None,
    min_position: Annotated[
        str | None, typer.Option(help="Lowest link angle per joint [rad] (default: the URDF's).")
    ] = None,
    max_position: Annotated[
        str | None, typer.Option(help="Highest link angle per joint [rad] (default: the URDF's).")
    ] = None,
    offset: Annotated[
        str | None,
        typer.Option(help="Mean link angle per joint [rad] (default: mid-range, else 0)."),
    ] = None,
    link_cpr: Annotated[int, typer.Option(help="Link encoder counts/rev (0: ideal).")] = 2**19,
    motor_cpr: Annotated[
        int, typer.Option(help="Motor encoder counts/rev, link side (0: ideal).")
    ] = 2**20,
    torque_noise: Annotated[
        float, typer.Option(help="Torque noise σ as a fraction of peak |u|.")
    ] = 0.003,
    epsilon: Annotated[
        float | None, typer.Option(help="Observer ε [s] (default: 4 samples).")
    ] = None,
    spring: Annotated[
        SpringLaw,
        typer.Option(
            help="Spring law to plan for: linear, or a harmonic drive's catalog spring (K1 below"
            " T1, K2 to T2, K3 = the stiffness above): the plan then loads every segment on"
            " both sides, and predicts K1..K3, T1, T2."
        ),
    ] = SpringLaw.LINEAR,
    catalog_t1: Annotated[
        str | None,
        typer.Option(help="Catalog spring: T1 [N·m], per joint (default: --from's)."),
    ] = None,
    catalog_t2: Annotated[
        str | None,
        typer.Option(help="Catalog spring: T2 > T1 [N·m], per joint (default: --from's)."),
    ] = None,
    catalog_k1: Annotated[
        str | None,
        typer.Option(
            help="Catalog spring: K1 [N·m/rad], per joint (default: --from's, else"
            " 0.55 × stiffness)."
        ),
    ] = None,
    catalog_k2: Annotated[
        str | None,
        typer.Option(
            help="Catalog spring: K2 [N·m/rad], per joint (default: --from's, else"
            " 0.85 × stiffness)."
        ),
    ] = None,
    quiet: Annotated[bool, typer.Option("-q", "--quiet", help="Only errors.")] = False,
) -> None:
    """Design an excitation that identifies every joint's stiffness, and predict its σ."""
    from hgcli.app.outputs import check_outputs
    from hgcli.app.plan import (
        Request,
        catalog_options,
        earlier_result,
        make_plan,
        measured_noise,
        nominal_drive,
        plan_paths,
        write_plan,
    )
    from hgcli.plan.synthesis import Noise
    from hgcli.robot.file import load_robot
    from hgcli.sim.presets import CatalogOptions, catalog_spring, parse_values
    from hgcli.sim.simulate import Sensors

    with _reporting_errors():
        described = load_robot(robot)
        names = described.joint_names
        check_outputs(plan_paths(out), [robot, described.urdf, from_result, like])
        n = len(names)
        earlier = None if from_result is None else earlier_result(from_result)
        nominal, viscous, coulomb = nominal_drive(stiffness, earlier, names)
        catalog = None
        if spring is SpringLaw.CATALOG:
            given = CatalogOptions(catalog_t1, catalog_t2, catalog_k1, catalog_k2)
            catalog = catalog_spring(catalog_options(given, earlier, names), nominal)
            try:
                catalog.check(nominal)
            except ValueError as err:
                raise UsageError(None, f"--spring catalog: {err}") from None
        elif any(v is not None for v in (catalog_t1, catalog_t2, catalog_k1, catalog_k2)):
            raise UsageError(None, "--catalog-* options need --spring catalog")
        noise = Noise(Sensors(link_cpr or None, motor_cpr or None, torque_noise))
        if like is not None:
            noise, like_rate = measured_noise(like, robot)
            rate = rate or like_rate
        rate = rate or 1000.0

        def values(text: str | None, option: str) -> tuple[float, ...] | None:
            return None if text is None else parse_values(text, n, (), option)

        if duration <= 0 or rate <= 0:
            raise UsageError(None, "--duration and --rate must be positive")
        request = Request(
            duration_s=duration, rate_hz=rate, stiffness=nominal, viscous_friction=viscous,
            coulomb_friction=coulomb, max_velocity=values(max_velocity, "max-velocity"),
            max_torque=values(max_torque, "max-torque"),
            max_deflection=values(max_deflection, "max-deflection"),
            offsets=values(offset, "offset"),
            noise=noise,
            epsilon_s=epsilon if epsilon is not None else 4.0 / rate,
            catalog=catalog,
            max_acceleration=values(max_acceleration, "max-acceleration"),
            min_position=values(min_position, "min-position"),
            max_position=values(max_position, "max-position"),
        )  # fmt: skip
        planned = make_plan(robot, request)
        written = write_plan(planned, out)
        if not quiet:
            peaks = planned.design.peaks
            typer.echo(f"plan: {duration:g} s at {rate:g} Hz, ε = {request.epsilon_s * 1e3:g} ms")
            typer.echo(f"{'joint':<12} {'E N·m/rad':>11} {'predicted σ':>12} {'peak q̇ rad/s':>14}"
                       f" {'peak u N·m':>11} {'peak q_e mrad':>14}")  # fmt: skip
            for j, name in enumerate(names):
                typer.echo(f"{name:<12} {nominal[j]:>11.5g} {planned.predicted_std[j]:>12.3g}"
                           f" {peaks.velocity[j]:>14.3g} {peaks.torque[j]:>11.3g}"
                           f" {peaks.deflection[j] * 1e3:>14.3g}")  # fmt: skip
            for line in planned.catalog_lines():
                typer.echo(line)
        for path in written:
            _wrote(path, quiet)


fleet_app = typer.Typer(
    help="Fleet-wide analysis of batch results.", no_args_is_help=True, rich_markup_mode=None,
    context_settings={"help_option_names": ["-h", "--help"]},
)  # fmt: skip
app.add_typer(fleet_app, name="fleet")
robot_app = typer.Typer(help="Robot files: start one for a new robot.", no_args_is_help=True)
app.add_typer(robot_app, name="robot")


@robot_app.command("init")
def robot_init(
    urdf: Annotated[
        Path | None, typer.Option(help="The robot's URDF: its movable joints.", show_default=False)
    ] = None,
    log: Annotated[
        Path | None,
        typer.Option(help="A log of the robot: its topics, fields, names.", show_default=False),
    ] = None,
    out: Annotated[
        Path | None,
        typer.Option(
            help="Write the draft here (the URDF named relative to it) instead of printing it.",
            show_default=False,
        ),
    ] = None,
) -> None:
    """Print a commented draft robot file: joints, and each signal's candidate sources."""
    from hgcli.app.outputs import check_outputs
    from hgcli.robot.draft import draft
    from hgcli.util.atomic import write_text

    with _reporting_errors():
        if out is not None:
            check_outputs({"--out": out}, [urdf, log])
        text = draft(urdf, log, out)
        if out is None:
            typer.echo(text, nl=False)
        else:
            write_text(out, text)
            sys.stderr.write(f"wrote {printable(str(out))}\n")


@fleet_app.command("report")
def fleet_report(
    out_dir: Annotated[
        Path, typer.Argument(help="The --out-dir of hgobs batch.", show_default=False)
    ],
    fail_on: Annotated[
        str | None,
        typer.Option(
            help="Exit 4 when any of these flags is raised: outlier,drift,failure (a log of"
            " the batch gave no result),suspect (a log's warnings suspect a signal or model)."
        ),
    ] = None,
    outlier_sigma: Annotated[
        float, typer.Option(help="Outlier: deviation beyond this many combined σ ...")
    ] = 4.0,
    min_deviation: Annotated[
        float, typer.Option(help="... and beyond this fraction of the fleet's centre.")
    ] = 0.03,
    min_drift: Annotated[
        float, typer.Option(help="Drift: significant and faster than this fraction per week.")
    ] = 0.0025,
) -> None:
    """Flag outlier robots/joints and stiffness drift; write report.html and verdict.json."""
    from hgcli.fleet.analysis import Thresholds, analyse
    from hgcli.fleet.report import write_report
    from hgcli.fleet.store import read_failures, read_fleet

    with _reporting_errors():
        flags = {f.strip() for f in (fail_on or "").split(",") if f.strip()}
        unknown = flags - {"outlier", "drift", "failure", "suspect"}
        if unknown:
            raise UsageError(None, "--fail-on takes outlier, drift, failure and/or suspect,"
                                   f" not {', '.join(sorted(unknown))}")  # fmt: skip
        thresholds = Thresholds(outlier_sigma, min_deviation, min_drift)
        verdict = analyse(read_fleet(out_dir), thresholds, read_failures(out_dir))
        write_report(out_dir, verdict)
        for note in verdict.notes:  # e.g. a joint with too few robots for the outlier test
            _warn(note)
        for f in verdict.failures:
            _warn(f"failed: {f.robot_id} {f.log}: {f.kind}: {f.message}")
        for o in verdict.outliers:
            _warn(f"outlier: {o.robot_id} {o.joint}: {o.level:.6g} N·m/rad vs fleet"
                  f" {o.centre:.6g} ({100 * o.deviation:+.1f}%, {o.z:+.1f}σ)")  # fmt: skip
        for d in verdict.drifts:
            if d.flagged:
                rate = f"{d.slope_per_week:+.4g} ± {d.slope_std_per_week:.2g} N·m/rad per week"
                _warn(f"drift: {d.robot_id} {d.joint}:"
                      f" {100 * d.relative_per_week:+.2f}%/week ({rate})")  # fmt: skip
        for x in verdict.suspects:
            _warn(f"suspect: {x.robot_id} {x.joint} {x.log}: {x.warnings}")
        for what in verdict.untested:
            _warn(f"not tested: {what}")
        typer.echo(f"wrote {out_dir / 'report.html'} and {out_dir / 'verdict.json'}")
        if not verdict.rows_used:
            raise HgobsError(out_dir, "nothing to report: no joint of any log was identified"
                                      f" ({len(verdict.failures)} failed logs)")  # fmt: skip
        raised = (
            ("outlier" in flags and verdict.outliers)
            or ("drift" in flags and any(d.flagged for d in verdict.drifts))
            or ("failure" in flags and verdict.failures)
            or ("suspect" in flags and verdict.suspects)
        )
        if raised:
            raise typer.Exit(EXIT_FLAGGED)


def main() -> None:
    """Console entry point."""
    app()
