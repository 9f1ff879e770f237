"""The exploration task as a Gymnasium ``Env`` and a batched ``VectorEnv``, over the trainer's own step.

Both classes drive one :class:`ExplorationTask`: the batched simulator (:class:`~semantic_exploration.sim.env.
ExplorationVectorEnv`) stepped through the trainer's :class:`~semantic_exploration.training.a2c.Stepper`, which
runs every frame through the project's segmenter, floor projection and AEM/BEM and computes the reward. So the
reward is the trainer's (same terms, same weights, same frames, including the last frame of an episode), and
there is no second implementation of any of it. The networks run in eval mode at float32, as in validation,
``explore-evaluate`` and the nodes.

Observation levels (``level``):

* ``"sensors"``: what the robot has. ``Dict(rgb: Box(0, 255, (H, W, 3), uint8), odom: Box((3,), float64),
  bump: MultiBinary(1))``: the camera image, the pose the odometry reports in the episode's odom frame
  (x m, y m, yaw rad in [-pi, pi]; x and y clipped to +-2 x the longest path of an episode, a bound that
  only an odometry erring by a whole step per step could reach) and whether the last move was refused.
  The agent does its own perception and mapping.
* ``"maps"``: the project's perception inside the env. ``Box(-1, 1, (n_scales, C, C), float32)``: the two
  egocentric AEM crops (scales 1 and 3, the robot at the centre facing up), exactly the input of the
  project's own policy, so any CNN policy can learn on top of it.

Both: ``Discrete(6)`` actions (:class:`~semantic_exploration.actions.Action`); the reward ``scale * (new free
BEM cells - w * falsely-free pixels - w * collision)`` of the preset, with its three terms in
``info["reward_terms"]``; ``terminated`` is never set; ``truncated`` after the preset's ``train.episode_steps``
(200) actions. The info of an episode's last step also holds the paper's score of the final map (BEM less the
bumped cells, as ``/map`` encodes it): ``score_m2``, ``correct_m2``, ``false_m2``.

Autoreset (vector env, ``autoreset_mode``, as Gymnasium 1.x defines it; ``metadata["autoreset_mode"]``):

* ``AutoresetMode.NEXT_STEP`` (the default, Gymnasium's): the step that truncates returns the episode's last
  observation and info; the next ``step`` ignores its actions and returns the new episodes' first
  observations and reset infos, with reward 0 and ``truncated`` False.
* ``AutoresetMode.SAME_STEP`` (what the trainer does): the step that truncates returns the new episodes' first
  observations and infos; ``info["final_obs"]`` (an object array of per-env observations) and
  ``info["final_info"]`` hold the ended ones, where ``info["_final_obs"]`` / ``info["_final_info"]`` are True.

Infos hold the simulator's (``true_pose``, ``start_pose``, ``building_index``, ``building_seed``, ``step``,
``start_kind``, ``episode_index``: episodes since the last reset). Vector infos are Gymnasium's: a dict of per-env
arrays, each key ``k`` with a bool mask ``_k``. All envs of
one simulator start together at ``reset`` and take the same number of actions, so their episodes always end
at the same step. ``reset(seed=s)`` seeds the simulator with ``s`` exactly as ``ExplorationVectorEnv.reset``,
the trainer and the evaluation do (one seed for the batch; each env's generator is spawned from it).

The single env is the same task with one robot. After a truncation, ``reset()`` without a seed starts the
episode the simulator already began (so its episodes are those of a one-env vector env); ``step`` before
``reset`` or after the episode's end raises RuntimeError.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import gymnasium
import numpy as np
import torch
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from semantic_exploration.actions import NUM_ACTIONS
from semantic_exploration.agent import ExplorationAgent, build_agent
from semantic_exploration.checkpoint import SHIPPED, load_agent_part, resolve_checkpoint
from semantic_exploration.config import Preset, get_preset, with_overrides
from semantic_exploration.mapping.maps import MapState
from semantic_exploration.sim.building import SPLIT_SEEDS
from semantic_exploration.sim.env import START_KINDS, ExplorationVectorEnv
from semantic_exploration.training.a2c import Advance, Stepper
from semantic_exploration.training.metrics import SectionTimer

LEVELS = ("sensors", "maps")
"""Observation levels: the robot's own sensors, or the project's egocentric map crops."""

SPLITS = tuple(SPLIT_SEEDS)
"""Building splits: disjoint seed ranges for training, validation and the held-out test buildings."""

REWARD_TERMS = ("newly_free_cells", "false_free_pixels", "collisions")
"""Keys of ``info["reward_terms"]``: the unweighted terms of the step's reward (RewardTerms)."""

SCORE_KEYS = ("score_m2", "correct_m2", "false_m2")
"""Info keys of an episode's last step: the paper's score of the final map, and its two areas."""

ODOM_REACH_PATHS = 2.0
"""The odom observation's x and y bounds, in longest paths of an episode (episode_steps x step_m)."""

Observation = dict[str, np.ndarray] | np.ndarray
"""One observation (or a batch): the ``maps`` crops array, or the ``sensors`` dict of arrays."""


def build_preset(preset: str | Preset, overrides: dict[str, object] | None = None) -> Preset:
    """The preset named ``preset`` (or given), with ``{"section.field": value}`` overrides; ValueError if unknown."""
    if not isinstance(preset, (str, Preset)):
        raise ValueError(f"preset must be a preset name or a Preset, got {type(preset).__name__}")
    chosen = get_preset(preset) if isinstance(preset, str) else preset
    return with_overrides(chosen, dict(overrides)) if overrides else chosen


def _check_choice(name: str, value: object, choices: tuple[str, ...]) -> None:
    if value not in choices:
        raise ValueError(f"unknown {name} {value!r}; known: {', '.join(choices)}")


def _check_arguments(num_envs: object, level: str, split: str, start_kind: str, building_pool: object) -> None:
    """ValueError naming the first bad constructor argument."""
    if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
        raise ValueError(f"num_envs must be a positive int, got {num_envs!r}")
    _check_choice("level", level, LEVELS)
    _check_choice("split", split, SPLITS)
    _check_choice("start_kind", start_kind, START_KINDS)
    available = len(SPLIT_SEEDS[split])
    if isinstance(building_pool, bool) or not isinstance(building_pool, (int, np.integer)) or not (
        1 <= building_pool <= available
    ):
        raise ValueError(f"building_pool must be an int in 1..{available} (split {split!r}), got {building_pool!r}")


def perception_agent(preset: Preset, checkpoint: str, device: torch.device) -> ExplorationAgent:
    """The agent whose segmenter the env runs, in eval mode: weights from ``checkpoint`` ('shipped': the model
    shipped for the preset, 'none': untrained, from seed 0, else a file); only the segmenter is loaded."""
    agent = build_agent(preset, seed=0, device=device)
    path = resolve_checkpoint(str(checkpoint), preset.name)
    if path is not None:
        load_agent_part(agent.segmenter, path, preset, "segmenter")
    return agent.to(device).eval()


def observation_space(preset: Preset, level: str) -> spaces.Space[Any]:
    """The observation space of one env at ``level``."""
    if level == "maps":
        shape = (len(preset.map.crop_scales), preset.map.crop_cells, preset.map.crop_cells)
        return spaces.Box(-1.0, 1.0, shape, np.float32)
    camera, reach = preset.camera, odom_reach_m(preset)
    return spaces.Dict({
        "rgb": spaces.Box(0, 255, (camera.height, camera.width, 3), np.uint8),
        "odom": spaces.Box(np.array([-reach, -reach, -math.pi]), np.array([reach, reach, math.pi]), (3,), np.float64),
        "bump": spaces.MultiBinary(1),
    })


def odom_reach_m(preset: Preset) -> float:
    """Bound of the reported x and y (m): :data:`ODOM_REACH_PATHS` longest paths of an episode."""
    return ODOM_REACH_PATHS * preset.train.episode_steps * preset.robot.step_m


@dataclass
class TaskStep:
    """What one action of every robot gives, batched over the robots."""

    obs: Observation
    """The frame after the action: an ended episode's last frame where one ended."""
    reward: np.ndarray
    """[N] float64 reward of the action."""
    truncated: np.ndarray
    """[N] bool: the action was its episode's last."""
    info: dict[str, Any]
    """The step's info, of the episode the action belonged to (reward terms; the score where it ended)."""
    restart_obs: Observation | None
    """Where episodes ended: the first frames of the new ones the simulator started (None when none ended)."""
    restart_info: dict[str, Any] | None
    """Their infos."""


class ExplorationTask:
    """``num_envs`` robots of the batched simulator seen through the project's perception and reward.

    The one implementation behind :class:`SemanticExplorationEnv` and :class:`SemanticExplorationVectorEnv`:
    batched numpy observations and infos (arrays with the robots along the first axis).
    """

    def __init__(
        self,
        num_envs: int,
        preset: str | Preset = "lite",
        level: str = "maps",
        split: str = "train",
        start_kind: str = "any",
        building_pool: int = 8,
        checkpoint: str = SHIPPED,
        overrides: dict[str, object] | None = None,
        device: str | torch.device = "cpu",
    ) -> None:
        _check_arguments(num_envs, level, split, start_kind, building_pool)
        self.preset = build_preset(preset, overrides)
        self.level = level
        self.num_envs = int(num_envs)
        self.device = torch.device(device)
        self.sim = ExplorationVectorEnv(
            self.preset, self.num_envs, split=split, device=self.device, start_kind=start_kind,
            building_pool=int(building_pool),
        )
        self.agent = perception_agent(self.preset, checkpoint, self.device)
        self.stepper = Stepper(self.agent, self.sim, self.device, SectionTimer(self.device), precision="float32")
        self.single_observation_space = observation_space(self.preset, level)
        self._odom_reach = odom_reach_m(self.preset)
        self._maps: MapState | None = None
        self.camera: np.ndarray | None = None
        """[N, H, W, 3] uint8: the camera frames of the last observations returned (for rendering)."""
        self.restart_camera: np.ndarray | None = None
        """The same for the new episodes' first frames of the last step that ended episodes."""

    @property
    def started(self) -> bool:
        """Whether the simulator has been reset (seeded) at least once."""
        return self._maps is not None

    @torch.no_grad()
    def reset(self, seed: int | None) -> tuple[Observation, dict[str, Any]]:
        """New episodes in every env, from ``seed`` (None: the simulator's generators go on)."""
        obs, info = self.sim.reset(seed=seed)
        self._maps, crops = self.stepper.start(obs)
        self.camera = obs["rgb"].cpu().numpy()
        return self._observation(obs, crops), self._info(info)

    @torch.no_grad()
    def step(self, actions: np.ndarray) -> TaskStep:
        """Execute ``actions`` [N] (valid ints) in every env."""
        if self._maps is None:
            raise RuntimeError("call reset() before step()")
        advance: Advance = self.stepper.advance(torch.as_tensor(actions, dtype=torch.long), self._maps)
        self._maps = advance.maps
        ended = advance.ended.numpy()
        terms = advance.terms
        reward_terms = {
            name: getattr(terms, name).detach().cpu().double().numpy() for name in REWARD_TERMS
        }
        reward = terms.total.detach().cpu().double().numpy()
        if not ended.any():
            self.camera = advance.obs["rgb"].cpu().numpy()
            info = {**self._info(advance.info), "reward_terms": reward_terms}
            return TaskStep(self._observation(advance.obs, advance.crops), reward, ended, info, None, None)
        if not ended.all():  # ExplorationVectorEnv starts and steps every robot together
            raise RuntimeError("the simulator's episodes ended at different steps; they always end together")
        final_frames = advance.info["final_obs"]
        final_info = self._info(advance.info["final_info"])
        free = advance.scored_maps.bem & ~advance.scored_maps.bumped
        correct, false, score = self.sim.score_maps(
            free, self.preset.map.cell_m, final_info["start_pose"], final_info["building_index"]
        )
        scores = {"score_m2": score, "correct_m2": correct, "false_m2": false}
        info = {**final_info, "reward_terms": reward_terms, **{k: v.cpu().numpy() for k, v in scores.items()}}
        self.camera = final_frames["rgb"].cpu().numpy()
        self.restart_camera = advance.obs["rgb"].cpu().numpy()
        return TaskStep(
            self._observation(final_frames, advance.scored_crops), reward, ended, info,
            self._observation(advance.obs, advance.crops), self._info(advance.info),
        )

    def _observation(self, frames: dict[str, torch.Tensor], crops: torch.Tensor) -> Observation:
        if self.level == "maps":
            return crops.detach().cpu().numpy().astype(np.float32, copy=True)
        odom = frames["odom"].cpu().numpy().astype(np.float64, copy=True)
        odom[:, :2] = np.clip(odom[:, :2], -self._odom_reach, self._odom_reach)
        return {
            "rgb": frames["rgb"].cpu().numpy().copy(),
            "odom": odom,
            "bump": frames["collided"].cpu().numpy().astype(np.int8).reshape(-1, 1),
        }

    @staticmethod
    def _info(sim_info: dict[str, Any]) -> dict[str, Any]:
        """The simulator's info as arrays (the start kinds as an object array)."""
        # final_obs / final_info (and their masks) are split off by ExplorationTask.step.
        kept = {key: value for key, value in sim_info.items() if not key.startswith(("final", "_"))}
        info = {key: np.array(value, copy=True) for key, value in kept.items()}
        info["start_kind"] = np.array(list(sim_info["start_kind"]), dtype=object)
        # "episode" is where Gymnasium's RecordEpisodeStatistics puts its statistics.
        info["episode_index"] = info.pop("episode")
        return info


def check_actions(actions: Any, num_envs: int) -> np.ndarray:
    """``actions`` as int64 [num_envs]; ValueError unless they are that many ints in 0..5."""
    array = np.asarray(actions)
    if array.shape != (num_envs,) and not (num_envs == 1 and array.shape == ()):
        raise ValueError(f"expected {num_envs} actions (shape ({num_envs},)), got shape {array.shape}")
    if array.dtype.kind not in "iu" or np.any(array < 0) or np.any(array >= NUM_ACTIONS):
        raise ValueError(f"actions must be ints in 0..{NUM_ACTIONS - 1} (Discrete({NUM_ACTIONS})), got {actions!r}")
    return array.astype(np.int64).reshape(num_envs)


def check_options(options: dict[str, Any] | None) -> None:
    """ValueError for any reset option: none are defined (a per-env reset_mask cannot be, see the module doc)."""
    if options:
        raise ValueError(f"reset takes no options, got {sorted(options)}")


def _seed_of(seed: Any) -> int | None:
    if seed is None:
        return None
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise ValueError(
            f"seed must be one int (the simulator spawns every env's generator from it) or None, got {seed!r}"
        )
    return int(seed)


def _row(batch: Any, index: int) -> Any:
    """One env's part of a batched observation or info (0-d values as Python scalars)."""
    if isinstance(batch, dict):
        return {key: _row(value, index) for key, value in batch.items()}
    value = batch[index]
    if isinstance(value, np.ndarray):
        return value.copy()
    return value.item() if isinstance(value, np.generic) else value


def vector_info(info: dict[str, Any], mask: np.ndarray) -> dict[str, Any]:
    """Gymnasium's vector info layout: every key ``k`` paired with the bool mask ``_k`` of the envs that have it."""
    out: dict[str, Any] = {}
    for key, value in info.items():
        out[key] = vector_info(value, mask) if isinstance(value, dict) else value
        out[f"_{key}"] = mask.copy()
    return out


class SemanticExplorationEnv(gymnasium.Env[Observation, np.int64]):
    """One robot exploring an unknown building (``gymnasium.make("SemanticExploration-v0", ...)``).

    ``preset``: 'lite' or 'paper' (or a Preset), with ``overrides`` ``{"section.field": value}``; ``level``:
    'sensors' or 'maps'; ``split``: 'train', 'val' or 'test' buildings, ``building_pool`` of them;
    ``start_kind``: 'any', 'room' or 'corridor'; ``checkpoint``: the segmenter's weights ('shipped', 'none' or a
    file); ``render_mode``: None or 'rgb_array' (the camera frame). See the module doc for the spaces.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}

    def __init__(
        self,
        preset: str | Preset = "lite",
        level: str = "maps",
        split: str = "train",
        start_kind: str = "any",
        building_pool: int = 8,
        checkpoint: str = SHIPPED,
        overrides: dict[str, object] | None = None,
        device: str = "cpu",
        render_mode: str | None = None,
    ) -> None:
        if render_mode is not None:
            _check_choice("render_mode", render_mode, tuple(self.metadata["render_modes"]))
        self.render_mode = render_mode
        self.task = ExplorationTask(1, preset, level, split, start_kind, building_pool, checkpoint, overrides, device)
        self.observation_space = self.task.single_observation_space
        self.action_space = spaces.Discrete(NUM_ACTIONS)
        self._next_episode: tuple[Observation, dict[str, Any]] | None = None
        self._running = False

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Observation, dict[str, Any]]:
        seed = _seed_of(seed)
        check_options(options)
        super().reset(seed=seed)
        if seed is None and self._next_episode is not None:
            obs, info = self._next_episode
            self.task.camera = self.task.restart_camera
        else:
            fresh = seed if seed is not None or self.task.started else int(self.np_random.integers(2**63 - 1))
            obs, info = self.task.reset(fresh)
        self._next_episode = None
        self._running = True
        return _row(obs, 0), _row(info, 0)

    def step(self, action: Any) -> tuple[Observation, float, bool, bool, dict[str, Any]]:
        if not self._running:
            raise RuntimeError(
                "call reset() first: the episode has ended" if self.task.started else "call reset() before step()"
            )
        if not self.action_space.contains(action):
            raise ValueError(f"action must be an int in 0..{NUM_ACTIONS - 1} (Discrete({NUM_ACTIONS})), got {action!r}")
        out = self.task.step(np.array([int(action)], np.int64))
        truncated = bool(out.truncated[0])
        if truncated:
            assert out.restart_obs is not None and out.restart_info is not None
            self._next_episode = (out.restart_obs, out.restart_info)
            self._running = False
        return _row(out.obs, 0), float(out.reward[0]), False, truncated, _row(out.info, 0)

    def render(self) -> np.ndarray | None:
        """The camera frame of the last observation (uint8 [H, W, 3]) in 'rgb_array' mode, else None."""
        if self.render_mode != "rgb_array" or self.task.camera is None:
            return None
        return self.task.camera[0].copy()


class SemanticExplorationVectorEnv(VectorEnv[Observation, np.ndarray, np.ndarray]):
    """``num_envs`` robots in one batched simulator (``gymnasium.make_vec(..., vectorization_mode=
    "vector_entry_point")``): the arguments of :class:`SemanticExplorationEnv` plus ``autoreset_mode``."""

    def __init__(
        self,
        num_envs: int = 1,
        preset: str | Preset = "lite",
        level: str = "maps",
        split: str = "train",
        start_kind: str = "any",
        building_pool: int = 8,
        checkpoint: str = SHIPPED,
        overrides: dict[str, object] | None = None,
        device: str = "cpu",
        autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP,
        render_mode: str | None = None,
    ) -> None:
        modes = (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP)
        mode = next((m for m in modes if autoreset_mode in (m, m.value)), None)
        if mode is None:
            raise ValueError(
                f"unknown autoreset_mode {autoreset_mode!r}; known: {', '.join(m.value for m in modes)}"
                " (AutoresetMode.NEXT_STEP or SAME_STEP)"
            )
        if render_mode is not None:
            raise ValueError(f"the vector env does not render (render_mode must be None, got {render_mode!r})")
        self.metadata = {"autoreset_mode": mode, "render_modes": []}
        self.render_mode = None
        self.autoreset_mode = mode
        self.task = ExplorationTask(
            num_envs, preset, level, split, start_kind, building_pool, checkpoint, overrides, device
        )
        self.num_envs = self.task.num_envs
        self.single_observation_space = self.task.single_observation_space
        self.single_action_space = spaces.Discrete(NUM_ACTIONS)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._next_episodes: tuple[Observation, dict[str, Any]] | None = None

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Observation, dict[str, Any]]:
        seed = _seed_of(seed)
        check_options(options)
        super().reset(seed=seed)
        fresh = seed if seed is not None or self.task.started else int(self.np_random.integers(2**63 - 1))
        obs, info = self.task.reset(fresh)
        self._next_episodes = None
        return obs, vector_info(info, np.ones(self.num_envs, bool))

    def step(self, actions: Any) -> tuple[Observation, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        actions = check_actions(actions, self.num_envs)
        everyone = np.ones(self.num_envs, bool)
        nothing = np.zeros(self.num_envs, bool)
        if self._next_episodes is not None:  # NEXT_STEP, the call after the episodes ended: the actions are ignored
            obs, info = self._next_episodes
            self._next_episodes = None
            return obs, np.zeros(self.num_envs), nothing, nothing.copy(), vector_info(info, everyone)
        out = self.task.step(actions)
        if out.restart_obs is None or out.restart_info is None:
            return out.obs, out.reward, nothing, out.truncated, vector_info(out.info, everyone)
        if self.autoreset_mode == AutoresetMode.NEXT_STEP:
            self._next_episodes = (out.restart_obs, out.restart_info)
            return out.obs, out.reward, nothing, out.truncated, vector_info(out.info, out.truncated)
        final_obs = np.full(self.num_envs, None, dtype=object)
        for index in np.nonzero(out.truncated)[0]:
            final_obs[index] = _row(out.obs, int(index))
        info = vector_info(out.restart_info, everyone)
        info.update({
            "final_obs": final_obs,
            "_final_obs": out.truncated.copy(),
            "final_info": vector_info(out.info, out.truncated),
            "_final_info": out.truncated.copy(),
        })
        return out.restart_obs, out.reward, nothing, out.truncated, info
