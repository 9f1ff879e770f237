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
from torch.nn.functional import cross_entropy

from semantic_exploration.config import Preset
from semantic_exploration.mapping.mapper import NO_ACTION, Mapper, MoveReport, attempted_poses
from semantic_exploration.mapping.maps import MapState
from semantic_exploration.perception import build_segmenter, floor_confidence, predicted_floor, rgb_to_input
from semantic_exploration.policy import build_policy

__all__ = ["NO_ACTION", "AgentStep", "ExplorationAgent", "MoveReport", "Observed", "PolicyState", "attempted_poses",
           "build_agent", "per_frame_cross_entropy", "select_actions"]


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


@dataclass
class Observed:
    """One camera frame processed by a learning agent (ours or a learned baseline): what the trainer and the
    evaluation need of it, the same for every method."""

    maps: MapState
    """Maps after this frame."""
    newly_free: torch.Tensor
    """[B] BEM cells that turned free with this frame."""
    policy_input: torch.Tensor
    """[B, ...] what the policy acts on (map crops, or the camera frame for the recurrent baselines)."""
    seg_logits: torch.Tensor | None
    """[B, 4, H, W] segmentation logits where the method segments (the reward's falsely-free pixel term)."""
    aux_loss: torch.Tensor | None
    """[B] supervised loss of this frame (segmentation cross-entropy, ...) when labels were given, else None."""
    floor: torch.Tensor
    """[B, H, W] bool: the pixels the method took for floor."""


PolicyState = tuple[torch.Tensor, ...]
"""A policy's recurrent state, per robot along dim 0 (empty for the feed-forward actor-critic)."""


def per_frame_cross_entropy(seg_logits: torch.Tensor, labels: torch.Tensor) -> torch.Tensor:
    """[B] mean segmentation cross-entropy of each frame against the super-class ``labels`` [B, H, W]."""
    return cross_entropy(seg_logits, labels.to(seg_logits.device).long(), reduction="none").mean(dim=(1, 2))


class ExplorationAgent(nn.Module):
    """Segmentation network + floor projection + maps + actor-critic, for one preset."""

    recurrent = False
    """Whether the policy carries a state from step to step (see :data:`PolicyState`)."""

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

    def observe(
        self, obs: dict[str, torch.Tensor], move: MoveReport, maps: MapState, bfloat16: bool = False,
        labels: torch.Tensor | None = None,
    ) -> Observed:
        """One simulator observation (``rgb``, ``odom``) through segmentation, projection and maps; with the
        frame's super-class ``labels`` the segmentation cross-entropy too."""
        device = maps.aem.device
        seg_logits, confidence = self.perceive(obs["rgb"].to(device), bfloat16)
        maps, newly_free, crops = self.map_step(maps, confidence, obs["odom"].to(device), move)
        aux = per_frame_cross_entropy(seg_logits, labels) if labels is not None else None
        return Observed(maps, newly_free, crops, seg_logits, aux, predicted_floor(seg_logits))

    def initial_state(self, batch: int, device: torch.device | str = "cpu") -> PolicyState:
        """The policy state at an episode's first frame: none, the policy is feed-forward."""
        return ()

    def policy_step(
        self, policy_input: torch.Tensor, state: PolicyState, starts: torch.Tensor, bfloat16: bool = False
    ) -> tuple[torch.Tensor, torch.Tensor, PolicyState]:
        """(action logits [B, 6], value [B], next state) on ``policy_input``; ``starts`` [B] marks first frames."""
        logits, value = self.act(policy_input, bfloat16)
        return logits, value, state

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
