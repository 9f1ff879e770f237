"""ROS graph throughput against the in-process loop, and the per-hop latency of a camera image.

1. The four nodes (one process each, lock-step over DDS) run one episode of the `lite` preset on the
   default test building; steps/s comes from the arrival times of /exploration/status. The in-process
   loop (evaluation.rollout, batch 1, same preset, building, seed and checkpoint) runs the same episode.
2. A 257x257 rgb8 Image goes from one process to another N times; latency = receive time - send stamp.
Writes benchmarks/results/graph.json.  Usage: python benchmarks/graph.py [--quick]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from machine import machine_info  # noqa: E402

RESULTS = Path(__file__).parent / "results" / "graph.json"
HOP_TOPIC = "/bench/image"


def graph_steps_per_s(steps: int, seed: int) -> dict[str, float]:
    """Launch the graph for one episode of ``steps`` steps; time its status messages."""
    import rclpy
    from exploration_msgs.msg import ExplorationStatus

    from semantic_exploration.ros import qos

    rclpy.init()
    node = rclpy.create_node("graph_benchmark")
    arrivals: list[float] = []
    node.create_subscription(
        ExplorationStatus, "/exploration/status", lambda _: arrivals.append(time.perf_counter()), qos.LOCKSTEP
    )
    launcher = subprocess.Popen(
        [str(Path(sys.executable).parent / "explore-launch"), "--episodes", "1", "--timeout", "900",
         "-p", f"seed:={seed}", "-p", f"train.episode_steps:={steps}"],
        stdout=subprocess.DEVNULL,
    )  # fmt: skip
    while launcher.poll() is None:
        rclpy.spin_once(node, timeout_sec=0.05)
    node.destroy_node()
    rclpy.try_shutdown()
    if launcher.returncode != 0 or len(arrivals) < steps:
        raise SystemExit(f"graph run failed (exit {launcher.returncode}, {len(arrivals)} statuses)")
    elapsed = arrivals[-1] - arrivals[0]
    return {"steps": steps, "seconds": elapsed, "steps_per_s": steps / elapsed}


def in_process_steps_per_s(steps: int, seed: int) -> dict[str, float]:
    """The same episode in one process, batch 1, one thread per node's worth of work."""
    import torch

    from semantic_exploration.agent import build_agent
    from semantic_exploration.config import get_preset, with_overrides
    from semantic_exploration.evaluation.rollout import policy_actions, run_episodes
    from semantic_exploration.sim.env import ExplorationVectorEnv

    torch.set_num_threads(1)  # as each node process does
    preset = with_overrides(get_preset("lite"), {"train.episode_steps": steps})
    agent = build_agent(preset, seed=seed)
    env = ExplorationVectorEnv(preset, num_envs=1, split="test", building_pool=1)
    start = time.perf_counter()
    run_episodes(agent, env, seed=seed, choose=policy_actions(), generator=torch.Generator().manual_seed(seed))
    elapsed = time.perf_counter() - start
    return {"steps": steps, "seconds": elapsed, "steps_per_s": steps / elapsed}


def hop_peer(count: int) -> None:
    """The publishing side of the hop benchmark (runs in its own process)."""
    import rclpy
    from sensor_msgs.msg import Image

    from semantic_exploration.ros import convert, qos

    rclpy.init()
    node = rclpy.create_node("hop_publisher")
    publisher = node.create_publisher(Image, HOP_TOPIC, qos.LOCKSTEP)
    while publisher.get_subscription_count() == 0:
        rclpy.spin_once(node, timeout_sec=0.05)
    time.sleep(0.5)
    rgb = np.random.default_rng(0).integers(0, 256, (257, 257, 3), dtype=np.uint8)
    for _ in range(count):
        msg = convert.image_msg(rgb, "rgb8", convert.header(convert.stamp_of_ns(time.time_ns()), "camera"))
        publisher.publish(msg)
        time.sleep(0.02)
    time.sleep(0.5)
    node.destroy_node()
    rclpy.try_shutdown()


def hop_latency_ms(count: int) -> dict[str, float]:
    """Receive-time minus send-stamp of 257x257 rgb8 images from another process."""
    import rclpy
    from sensor_msgs.msg import Image

    from semantic_exploration.ros import convert, qos

    rclpy.init()
    node = rclpy.create_node("hop_subscriber")
    latencies: list[float] = []
    node.create_subscription(
        Image,
        HOP_TOPIC,
        lambda m: latencies.append((time.time_ns() - convert.stamp_ns(m.header.stamp)) / 1e6),
        qos.LOCKSTEP,
    )
    peer = subprocess.Popen([sys.executable, __file__, "--hop-peer", str(count)])
    deadline = time.monotonic() + 60 + count * 0.05
    while len(latencies) < count and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)
    peer.wait(10)
    node.destroy_node()
    rclpy.try_shutdown()
    values = np.sort(np.array(latencies))
    return {"messages": int(len(values)), "sent": count, "median_ms": float(np.median(values)),
            "p99_ms": float(np.percentile(values, 99)), "min_ms": float(values[0])}  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--hop-peer", type=int, default=0, help=argparse.SUPPRESS)
    args = parser.parse_args()
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    if args.hop_peer:
        hop_peer(args.hop_peer)
        return
    steps, seed = (50 if args.quick else 200), 0
    graph = graph_steps_per_s(steps, seed)
    in_process = in_process_steps_per_s(steps, seed)
    hop = hop_latency_ms(100 if args.quick else 500)
    payload = {
        "machine": machine_info(),
        "preset": "lite",
        "graph": graph,
        "in_process": in_process,
        "ratio": graph["steps_per_s"] / in_process["steps_per_s"],
        "ratio_goal": 0.9,
        "hop_257x257_rgb8": hop,
    }
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps(payload, indent=2) + "\n")
    print(
        f"graph {graph['steps_per_s']:.1f} steps/s, in-process {in_process['steps_per_s']:.1f} steps/s, "
        f"ratio {payload['ratio']:.2f}; image hop median {hop['median_ms']:.2f} ms, p99 {hop['p99_ms']:.2f} ms"
    )
    print(f"wrote {RESULTS}")


if __name__ == "__main__":
    with tempfile.TemporaryDirectory():
        main()
