"""The paper's reward: new free cells, minus falsely-free pixels, minus a collision penalty."""

from __future__ import annotations

from dataclasses import dataclass

import torch

from semantic_exploration.config import RewardConfig
from semantic_exploration.perception.segmentation import FLOOR_CLASS, predicted_floor


@dataclass
class RewardTerms:
    """The three terms per robot, before weighting, and the weighted total."""

    newly_free_cells: torch.Tensor
    """[B] BEM cells that turned free this step."""
    false_free_pixels: torch.Tensor
    """[B] pixels predicted floor whose true label is not floor."""
    collisions: torch.Tensor
    """[B] 1 where the last move was refused."""
    total: torch.Tensor
    """[B] ``scale * (w_free * free - w_false * false - w_collision * collisions)``."""


def false_free_pixels(seg_logits: torch.Tensor, labels: torch.Tensor) -> torch.Tensor:
    """Per image, the pixels whose most likely class is floor but whose label is not."""
    floor = predicted_floor(seg_logits)
    return (floor & (labels.to(seg_logits.device) != FLOOR_CLASS)).flatten(1).sum(dim=1)


def exploration_reward(
    newly_free: torch.Tensor,
    seg_logits: torch.Tensor | None,
    labels: torch.Tensor,
    collided: torch.Tensor,
    cfg: RewardConfig,
) -> RewardTerms:
    """Weighted reward of one step for a batch of robots; ``seg_logits=None`` for a method that does not segment
    (its map comes from ground truth or depth, so it has no falsely-free pixels)."""
    free = newly_free.detach().to(torch.float32)
    if seg_logits is None:
        false = torch.zeros_like(free)
    else:
        false = false_free_pixels(seg_logits.detach(), labels).to(torch.float32)
    bumps = collided.to(device=free.device, dtype=torch.float32)
    total = cfg.scale * (cfg.new_free_cell * free - cfg.false_free_pixel * false - cfg.collision * bumps)
    return RewardTerms(free, false, bumps, total)
