"""Benchmark of the simulator's renderer: frames/s of RGB + labels + depth and peak memory.

Runs 128x128 and 257x257 views at batch 1 and 64 on robots at random start poses of test buildings and
writes ``benchmarks/results/render.json``. Memory is the growth of the process's max resident set size
(``resource.getrusage(...).ru_maxrss``, a high-water mark, so configurations run from small to large)
and, on CUDA, ``torch.cuda.max_memory_allocated``. Besides wall-clock frames/s it reports frames per
second of process CPU time, which other programs loading a shared machine disturb far less.
``--quick`` times fewer repetitions.

    python benchmarks/render.py [--quick] [--device cpu] [--threads 1 2] [--compile] [--backends auto torch]

``auto`` is the fused C kernel where it builds (rows say ``native``), ``torch`` the torch-ops path.
"""

from __future__ import annotations

import argparse
import itertools
import json
import resource
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import torch

from semantic_exploration.config import CameraConfig
from semantic_exploration.sim.building import generate_building, split_seed
from semantic_exploration.sim.render import BACKENDS, Renderer

sys.path.insert(0, str(Path(__file__).parent))
from machine import machine_info  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results" / "render.json"


def start_poses(buildings: list, count: int, rng: np.random.Generator) -> tuple[torch.Tensor, torch.Tensor]:
    """Random start poses (any kind, yaw uniform) spread over the buildings."""
    index, poses = [], []
    for i in range(count):
        b = i % len(buildings)
        cells = buildings[b].start_cells("any", 0.18)
        x, y = buildings[b].cell_centre(cells[rng.integers(len(cells))])
        index.append(b)
        poses.append([x, y, rng.uniform(-np.pi, np.pi)])
    return torch.tensor(index), torch.tensor(poses, dtype=torch.float32)


def time_config(
    renderer: Renderer, buildings: list, batch: int, repeats: int, rng: np.random.Generator, device: torch.device
) -> dict:
    """Median and best frames/s over ``repeats`` renders of fresh random poses."""
    generator = torch.Generator(device=device).manual_seed(0)
    rss_before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    if device.type == "cuda":
        torch.cuda.reset_peak_memory_stats(device)
    times: list[float] = []
    cpu_times: list[float] = []
    # Poses are drawn before the clock starts: numpy's pose sampling between renders would be timed as
    # cache misses and as OpenBLAS worker threads still spinning on the second core.
    inputs = [start_poses(buildings, batch, rng) for _ in range(repeats + 1)]
    for i, (index, poses) in enumerate(inputs):
        if device.type == "cuda":
            torch.cuda.synchronize(device)
        start, cpu_start = time.perf_counter(), time.process_time()
        out = renderer.render(index, poses, generator)
        if device.type == "cuda":
            torch.cuda.synchronize(device)
        if i > 0:  # the first render warms up allocators and thread pools
            times.append(time.perf_counter() - start)
            cpu_times.append(time.process_time() - cpu_start)
        del out
    result = {
        "batch": batch,
        "repeats": repeats,
        "fps_median": batch / statistics.median(times),
        "fps_best": batch / min(times),
        "ms_per_batch_median": 1e3 * statistics.median(times),
        # Frames per second of process CPU time (all threads): robust to other load on the machine.
        "frames_per_cpu_s": batch / statistics.median(cpu_times),
        "max_rss_growth_mib": (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - rss_before) / 1024.0,
    }
    if device.type == "cuda":
        result["cuda_max_allocated_mib"] = torch.cuda.max_memory_allocated(device) / 2**20
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repetitions")
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--threads", type=int, nargs="+", default=[2], help="torch CPU thread counts to run")
    parser.add_argument("--compile", action="store_true", help="torch.compile the renderer's kernels")
    parser.add_argument(
        "--backends", nargs="+", default=["auto", "torch"], choices=BACKENDS, help="renderer backends to time"
    )
    parser.add_argument("--out", type=Path, default=RESULTS)
    args = parser.parse_args()
    device = torch.device(args.device)
    rng = np.random.default_rng(0)
    buildings = [generate_building(split_seed("test", i)) for i in range(4)]
    configs = []
    for threads in args.threads:
        torch.set_num_threads(threads)
        for backend, size in itertools.product(args.backends, (128, 257)):
            camera = CameraConfig(width=size, height=size)
            renderer = Renderer(buildings, camera, device, compile_kernels=args.compile, backend=backend)
            used = "native" if renderer._kernel is not None else "torch"
            if backend == "auto" and used == "torch" and "torch" in args.backends:
                continue  # the kernel is unavailable here: the torch rows say it all
            for batch in (1, 64):
                repeats = (5 if batch > 1 else 20) if args.quick else (20 if batch > 1 else 100)
                timing = time_config(renderer, buildings, batch, repeats, rng, device)
                result = {"backend": used, "threads": threads, "width": size, "height": size, **timing}
                configs.append(result)
                print(
                    f"{used:6s} {threads} threads {size}x{size} batch {batch:3d}: {result['fps_median']:8.1f} frames/s "
                    f"(median), {result['fps_best']:8.1f} best, {result['frames_per_cpu_s']:8.1f} per CPU-s, "
                    f"RSS +{result['max_rss_growth_mib']:.0f} MiB"
                )
    report = {
        "benchmark": "sim.render: RGB + labels + depth, level camera, hfov 90, max depth 20 m",
        "machine": machine_info(threads=args.threads, device=str(device), compiled=args.compile),
        "memory_note": "max_rss_growth_mib: growth of getrusage ru_maxrss (process high-water mark) during a config",
        "quick": args.quick,
        "results": configs,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=2))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
