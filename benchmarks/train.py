"""End-to-end A2C training throughput (env steps/s) and where the time goes, for `lite` and candidate variants.

Each configuration trains for a few updates through the real ``training.a2c.train`` loop with validation
off; its section timers (``time.perf_counter`` around each stage, device-synchronised on CUDA) split
every update into:

* ``render``: ``env.step``/``env.reset``: collision check, odometry and the ray-marched RGB/labels;
* ``segmentation``: segmenter forward;
* ``projection_maps``: floor projection, AEM/BEM update, egocentric crops, policy-input quantisation;
* ``policy``: actor-critic forward and action sampling;
* ``loss``: rewards, cross-entropy, n-step returns and the loss;
* ``backward``: one backward through the whole rollout (all stages above at once);
* ``optimizer``: gradient all-reduce (multi-process only), clipping and the Adam step;
* ``other``: the rest of the update (logging, bookkeeping).

``projection_maps`` is further split by timing its parts (projection, map reset, map update, crops) on
their own. The first update (allocations, first reset) is excluded from the steady-state numbers. For the ``lite``
run, a torch.profiler pass over one more update attributes the backward to autograd nodes. The variants
are preset overrides the report recommends or rejects; config.py is not changed here.
Writes benchmarks/results/train.json.  Usage: python benchmarks/train.py [--quick] [--threads N]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import torch
from torch.profiler import ProfilerActivity, profile

sys.path.insert(0, str(Path(__file__).parent))
from machine import machine_info  # noqa: E402

from semantic_exploration.cli import preset_with_overrides  # noqa: E402
from semantic_exploration.hardware import resolve_precision  # noqa: E402
from semantic_exploration.training.a2c import Args, train  # noqa: E402
from semantic_exploration.training.metrics import read_jsonl  # noqa: E402

RESULTS = Path(__file__).parent / "results" / "train.json"
GOAL_STEPS_PER_S = 500.0
VARIANTS: dict[str, list[str]] = {
    "lite": [],
    "lite, float32 convolutions": ["train.precision=float32"],
    "lite, bfloat16 convolutions": ["train.precision=bfloat16"],
}
"""Configurations measured: name -> preset overrides."""
METHODS = ("projecting-features", "cnn-projection")
"""The ablations that cost more per env step than ours (measured with ours' preset, best thread count): what
decides how many env steps ours' training hour gives them."""


def measure(
    name: str, overrides: list[str], updates: int, threads: int, num_envs: int, processes: int = 1,
    method: str = "ours",
) -> dict[str, object]:
    """Steady-state steps/s and seconds per env step of each section, for ``updates`` updates (+1 warm-up).

    ``processes`` > 1 trains with that many DDP ranks (torchrun, gloo) of ``num_envs / processes`` robots
    each, so the update still spans ``num_envs`` robots; sections are rank 0's."""
    steps_per_update = 20 * num_envs
    with tempfile.TemporaryDirectory() as run_dir:
        args = Args(method=method, override=overrides, total_steps=(updates + 1) * steps_per_update,
                    num_envs=num_envs // processes, building_pool=2, run_dir=run_dir, eval_envs=0, threads=threads,
                    progress=False)
        started = time.perf_counter()
        if processes == 1:
            train(args)
        else:
            flags = [f"--{field.replace('_', '-')}={getattr(args, field)}" for field in
                     ("total_steps", "num_envs", "building_pool", "run_dir", "eval_envs", "threads")]
            torchrun = [str(Path(sys.executable).parent / "torchrun"), "--standalone", f"--nproc_per_node={processes}"]
            subprocess.run([*torchrun, "-m", "semantic_exploration.training.a2c", "--preset=lite", *flags,
                            "--no-progress"], check=True, capture_output=True)
        wall = time.perf_counter() - started
        records = [r for r in read_jsonl(Path(run_dir) / "train.jsonl") if r["kind"] == "update"][1:]
    steps = steps_per_update * len(records)
    seconds = sum(steps_per_update / r["steps_per_s"] for r in records)
    sections: dict[str, float] = {}
    for record in records:
        for section, value in record["seconds"].items():
            sections[section] = sections.get(section, 0.0) + value
    sections["other"] = max(seconds - sum(sections.values()), 0.0)
    precision = resolve_precision(preset_with_overrides("lite", overrides).train.precision)
    return {
        "name": name,
        "method": method,
        "precision": precision,
        "overrides": overrides,
        "num_envs": num_envs,
        "threads": threads,
        "processes": processes,
        "measured_updates": len(records),
        "steps_per_s": steps / seconds,
        "steps_per_s_median_update": statistics.median(r["steps_per_s"] for r in records),
        "ms_per_env_step": {k: round(1000 * v / steps, 3) for k, v in sorted(sections.items(), key=lambda kv: -kv[1])},
        "fraction": {k: round(v / seconds, 3) for k, v in sorted(sections.items(), key=lambda kv: -kv[1])},
        "wall_s_including_setup": wall,
    }


def backward_profile(threads: int, num_envs: int) -> dict[str, float]:
    """Seconds of the top autograd nodes in the backward of one lite update (after one warm-up update)."""
    with tempfile.TemporaryDirectory() as run_dir, profile(activities=[ProfilerActivity.CPU]) as prof:
        train(Args(total_steps=2 * 20 * num_envs, num_envs=num_envs, building_pool=2, run_dir=run_dir,
                   eval_envs=0, threads=threads, progress=False))
    nodes = [e for e in prof.key_averages() if e.key.startswith("autograd::engine::evaluate_function:")]
    nodes.sort(key=lambda e: -e.cpu_time_total)
    return {e.key.split(": ", 1)[1]: round(e.cpu_time_total / 1e6, 3) for e in nodes[:10]}


def mapping_breakdown(threads: int, num_envs: int, repeats: int = 5) -> dict[str, float]:
    """ms per env step of each part of the ``projection_maps`` stage for lite, as ``ExplorationAgent.map_step``
    runs them in training (maps updated in place without autograd, the gradient through this frame's window
    crops), forward and, for the differentiable parts, forward + backward."""
    from semantic_exploration.agent import MoveReport, build_agent
    from semantic_exploration.config import LITE
    from semantic_exploration.mapping.crops import egocentric_crops, window_crop_gradient
    from semantic_exploration.mapping.maps import update_maps
    from semantic_exploration.mapping.occupancy import policy_input
    from semantic_exploration.mapping.projection import ProjectedFrame

    torch.set_num_threads(threads)
    agent = build_agent(LITE)
    confidence = torch.rand(num_envs, LITE.camera.height, LITE.camera.width, requires_grad=True)
    poses = torch.zeros(num_envs, 3)
    poses[:, 0] = torch.arange(num_envs) * LITE.robot.step_m
    poses[:, 2] = (torch.arange(num_envs) % 4) * LITE.robot.turn_rad
    no = torch.zeros(num_envs, dtype=torch.bool)
    move = MoveReport(torch.zeros(num_envs, dtype=torch.long), no, no)
    maps = agent.init_maps(num_envs)
    projected = agent.projector.project(confidence.detach(), poses)
    # A leaf of its own, so that the window crops' backward can run again and again.
    frame = ProjectedFrame(projected.confidence.requires_grad_(), projected.observed, projected.row0, projected.col0)

    def update() -> None:
        with torch.no_grad():
            update_maps(maps, frame.detached(), poses, no, no, poses, LITE.robot, LITE.map, in_place=True)

    def window_crop_path() -> torch.Tensor:
        evidence = frame.evidence(LITE.map.size_cells)
        return window_crop_gradient(evidence, poses, LITE.map, origin=(frame.row0, frame.col0))

    with torch.no_grad():
        crops = egocentric_crops(maps.aem, poses, LITE.map)

    def aem_crops() -> None:
        with torch.no_grad():
            egocentric_crops(maps.aem, poses, LITE.map)

    parts = {
        "project": (lambda: agent.projector.project(confidence, poses).confidence, True),
        "update_maps (in place)": (update, False),
        "egocentric_crops of the AEM": (aem_crops, False),
        "window crop gradient (the policy input's path to the frame)": (window_crop_path, True),
        "policy_input": (lambda: policy_input(crops, LITE.map.aem_saturation), False),
        "map_step (all of the stage)": (lambda: agent.map_step(maps, confidence, poses, move)[2], True),
    }
    result = {}
    for name, (part, differentiable) in parts.items():
        runs = [("forward", part)]
        if differentiable:
            runs.append(("forward+backward", lambda p=part: p().sum().backward()))
        for label, run in runs:
            run()
            started = time.perf_counter()
            for _ in range(repeats):
                run()
            result[f"{name} {label}"] = round(1000 * (time.perf_counter() - started) / repeats / num_envs, 3)
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="lite only, 2 measured updates, no profile")
    parser.add_argument("--threads", type=int, nargs="+", default=[1, 2], help="torch threads to measure lite with")
    parser.add_argument("--num-envs", type=int, default=32, help="robots per update")
    parser.add_argument("--updates", type=int, default=3, help="measured updates per configuration")
    args = parser.parse_args()
    updates = 2 if args.quick else args.updates
    load_before = os.getloadavg()
    runs = [measure("lite", [], updates, threads, args.num_envs) for threads in args.threads]
    best_threads = max(runs, key=lambda r: r["steps_per_s"])["threads"]
    if not args.quick:
        runs += [measure(name, overrides, updates, best_threads, args.num_envs)
                 for name, overrides in VARIANTS.items() if overrides]
        # Both cores as two DDP processes of one thread each: no intra-op thread hand-offs.
        runs.append(measure("lite, 2 DDP processes x 1 thread", [], updates, 1, args.num_envs, processes=2))
        runs += [measure(f"lite, --method {method}", [], updates, best_threads, args.num_envs, method=method)
                 for method in METHODS]
    result: dict[str, object] = {
        "benchmark": "train",
        "machine": machine_info(),
        "goal_steps_per_s": GOAL_STEPS_PER_S,
        "quick": args.quick,
        # Other processes share these cores; a high load average explains slow multi-threaded runs.
        "load_average_before": load_before,
        "runs": runs,
    }
    if not args.quick:
        result["lite_projection_maps_ms_per_env_step"] = mapping_breakdown(best_threads, args.num_envs)
        result["lite_backward_top_nodes_s"] = backward_profile(best_threads, args.num_envs)
    result["load_average_after"] = os.getloadavg()
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps(result, indent=2) + "\n")
    for run in runs:
        print(f"{run['name']:<34} threads {run['threads']}: {run['steps_per_s']:7.1f} steps/s  "
              f"ms/env-step {run['ms_per_env_step']}")
    print(f"wrote {RESULTS}")


if __name__ == "__main__":
    torch.set_num_threads(1)
    main()
