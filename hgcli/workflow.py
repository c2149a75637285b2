"""One log, one robot: read, assemble, identify. The CLI and batch runner call this."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from hgcli.errors import HgobsError
from hgcli.identify.pipeline import identify
from hgcli.identify.result import Identification
from hgcli.identify.settings import IdentifySettings
from hgcli.logs.assemble import assemble
from hgcli.logs.contract import TopicContract
from hgcli.logs.mcap_reader import ProgressFn, read_mcap
from hgcli.robot import Robot


@dataclass(frozen=True)
class LogSummary:
    """What was read from the log."""

    path: Path
    duration_s: float
    start_ns: int
    samples: dict[str, int]  # per topic, as read
    used_samples: int  # on the common grid
    unmatched: dict[str, int]  # samples with no partner on the other topic


@dataclass(frozen=True)
class Report:
    """Everything ``hgobs identify`` prints and exports."""

    robot: Robot
    log: LogSummary
    result: Identification
    warnings: tuple[str, ...]


def identify_log(
    log_path: Path,
    robot: Robot,
    settings: IdentifySettings,
    contract: TopicContract | None = None,
    progress: ProgressFn | None = None,
) -> Report:
    """Identify every joint of ``robot`` from the log at ``log_path``."""
    contract = contract or robot.topics
    topics = read_mcap(log_path, [contract.link, contract.motor], contract.time_source, progress)
    joined = assemble(topics[contract.link], topics[contract.motor], robot.joint_names, log_path)
    signals = joined.signals
    try:
        result = identify(signals, robot.rotor_inertia, settings)
    except HgobsError as err:
        if err.path is None:
            raise type(err)(log_path, err.problem) from err
        raise
    warnings = [
        f"{count} samples of {topic} have no partner on the other topic and were dropped"
        for topic, count in joined.unmatched.items()
        if count
    ]
    for estimates in result.estimates.values():
        warnings += [f"{e.method.value}: {e.name}: {w}" for e in estimates for w in e.warnings]
    summary = LogSummary(
        path=log_path,
        duration_s=signals.duration_s,
        start_ns=int(signals.stamps_ns[0]),
        samples={t: s.count for t, s in topics.items()},
        used_samples=signals.samples,
        unmatched=dict(joined.unmatched),
    )
    return Report(robot, summary, result, tuple(warnings))
