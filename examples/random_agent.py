"""The Gymnasium env with no RL library: one episode of a random agent, then policies scored on held-out starts.

Plays one 200-step episode of uniform-random actions through ``gymnasium.make`` and prints its return and
reward terms, then scores the random policy (and, with ``--policy shipped``, the project's shipped policy
acting on the same ``maps`` observations) with ``score_policy`` on the test buildings, from the starts that
``explore-evaluate`` uses::

    .venv/bin/python examples/random_agent.py                       # random, 10 starts per kind
    .venv/bin/python examples/random_agent.py --policy shipped --starts 25
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import gymnasium
import numpy as np
import torch

import semantic_exploration  # noqa: F401  (registers SemanticExploration-v0)
from semantic_exploration.agent import build_agent, select_actions
from semantic_exploration.checkpoint import shipped_checkpoint
from semantic_exploration.config import get_preset
from semantic_exploration.gym.scoring import score_policy


def random_policy(batch: int, seed: int) -> Callable[[object], np.ndarray]:
    """Uniform actions for a batch of ``batch`` robots, whatever the observation."""
    rng = np.random.default_rng(seed)
    return lambda obs: rng.integers(0, 6, size=batch)


def shipped_policy(seed: int) -> Callable[[np.ndarray], np.ndarray]:
    """The project's trained actor-critic on the ``maps`` crops, sampling its actions."""
    agent = build_agent(get_preset("lite"), checkpoint=str(shipped_checkpoint("lite")))
    generator = torch.Generator().manual_seed(seed)

    @torch.no_grad()
    def act(obs: np.ndarray) -> np.ndarray:
        logits, _ = agent.act(torch.from_numpy(obs))
        return select_actions(logits, generator).numpy()

    return act


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--level", choices=["maps", "sensors"], default="maps")
    parser.add_argument("--policy", choices=["random", "shipped"], default="random",
                        help="what score_policy scores ('shipped' needs --level maps)")
    parser.add_argument("--starts", type=int, default=10, help="held-out starts per start kind")
    parser.add_argument("--batch", type=int, default=10, help="robots simulated at once while scoring")
    parser.add_argument("--buildings", type=int, default=10, help="test buildings to start in")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--threads", type=int, default=1, help="torch threads")
    args = parser.parse_args()
    if args.policy == "shipped" and args.level != "maps":
        parser.error("--policy shipped acts on the maps level's crops: use --level maps")
    torch.set_num_threads(args.threads)

    env = gymnasium.make("SemanticExploration-v0", preset="lite", level=args.level, split="train")
    env.action_space.seed(args.seed)
    obs, info = env.reset(seed=args.seed)
    started, episode_return, steps = time.perf_counter(), 0.0, 0
    terms = dict.fromkeys(("newly_free_cells", "false_free_pixels", "collisions"), 0.0)
    terminated = truncated = False
    while not (terminated or truncated):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        episode_return += float(reward)
        steps += 1
        for name in terms:
            terms[name] += info["reward_terms"][name]
    elapsed = time.perf_counter() - started
    print(f"one {args.level} episode from a {info['start_kind']} start: {steps} steps in {elapsed:.1f} s, "
          f"return {episode_return:+.2f} ({', '.join(f'{k} {v:.0f}' for k, v in terms.items())}), "
          f"score {info['score_m2']:.2f} m^2")
    env.close()

    policy = shipped_policy(args.seed) if args.policy == "shipped" else random_policy(args.batch, args.seed)
    started = time.perf_counter()
    scores = score_policy(policy, level=args.level, starts=args.starts, batch=args.batch,
                          buildings=args.buildings, seed=args.seed)
    print(f"{args.policy} policy on {args.starts} held-out starts per kind ({time.perf_counter() - started:.0f} s):")
    for kind, result in scores.items():
        summary = result.summary()
        print(f"  {kind:8s} {summary['mean_score_m2']:6.2f} ± {summary['std_score_m2']:5.2f} m^2")


if __name__ == "__main__":
    main()
