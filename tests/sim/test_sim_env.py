"""The vectorised exploration environment: API, autoreset, seeding, start kinds."""

import gc
import weakref

import numpy as np
import pytest
import torch

from semantic_exploration.config import LITE
from semantic_exploration.sim.building import REGION_KINDS
from semantic_exploration.sim.env import ExplorationVectorEnv


@pytest.fixture(scope="module")
def env():
    return ExplorationVectorEnv(LITE, num_envs=3, split="val", building_pool=2, episode_steps=3)


def test_observation_api(env):
    obs, info = env.reset(seed=0)
    h, w = LITE.camera.height, LITE.camera.width
    assert obs["rgb"].shape == (3, h, w, 3) and obs["rgb"].dtype == torch.uint8
    assert obs["labels"].shape == (3, h, w) and obs["labels"].dtype == torch.uint8
    assert int(obs["labels"].max()) <= 3 and obs["fine_labels"].dtype == torch.uint8
    assert obs["depth"].dtype == torch.float32 and obs["odom"].dtype == torch.float64
    assert obs["collided"].dtype == torch.bool and not obs["collided"].any()
    assert obs["episode_start"].all()
    assert all(v.device == env.device for v in obs.values())
    assert torch.equal(obs["odom"], torch.zeros(3, 3, dtype=torch.float64))
    assert np.array_equal(info["true_pose"], info["start_pose"])
    assert info["episode"].tolist() == [0, 0, 0] and info["step"].tolist() == [0, 0, 0]
    assert set(info["start_kind"]) <= {"room", "corridor"}
    assert len(info["building_seed"]) == 3


def test_autoreset_after_episode_steps(env):
    env.reset(seed=1)
    turn = np.full(3, 4)
    for step in range(1, 3):
        obs, rewards, terminated, truncated, info = env.step(turn)
        assert not truncated.any() and "final_obs" not in info and info["step"].tolist() == [step] * 3
        assert not obs["episode_start"].any()
    last_pose = env.true_pose.copy()
    obs, rewards, terminated, truncated, info = env.step(turn)
    assert truncated.all() and not terminated.any() and (rewards == 0).all()
    assert obs["episode_start"].all() and info["episode"].tolist() == [1, 1, 1]
    assert torch.equal(obs["odom"], torch.zeros(3, 3, dtype=torch.float64))
    final = info["final_obs"]
    assert info["_final_obs"].all() and not final["episode_start"].any()
    # Four quarter turns: the final odometry is back at the start heading after three.
    assert np.allclose(final["odom"][:, 2].numpy(), -np.pi / 2, atol=1e-6)
    assert info["final_info"]["step"].tolist() == [3, 3, 3]
    final_pose = info["final_info"]["true_pose"]
    expected = env.renderer.render(torch.from_numpy(info["final_info"]["building_index"]),
                                   torch.from_numpy(final_pose).float())
    # Turning in place: the last view is rendered from the last pose (compare the noise-free labels).
    assert np.allclose(final_pose[:, :2], last_pose[:, :2])
    assert torch.equal(final["fine_labels"], expected.labels)


def test_same_seed_same_observations():
    def run(seed):
        e = ExplorationVectorEnv(LITE, num_envs=2, split="val", building_pool=2, episode_steps=4)
        obs, _ = e.reset(seed=seed)
        frames = [obs["rgb"]]
        actions = np.random.default_rng(0).integers(6, size=(6, 2))
        for a in actions:
            obs, *_ = e.step(a)
            frames.append(obs["rgb"])
        return torch.stack(frames), e.true_pose.copy()

    a, pose_a = run(5)
    b, pose_b = run(5)
    c, _ = run(6)
    assert torch.equal(a, b) and np.array_equal(pose_a, pose_b)
    assert not torch.equal(a, c)


@pytest.mark.parametrize("kind", ["room", "corridor"])
def test_start_kind_is_honoured(kind):
    e = ExplorationVectorEnv(LITE, num_envs=4, split="val", building_pool=2, start_kind=kind)
    _, info = e.reset(seed=2)
    assert info["start_kind"] == [kind] * 4
    for i in range(4):
        b = e.building_of(i)
        row, col = b.world_to_cell(info["start_pose"][i, :2])
        assert b.region_kind[row, col] == REGION_KINDS[kind]


def test_score_current_episode(env):
    env.reset(seed=3)
    size = 21
    free = torch.zeros(3, size, size, dtype=torch.bool)
    free[:, size // 2, size // 2] = True
    correct, false, score = env.score_maps(free, 0.05)
    assert torch.allclose(correct, torch.full((3,), 0.0025, dtype=torch.float64)) and (false == 0).all()
    assert env.score_map(0, free[0].numpy(), 0.05).correct_m2 == pytest.approx(0.0025)


def test_a_dropped_env_frees_its_renderer_at_once():
    # A training run builds a pool for pre-training and then one for A2C: with 256 buildings each holds ~4 GB,
    # so the first must go when dropped, not when the cyclic garbage collector next happens to run.
    gc.disable()
    try:
        dropped = ExplorationVectorEnv(LITE, num_envs=2, split="val", building_pool=1, episode_steps=3)
        dropped.reset(seed=0)
        dropped.step(np.zeros(2, np.int64))
        renderer = weakref.ref(dropped.renderer)
        del dropped
        assert renderer() is None
    finally:
        gc.enable()
