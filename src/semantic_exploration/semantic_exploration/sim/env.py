"""Vectorised exploration environment in the shape of Gymnasium's VectorEnv (no gymnasium dependency).

``num_envs`` robots explore buildings of one split. Each episode draws a building from a pool
generated once, a start cell of the requested kind (room, corridor or any) where the robot fits and a
start heading that is a multiple of 90 degrees. Episodes last ``episode_steps`` steps and reset in the
same step (``truncated`` is True, the returned observation already starts the new episode, and
``info['final_obs']`` / ``info['final_info']`` hold the ended one's last observation and info, valid
where ``info['_final_obs']`` is True). Rewards are zeros: they come from the agent's maps. Same
``reset(seed=...)``, same observations.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import torch

from ..config import Preset
from .building import REGION_CORRIDOR, REGION_ROOM, Building, generate_building, split_seed
from .classes import FINE_TO_SUPER
from .render import Renderer
from .robot import Odometry, try_move
from .score import FreeGridStack, ScoreResult, score_odom_map

START_KINDS = ("any", "room", "corridor")
_KIND_NAMES = {REGION_ROOM: "room", REGION_CORRIDOR: "corridor"}


class ExplorationVectorEnv:
    """``num_envs`` simulated robots; observations are dicts of torch tensors on ``device``."""

    def __init__(
        self,
        preset: Preset,
        num_envs: int,
        split: str = "train",
        device: str | torch.device = "cpu",
        start_kind: str = "any",
        building_pool: int = 8,
        episode_steps: int | None = None,
        pool_start: int = 0,
    ) -> None:
        if start_kind not in START_KINDS:
            raise ValueError(f"start_kind must be one of {START_KINDS}, got {start_kind!r}")
        self.preset = preset
        self.num_envs = num_envs
        self.split = split
        self.device = torch.device(device)
        self.start_kind = start_kind
        self.episode_steps = preset.train.episode_steps if episode_steps is None else episode_steps
        self.buildings: list[Building] = [
            generate_building(split_seed(split, pool_start + i)) for i in range(building_pool)
        ]
        self._blocked = [~b.free for b in self.buildings]
        self._starts = [b.start_cells(start_kind, preset.robot.radius_m) for b in self.buildings]
        self.renderer = Renderer(self.buildings, preset.camera, self.device)
        self.ground_truth = FreeGridStack(self.buildings, self.device)
        self._fine_to_super = torch.from_numpy(FINE_TO_SUPER).to(self.device)
        self.odometry = Odometry(preset.robot, num_envs)
        self._rngs: list[np.random.Generator] | None = None
        self._render_generator = torch.Generator(device=self.device)
        self.building_index = np.zeros(num_envs, np.int64)
        self.true_pose = np.zeros((num_envs, 3))
        self.start_pose = np.zeros((num_envs, 3))
        self.steps = np.zeros(num_envs, np.int64)
        self.episode = np.full(num_envs, -1, np.int64)
        self.kind = ["room"] * num_envs

    def building_of(self, env_index: int) -> Building:
        """The building of env ``env_index``'s current episode."""
        return self.buildings[int(self.building_index[env_index])]

    def reset(self, seed: int | None = None, options: dict | None = None) -> tuple[dict[str, torch.Tensor], dict]:
        """Start new episodes in every env; ``seed`` makes everything that follows reproducible."""
        del options  # accepted for VectorEnv compatibility; no options are defined
        if seed is not None or self._rngs is None:
            sequence = np.random.SeedSequence(seed)
            env_sequences = sequence.spawn(self.num_envs + 1)
            self._rngs = [np.random.default_rng(s) for s in env_sequences[: self.num_envs]]
            self._render_generator.manual_seed(int(env_sequences[-1].generate_state(1, np.uint64)[0] >> 1))
        self.episode[:] = -1
        self._start_episodes(np.arange(self.num_envs))
        collided = np.zeros(self.num_envs, bool)
        obs = self._observe(self.true_pose, self.building_index, self.odometry.poses, collided, np.ones_like(collided))
        return obs, self._info()

    def step(self, actions: Any) -> tuple[dict[str, torch.Tensor], np.ndarray, np.ndarray, np.ndarray, dict]:
        """Apply one action per env; returns (obs, rewards, terminated, truncated, info)."""
        if self._rngs is None:
            raise RuntimeError("call reset() before step()")
        if isinstance(actions, torch.Tensor):
            actions = actions.detach().cpu().numpy()
        actions = np.asarray(actions, dtype=np.int64).reshape(self.num_envs)
        self.true_pose, collided = try_move(
            self._blocked, self.buildings[0].cell_m, self.true_pose, actions, self.preset.robot, self.building_index
        )
        self.odometry.step(actions, collided, self._rngs)
        self.steps += 1
        truncated = self.steps >= self.episode_steps
        ended = np.nonzero(truncated)[0]
        info: dict[str, Any] = {}
        if len(ended):
            final_info = self._info()
            final_pose, final_building = self.true_pose.copy(), self.building_index.copy()
            final_odom, final_collided = self.odometry.poses.copy(), collided.copy()
            self._start_episodes(ended)
            collided = np.where(truncated, False, collided)
            # Ended envs are rendered twice in one batch: at their final pose and at their new start.
            poses = np.concatenate([self.true_pose, final_pose[ended]])
            buildings = np.concatenate([self.building_index, final_building[ended]])
            odom = np.concatenate([self.odometry.poses, final_odom[ended]])
            flags = np.concatenate([collided, final_collided[ended]])
            starts = np.concatenate([truncated, np.zeros(len(ended), bool)])
            both = self._observe(poses, buildings, odom, flags, starts)
            obs = {k: v[: self.num_envs] for k, v in both.items()}
            final_obs = {k: v.clone() for k, v in obs.items()}
            index = torch.from_numpy(ended).to(self.device)
            for key, value in both.items():
                final_obs[key][index] = value[self.num_envs :]
            info["final_obs"] = final_obs
            info["final_info"] = final_info
            info["_final_obs"] = truncated.copy()
            info["_final_info"] = truncated.copy()
        else:
            obs = self._observe(self.true_pose, self.building_index, self.odometry.poses, collided, truncated)
        info.update(self._info())
        rewards = np.zeros(self.num_envs, np.float32)
        return obs, rewards, np.zeros(self.num_envs, bool), truncated, info

    def score_maps(
        self,
        free_maps: torch.Tensor,
        cell_m: float,
        start_poses: np.ndarray | None = None,
        building_index: np.ndarray | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(correct_m2, false_m2, score_m2) [N] of odom-frame bool maps [N, S, S]; by default of the
        current episodes (pass ``info['final_info']``'s start_pose and building_index for ended ones)."""
        poses = self.start_pose if start_poses is None else start_poses
        index = self.building_index if building_index is None else building_index
        return self.ground_truth.score(
            free_maps, cell_m, torch.as_tensor(np.asarray(poses)), torch.as_tensor(np.asarray(index))
        )

    def score_map(self, env_index: int, free: np.ndarray, cell_m: float) -> ScoreResult:
        """Score one odom-frame bool map [S, S] of env ``env_index``'s current episode."""
        return score_odom_map(free, cell_m, self.start_pose[env_index], self.building_of(env_index))

    def _start_episodes(self, envs: np.ndarray) -> None:
        assert self._rngs is not None
        for i in envs:
            rng = self._rngs[i]
            b = int(rng.integers(len(self.buildings)))
            while len(self._starts[b]) == 0:
                b = int(rng.integers(len(self.buildings)))
            building = self.buildings[b]
            cell = self._starts[b][rng.integers(len(self._starts[b]))]
            x, y = building.cell_centre(cell)
            self.building_index[i] = b
            self.true_pose[i] = (x, y, int(rng.integers(4)) * math.pi / 2)
            self.start_pose[i] = self.true_pose[i]
            self.kind[i] = _KIND_NAMES[int(building.region_kind[cell[0], cell[1]])]
            self.steps[i] = 0
            self.episode[i] += 1
        self.odometry.reset(envs)

    def render_at(self, poses: np.ndarray, buildings: np.ndarray | None = None) -> dict[str, torch.Tensor]:
        """rgb, labels, fine_labels and depth seen from world ``poses`` [N, 3] in ``buildings`` [N] (default:
        each env's current building, N = num_envs), with the episodes' sensor noise: for a robot that moves
        continuously between the discrete steps (``sim.continuous``)."""
        buildings = self.building_index if buildings is None else np.asarray(buildings, np.int64)
        view = self.renderer.render(
            torch.from_numpy(buildings), torch.from_numpy(np.asarray(poses, np.float64)).float(), self._render_generator
        )
        return {
            "rgb": view.rgb,
            "labels": self._fine_to_super[view.labels.long()],
            "fine_labels": view.labels,
            "depth": view.depth,
        }

    def _observe(
        self, poses: np.ndarray, buildings: np.ndarray, odom: np.ndarray, collided: np.ndarray, starts: np.ndarray
    ) -> dict[str, torch.Tensor]:
        dev = self.device
        return {
            **self.render_at(poses, buildings),
            "odom": torch.from_numpy(odom.copy()).to(dev, torch.float64),
            "collided": torch.from_numpy(np.asarray(collided, bool).copy()).to(dev),
            "episode_start": torch.from_numpy(np.asarray(starts, bool).copy()).to(dev),
        }

    def _info(self) -> dict[str, Any]:
        return {
            "true_pose": self.true_pose.copy(),
            "start_pose": self.start_pose.copy(),
            "building_index": self.building_index.copy(),
            "building_seed": np.array([self.buildings[b].seed for b in self.building_index], np.int64),
            "step": self.steps.copy(),
            "start_kind": list(self.kind),
            "episode": self.episode.copy(),
        }
