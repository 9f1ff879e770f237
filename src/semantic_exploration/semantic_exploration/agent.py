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

from semantic_exploration.config import Preset
from semantic_exploration.mapping.mapper import NO_ACTION, Mapper, MoveReport, attempted_poses
from semantic_exploration.mapping.maps import MapState
from semantic_exploration.perception import build_segmenter, floor_confidence, rgb_to_input
from semantic_exploration.policy import build_policy

__all__ = ["NO_ACTION", "AgentStep", "ExplorationAgent", "MoveReport", "attempted_poses", "build_agent",
           "select_actions"]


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


class ExplorationAgent(nn.Module):
    """Segmentation network + floor projection + maps + actor-critic, for one preset."""

    def __init__(self, preset: Preset, generator: torch.Generator | None = None) -> None:
        super().__init__()
        self.preset = preset
        self.segmenter = build_segmenter(preset.network, generator)
        self.mapper = Mapper(preset)
        self.projector = self.mapper.projector
        self.policy = build_policy(preset.network, preset.map.crop_cells, len(preset.map.crop_scales), generator)

    def init_maps(self, batch: int, device: torch.device | str = "cpu") -> MapState:
        """Empty maps for ``batch`` robots."""
        return self.mapper.init_maps(batch, device)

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
        See :meth:`Mapper.step`."""
        return self.mapper.step(maps, confidence, poses, move)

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
