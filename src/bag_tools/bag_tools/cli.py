"""``explore-bag record | play | info | reindex``: a rosbag2-compatible bag tool on rclpy (``ros2 bag`` is not on
PyPI)."""

from __future__ import annotations

import argparse
import signal
import sys
import time
from collections.abc import Sequence

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions

from bag_tools.player import Player
from bag_tools.reader import BagError, BagReader, format_time
from bag_tools.recorder import Recorder
from bag_tools.reindex import reindex
from bag_tools.writer import DEFAULT_CHUNK_SIZE

_LABEL_WIDTH = 19


def _size(num_bytes: int) -> str:
    """``ros2 bag info``'s size format: B, KiB, MiB, GiB with one decimal."""
    value = float(num_bytes)
    for unit in ("B", "KiB", "MiB", "GiB"):
        if value < 1024 or unit == "GiB":
            return f"{num_bytes} B" if unit == "B" else f"{value:.1f} {unit}"
        value /= 1024
    raise AssertionError("unreachable")


def _line(label: str, value: str) -> str:
    return f"{label + ':':<{_LABEL_WIDTH}}{value}"


def format_info(reader: BagReader) -> str:
    """The ``ros2 bag info`` report of a bag, plus a line naming where a damaged file stops being readable."""
    lines = ["", _line("Files", ("\n" + " " * _LABEL_WIDTH).join(str(path.name) for path in reader.files))]
    lines.append(_line("Bag size", _size(reader.size_bytes)))
    lines.append(_line("Storage id", "mcap"))
    lines.append(_line("ROS Distro", reader.ros_distro or "unknown"))
    duration_ns = reader.duration_ns
    lines.append(_line("Duration", f"{duration_ns // 1_000_000_000}.{duration_ns % 1_000_000_000:09d}s"))
    if reader.start_time_ns is not None and reader.end_time_ns is not None:
        lines.append(_line("Start", format_time(reader.start_time_ns)))
        lines.append(_line("End", format_time(reader.end_time_ns)))
    lines.append(_line("Messages", str(reader.message_count)))
    topic_lines = [
        f"Topic: {topic.name} | Type: {topic.type} | Count: {topic.message_count} | "
        f"Serialization Format: {topic.serialization_format}"
        for topic in reader.topics()
    ]
    lines.append(_line("Topic information", ("\n" + " " * _LABEL_WIDTH).join(topic_lines)))
    lines.append(_line("Service", "0"))
    lines.append(_line("Service information", ""))
    if reader.metadata_problem:
        lines.append(_line("Note", reader.metadata_problem))
    for problem in reader.problems:
        lines.append(_line("Damaged", str(problem)))
    if reader.problems or reader.metadata_problem:
        lines.append(_line("Repair", f"explore-bag reindex {reader.path}"))
    return "\n".join(lines)


def _info(args: argparse.Namespace) -> int:
    reader = BagReader(args.bag)
    print(format_info(reader))
    return 0


def _reindex(args: argparse.Namespace) -> int:
    print(reindex(args.bag, args.output, salvage=not args.drop_partial))
    return 0


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def _record(args: argparse.Namespace) -> int:
    # Ctrl-C / SIGINT as a plain KeyboardInterrupt: the context stays valid while the bag is closed, so the
    # closing summary still reaches /rosout.
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    signal.signal(signal.SIGTERM, _interrupt)
    try:
        recorder = Recorder(
            args.output,
            args.topics,
            all_topics=args.all,
            chunk_size=args.chunk_size,
            compression=args.compression,
            discovery_period_s=args.discovery_period,
        )
        executor = SingleThreadedExecutor()  # subscriptions appear as topics are discovered
        executor.add_node(recorder)
        try:
            while rclpy.ok() and not recorder.stopped:
                executor.spin_once(timeout_sec=0.1)
        except (KeyboardInterrupt, ExternalShutdownException):
            recorder.get_logger().info("interrupted: closing the bag")
        finally:
            executor.shutdown()
            recorder.destroy_node()
    finally:
        rclpy.try_shutdown()
    return 1 if recorder.writer.failure else 0


def _play(args: argparse.Namespace) -> int:
    rclpy.init()
    try:
        player = Player(
            args.bag,
            rate=args.rate,
            loop=args.loop,
            topics=args.topics,
            start_offset_s=args.start_offset,
            clock_hz=args.clock,
        )
        if args.delay > 0:
            time.sleep(args.delay)
        try:
            player.play()
        except KeyboardInterrupt:
            player.get_logger().info("interrupted")
        player.get_logger().info(f"published {player.published_count} messages")
        player.destroy_node()
    finally:
        rclpy.try_shutdown()
    return 0


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="explore-bag", description=__doc__)
    commands = parser.add_subparsers(dest="command", required=True)

    record = commands.add_parser("record", help="record topics into a rosbag2 (mcap) bag until Ctrl-C")
    record.add_argument("-o", "--output", required=True, help="bag directory to create")
    record.add_argument("topics", nargs="*", help="topics to record")
    record.add_argument("-a", "--all", action="store_true", help="record every (non-hidden) topic")
    record.add_argument("--chunk-size", type=int, default=DEFAULT_CHUNK_SIZE, help="MCAP chunk size in bytes")
    record.add_argument(
        "--compression",
        choices=("none", "lz4", "zstd"),
        default="none",
        help="chunk compression (default none, as rosbag2)",
    )
    record.add_argument("--discovery-period", type=float, default=0.5, help="seconds between topic discoveries")
    record.set_defaults(run=_record)

    play = commands.add_parser("play", help="republish a bag with its original timing")
    play.add_argument("bag", help="bag directory or .mcap file")
    play.add_argument("-r", "--rate", type=float, default=1.0, help="playback speed factor")
    play.add_argument("-l", "--loop", action="store_true", help="repeat until Ctrl-C")
    play.add_argument("--topics", nargs="+", help="only these topics")
    play.add_argument("--start-offset", type=float, default=0.0, help="seconds into the bag to start at")
    play.add_argument(
        "--clock",
        type=float,
        nargs="?",
        const=40.0,
        default=None,
        metavar="HZ",
        help="publish the bag time on /clock (default 40 Hz)",
    )
    play.add_argument(
        "-d",
        "--delay",
        type=float,
        default=0.0,
        help="seconds to wait after creating the publishers, so subscribers can match",
    )
    play.set_defaults(run=_play)

    info = commands.add_parser("info", help="summarise a bag like `ros2 bag info`")
    info.add_argument("bag", help="bag directory or .mcap file")
    info.set_defaults(run=_info)

    repair = commands.add_parser(
        "reindex",
        help="rebuild a damaged or unfinished bag: summary, indexes, footer and metadata.yaml (`ros2 bag reindex`)",
    )
    repair.add_argument("bag", help="bag directory (an .mcap file needs --output)")
    repair.add_argument(
        "-o",
        "--output",
        help="write the rebuilt bag into this new directory and leave the original as it is (default: in place)",
    )
    repair.add_argument(
        "--drop-partial",
        action="store_true",
        help="drop the chunk a cut file ends in (default: keep its complete messages)",
    )
    repair.set_defaults(run=_reindex)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``explore-bag``; returns the exit status (2 for a bag or argument it cannot use)."""
    args = _parser().parse_args(argv)
    try:
        return int(args.run(args))
    except (BagError, OSError, ValueError) as error:
        print(f"explore-bag {args.command}: {error}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
