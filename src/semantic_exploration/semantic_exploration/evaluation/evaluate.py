"""explore-evaluate: the paper's score on held-out test buildings, from starts in rooms and corridors.

Score = free map area that is truly free minus falsely-free area (m^2) after one episode, averaged
over starts; the Random baseline uses the same segmentation network and maps as the policy.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import torch

from semantic_exploration.agent import build_agent
from semantic_exploration.config import get_preset
from semantic_exploration.evaluation.rollout import policy_actions, run_episodes, uniform_random_actions
from semantic_exploration.sim.env import ExplorationVectorEnv
from semantic_exploration.training.checkpoint import CheckpointError

START_KINDS = ("room", "corridor")


def evaluate(
    preset_name: str,
    checkpoint: str | None,
    starts: int,
    batch: int,
    buildings: int,
    seed: int,
    methods: tuple[str, ...] = ("policy", "random"),
    greedy: bool = False,
) -> dict[str, dict[str, dict[str, float]]]:
    """{method: {start kind: {mean, std, n, correct, false}}} over ``starts`` episodes per start kind."""
    preset = get_preset(preset_name)
    agent = build_agent(preset, seed=seed, checkpoint=checkpoint)
    results: dict[str, dict[str, dict[str, float]]] = {}
    for method in methods:
        choose = policy_actions(greedy) if method == "policy" else uniform_random_actions
        results[method] = {}
        for kind in START_KINDS:
            env = ExplorationVectorEnv(preset, num_envs=batch, split="test", start_kind=kind, building_pool=buildings)
            scores, correct, false = [], [], []
            for round_index in range(-(-starts // batch)):
                # Same seeds for every method: each method starts from exactly the same poses.
                episode = run_episodes(agent, env, seed=seed + 1000 * round_index, choose=choose)
                scores.extend(episode.score_m2.tolist())
                correct.extend(episode.correct_m2.tolist())
                false.extend(episode.false_m2.tolist())
            scores, correct, false = scores[:starts], correct[:starts], false[:starts]
            results[method][kind] = {
                "mean_score_m2": float(np.mean(scores)),
                "std_score_m2": float(np.std(scores)),
                "mean_correct_m2": float(np.mean(correct)),
                "mean_false_m2": float(np.mean(false)),
                "episodes": len(scores),
            }
    return results


def format_table(results: dict[str, dict[str, dict[str, float]]]) -> str:
    """The paper's Table 1 layout: mean score per method and start kind."""
    lines = ["| Method | Start in rooms (m^2) | Start in corridors (m^2) |", "|---|---|---|"]
    for method, by_kind in results.items():
        cells = [f"{by_kind[k]['mean_score_m2']:.2f} ± {by_kind[k]['std_score_m2']:.2f}" for k in START_KINDS]
        lines.append(f"| {method} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="explore-evaluate", description=__doc__.split("\n\n")[0])
    parser.add_argument("--preset", default="lite")
    parser.add_argument("--checkpoint", default=None, help="trained checkpoint; omit for the untrained agent")
    parser.add_argument("--starts", type=int, default=100, help="episodes per start kind")
    parser.add_argument("--batch", type=int, default=25, help="robots simulated at once")
    parser.add_argument("--buildings", type=int, default=10, help="test buildings to start in")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--greedy", action="store_true", help="most likely action instead of sampling")
    parser.add_argument("--methods", nargs="+", default=["policy", "random"], choices=["policy", "random"])
    parser.add_argument("--json", type=Path, default=None, help="also write the results here")
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    started = time.perf_counter()
    try:
        results = evaluate(
            args.preset,
            args.checkpoint,
            args.starts,
            args.batch,
            args.buildings,
            args.seed,
            tuple(args.methods),
            args.greedy,
        )
    except CheckpointError as error:
        sys.exit(f"explore-evaluate: {error}")
    print(format_table(results))
    print(f"({args.starts} starts per kind on {args.buildings} test buildings, {time.perf_counter() - started:.0f} s)")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        payload = {"args": {k: str(v) for k, v in vars(args).items()}, "results": results}
        args.json.write_text(json.dumps(payload, indent=2))


if __name__ == "__main__":
    main()
