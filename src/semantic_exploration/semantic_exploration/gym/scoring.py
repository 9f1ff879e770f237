"""The paper's score of any policy, given as a callable, on the evaluation's held-out starts.

``score_policy(policy, ...)`` runs the Gymnasium vector env on the test buildings from starts in rooms and in
corridors, built and seeded exactly as ``explore-evaluate`` builds and seeds its episodes (``batch`` robots per
round, round r reset with ``seed + 1000 r``, the same ``buildings``), so every policy starts from the same
poses as the project's agent and the Random baseline there. The score of an episode is that of the map the
project's perception built along the policy's path (BEM less the bumped cells after the last frame, against
the ground truth): free area that is truly free minus falsely-free area, m^2.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode

from semantic_exploration.checkpoint import SHIPPED
from semantic_exploration.config import Preset
from semantic_exploration.gym.envs import Observation, SemanticExplorationVectorEnv

START_KINDS = ("room", "corridor")
"""The evaluation's start kinds (the paper's Table 1 columns)."""

ROUND_SEED_STRIDE = 1000
"""Round r of the evaluation resets its env with ``seed + ROUND_SEED_STRIDE * r``."""

Policy = Callable[[Observation], Any]
"""A batch of observations of the vector env (the level's space, batched over the robots) -> [B] actions."""


@dataclass
class PolicyScores:
    """One start kind's episodes."""

    start_kind: str
    score_m2: np.ndarray
    """[E] the paper's score per episode: correct minus falsely-free area."""
    correct_m2: np.ndarray
    """[E] free map area that is truly free."""
    false_m2: np.ndarray
    """[E] free map area that is not."""
    building_seed: np.ndarray
    """[E] the test building of each episode."""
    start_pose: np.ndarray
    """[E, 3] world start poses."""

    def summary(self) -> dict[str, float]:
        """Mean and spread in the layout of ``explore-evaluate``'s results per start kind."""
        return {
            "mean_score_m2": float(np.mean(self.score_m2)),
            "std_score_m2": float(np.std(self.score_m2)),
            "mean_correct_m2": float(np.mean(self.correct_m2)),
            "mean_false_m2": float(np.mean(self.false_m2)),
            "episodes": len(self.score_m2),
        }


def score_policy(
    policy: Policy,
    preset: str | Preset = "lite",
    level: str = "maps",
    starts: int = 100,
    batch: int = 25,
    buildings: int = 10,
    seed: int = 0,
    checkpoint: str = SHIPPED,
    start_kinds: tuple[str, ...] = START_KINDS,
    overrides: dict[str, object] | None = None,
    device: str = "cpu",
) -> dict[str, PolicyScores]:
    """``starts`` episodes per start kind of ``policy`` on the test buildings: {start kind: scores}.

    ``policy`` is called once per step with the batch of observations of ``batch`` robots at ``level``
    ('maps' or 'sensors') and returns their actions (ints in 0..5); the first call of each round sees the
    first frames of new episodes. ``checkpoint`` names the segmenter that builds the scored maps.
    """
    if starts < 1 or batch < 1:
        raise ValueError(f"starts and batch must be positive, got starts={starts}, batch={batch}")
    results: dict[str, PolicyScores] = {}
    for kind in start_kinds:
        if kind not in START_KINDS:
            raise ValueError(f"unknown start kind {kind!r}; known: {', '.join(START_KINDS)}")
        env = SemanticExplorationVectorEnv(
            num_envs=batch, preset=preset, level=level, split="test", start_kind=kind, building_pool=buildings,
            checkpoint=checkpoint, overrides=overrides, device=device, autoreset_mode=AutoresetMode.SAME_STEP,
        )
        rounds: list[dict[str, np.ndarray]] = []
        for round_index in range(-(-starts // batch)):
            rounds.append(_one_round(env, policy, seed + ROUND_SEED_STRIDE * round_index))
        env.close()
        merged = {key: np.concatenate([r[key] for r in rounds])[:starts] for key in rounds[0]}
        results[kind] = PolicyScores(kind, **merged)
    return results


def _one_round(env: SemanticExplorationVectorEnv, policy: Policy, seed: int) -> dict[str, np.ndarray]:
    """One episode of every robot of ``env`` from ``reset(seed=seed)``; the final infos' scores."""
    obs, _ = env.reset(seed=seed)
    while True:
        try:
            obs, _, _, truncated, info = env.step(policy(obs))
        except ValueError as error:
            raise ValueError(f"the policy's actions are not valid: {error}") from error
        if truncated.any():
            final = info["final_info"]
            return {
                "score_m2": final["score_m2"], "correct_m2": final["correct_m2"], "false_m2": final["false_m2"],
                "building_seed": final["building_seed"], "start_pose": final["start_pose"],
            }
