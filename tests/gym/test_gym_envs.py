"""The Gymnasium envs: Gymnasium's env checker, vector spaces, seeding, autoreset, the trainer's rewards, bad input."""

from __future__ import annotations

import re
import subprocess
import sys
import warnings
from typing import Any

import gymnasium
import numpy as np
import pytest
import torch
from gymnasium import spaces
from gymnasium.utils.env_checker import check_env, data_equivalence
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

import semantic_exploration  # noqa: F401  (registers the env id)
from semantic_exploration.gym import ENV_ID
from semantic_exploration.gym.envs import (
    REWARD_TERMS,
    SCORE_KEYS,
    SemanticExplorationEnv,
    SemanticExplorationVectorEnv,
    build_preset,
    perception_agent,
)
from semantic_exploration.sim.env import ExplorationVectorEnv
from semantic_exploration.training.a2c import Stepper, validate
from semantic_exploration.training.metrics import SectionTimer

SHORT = {"train.episode_steps": 6}
"""Episodes of 6 actions, so a test crosses episode boundaries quickly."""
LEVELS = ("maps", "sensors")


def make_vec(num_envs: int, **kwargs: Any) -> SemanticExplorationVectorEnv:
    arguments: dict[str, Any] = {"building_pool": 2, "overrides": SHORT, **kwargs}
    envs = gymnasium.make_vec(ENV_ID, num_envs=num_envs, vectorization_mode="vector_entry_point", **arguments)
    assert isinstance(envs, SemanticExplorationVectorEnv)
    return envs


def actions_for(steps: int, num_envs: int, seed: int = 7) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 6, size=(steps, num_envs))


@pytest.mark.parametrize("level", LEVELS)
def test_gymnasium_env_checker_passes_without_warnings(level: str) -> None:
    env = gymnasium.make(ENV_ID, level=level, building_pool=1, overrides=SHORT)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    assert [str(w.message) for w in caught] == []
    env.close()


@pytest.mark.parametrize("level", LEVELS)
def test_declared_spaces(level: str) -> None:
    env = SemanticExplorationEnv(level=level, building_pool=1)
    assert env.action_space == spaces.Discrete(6)
    if level == "maps":
        assert env.observation_space == spaces.Box(-1.0, 1.0, (2, 65, 65), np.float32)
    else:
        space = env.observation_space
        assert isinstance(space, spaces.Dict)
        assert space["rgb"] == spaces.Box(0, 255, (32, 32, 3), np.uint8)
        assert space["bump"] == spaces.MultiBinary(1)
        assert space["odom"].dtype == np.float64
        # 200 actions of 0.4 m, twice over; the yaw is wrapped.
        np.testing.assert_array_equal(space["odom"].high, [160.0, 160.0, np.pi])
        np.testing.assert_array_equal(space["odom"].low, [-160.0, -160.0, -np.pi])


def test_an_episode_is_200_actions_never_terminated_and_ends_with_the_score() -> None:
    env = gymnasium.make(ENV_ID, building_pool=1)
    env.reset(seed=3)
    weights = build_preset("lite").reward
    for step, action in enumerate(actions_for(200, 1)[:, 0], start=1):
        _, reward, terminated, truncated, info = env.step(action)
        assert terminated is False
        assert truncated is (step == 200)
        terms = info["reward_terms"]
        assert set(terms) == set(REWARD_TERMS)
        weighted = weights.new_free_cell * terms["newly_free_cells"] - weights.false_free_pixel * terms[
            "false_free_pixels"] - weights.collision * terms["collisions"]
        assert reward == pytest.approx(weights.scale * weighted, rel=1e-6, abs=1e-7)
        assert info["step"] == step
        assert all(key in info for key in SCORE_KEYS) is (step == 200)
    assert info["score_m2"] == pytest.approx(info["correct_m2"] - info["false_m2"])
    assert info["correct_m2"] > 0
    with pytest.raises(RuntimeError, match="reset"):
        env.step(0)
    _, info = env.reset()
    assert (info["step"], info["episode_index"]) == (0, 1)
    env.close()
    env.close()  # closing twice is allowed


@pytest.mark.parametrize("level", LEVELS)
@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
def test_vector_spaces_dtypes_and_info_layout(level: str, mode: AutoresetMode) -> None:
    envs = make_vec(3, level=level, autoreset_mode=mode)
    assert envs.metadata["autoreset_mode"] is mode
    assert envs.single_action_space == spaces.Discrete(6)
    assert envs.action_space == spaces.MultiDiscrete([6, 6, 6])
    assert envs.observation_space == batch_space(envs.single_observation_space, 3)
    obs, info = envs.reset(seed=0)
    assert obs in envs.observation_space
    assert info["_step"].all() and info["step"].shape == (3,)
    for actions in actions_for(2 * 6 + 1, 3):
        obs, rewards, terminated, truncated, info = envs.step(actions)
        assert obs in envs.observation_space
        assert rewards.dtype == np.float64 and rewards.shape == (3,)
        assert terminated.dtype == np.bool_ and not terminated.any()
        assert truncated.dtype == np.bool_ and truncated.shape == (3,)
        for key, value in info.items():
            if not key.startswith("_") and key != "final_obs":
                assert info[f"_{key}"].shape == (3,), key
                assert len(value) == 3 or isinstance(value, dict), key
    envs.close()


def test_gymnasium_vector_wrappers_and_sync_vectorisation_work() -> None:
    envs = gymnasium.wrappers.vector.RecordEpisodeStatistics(make_vec(2))
    envs.reset(seed=0)
    returns = np.zeros(2)
    for actions in actions_for(6, 2):
        _, rewards, _, _, info = envs.step(actions)
        returns += rewards
    assert info["_episode"].all() and (info["episode"]["l"] == 6).all()
    np.testing.assert_allclose(info["episode"]["r"], returns, rtol=1e-6)
    # Gymnasium's own SyncVectorEnv of single envs (NEXT_STEP): a reset step follows every truncation.
    sync = gymnasium.make_vec(ENV_ID, num_envs=2, vectorization_mode="sync", building_pool=1, overrides=SHORT)
    sync.reset(seed=0)
    truncations = [sync.step(a)[3].tolist() for a in actions_for(7, 2)]
    assert truncations == [[False, False]] * 5 + [[True, True], [False, False]]


def _rollout(envs: SemanticExplorationVectorEnv, seed: int | None, actions: np.ndarray) -> list[tuple]:
    first = envs.reset(seed=seed)
    return [first] + [envs.step(a) for a in actions]


@pytest.mark.parametrize("level", LEVELS)
def test_vector_seeding_is_deterministic(level: str) -> None:
    envs = make_vec(2, level=level)
    actions = actions_for(8, 2)
    first = _rollout(envs, 11, actions)
    assert data_equivalence(first, _rollout(envs, 11, actions), exact=True)
    assert not data_equivalence(first[0][0], _rollout(envs, 12, actions)[0][0])
    # Unseeded resets go on from the seeded state, the same way every time.
    envs.reset(seed=11)
    continued = _rollout(envs, None, actions)
    envs.reset(seed=11)
    assert data_equivalence(continued, _rollout(envs, None, actions), exact=True)
    assert not data_equivalence(continued[0][0], first[0][0])
    # An unseeded env draws its simulator seed from its np_random.
    fresh = make_vec(2, level=level)
    fresh.np_random = np.random.default_rng(5)
    again = make_vec(2, level=level)
    again.np_random = np.random.default_rng(5)
    assert data_equivalence(_rollout(fresh, None, actions), _rollout(again, None, actions), exact=True)


@pytest.mark.parametrize("level", LEVELS)
def test_autoreset_next_step_and_same_step_as_gymnasium_defines_them(level: str) -> None:
    num_envs, episode = 2, 6
    next_step = make_vec(num_envs, level=level, autoreset_mode="NextStep")
    same_step = make_vec(num_envs, level=level, autoreset_mode=AutoresetMode.SAME_STEP)
    actions = actions_for(2 * episode, num_envs)
    next_step.reset(seed=4)
    same_step.reset(seed=4)
    for t, a in enumerate(actions, start=1):
        obs_n, reward_n, _, truncated_n, info_n = next_step.step(a)
        obs_s, reward_s, _, truncated_s, info_s = same_step.step(a)
        np.testing.assert_array_equal(reward_n, reward_s)
        ends = t % episode == 0
        assert truncated_n.tolist() == truncated_s.tolist() == [ends] * num_envs
        if not ends:
            assert data_equivalence(obs_n, obs_s, exact=True)
            assert data_equivalence(info_n, info_s, exact=True)
            continue
        # SAME_STEP: the new episodes' first frames, the ended ones in final_obs / final_info.
        assert info_s["_final_obs"].all() and info_s["_final_info"].all()
        for i in range(num_envs):
            assert data_equivalence(info_s["final_obs"][i], _row_of(obs_n, i), exact=True)
        assert data_equivalence(info_s["final_info"], info_n, exact=True)
        assert (info_s["step"] == 0).all() and (info_s["episode_index"] == t // episode).all()
        for key in SCORE_KEYS:
            assert info_n[f"_{key}"].all() and np.isfinite(info_n[key]).all()
            assert key not in info_s
        # NEXT_STEP: the next call ignores its actions and returns the new episodes' first frames, reward 0.
        obs_r, reward_r, terminated_r, truncated_r, info_r = next_step.step(np.array([5, 4]))
        assert not terminated_r.any() and not truncated_r.any() and not reward_r.any()
        assert data_equivalence(obs_r, obs_s, exact=True)
        without_final = {k: v for k, v in info_s.items() if "final" not in k}
        assert data_equivalence(info_r, without_final, exact=True)


def _row_of(obs: Any, index: int) -> Any:
    return {k: v[index] for k, v in obs.items()} if isinstance(obs, dict) else obs[index]


def test_single_env_is_the_one_env_vector_env() -> None:
    single = SemanticExplorationEnv(level="sensors", building_pool=2, overrides=SHORT)
    vector = make_vec(1, level="sensors")
    actions = actions_for(7, 1)[:, 0]
    for seed in (2, None):  # the unseeded reset after a truncation starts the episode the vector env goes on with
        obs, info = single.reset(seed=seed)
        if seed is not None:
            obs_v, info_v = vector.reset(seed=seed)
        else:
            obs_v, _, _, _, info_v = vector.step(np.array([0]))
        assert data_equivalence(obs, _row_of(obs_v, 0), exact=True)
        assert info["start_pose"].tolist() == info_v["start_pose"][0].tolist()
        for t, action in enumerate(actions[:6]):
            obs, reward, _, truncated, info = single.step(int(action))
            obs_v, reward_v, _, truncated_v, info_v = vector.step(np.array([action]))
            assert data_equivalence(obs, _row_of(obs_v, 0), exact=True)
            assert reward == reward_v[0] and truncated == truncated_v[0] == (t == 5)
        assert info["score_m2"] == info_v["score_m2"][0]


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
def test_rewards_and_crops_equal_the_trainers(mode: AutoresetMode) -> None:
    num_envs, seed = 3, 9
    envs = make_vec(num_envs, autoreset_mode=mode)
    preset = build_preset("lite", SHORT)
    sim = ExplorationVectorEnv(preset, num_envs, split="train", building_pool=2)
    stepper = Stepper(perception_agent(preset, "shipped", torch.device("cpu")), sim, torch.device("cpu"),
                      SectionTimer(torch.device("cpu")))
    obs, _ = envs.reset(seed=seed)
    with torch.no_grad():
        maps, crops = stepper.reset(seed)
    np.testing.assert_array_equal(obs, crops.numpy())
    for actions in actions_for(3 * 6, num_envs):
        obs, rewards, _, truncated, info = envs.step(actions)
        with torch.no_grad():
            step = stepper.advance(torch.as_tensor(actions), maps)
        maps = step.maps
        np.testing.assert_array_equal(rewards, step.terms.total.double().numpy())
        terms = info["final_info"]["reward_terms"] if "final_info" in info else info["reward_terms"]
        for name in REWARD_TERMS:
            np.testing.assert_array_equal(terms[name], getattr(step.terms, name).double().numpy())
        if truncated.any() and mode == AutoresetMode.NEXT_STEP:
            np.testing.assert_array_equal(obs, step.scored_crops.numpy())
            obs = envs.step(actions)[0]  # the reset step
        np.testing.assert_array_equal(obs, step.crops.numpy())


def test_greedy_project_policy_earns_the_validation_return() -> None:
    """The trainer's validate() on its own simulator, and the project's policy acting on the maps level."""
    longer = {"train.episode_steps": 30}
    envs = make_vec(2, overrides=longer, building_pool=1, autoreset_mode=AutoresetMode.SAME_STEP)
    agent = envs.task.agent
    sim = ExplorationVectorEnv(build_preset("lite", longer), 2, building_pool=1)
    expected = validate(agent, sim, 21, True, torch.device("cpu"))
    obs, _ = envs.reset(seed=21)
    returns = torch.zeros(2)
    with torch.no_grad():
        while True:
            actions = agent.act(torch.from_numpy(obs))[0].argmax(dim=-1).numpy()
            obs, rewards, _, truncated, _ = envs.step(actions)
            returns += torch.from_numpy(rewards).float()
            if truncated.all():
                break
    assert float(returns.mean()) == expected["return"]


def test_sensors_are_the_simulators_frames() -> None:
    envs = make_vec(2, level="sensors")
    sim = ExplorationVectorEnv(build_preset("lite", SHORT), 2, building_pool=2)
    obs, _ = envs.reset(seed=1)
    frames, _ = sim.reset(seed=1)
    for actions in actions_for(5, 2):
        np.testing.assert_array_equal(obs["rgb"], frames["rgb"].numpy())
        np.testing.assert_array_equal(obs["odom"], frames["odom"].numpy())
        np.testing.assert_array_equal(obs["bump"][:, 0], frames["collided"].numpy())
        obs = envs.step(actions)[0]
        frames = sim.step(actions)[0]


@pytest.fixture(scope="module")
def small_env() -> SemanticExplorationVectorEnv:
    return make_vec(2, building_pool=1)


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        ({"preset": "huge"}, "unknown preset 'huge'; known presets: paper, lite"),
        ({"level": "pixels"}, "unknown level 'pixels'; known: sensors, maps"),
        ({"split": "holdout"}, "unknown split 'holdout'; known: train, val, test"),
        ({"start_kind": "attic"}, "unknown start_kind 'attic'; known: any, room, corridor"),
        ({"building_pool": 0}, "building_pool must be an int in 1..100000 (split 'train'), got 0"),
        ({"split": "test", "building_pool": 1001}, "building_pool must be an int in 1..1000 (split 'test'), got 1001"),
        ({"overrides": {"train.colour": 1}}, "unknown preset field 'train.colour'"),
        ({"autoreset_mode": "Sometimes"}, "unknown autoreset_mode 'Sometimes'; known: NextStep, SameStep"),
        ({"num_envs": 0}, "num_envs must be a positive int, got 0"),
        ({"render_mode": "human"}, "the vector env does not render"),
    ],
)
def test_bad_constructor_arguments_raise_a_clear_error(arguments: dict[str, Any], message: str) -> None:
    kwargs = {"num_envs": 1, "building_pool": 1, **arguments}
    with pytest.raises(ValueError, match=re.escape(message)):
        SemanticExplorationVectorEnv(**kwargs)


def test_bad_single_env_arguments_raise_a_clear_error() -> None:
    with pytest.raises(ValueError, match="unknown level 'map'"):
        gymnasium.make(ENV_ID, level="map")
    with pytest.raises(ValueError, match="unknown render_mode 'human'; known: rgb_array"):
        SemanticExplorationEnv(render_mode="human", building_pool=1)
    env = SemanticExplorationEnv(building_pool=1, overrides=SHORT, render_mode="rgb_array")
    with pytest.raises(RuntimeError, match="call reset"):
        env.step(0)
    env.reset(seed=0)
    frame = env.render()
    assert frame is not None and frame.shape == (32, 32, 3) and frame.dtype == np.uint8
    for action in (6, -1, 1.5, "left"):
        with pytest.raises(ValueError, match=r"action must be an int in 0\.\.5"):
            env.step(action)


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda e: e.step(np.array([0, 6])), r"actions must be ints in 0\.\.5"),
        (lambda e: e.step(np.array([0.0, 1.0])), r"actions must be ints in 0\.\.5"),
        (lambda e: e.step(np.array([0, 1, 2])), r"expected 2 actions \(shape \(2,\)\), got shape \(3,\)"),
        (lambda e: e.reset(seed=[1, 2]), "seed must be one int"),
        (lambda e: e.reset(options={"reset_mask": np.ones(2, bool)}), r"reset takes no options, got \['reset_mask'\]"),
    ],
)
def test_bad_calls_raise_a_clear_error(small_env: SemanticExplorationVectorEnv, call: Any, message: str) -> None:
    small_env.reset(seed=0)
    with pytest.raises(ValueError, match=message):
        call(small_env)


def test_importing_the_library_registers_the_env_without_loading_torch() -> None:
    code = (
        "import sys, gymnasium, semantic_exploration\n"
        "spec = gymnasium.spec('SemanticExploration-v0')\n"
        "assert spec.vector_entry_point and spec.max_episode_steps is None\n"
        "assert 'torch' not in sys.modules, 'torch was imported'\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
