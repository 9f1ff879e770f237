"""The whole method as one batched, differentiable step.

(rgb, reported pose, result of the last move, map state) -> segmentation -> floor confidence ->
projection -> AEM/BEM update -> egocentric crops -> actor-critic. Gradients of the policy loss reach
the segmentation weights through the floor confidence that the projection writes into the AEM.

In-process training calls :meth:`ExplorationAgent.forward`; the ROS nodes call its three stages
(:meth:`perceive`, :meth:`map_step`, :meth:`act`) one per node, so both run the same code.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from semantic_exploration.actions import ACTION_UNIT_DELTAS, Action
from semantic_exploration.config import Preset
from semantic_exploration.mapping.crops import egocentric_crops, window_crop_gradient
from semantic_exploration.mapping.maps import MapState, init_maps, reset_maps, update_maps
from semantic_exploration.mapping.occupancy import policy_input
from semantic_exploration.mapping.projection import FloorProjector
from semantic_exploration.perception import build_segmenter, floor_confidence, rgb_to_input
from semantic_exploration.policy import build_policy

NO_ACTION = -1
"""``MoveReport.last_action`` of the first frame of an episode."""

_TRANSLATIONS = (Action.FORWARD, Action.BACKWARD, Action.LEFT, Action.RIGHT)


@dataclass
class MoveReport:
    """What the robot base reports about the command it just executed (the bump signal)."""

    last_action: torch.Tensor
    """[B] long: the action just executed, NO_ACTION on the first frame of an episode."""
    collided: torch.Tensor
    """[B] bool: the move was refused and the robot did not move."""
    episode_start: torch.Tensor
    """[B] bool: this frame starts a new episode, so the maps start empty."""


@dataclass
class AgentStep:
    """Everything one agent step produces."""

    seg_logits: torch.Tensor
    """[B, 4, H, W] segmentation logits."""
    floor_confidence: torch.Tensor
    """[B, H, W] softmax probability of floor."""
    maps: MapState
    """Maps after this frame."""
    newly_free: torch.Tensor
    """[B] BEM cells that turned free with this frame."""
    policy_input: torch.Tensor
    """[B, n_scales, C, C] quantised crops, exactly what policy_node receives over ROS."""
    action_logits: torch.Tensor
    """[B, 6]."""
    value: torch.Tensor
    """[B] critic estimate."""


def attempted_poses(poses: torch.Tensor, actions: torch.Tensor, step_m: float, turn_rad: float) -> torch.Tensor:
    """Where each robot would be after ``actions`` from ``poses`` [B, 3] (ignoring NO_ACTION)."""
    unit = torch.as_tensor(ACTION_UNIT_DELTAS, dtype=poses.dtype, device=poses.device)
    delta = unit[actions.clamp(min=0)] * torch.tensor(
        [step_m, step_m, turn_rad], dtype=poses.dtype, device=poses.device
    )
    cos, sin = torch.cos(poses[:, 2]), torch.sin(poses[:, 2])
    return torch.stack(
        [
            poses[:, 0] + cos * delta[:, 0] - sin * delta[:, 1],
            poses[:, 1] + sin * delta[:, 0] + cos * delta[:, 1],
            poses[:, 2] + delta[:, 2],
        ],
        dim=1,
    )


class ExplorationAgent(nn.Module):
    """Segmentation network + floor projection + maps + actor-critic, for one preset."""

    def __init__(self, preset: Preset, generator: torch.Generator | None = None) -> None:
        super().__init__()
        self.preset = preset
        self.segmenter = build_segmenter(preset.network, generator)
        self.projector = FloorProjector(preset.camera, preset.map)
        self.policy = build_policy(preset.network, preset.map.crop_cells, len(preset.map.crop_scales), generator)

    def init_maps(self, batch: int, device: torch.device | str = "cpu") -> MapState:
        """Empty maps for ``batch`` robots."""
        return init_maps(batch, self.preset.map, torch.device(device))

    def perceive(self, rgb: torch.Tensor, bfloat16: bool = False) -> tuple[torch.Tensor, torch.Tensor]:
        """Segmentation logits [B, 4, H, W] and floor confidence [B, H, W] (float32) of uint8 RGB [B, H, W, 3].

        ``bfloat16`` runs the segmenter under autocast (TrainConfig.precision)."""
        with torch.autocast(rgb.device.type, dtype=torch.bfloat16, enabled=bfloat16):
            logits = self.segmenter(rgb_to_input(rgb))
        logits = logits.float()
        return logits, floor_confidence(logits)

    def map_step(
        self, maps: MapState, confidence: torch.Tensor, poses: torch.Tensor, move: MoveReport
    ) -> tuple[MapState, torch.Tensor, torch.Tensor]:
        """Fold one frame's floor confidence into the maps; returns (maps, newly free cells, policy input).

        The maps are updated in place and are never tracked by autograd: copying a full map per step (and
        back-propagating through it) would cost more than everything else. The gradient of the policy
        input reaches the floor confidence through this frame's projected evidence instead: crops are
        linear in the map, so crop(A_t) = crop(A_{t-1} + M_t) has the derivative of crop(M_t). Evidence
        of earlier frames enters as a constant, i.e. the map's gradient is truncated to the current frame.
        """
        robot, map_cfg = self.preset.robot, self.preset.map
        poses = poses.to(torch.float32)
        maps = reset_maps(maps, move.episode_start, in_place=True)
        is_translation = torch.zeros_like(move.collided)
        for action in _TRANSLATIONS:
            is_translation |= move.last_action == int(action)
        moved = move.episode_start | (is_translation & ~move.collided)
        bumped = move.collided & is_translation & ~move.episode_start
        target = attempted_poses(poses, move.last_action, robot.step_m, robot.turn_rad)
        frame = self.projector.project(confidence, poses)
        with torch.no_grad():
            maps, newly_free = update_maps(
                maps, frame.detached(), poses, moved, bumped, target, robot, map_cfg, in_place=True
            )
            crops = egocentric_crops(maps.aem, poses, map_cfg)
        if frame.confidence.requires_grad:
            evidence = frame.evidence(map_cfg.size_cells)
            gradient_path = window_crop_gradient(evidence, poses, map_cfg, origin=(frame.row0, frame.col0))
            # The value stays exactly crop(A_t); only the gradient of crop(M_t) flows, scaled as configured.
            crops = crops + self.preset.train.segmenter_policy_grad * gradient_path
        return maps, newly_free, policy_input(crops, map_cfg.aem_saturation)

    def act(self, policy_input_crops: torch.Tensor, bfloat16: bool = False) -> tuple[torch.Tensor, torch.Tensor]:
        """Action logits [B, 6] and value [B] (float32) from the quantised crops; ``bfloat16``: the policy trunk
        under autocast (TrainConfig.precision)."""
        return self.policy(policy_input_crops, bfloat16)

    def forward(self, rgb: torch.Tensor, poses: torch.Tensor, move: MoveReport, maps: MapState) -> AgentStep:
        """One full step for a batch of robots."""
        seg_logits, confidence = self.perceive(rgb)
        maps, newly_free, crops = self.map_step(maps, confidence, poses, move)
        logits, value = self.act(crops)
        return AgentStep(seg_logits, confidence, maps, newly_free, crops, logits, value)


def select_actions(
    logits: torch.Tensor, generator: torch.Generator | None = None, greedy: bool = False
) -> torch.Tensor:
    """Sample (or take the most likely) action per robot; the generator makes it reproducible."""
    if greedy:
        return logits.argmax(dim=-1)
    probs = torch.softmax(logits.detach().to(torch.float64), dim=-1)
    return torch.multinomial(probs, 1, generator=generator).squeeze(-1)


def build_agent(
    preset: Preset, seed: int = 0, checkpoint: str | None = None, device: torch.device | str = "cpu"
) -> ExplorationAgent:
    """The agent with weights initialised from ``seed`` (so every process builds the same ones) or loaded
    from ``checkpoint``; in eval mode on ``device``."""
    from semantic_exploration.checkpoint import load_agent_part

    agent = ExplorationAgent(preset, torch.Generator().manual_seed(seed))
    if checkpoint:
        load_agent_part(agent.segmenter, checkpoint, preset, "segmenter")
        load_agent_part(agent.policy, checkpoint, preset, "policy")
    return agent.to(torch.device(device)).eval()
