"""Bag benchmark: write throughput against the plain mcap writer, recording loss at 30 Hz, replay timing error.

Writes ``benchmarks/results/bag.json``. ``--quick`` shortens every part (for CI smoke runs).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

# A DDS domain of this run only, set before rclpy initialises, so parallel runs and tests do not cross-talk.
os.environ.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 200))
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

import rclpy  # noqa: E402
from mcap.writer import CompressionType, Writer  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.qos import QoSProfile  # noqa: E402
from rclpy.serialization import serialize_message  # noqa: E402
from sensor_msgs.msg import Image  # noqa: E402
from std_msgs.msg import Header  # noqa: E402

from bag_tools import BagReader, BagWriter, Player, Recorder  # noqa: E402
from bag_tools.schema import message_definition, type_description_hash  # noqa: E402
from bag_tools.writer import DEFAULT_CHUNK_SIZE  # noqa: E402

sys.path.insert(0, str(Path(__file__).parent))
from machine import machine_info  # noqa: E402

IMAGE_SIZE = 257
IMAGE_TYPE = "sensor_msgs/msg/Image"
RESULTS = Path(__file__).resolve().parent / "results" / "bag.json"


def image(index: int, rng: np.random.Generator) -> Image:
    """A 257x257 rgb8 camera frame of noise (incompressible, like the worst case of a real camera)."""
    pixels = rng.integers(0, 256, size=(IMAGE_SIZE, IMAGE_SIZE, 3), dtype=np.uint8)
    stamp_ns = 1_700_000_000_000_000_000 + index * 33_333_333
    header = Header(frame_id="camera_optical_frame")
    header.stamp.sec, header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
    return Image(
        header=header, height=IMAGE_SIZE, width=IMAGE_SIZE, encoding="rgb8", step=IMAGE_SIZE * 3, data=pixels.tobytes()
    )


def _write_ours(directory: Path, frames: list[bytes], count: int) -> float:
    start = time.perf_counter()
    with BagWriter(directory / "ours", chunk_size=DEFAULT_CHUNK_SIZE) as writer:
        writer.add_topic("/camera/image_raw", IMAGE_TYPE, "", type_description_hash(IMAGE_TYPE))
        for index in range(count):
            writer.write("/camera/image_raw", frames[index % len(frames)], index * 33_333_333)
    return time.perf_counter() - start


def _write_plain_mcap(directory: Path, frames: list[bytes], count: int) -> float:
    definition = message_definition(IMAGE_TYPE)
    start = time.perf_counter()
    with open(directory / "plain.mcap", "wb") as file:
        writer = Writer(file, chunk_size=DEFAULT_CHUNK_SIZE, compression=CompressionType.NONE)
        writer.start(profile="ros2", library="plain")
        schema = writer.register_schema(IMAGE_TYPE, definition.encoding, definition.text.encode())
        channel = writer.register_channel("/camera/image_raw", "cdr", schema)
        for index in range(count):
            writer.add_message(channel, index * 33_333_333, frames[index % len(frames)], index * 33_333_333, index)
        writer.finish()
    return time.perf_counter() - start


def write_throughput(count: int, repeats: int) -> dict[str, Any]:
    """Best-of-``repeats`` time to write ``count`` serialized frames, ours against the plain mcap writer."""
    rng = np.random.default_rng(0)
    frames = [serialize_message(image(index, rng)) for index in range(8)]
    megabytes = count * len(frames[0]) / 1e6
    best = {"ours": float("inf"), "plain_mcap": float("inf")}
    for _ in range(repeats):
        for name, write in (("ours", _write_ours), ("plain_mcap", _write_plain_mcap)):
            directory = Path(tempfile.mkdtemp(prefix="bag_bench_"))
            try:
                best[name] = min(best[name], write(directory, frames, count))
            finally:
                shutil.rmtree(directory)
    result: dict[str, Any] = {"messages": count, "message_bytes": len(frames[0])}
    for name, seconds in best.items():
        result[name] = {"MB_per_s": megabytes / seconds, "msgs_per_s": count / seconds, "seconds": seconds}
    result["ratio_ours_to_plain"] = result["ours"]["MB_per_s"] / result["plain_mcap"]["MB_per_s"]
    return result


class _Spinner:
    def __init__(self, context: Context, nodes: list[Node]) -> None:
        self.executor = SingleThreadedExecutor(context=context)
        for node in nodes:
            self.executor.add_node(node)
        self._running = True
        self._context = context
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while self._running and self._context.ok():
            self.executor.spin_once(timeout_sec=0.02)

    def close(self) -> None:
        self._running = False
        self._thread.join()
        self.executor.shutdown()


def _wait(condition: Any, timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and not condition():
        time.sleep(0.01)
    return bool(condition())


def recording_loss(directory: Path, duration_s: float, rate_hz: float = 30.0) -> dict[str, Any]:
    """Publish 257x257 rgb8 frames at ``rate_hz`` over DDS to a ``Recorder`` (own thread); count what is lost."""
    context = Context()
    rclpy.init(context=context)
    try:
        camera = Node("bench_camera", context=context)
        publisher = camera.create_publisher(Image, "/camera/image_raw", QoSProfile(depth=10))
        recorder = Recorder(directory / "recorded", ["/camera/image_raw"], discovery_period_s=0.1, context=context)
        recorder_spinner = _Spinner(context, [recorder])
        if not _wait(lambda: publisher.get_subscription_count() >= 1, 10.0):
            raise RuntimeError("the recorder never subscribed")
        rng = np.random.default_rng(1)
        frames = [image(index, rng) for index in range(8)]
        count = int(duration_s * rate_hz)
        start = time.monotonic()
        for index in range(count):
            # Absolute schedule: publishing time does not accumulate into drift.
            delay = start + index / rate_hz - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            publisher.publish(frames[index % len(frames)])
        _wait(lambda: recorder.message_count >= count, 5.0)
        recorder_spinner.close()
        recorder.destroy_node()
        camera.destroy_node()
    finally:
        rclpy.shutdown(context=context)
    recorded = BagReader(directory / "recorded").message_count
    return {"rate_hz": rate_hz, "published": count, "recorded": recorded, "lost": count - recorded}


class _TimedPublisher:
    """Stands in front of a player's publisher to note when each message is handed to DDS."""

    def __init__(self, publisher: Any, times: list[int]) -> None:
        self._publisher = publisher
        self._times = times

    def publish(self, data: bytes) -> None:
        self._times.append(time.monotonic_ns())
        self._publisher.publish(data)


def _stats(values_ms: np.ndarray, prefix: str) -> dict[str, float]:
    return {
        f"{prefix}median_ms": float(np.median(values_ms)),
        f"{prefix}p99_ms": float(np.percentile(values_ms, 99)),
        f"{prefix}max_ms": float(values_ms.max()),
    }


def replay_timing(bag: Path, rate: float = 1.0) -> dict[str, Any]:
    """Play ``bag`` into a subscriber; timing errors of the arrivals against the recorded spacing (ms).

    ``error_*`` is the relative timing error of the arrivals (deviation from their median latency), ``latency_*``
    their lateness against the schedule (DDS delivery and the subscriber's executor included) and ``publish_*`` the
    player's own lateness in handing each message to DDS.
    """
    log_times = np.array([message.log_time_ns for message in BagReader(bag)], dtype=np.float64)
    context = Context()
    rclpy.init(context=context)
    arrivals: list[int] = []
    published: list[int] = []
    try:
        listener = Node("bench_listener", context=context)
        listener.create_subscription(
            Image, "/camera/image_raw", lambda _: arrivals.append(time.monotonic_ns()), QoSProfile(depth=100), raw=True
        )
        player = Player(bag, rate=rate, context=context)
        spinner = _Spinner(context, [listener])
        player.wait_for_subscribers(1, timeout_s=10.0)
        player.publishers_by_topic = {
            topic: _TimedPublisher(publisher, published)  # type: ignore[misc]
            for topic, publisher in player.publishers_by_topic.items()
        }
        play_start_ns = time.monotonic_ns()
        player.play()
        _wait(lambda: len(arrivals) >= len(log_times), 5.0)
        spinner.close()
        player.destroy_node()
        listener.destroy_node()
    finally:
        rclpy.shutdown(context=context)
    schedule_ns = (log_times - log_times[0]) / rate + play_start_ns
    received = np.array(arrivals[: len(log_times)], dtype=np.float64)
    lateness_ms = (received - schedule_ns[: len(received)]) / 1e6
    # Relative timing: spacing errors once the constant part of the delivery latency is taken out.
    jitter_ms = np.abs(lateness_ms - np.median(lateness_ms))
    publish_lateness_ms = (np.array(published, dtype=np.float64) - schedule_ns[: len(published)]) / 1e6
    return {
        "rate": rate,
        "messages": len(log_times),
        "received": len(arrivals),
        **_stats(jitter_ms, "error_"),
        **_stats(lateness_ms, "latency_"),
        **_stats(publish_lateness_ms, "publish_"),
    }


def main() -> None:
    """Run the three measurements and write the results file."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--quick", action="store_true", help="short runs")
    args = parser.parse_args()
    results: dict[str, Any] = {"quick": args.quick}
    results["write_throughput"] = write_throughput(count=150 if args.quick else 900, repeats=2 if args.quick else 3)
    directory = Path(tempfile.mkdtemp(prefix="bag_bench_"))
    try:
        results["recording_loss"] = recording_loss(directory, duration_s=3.0 if args.quick else 20.0)
        results["replay_timing"] = replay_timing(directory / "recorded")
    finally:
        shutil.rmtree(directory)
    rmw = os.environ.get("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp (default)")
    results = {"machine": machine_info(rmw=rmw), **results}  # at the end: the steal covers the whole run
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps(results, indent=2) + "\n")
    print(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
