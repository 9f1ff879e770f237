"""The shipped model through base_node on the continuous simulator against the discrete graph, from the same
starts: how much of the area the discrete graph maps the closed-loop one maps, and the time per action.

For each seed (the start and the policy's sampling seed, on test building 0 as graph.yaml draws it) one
200-step episode of ``explore-launch`` (discrete) and one of ``explore-launch --base continuous``; each reports
its final explored free area (truly free, m^2) and score in sim_node's log, and base_node its wall time per
action. Episodes run one at a time, in DDS domain 101 (the test sessions' conftest picks domains 1 to 100, an
interactive run uses 0), so that no other graph on this machine hears them.

The continuous runs use the base speeds of ``--speeds`` (``fast``: 0.8 m/s and 3 rad/s, so that 20 starts
fit in an hour; ``default``: base_node's defaults, a small indoor base's 0.25 m/s and 1 rad/s).
``--default-speed-starts N`` adds N starts at the default speeds, timed only.

Writes benchmarks/results/base.json. Usage: python benchmarks/base.py [--starts 20] [--quick]
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from semantic_exploration.ros.launch import executable

sys.path.insert(0, str(Path(__file__).parent))
from machine import machine_info  # noqa: E402

RESULTS = Path(__file__).parent / "results" / "base.json"
DOMAIN = 101
GOAL = 0.8
SPEEDS = {
    "fast": {"max_linear_mps": 0.8, "linear_accel_mps2": 2.0, "max_angular_rps": 3.0, "angular_accel_rps2": 8.0},
    "default": {},
}
SIM_DONE = re.compile(
    r"episode (\d+) done: explored ([\d.]+) m\^2, falsely free ([\d.]+) m\^2, score (-?[\d.]+) m\^2, (\d+) collisions"
)
BASE_DONE = re.compile(r"episode \d+ done: (\d+) actions in ([\d.]+) s \(([\d.]+) s per action, moving ([\d.]+) s")


def run_episode(seed: int, continuous: bool, speeds: dict[str, float], steps: int, domain: int) -> dict[str, Any]:
    """One launched episode; what its logs say."""
    command = [executable("explore-launch"), "--episodes", "1", "--timeout", str(20 * steps + 120)]
    command += ["-p", f"seed:={seed}", "-p", f"train.episode_steps:={steps}"]
    if continuous:
        command += ["--base", "continuous"]
        for name, value in speeds.items():
            command += ["-p", f"{name}:={value}"]
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    started = time.perf_counter()
    launched = subprocess.run(command, capture_output=True, text=True, env=env, timeout=20 * steps + 300)
    wall_s = time.perf_counter() - started
    sim = SIM_DONE.search(launched.stdout)
    if launched.returncode != 0 or sim is None:
        tail = launched.stdout[-2000:]
        raise RuntimeError(f"seed {seed} ({'continuous' if continuous else 'discrete'}) failed:\n{tail}")
    result: dict[str, Any] = {
        "seed": seed,
        "explored_m2": float(sim.group(2)),
        "falsely_free_m2": float(sim.group(3)),
        "score_m2": float(sim.group(4)),
        "collisions": int(sim.group(5)),
        "launch_wall_s": round(wall_s, 1),
    }
    base = BASE_DONE.search(launched.stdout)
    if continuous and base is not None:
        result.update(
            actions=int(base.group(1)),
            episode_s=float(base.group(2)),
            time_per_action_s=float(base.group(3)),
            moving_per_action_s=float(base.group(4)),
            refused_or_aborted=launched.stdout.count(" refused: ") + launched.stdout.count(" aborted: "),
        )
    print(f"  seed {seed:2d} {'continuous' if continuous else 'discrete  '}: {result}", flush=True)
    return result


def run_all(seeds: list[int], continuous: bool, speeds: dict[str, float], steps: int) -> list[dict]:
    """One episode per seed; an episode that fails is run once more (the machine is shared) before giving up."""
    results = []
    for seed in seeds:
        try:
            results.append(run_episode(seed, continuous, speeds, steps, DOMAIN))
        except (RuntimeError, subprocess.TimeoutExpired) as error:
            print(f"  seed {seed}: {error}; once more", flush=True)
            results.append(run_episode(seed, continuous, speeds, steps, DOMAIN))
    return results


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--starts", type=int, default=20)
    parser.add_argument("--steps", type=int, default=200, help="actions per episode")
    parser.add_argument("--speeds", choices=sorted(SPEEDS), default="fast")
    parser.add_argument("--default-speed-starts", type=int, default=0)
    parser.add_argument("--quick", action="store_true", help="3 starts of 40 actions")
    parser.add_argument("--out", type=Path, default=RESULTS)
    args = parser.parse_args()
    if args.quick:
        args.starts, args.steps = 3, 40
    seeds = list(range(args.starts))
    started = time.perf_counter()
    print(f"discrete graph, {len(seeds)} starts", flush=True)
    discrete = run_all(seeds, False, {}, args.steps)
    print(f"continuous graph ({args.speeds} speeds), {len(seeds)} starts", flush=True)
    continuous = run_all(seeds, True, SPEEDS[args.speeds], args.steps)
    default_speed = []
    if args.default_speed_starts:
        print(f"continuous graph (default speeds), {args.default_speed_starts} starts", flush=True)
        default_speed = run_all(seeds[: args.default_speed_starts], True, SPEEDS["default"], args.steps)
    ratios = [c["explored_m2"] / d["explored_m2"] for c, d in zip(continuous, discrete, strict=True)]
    ratio = sum(c["explored_m2"] for c in continuous) / sum(d["explored_m2"] for d in discrete)
    times = [c["time_per_action_s"] for c in continuous if "time_per_action_s" in c]

    def mean(values: list[float]) -> float:
        return round(sum(values) / len(values), 3) if values else float("nan")

    result = {
        "benchmark": "base",
        "what": (
            "shipped lite model, test building 0, one 200-step episode per seed: explored free area (truly free, "
            "m^2) of explore-launch --base continuous (base_node closed-loop on sim_node motion:=continuous) "
            "against the discrete graph from the same start and seed"
        ),
        "machine": machine_info(),
        "starts": len(seeds),
        "starts_note": (
            "20 starts as the issue asks"
            if len(seeds) >= 20
            else f"{len(seeds)} starts, fewer than the 20 asked: 20 continuous episodes did not fit this run"
        ),
        "episode_steps": args.steps,
        "continuous_speeds": args.speeds,
        "continuous_base_parameters": SPEEDS[args.speeds] or "base_node defaults",
        "goal_ratio": GOAL,
        "ratio": round(ratio, 3),
        "ratio_note": "mean explored free area of the continuous graph over that of the discrete graph, same starts",
        "ratio_of_mean_explored": round(ratio, 3),
        "mean_of_per_start_ratios": mean(ratios),
        "per_start_ratio": [round(r, 3) for r in ratios],
        "starts_at_or_above_goal": sum(r >= GOAL for r in ratios),
        "met": ratio >= GOAL,
        "mean_explored_m2": {
            "discrete": mean([d["explored_m2"] for d in discrete]),
            "continuous": mean([c["explored_m2"] for c in continuous]),
        },  # fmt: skip
        "mean_score_m2": {
            "discrete": mean([d["score_m2"] for d in discrete]),
            "continuous": mean([c["score_m2"] for c in continuous]),
        },  # fmt: skip
        "mean_time_per_action_s": mean(times),
        "mean_moving_per_action_s": mean([c["moving_per_action_s"] for c in continuous if "moving_per_action_s" in c]),
        "time_per_action_note": (
            "wall time from an episode's first frame to its last over its actions (moving, settling, waiting for "
            "the next camera image, segmentation, mapping, policy), measured by base_node"
        ),
        "default_speeds": default_speed,
        "default_speeds_mean_time_per_action_s": mean([c["time_per_action_s"] for c in default_speed]),
        "discrete": discrete,
        "continuous": continuous,
        "wall_s": round(time.perf_counter() - started, 1),
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps({k: result[k] for k in ("ratio_of_mean_explored", "mean_time_per_action_s", "met")}))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    sys.exit(main())
