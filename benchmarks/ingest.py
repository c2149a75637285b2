"""Ingestion speed: hgobs' readers against the per-message decoders, in one run.

A synthetic log (default 10 minutes, 7 joints, 1 kHz, link and motor
JointState topics: 1.2 M messages) is written once as MCAP (zstd chunks of
768 KiB, what ros2 bag record writes), as a rosbag2 sqlite3 bag and as a ROS 1
bag, into benchmarks/.data/ (kept between runs, not committed). Then, each timed
in this run (best of ``--repeat``):

* floor: read and zstd-decompress every chunk of the MCAP (nothing decoded);
* hgobs: ``read_joint_states`` on each container (arrays out);
* mcap-ros2-support: ``iter_decoded_messages`` plus collecting the arrays;
* rosbags: its reader plus ``deserialize_cdr`` / ``deserialize_ros1`` per message;
* memory: peak RSS of a fresh process that only runs hgobs' MCAP ingestion,
  against the bytes of the arrays it returns.

Prints a Markdown table of times and ratios; ``--write-docs`` puts it into
docs/ingestion.md between the benchmark markers.

    python benchmarks/ingest.py [--minutes 10] [--repeat 2] [--write-docs]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from docs_table import write_table

from hgcli.logs.reader import read_joint_states
from hgcli.signals import TopicSamples
from hgcli.sim.formats import LogFormat
from hgcli.sim.writers import write_log

DATA = Path(__file__).parent / ".data"
TOPICS = ["/joint_states", "/motor_states"]
JOINTS = tuple(f"joint{i + 1}" for i in range(7))


def synthetic(minutes: float) -> list[TopicSamples]:
    n = int(minutes * 60 * 1000)
    t = np.arange(n) * 1e-3
    rng = np.random.default_rng(0)
    freq = rng.uniform(0.2, 3.0, (1, 7))
    q = 0.5 * np.sin(2 * np.pi * freq * t[:, None]) + 1e-6 * rng.standard_normal((n, 7))
    theta = q + 0.01 * np.cos(2 * np.pi * freq * t[:, None])
    u = 20.0 * np.sin(2 * np.pi * 1.7 * freq * t[:, None]) + 0.05 * rng.standard_normal((n, 7))
    stamps = 1_767_225_600_000_000_000 + np.arange(n, dtype=np.int64) * 1_000_000
    return [
        TopicSamples(TOPICS[0], JOINTS, stamps, q, np.full((n, 7), np.nan)),
        TopicSamples(TOPICS[1], JOINTS, stamps, theta, u),
    ]


def files(minutes: float) -> dict[str, Path]:
    DATA.mkdir(exist_ok=True)
    paths = {
        "mcap": DATA / f"bench-{minutes:g}min.mcap",
        "sqlite": DATA / f"bench-{minutes:g}min-sqlite",
        "ros1": DATA / f"bench-{minutes:g}min.bag",
    }
    formats = {"mcap": LogFormat.MCAP, "sqlite": LogFormat.ROS2_SQLITE, "ros1": LogFormat.ROS1}
    topics = None
    for key, path in paths.items():
        if not path.exists():
            topics = topics or synthetic(minutes)
            start = time.perf_counter()
            write_log(path, topics, formats[key])
            print(f"wrote {path} in {time.perf_counter() - start:.1f} s", file=sys.stderr)
    return paths


def floor(path: Path) -> int:
    """Read and decompress every chunk; returns the decompressed bytes."""
    import zstandard
    from mcap.reader import make_reader

    with open(path, "rb") as stream:
        summary = make_reader(stream).get_summary()
        total = 0
        decompressor = zstandard.ZstdDecompressor()
        for index in summary.chunk_indexes:
            stream.seek(
                index.chunk_start_offset + 9 + 8 + 8 + 8 + 4 + 4 + len(index.compression) + 8
            )
            data = stream.read(index.compressed_size)
            total += len(decompressor.decompress(data, max_output_size=index.uncompressed_size))
    return total


def hgobs(path: Path) -> int:
    read = read_joint_states(path, TOPICS)
    return sum(t.count for t in read.topics.values())


def mcap_ros2(path: Path) -> int:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    out: dict[str, list[tuple[int, list[float], list[float]]]] = {t: [] for t in TOPICS}
    with open(path, "rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        for _, channel, _, m in reader.iter_decoded_messages(topics=TOPICS, log_time_order=False):
            stamp = m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
            out[channel.topic].append((stamp, m.position, m.effort))
    arrays = {t: np.array([r[1] for r in rows]) for t, rows in out.items()}
    return sum(a.shape[0] for a in arrays.values())


def _collect(messages: Callable[[], object]) -> int:
    rows: list[tuple[int, object, object]] = []
    for stamp, m in messages():  # type: ignore[attr-defined]
        rows.append((stamp, m.position, m.effort))
    return len(np.array([r[1] for r in rows]))


def rosbags_mcap(path: Path) -> int:
    from mcap.reader import make_reader
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)

    def messages():  # type: ignore[no-untyped-def]
        with open(path, "rb") as stream:
            for _, _, message in make_reader(stream).iter_messages(
                topics=TOPICS, log_time_order=False
            ):
                yield (
                    message.log_time,
                    store.deserialize_cdr(message.data, "sensor_msgs/msg/JointState"),
                )

    return _collect(messages)


def _rosbags_bag(path: Path, version: int) -> int:
    """rosbags' own bag reader (rosbag2 or rosbag1) and its deserializer, per message."""
    from rosbags.rosbag1 import Reader as Reader1
    from rosbags.rosbag2 import Reader as Reader2
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE if version == 2 else Stores.ROS1_NOETIC)
    deserialize = store.deserialize_cdr if version == 2 else store.deserialize_ros1

    def messages():  # type: ignore[no-untyped-def]
        with (Reader2 if version == 2 else Reader1)(path) as reader:
            conns = [c for c in reader.connections if c.topic in TOPICS]
            for conn, stamp, raw in reader.messages(connections=conns):
                yield stamp, deserialize(raw, conn.msgtype)

    return _collect(messages)


def rosbags_rosbag2(path: Path) -> int:
    return _rosbags_bag(path, 2)


def rosbags_rosbag1(path: Path) -> int:
    return _rosbags_bag(path, 1)


def best(fn: Callable[[Path], int], path: Path, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        fn(path)
        times.append(time.perf_counter() - start)
    return min(times)


def peak_rss(path: Path) -> tuple[int, int]:
    """(peak RSS growth of a fresh process while ingesting ``path``, bytes of its arrays).

    From VmHWM in /proc/self/status (per address space; ``ru_maxrss`` would be
    inherited from this parent process across fork and exec on Linux).
    """
    code = (
        "import pathlib\n"
        "from hgcli.logs.reader import read_joint_states\n"
        "def hwm():\n"
        "    for line in open('/proc/self/status'):\n"
        "        if line.startswith('VmHWM:'):\n"
        "            return int(line.split()[1]) * 1024\n"
        "before = hwm()\n"
        f"r = read_joint_states(pathlib.Path({str(path)!r}), {TOPICS!r})\n"
        "out = sum(t.stamps_ns.nbytes + t.position.nbytes + t.effort.nbytes"
        " for t in r.topics.values())\n"
        "print(out, hwm() - before)\n"
    )
    out, rss = map(int, subprocess.check_output([sys.executable, "-c", code]).split())
    return rss, out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=10.0)
    parser.add_argument("--repeat", type=int, default=2)
    parser.add_argument(
        "--slow-repeat", type=int, default=1, help="repeats of per-message decoders"
    )
    parser.add_argument("--write-docs", action="store_true")
    args = parser.parse_args()
    paths = files(args.minutes)
    messages = hgobs(paths["mcap"])
    size_mb = paths["mcap"].stat().st_size / 1e6
    fast, slow = args.repeat, args.slow_repeat
    # (label, reader, container, repeats, compared with)
    plan = [
        ("MCAP: read + zstd-decompress all chunks (floor)", floor, "mcap", fast, None),
        ("MCAP: hgobs", hgobs, "mcap", fast, "floor"),
        ("MCAP: mcap-ros2-support per message", mcap_ros2, "mcap", slow, "MCAP: hgobs"),
        ("MCAP: rosbags deserialize_cdr per message", rosbags_mcap, "mcap", slow, "MCAP: hgobs"),
        ("ROS 2 sqlite3: hgobs", hgobs, "sqlite", fast, None),
        ("ROS 2 sqlite3: rosbags reader + deserialize_cdr", rosbags_rosbag2, "sqlite", slow,
         "ROS 2 sqlite3: hgobs"),
        ("ROS 1 bag: hgobs", hgobs, "ros1", fast, None),
        ("ROS 1 bag: rosbags reader + deserialize_ros1", rosbags_rosbag1, "ros1", slow,
         "ROS 1 bag: hgobs"),
    ]  # fmt: skip
    times = {label: best(fn, paths[key], n) for label, fn, key, n, _ in plan}
    memory = {key: peak_rss(paths[key]) for key in ("mcap", "sqlite", "ros1")}
    sqlite_mb = sum(p.stat().st_size for p in paths["sqlite"].rglob("*")) / 1e6
    lines = [
        f"{args.minutes:g}-minute log, 7 joints, 1 kHz, 2 topics: {messages} messages;"
        f" MCAP {size_mb:.0f} MB (zstd), sqlite3 {sqlite_mb:.0f} MB,"
        f" ROS 1 {paths['ros1'].stat().st_size / 1e6:.0f} MB.",
        "",
        "| reader | time [s] | messages/s | ratio |",
        "|---|---:|---:|---:|",
    ]
    for label, _, _, _, against in plan:
        t = times[label]
        if against == "floor":
            ratio = f"{t / times[plan[0][0]]:.2f}x the floor"
        elif against is not None:
            ratio = f"{t / times[against]:.1f}x slower than hgobs"
        else:
            ratio = ""
        lines.append(f"| {label} | {t:.2f} | {messages / t / 1e3:.0f} k | {ratio} |")
    lines += ["", "Peak RSS growth of a fresh process during hgobs' ingestion (VmHWM):", ""]
    for key, name in (("mcap", "MCAP"), ("sqlite", "ROS 2 sqlite3"), ("ros1", "ROS 1 bag")):
        rss, arrays = memory[key]
        lines.append(
            f"- {name}: {rss / 1e6:.0f} MB for {arrays / 1e6:.0f} MB of output arrays"
            f" ({rss / arrays:.2f}x)"
        )
    table = "\n".join(lines)
    print(table)
    if args.write_docs:
        write_table("ingestion.md", table)


if __name__ == "__main__":
    main()
