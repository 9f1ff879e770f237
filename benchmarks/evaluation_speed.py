"""Speed of the evaluation suite: frontier planning per robot-step, and the whole suite at its defaults.

Frontier planning is timed around ``FrontierExplorer.act`` (sensing the boundary, frontier search, lattice
planning) during real ``frontier-gt`` and ``frontier`` episodes, in wall time and in process CPU time (robust to
other load on a shared machine). The whole suite's figure is read from the JSON of the last ``make eval``
(``out/eval/evaluation.json`` or ``--suite-json``): its wall time, processes and the CPU per robot-step per
method. Writes ``benchmarks/results/evaluation_speed.json``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import cv2
import torch

from semantic_exploration.agent import build_agent
from semantic_exploration.baselines.frontier import FrontierExplorer
from semantic_exploration.checkpoint import shipped_checkpoint
from semantic_exploration.config import get_preset
from semantic_exploration.evaluation.methods import METHODS
from semantic_exploration.evaluation.rollout import run_method_episodes
from semantic_exploration.sim.env import ExplorationVectorEnv

sys.path.insert(0, str(Path(__file__).parent))
from machine import machine_info  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results" / "evaluation_speed.json"
GOALS = {"frontier_planning_ms_per_robot_step": 2.0, "suite_minutes": 30.0}


def time_frontier(method: str, kind: str, robots: int, steps: int) -> dict[str, float]:
    """Wall and CPU milliseconds of FrontierExplorer.act per robot-step over one batch of episodes."""
    preset = get_preset("lite")
    agent = build_agent(preset, checkpoint=str(shipped_checkpoint("lite")))
    env = ExplorationVectorEnv(preset, num_envs=robots, split="test", start_kind=kind, building_pool=10,
                               episode_steps=steps)
    totals = {"wall": 0.0, "cpu": 0.0, "robot_steps": 0}
    original = FrontierExplorer.act

    def timed(self: FrontierExplorer, *args: object) -> object:
        wall, cpu = time.perf_counter(), time.process_time()
        result = original(self, *args)  # type: ignore[arg-type]
        totals["wall"] += time.perf_counter() - wall
        totals["cpu"] += time.process_time() - cpu
        totals["robot_steps"] += self.batch
        return result

    FrontierExplorer.act = timed  # type: ignore[method-assign]
    try:
        run_method_episodes(agent, env, METHODS[method], seed=0)
    finally:
        FrontierExplorer.act = original  # type: ignore[method-assign]
    n = totals["robot_steps"]
    return {"wall_ms": 1000 * totals["wall"] / n, "cpu_ms": 1000 * totals["cpu"] / n, "robot_steps": n}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="fewer robots and steps")
    parser.add_argument("--suite-json", type=Path, default=Path("out/eval/evaluation.json"))
    parser.add_argument("--out", type=Path, default=RESULTS)
    args = parser.parse_args()
    torch.set_num_threads(1)
    cv2.setNumThreads(1)  # as explore-evaluate's workers run (one thread each)
    robots, steps = (4, 50) if args.quick else (10, 200)
    planning = {f"{method}/{kind}": time_frontier(method, kind, robots, steps)
                for method in ("frontier-gt", "frontier") for kind in ("room", "corridor")}
    worst_cpu = max(v["cpu_ms"] for v in planning.values())
    report: dict[str, object] = {
        "machine": machine_info(),
        "goals": GOALS,
        "frontier_planning": planning,
        "frontier_planning_cpu_ms_per_robot_step_max": worst_cpu,
        "frontier_planning_goal_met": worst_cpu <= GOALS["frontier_planning_ms_per_robot_step"],
    }
    if args.suite_json.is_file():
        suite = json.loads(args.suite_json.read_text())
        minutes = suite["timing"]["wall_s"] / 60
        report["suite"] = {
            "json": str(args.suite_json), "command": suite["provenance"]["command"],
            "machine": suite["provenance"]["machine"], "date": suite["provenance"]["date"],
            "minutes": minutes, "workers": suite["timing"]["workers"],
            "cpu_ms_per_robot_step": suite["timing"]["cpu_ms_per_robot_step"],
            "goal_met": minutes <= GOALS["suite_minutes"],
        }
    else:
        print(f"evaluation_speed: no suite JSON at {args.suite_json}; run make eval first", file=sys.stderr)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=2))
    print(json.dumps({k: v for k, v in report.items() if k != "machine"}, indent=2))


if __name__ == "__main__":
    main()
