"""Reading any message type: a vendor state and a DynamicJointState log against JointState.

The synthetic log of benchmarks/ingest.py (default 10 minutes, 7 joints, 1 kHz) is
written three ways as zstd MCAP into benchmarks/.data/: the JointState contract
(two topics, 1.2 M messages), one ``hgobs_sim_msgs/msg/ArmState`` per sample (a
Franka-like state with fixed arrays, 0.6 M messages) and one
``control_msgs/msg/DynamicJointState`` per sample. Timed in this run (best of
``--repeat``): ``read_signals`` of link angle, motor angle and motor torque from
each, the floor (read + decompress every chunk) of each file, and rosbags'
``deserialize_cdr`` of every vendor-state message against hgobs' per-message path
(every message deserialized, as when no layout is shared). The target: the vendor
state within 3x the JointState log, the per-message path no slower than rosbags.

    python benchmarks/message_types.py [--minutes 10] [--repeat 2] [--write-docs]
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from pathlib import Path

from docs_table import publish
from ingest import DATA, JOINTS, best, floor, synthetic

from hgcli.logs.contract import Signal, Source, TopicContract
from hgcli.logs.reader import read_signals
from hgcli.sim.formats import LogFormat
from hgcli.sim.vendor_messages import ARM_STATE, dynamic_joint_states, vendor_state
from hgcli.sim.writers import write_log

LAYOUTS = ("joint-states", "vendor-state", "dynamic-joint-states")


def files(minutes: float) -> dict[str, tuple[Path, dict[Signal, Source]]]:
    DATA.mkdir(exist_ok=True)
    topics = None
    out = {}
    for layout in LAYOUTS:
        path = DATA / f"bench-{minutes:g}min-{layout}.mcap"
        contract = TopicContract("/joint_states", "/motor_states")
        if layout == "joint-states":
            sources, written = contract.sources(), None
        else:
            topics = topics or synthetic(minutes)
            convert = vendor_state if layout == "vendor-state" else dynamic_joint_states
            written, signals = convert(topics, JOINTS)
            sources = dict(signals)
        if not path.exists():
            topics = topics or synthetic(minutes)
            start = time.perf_counter()
            write_log(path, written or topics, LogFormat.MCAP)
            print(f"wrote {path} in {time.perf_counter() - start:.1f} s", file=sys.stderr)
        out[layout] = (path, sources)
    return out


def reader(sources: dict[Signal, Source]) -> Callable[[Path], int]:
    def read(path: Path) -> int:
        signals = read_signals(path, sources).signals
        return sum(s.count for s in signals.values())

    return read


def _one_by_one(sources: dict[Signal, Source]) -> Callable[[Path], int]:
    """read_signals with no layout tried: every message deserialized by rosbags."""
    from hgcli.logs.decode import messages

    def read(path: Path) -> int:
        saved, messages.MAX_TEMPLATES = messages.MAX_TEMPLATES, 0
        try:
            return reader(sources)(path)
        finally:
            messages.MAX_TEMPLATES = saved

    return read


def rosbags_vendor(path: Path) -> int:
    """rosbags' deserialize_cdr of every vendor-state message, the picked arrays kept."""
    import numpy as np
    from mcap.reader import make_reader
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    from hgcli.logs.decode.msgtypes import normalized

    store = get_typestore(Stores.ROS2_HUMBLE)
    rows = []
    with open(path, "rb") as stream:
        for schema, _, message in make_reader(stream).iter_messages(log_time_order=False):
            if normalized(schema.name) not in store.fielddefs:
                parsed = get_types_from_msg(schema.data.decode(), ARM_STATE)
                store.register({k: v for k, v in parsed.items() if k not in store.fielddefs})
            m = store.deserialize_cdr(message.data, ARM_STATE)
            rows.append((m.q, m.theta, m.tau_m))
    return len(np.array([r[0] for r in rows]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=10.0)
    parser.add_argument("--repeat", type=int, default=2)
    parser.add_argument("--write-docs", action="store_true")
    args = parser.parse_args()
    paths = files(args.minutes)
    times, floors, sizes = {}, {}, {}
    for layout, (path, sources) in paths.items():
        floors[layout] = best(floor, path, args.repeat)
        times[layout] = best(reader(sources), path, args.repeat)
        sizes[layout] = path.stat().st_size / 1e6
    vendor_path, vendor_sources = paths["vendor-state"]
    per_message = best(rosbags_vendor, vendor_path, 1)
    one_by_one = best(_one_by_one(vendor_sources), vendor_path, 1)
    base = times["joint-states"]
    lines = [
        f"{args.minutes:g}-minute log, 7 joints, 1 kHz; link angle, motor angle and motor torque"
        " read into arrays (`read_signals`).",
        "",
        "| log | MCAP [MB] | floor [s] | hgobs [s] | vs. its floor | vs. JointState |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for layout in LAYOUTS:
        lines.append(
            f"| {layout} | {sizes[layout]:.0f} | {floors[layout]:.2f} | {times[layout]:.2f} |"
            f" {times[layout] / floors[layout]:.2f}x | {times[layout] / base:.2f}x |"
        )
    lines += [
        "",
        f"Vendor state, every message through the per-message path (no layout shared):"
        f" {one_by_one:.1f} s; rosbags' `deserialize_cdr` of every message with the three"
        f" arrays kept: {per_message:.1f} s ({one_by_one / per_message:.2f}x). The vectorized"
        f" read is {per_message / times['vendor-state']:.0f}x faster than rosbags.",
    ]
    publish("\n".join(lines), "ingestion.md", "message-types", args.write_docs)


if __name__ == "__main__":
    main()
