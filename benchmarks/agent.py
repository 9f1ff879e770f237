"""Agent step latency (segmentation + projection + maps + crops + policy) for `lite` and `paper`.

Each (preset, batch) runs in a fresh process so its peak RSS is its own. Also measures this CPU's
float32 matrix-multiply rate and the fraction of it the `paper` step reaches.
Writes benchmarks/results/agent.json.  Usage: python benchmarks/agent.py [--quick]
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).parent))
from machine import machine_info  # noqa: E402

RESULTS = Path(__file__).parent / "results" / "agent.json"
GOALS_MS = {"lite": 10.0, "paper": 300.0}


def matmul_gflops(threads: int, size: int = 2048, repeats: int = 10) -> float:
    """Sustained float32 GEMM rate of this CPU (GFLOP/s)."""
    torch.set_num_threads(threads)
    a, b = torch.randn(size, size), torch.randn(size, size)
    torch.mm(a, b)
    start = time.perf_counter()
    for _ in range(repeats):
        torch.mm(a, b)
    return 2 * size**3 * repeats / (time.perf_counter() - start) / 1e9


def measure_one(preset_name: str, batch: int, repeats: int, threads: int) -> dict[str, float]:
    """Latency and FLOPs of one agent step, in this process."""
    from semantic_exploration.agent import NO_ACTION, MoveReport, build_agent
    from semantic_exploration.config import get_preset
    from semantic_exploration.networks.flops import count_flops
    from semantic_exploration.perception import rgb_to_input

    torch.set_num_threads(threads)
    preset = get_preset(preset_name)
    rss_before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    agent = build_agent(preset)
    cam = preset.camera
    rgb = torch.randint(0, 256, (batch, cam.height, cam.width, 3), dtype=torch.uint8)
    poses = torch.zeros(batch, 3)
    move = MoveReport(
        torch.full((batch,), NO_ACTION), torch.zeros(batch, dtype=torch.bool), torch.zeros(batch, dtype=torch.bool)
    )
    maps = agent.init_maps(batch)
    times = []
    with torch.no_grad():
        for index in range(repeats + 2):
            start = time.perf_counter()
            step = agent(rgb, poses, move, maps)
            if index >= 2:
                times.append(time.perf_counter() - start)
            maps = step.maps
        seg_flops = count_flops(agent.segmenter, rgb_to_input(rgb[:1]))
        policy_flops = count_flops(agent.policy, step.policy_input[:1])
    times.sort()
    return {
        "median_ms": 1000 * times[len(times) // 2],
        "min_ms": 1000 * times[0],
        "ms_per_robot": 1000 * times[len(times) // 2] / batch,
        "peak_rss_mib": (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - rss_before) / 1024,
        "flops_per_robot_step": seg_flops + policy_flops,
        "segmentation_flops": seg_flops,
        "policy_flops": policy_flops,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--threads", type=int, nargs="+", default=[1, 2], help="torch threads to measure")
    parser.add_argument("--one", nargs=2, metavar=("PRESET", "BATCH"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    repeats = 3 if args.quick else 10
    if args.one:
        print(json.dumps(measure_one(args.one[0], int(args.one[1]), repeats, args.threads[0])))
        return
    gemm = matmul_gflops(max(args.threads))
    runs = []
    for preset, batch, threads in ((p, b, t) for p in ("lite", "paper") for b in (1, 16) for t in args.threads):
        output = subprocess.run(
            [sys.executable, __file__, "--one", preset, str(batch), "--threads", str(threads)]
            + (["--quick"] if args.quick else []),
            check=True,
            capture_output=True,
            text=True,
        ).stdout
        result = {"preset": preset, "batch": batch, "threads": threads, **json.loads(output.strip().splitlines()[-1])}
        seconds = result["median_ms"] / 1000
        result["achieved_gflops"] = result["flops_per_robot_step"] * batch / seconds / 1e9
        result["fraction_of_matmul_rate"] = result["achieved_gflops"] / gemm
        if batch == 1:
            result["goal_ms"] = GOALS_MS[preset]
            result["meets_goal"] = result["median_ms"] <= GOALS_MS[preset]
        runs.append(result)
        print(
            f"{preset:5s} batch {batch:2d} threads {threads}: {result['median_ms']:8.1f} ms/step "
            f"({result['ms_per_robot']:.2f} ms/robot), {result['flops_per_robot_step'] / 1e9:.2f} GFLOP/robot, "
            f"{100 * result['fraction_of_matmul_rate']:.0f}% of GEMM, peak +{result['peak_rss_mib']:.0f} MiB"
        )
    payload = {"machine": machine_info(), "matmul_gflops": gemm, "matmul_threads": max(args.threads), "runs": runs}
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps(payload, indent=2) + "\n")
    print(f"matmul: {gemm:.1f} GFLOP/s; wrote {RESULTS}")


if __name__ == "__main__":
    main()
