"""Stable-Baselines3 PPO on the ``maps`` level for a few minutes, then scored on held-out starts against Random.

An off-the-shelf agent on the project's perception: SB3's ``CnnPolicy`` (NatureCNN) learns on the two
egocentric AEM crops that the env builds with the project's segmenter, floor projection and AEM/BEM, from the
project's reward. Afterwards it and a uniform-random policy are scored by ``score_policy`` on the test
buildings, from the starts ``explore-evaluate`` uses. Stable-Baselines3 is optional, not a dependency of this
project::

    .venv/bin/pip install 'stable-baselines3>=2.7'
    .venv/bin/python examples/sb3_ppo_maps.py --minutes 5
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np
import torch

try:
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.env_util import make_vec_env
except ImportError:
    sys.exit(
        "examples/sb3_ppo_maps.py needs Stable-Baselines3, which this project does not install: "
        "run .venv/bin/pip install 'stable-baselines3>=2.7' and try again"
    )

import semantic_exploration  # noqa: F401  (registers SemanticExploration-v0)
from semantic_exploration.gym import ENV_ID
from semantic_exploration.gym.scoring import score_policy


class StopAfter(BaseCallback):
    """Ends training once ``seconds`` of wall-clock time have passed."""

    def __init__(self, seconds: float) -> None:
        super().__init__()
        self.deadline = time.perf_counter() + seconds

    def _on_step(self) -> bool:
        return time.perf_counter() < self.deadline


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--minutes", type=float, default=5.0, help="training time")
    parser.add_argument("--envs", type=int, default=8, help="environments PPO collects from")
    parser.add_argument("--starts", type=int, default=20, help="held-out starts per start kind for the score")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--threads", type=int, default=1, help="torch threads (each env steps one robot)")
    parser.add_argument("--save", default="", help="write the trained model here (.zip)")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)

    env = make_vec_env(
        ENV_ID, n_envs=args.envs, seed=args.seed,
        env_kwargs={"preset": "lite", "level": "maps", "split": "train", "building_pool": 8},
    )
    # The crops are already in [-1, 1] (AEM codes / 127): no division by 255.
    model = PPO(
        "CnnPolicy", env, n_steps=128, batch_size=256, n_epochs=4, learning_rate=3e-4, gamma=0.99, ent_coef=0.01,
        policy_kwargs={"normalize_images": False}, seed=args.seed, device="cpu", verbose=1,
    )
    started = time.perf_counter()
    model.learn(total_timesteps=10**9, callback=StopAfter(60 * args.minutes))
    print(f"PPO: {model.num_timesteps} env steps in {time.perf_counter() - started:.0f} s")
    if args.save:
        model.save(args.save)
    env.close()

    rng = np.random.default_rng(args.seed)
    batch = min(args.starts, 10)
    policies = {
        "SB3 PPO (CnnPolicy on the crops)": lambda obs: model.predict(obs, deterministic=False)[0],
        "Random": lambda obs: rng.integers(0, 6, size=batch),
    }
    print(f"score on {args.starts} held-out starts per kind (m^2, mean ± std):")
    for name, policy in policies.items():
        scores = score_policy(policy, level="maps", starts=args.starts, batch=batch, seed=args.seed)
        cells = [f"{s.summary()['mean_score_m2']:.2f} ± {s.summary()['std_score_m2']:.2f}" for s in scores.values()]
        print(f"  {name}: rooms {cells[0]}, corridors {cells[1]}")


if __name__ == "__main__":
    main()
