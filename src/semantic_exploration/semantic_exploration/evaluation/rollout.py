"""Whole episodes of the in-process agent loop, batched over robots.

The same loop the ROS graph runs, node by node: frame -> agent step -> action -> env step, and after
the last action the final frame is mapped (no action follows it) and the BEM is scored.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch

from semantic_exploration.actions import NUM_ACTIONS
from semantic_exploration.agent import NO_ACTION, ExplorationAgent, MoveReport, select_actions
from semantic_exploration.mapping.occupancy import decode_bem, encode_bem
from semantic_exploration.sim.env import ExplorationVectorEnv
from semantic_exploration.sim.score import score_odom_map

ActionSource = Callable[[torch.Tensor, torch.Generator], torch.Tensor]
"""(action logits [B, 6], generator) -> actions [B]."""


def policy_actions(greedy: bool = False) -> ActionSource:
    """Actions from the agent's policy (sampled, or most likely)."""
    return lambda logits, generator: select_actions(logits, generator, greedy)


def uniform_random_actions(logits: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
    """The Random baseline: every action equally likely, same sensor and map as the agent."""
    return torch.randint(0, NUM_ACTIONS, (logits.shape[0],), generator=generator)


def move_report(obs: dict[str, torch.Tensor], last_actions: torch.Tensor) -> MoveReport:
    """The base's report of the move that produced ``obs`` (NO_ACTION where an episode starts)."""
    starts = obs["episode_start"].to(torch.bool)
    actions = torch.where(starts.cpu(), torch.full_like(last_actions, NO_ACTION), last_actions)
    return MoveReport(last_action=actions, collided=obs["collided"].to(torch.bool), episode_start=starts)


@dataclass
class EpisodeResult:
    """One episode per robot."""

    actions: np.ndarray
    """[B, T] int: the actions taken."""
    poses: np.ndarray
    """[B, T + 1, 3] reported (odom) poses of every frame."""
    bem: np.ndarray
    """[B, S, S] bool: the final map's free cells (BEM less the bumped cells, as /map encodes it)."""
    correct_m2: np.ndarray
    """[B] free map area that is truly free."""
    false_m2: np.ndarray
    """[B] free map area that is not."""
    collisions: np.ndarray
    """[B] refused moves."""
    start_kind: list[str]
    """'room' or 'corridor' per robot."""

    @property
    def score_m2(self) -> np.ndarray:
        """The paper's score: correct minus falsely-free area."""
        return self.correct_m2 - self.false_m2


@torch.no_grad()
def run_episodes(
    agent: ExplorationAgent,
    env: ExplorationVectorEnv,
    seed: int,
    choose: ActionSource,
    generator: torch.Generator | None = None,
) -> EpisodeResult:
    """One full episode for each of the env's robots, from ``env.reset(seed=seed)``."""
    generator = generator or torch.Generator().manual_seed(seed)
    obs, info = env.reset(seed=seed)
    batch, steps = env.num_envs, env.episode_steps
    device = next(agent.parameters()).device
    maps = agent.init_maps(batch, device)
    last_actions = torch.full((batch,), NO_ACTION, dtype=torch.long)
    actions_taken, poses, collisions = [], [obs["odom"].cpu().numpy()], np.zeros(batch, dtype=np.int64)
    start_kind = list(info["start_kind"])
    for _ in range(steps):
        step = agent(obs["rgb"].to(device), obs["odom"].to(device), _on(move_report(obs, last_actions), device), maps)
        maps = step.maps
        last_actions = choose(step.action_logits.cpu(), generator).to(torch.long)
        actions_taken.append(last_actions.numpy().copy())
        obs, _, _, truncated, info = env.step(last_actions.numpy())
        if bool(truncated.all()):
            obs, info = info["final_obs"], info["final_info"]
        poses.append(obs["odom"].cpu().numpy())
        collisions += obs["collided"].cpu().numpy().astype(np.int64)
    _, confidence = agent.perceive(obs["rgb"].to(device))
    maps, _, _ = agent.map_step(maps, confidence, obs["odom"].to(device), _on(move_report(obs, last_actions), device))
    # Score what the map says over ROS: a cell a move bumped into is occupied even if it once looked free.
    bem, _ = decode_bem(encode_bem(maps.bem.cpu().numpy(), maps.bumped.cpu().numpy()))
    scores = [
        score_odom_map(bem[i], agent.preset.map.cell_m, np.asarray(info["start_pose"][i]), env.buildings[int(b)])
        for i, b in enumerate(info["building_index"])
    ]
    return EpisodeResult(
        actions=np.stack(actions_taken, axis=1),
        poses=np.stack(poses, axis=1),
        bem=bem,
        correct_m2=np.array([s.correct_m2 for s in scores]),
        false_m2=np.array([s.false_m2 for s in scores]),
        collisions=collisions,
        start_kind=start_kind,
    )


def _on(move: MoveReport, device: torch.device) -> MoveReport:
    return MoveReport(move.last_action.to(device), move.collided.to(device), move.episode_start.to(device))
