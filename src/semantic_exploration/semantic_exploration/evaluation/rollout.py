"""Whole episodes of the in-process agent loop, batched over robots: the one episode runner of the evaluation,
the ROS graph's reference test, the Gymnasium scoring test and the graph benchmark.

The same loop the ROS graph runs, node by node: frame -> perception and maps -> action -> env step, and after
the last action the final frame is mapped (no action follows it) and the BEM is scored.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import cv2
import numpy as np
import torch

from semantic_exploration.agent import NO_ACTION, ExplorationAgent
from semantic_exploration.baselines.learned import LearningAgent
from semantic_exploration.config import MapConfig
from semantic_exploration.evaluation.methods import GROUND_TRUTH, OWN, Method, StepInputs
from semantic_exploration.mapping.mapper import move_report
from semantic_exploration.mapping.maps import MapState
from semantic_exploration.sim.building import Building
from semantic_exploration.sim.classes import SuperClass
from semantic_exploration.sim.env import ExplorationVectorEnv
from semantic_exploration.sim.score import OdomMapScorer, odom_cells_to_world


@dataclass
class MethodEpisodes:
    """One episode per robot of one method, with the metrics at every step (index t: after t actions)."""

    method: str
    start_kind: list[str]
    """'room' or 'corridor' per robot."""
    building_seed: np.ndarray
    """[B] int: the building of each episode."""
    start_pose: np.ndarray
    """[B, 3] world start poses."""
    actions: np.ndarray
    """[B, T] int."""
    odom_poses: np.ndarray
    """[B, T + 1, 3] reported poses of every frame."""
    true_poses: np.ndarray
    """[B, T + 1, 3] true world poses of every frame."""
    correct_m2: np.ndarray
    """[B, T + 1] free map area that is truly free."""
    false_m2: np.ndarray
    """[B, T + 1] free map area that is not."""
    coverage: np.ndarray
    """[B, T + 1] fraction of the free area reachable from the start that the map marks free (%Cov / 100)."""
    collisions: np.ndarray
    """[B, T + 1] refused moves so far."""
    reachable_m2: np.ndarray
    """[B] the free area reachable from the start, within the map's extent."""
    bem: np.ndarray
    """[B, S, S] bool: the final map's free cells (BEM less the bumped cells, as /map encodes it)."""

    @property
    def score_m2(self) -> np.ndarray:
        """[B, T + 1] the paper's score: correct minus falsely-free area."""
        return self.correct_m2 - self.false_m2


class EpisodeGroundTruth:
    """The ground truth under every odom-map cell of a batch of episodes: truly free, and free and reachable from
    the start (the 4-connected free area of the start cell), so a map is scored by two masked counts per step."""

    def __init__(self, env: ExplorationVectorEnv, info: dict, map_cfg: MapConfig) -> None:
        size = map_cfg.size_cells
        truly_free, reachable = [], []
        for start_pose, index in zip(info["start_pose"], info["building_index"], strict=True):
            building = env.buildings[int(index)]
            scorer = OdomMapScorer(building, np.asarray(start_pose), size, map_cfg.cell_m)
            rows, cols = np.indices((size, size)).reshape(2, -1)
            cells = building.world_to_cell(odom_cells_to_world(rows, cols, size, map_cfg.cell_m, start_pose))
            start_cell = building.world_to_cell(np.asarray(start_pose)[None, :2])[0]
            component = free_component(building, (int(start_cell[0]), int(start_cell[1])))
            inside = (cells[:, 0] >= 0) & (cells[:, 0] < building.shape[0]) & (cells[:, 1] >= 0) & (
                cells[:, 1] < building.shape[1])
            reach = np.zeros(len(cells), bool)
            reach[inside] = component[cells[inside, 0], cells[inside, 1]]
            truly_free.append(scorer.truly_free)
            reachable.append(reach.reshape(size, size))
        self.truly_free = torch.from_numpy(np.stack(truly_free))
        self.reachable = torch.from_numpy(np.stack(reachable))
        self.cell_area_m2 = map_cfg.cell_m**2
        self.reachable_m2 = self.reachable.sum(dim=(1, 2)).double().numpy() * self.cell_area_m2

    def measure(self, maps: MapState) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(correct_m2, false_m2, coverage) [B] of the maps' free cells (BEM less bumped)."""
        free = (maps.bem & ~maps.bumped).cpu()
        free_cells = free.sum(dim=(1, 2)).double()
        correct = (free & self.truly_free).sum(dim=(1, 2)).double()
        covered = (free & self.reachable).sum(dim=(1, 2)).double()
        area = self.cell_area_m2
        coverage = covered.numpy() / np.maximum(self.reachable_m2 / area, 1.0)
        return correct.numpy() * area, (free_cells - correct).numpy() * area, coverage


_COMPONENTS: dict[int, np.ndarray] = {}


def free_component(building: Building, cell: tuple[int, int]) -> np.ndarray:
    """bool [H, W]: the 4-connected free area of ``building`` that contains ``cell``."""
    if building.seed not in _COMPONENTS:
        _COMPONENTS[building.seed] = cv2.connectedComponents(building.free.astype(np.uint8), connectivity=4)[1]
    labels = _COMPONENTS[building.seed]
    label = labels[cell]
    return labels == label if label else np.zeros_like(building.free)


@torch.no_grad()
def run_method_episodes(
    agent: LearningAgent, env: ExplorationVectorEnv, method: Method, seed: int,
    progress: Callable[[int], None] | None = None,
) -> MethodEpisodes:
    """One full episode of ``method`` for each of the env's robots, from ``env.reset(seed=seed)``, with the
    method's perception and controller, measured after every frame; actions are drawn from a generator seeded
    with ``seed``, as the nodes seed theirs. For a method with OWN perception ``agent`` is that method's agent
    (its maps, policy and recurrent state)."""
    generator = torch.Generator().manual_seed(seed)
    obs, info = env.reset(seed=seed)
    batch, steps = env.num_envs, env.episode_steps
    preset = agent.preset
    device = next(agent.parameters()).device
    controller = method.make_controller(batch, preset)
    truth = EpisodeGroundTruth(env, info, preset.map)
    start_kind, building_seed = list(info["start_kind"]), info["building_seed"].copy()
    start_pose = info["start_pose"].copy()
    maps = agent.init_maps(batch, device)
    own = method.perception == OWN
    policy_state = agent.initial_state(batch, device)
    starts = torch.ones(batch, dtype=torch.bool)
    last_actions = torch.full((batch,), NO_ACTION, dtype=torch.long)
    actions_taken: list[np.ndarray] = []
    odom, true_pose = [obs["odom"].cpu().numpy()], [info["true_pose"].copy()]
    correct, false, coverage, collisions = [], [], [], [np.zeros(batch, np.int64)]
    for t in range(steps + 1):
        move = move_report(obs, last_actions, device)
        if own:
            observed = agent.observe(obs, move, maps)
            maps, crops, floor_mask = observed.maps, observed.policy_input, observed.floor
        else:
            assert isinstance(agent, ExplorationAgent)
            if method.perception == GROUND_TRUTH:
                floor_mask = obs["labels"] == int(SuperClass.FLOOR)
                confidence = floor_mask.to(torch.float32)
            else:
                logits, confidence = agent.perceive(obs["rgb"].to(device))
                floor_mask = logits.argmax(dim=1) == int(SuperClass.FLOOR)
            maps, _, crops = agent.map_step(maps, confidence.to(device), obs["odom"].to(device), move)
        measured = truth.measure(maps)
        correct.append(measured[0])
        false.append(measured[1])
        coverage.append(measured[2])
        if t == steps:
            break
        policy_logits = None
        if controller.uses_policy:
            policy_logits, _, policy_state = agent.policy_step(crops, policy_state, starts)
            policy_logits, starts = policy_logits.cpu(), torch.zeros_like(starts)
        chosen = controller.act(StepInputs(
            step=t, poses=obs["odom"].cpu().numpy(), collided=obs["collided"].cpu().numpy(), maps=maps,
            floor=floor_mask.cpu().numpy(), logits=policy_logits, generator=generator,
        ))
        last_actions = torch.as_tensor(chosen, dtype=torch.long)
        actions_taken.append(chosen.copy())
        obs, _, _, truncated, info = env.step(chosen)
        if bool(truncated.all()):
            obs, info = info["final_obs"], info["final_info"]
        odom.append(obs["odom"].cpu().numpy())
        true_pose.append(info["true_pose"].copy())
        collisions.append(collisions[-1] + obs["collided"].cpu().numpy().astype(np.int64))
        if progress is not None:
            progress(batch)
    return MethodEpisodes(
        method=method.name, start_kind=start_kind, building_seed=building_seed, start_pose=start_pose,
        actions=np.stack(actions_taken, axis=1), odom_poses=np.stack(odom, axis=1),
        true_poses=np.stack(true_pose, axis=1), correct_m2=np.stack(correct, axis=1),
        false_m2=np.stack(false, axis=1), coverage=np.stack(coverage, axis=1),
        collisions=np.stack(collisions, axis=1), reachable_m2=truth.reachable_m2,
        bem=(maps.bem & ~maps.bumped).cpu().numpy(),
    )
