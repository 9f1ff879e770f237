"""score_policy: any policy callable scored like explore-evaluate scores the agent, on the same held-out starts."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest

from semantic_exploration.agent import build_agent
from semantic_exploration.checkpoint import shipped_checkpoint
from semantic_exploration.evaluation.methods import METHODS
from semantic_exploration.evaluation.rollout import run_method_episodes
from semantic_exploration.gym.envs import build_preset
from semantic_exploration.gym.scoring import ROUND_SEED_STRIDE, score_policy
from semantic_exploration.sim.env import ExplorationVectorEnv

SHORT = {"train.episode_steps": 10}


def replay(rounds: list[np.ndarray]) -> Iterator[np.ndarray]:
    """The actions [B, T] of each round, one step per call."""
    for actions in rounds:
        yield from actions.T


@pytest.mark.parametrize("kind", ["room", "corridor"])
def test_replayed_evaluation_episodes_get_the_evaluations_scores(kind: str) -> None:
    preset = build_preset("lite", SHORT)
    agent = build_agent(preset, checkpoint=str(shipped_checkpoint("lite")))
    env = ExplorationVectorEnv(preset, num_envs=2, split="test", start_kind=kind, building_pool=2)
    seed = 5
    episodes = [
        run_method_episodes(agent, env, METHODS["random-seg"], seed=seed + ROUND_SEED_STRIDE * r) for r in range(2)
    ]
    steps = replay([episode.actions for episode in episodes])
    seen: list[np.ndarray] = []

    def policy(obs: np.ndarray) -> np.ndarray:
        seen.append(obs)
        return next(steps)

    scores = score_policy(policy, overrides=SHORT, starts=3, batch=2, buildings=2, seed=seed, start_kinds=(kind,))
    assert list(scores) == [kind]
    result = scores[kind]
    expected = np.concatenate([e.score_m2[:, -1] for e in episodes])[:3]
    np.testing.assert_allclose(result.score_m2, expected, rtol=0, atol=1e-9)
    correct = np.concatenate([e.correct_m2[:, -1] for e in episodes])[:3]
    np.testing.assert_allclose(result.correct_m2, correct, rtol=0, atol=1e-9)
    assert len(seen) == 2 * 10 and seen[0].shape == (2, 2, 65, 65)
    assert next(steps, None) is None  # every recorded action was used
    assert result.summary()["episodes"] == 3
    assert result.summary()["mean_score_m2"] == pytest.approx(float(np.mean(expected)))


def test_any_level_and_a_random_policy() -> None:
    rng = np.random.default_rng(0)

    def random_policy(obs: dict[str, np.ndarray]) -> np.ndarray:
        assert set(obs) == {"rgb", "odom", "bump"} and obs["rgb"].shape == (3, 32, 32, 3)
        return rng.integers(0, 6, size=3)

    scores = score_policy(random_policy, level="sensors", overrides=SHORT, starts=3, batch=3, buildings=1)
    assert set(scores) == {"room", "corridor"}
    for result in scores.values():
        assert result.score_m2.shape == (3,) and np.isfinite(result.score_m2).all()
        np.testing.assert_allclose(result.score_m2, result.correct_m2 - result.false_m2)
        assert (result.correct_m2 > 0).all()


def test_bad_policies_and_arguments_raise_a_clear_error() -> None:
    with pytest.raises(ValueError, match=r"the policy's actions are not valid: actions must be ints in 0\.\.5"):
        score_policy(lambda obs: np.full(2, 6), overrides=SHORT, starts=2, batch=2, buildings=1)
    with pytest.raises(ValueError, match=r"expected 2 actions"):
        score_policy(lambda obs: 0, overrides=SHORT, starts=2, batch=2, buildings=1)
    with pytest.raises(ValueError, match="unknown start kind 'any'; known: room, corridor"):
        score_policy(lambda obs: np.zeros(2, int), start_kinds=("any",), starts=2, batch=2, buildings=1)
    with pytest.raises(ValueError, match="starts and batch must be positive"):
        score_policy(lambda obs: np.zeros(2, int), starts=0)
