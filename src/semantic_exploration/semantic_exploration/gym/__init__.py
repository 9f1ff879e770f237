"""The exploration task as Gymnasium (1.x) environments, so any RL library can train on it.

``import semantic_exploration`` registers :data:`ENV_ID` (this module imports nothing heavy: the classes load
when an env is made)::

    env = gymnasium.make("SemanticExploration-v0", preset="lite", level="maps", split="train")
    envs = gymnasium.make_vec("SemanticExploration-v0", num_envs=8, vectorization_mode="vector_entry_point")

The classes are in :mod:`.envs` (``SemanticExplorationEnv``, ``SemanticExplorationVectorEnv``), and
:func:`.scoring.score_policy` gives any policy callable the paper's score on the evaluation's held-out starts.
"""

from __future__ import annotations

ENV_ID = "SemanticExploration-v0"
"""The Gymnasium id of the task."""

ENTRY_POINT = "semantic_exploration.gym.envs:SemanticExplorationEnv"
VECTOR_ENTRY_POINT = "semantic_exploration.gym.envs:SemanticExplorationVectorEnv"


def register_envs() -> None:
    """Register :data:`ENV_ID` with Gymnasium (once; nothing happens where gymnasium is not installed)."""
    try:
        import gymnasium
    except ImportError:  # the rest of the library does not need it
        return
    if ENV_ID not in gymnasium.registry:
        # No max_episode_steps: the env truncates by itself after the preset's train.episode_steps (200) actions,
        # as the simulator and the trainer do, so no TimeLimit wrapper is added.
        gymnasium.register(id=ENV_ID, entry_point=ENTRY_POINT, vector_entry_point=VECTOR_ENTRY_POINT)
