"""Actor-critic on the egocentric map crops: a convolutional trunk, a spatial head, action logits and a value.

Input: float [B, n_scales, C, C] in [-1, 1], one channel per crop scale, the robot on the centre cell.

* ``paper``: ResNet-18 trunk with ``n_scales`` input channels (9x9x512 features at C = 257).
* ``lite``: four 3x3 stride-2 convolutions (widths w, 2w, 4w, 4w with w = ``policy_width``):
  65 -> 33 -> 17 -> 9 -> 5 cells.

The features are **flattened, not pooled**: global pooling would throw away where free space, walls
and visited cells lie relative to the robot, which is what decides between the six moves. A 1x1 conv
first reduces the channels (512 -> 32 for ResNet-18) so the flattened vector stays small (2,592 at
9x9), then one hidden layer feeds the actor (6 logits, in ``actions.Action`` order) and the critic.

Normalisation: the ResNet-18 trunk uses GroupNorm instead of BatchNorm. A2C computes log-probabilities
on rollout batches; BatchNorm would make them depend on the batch and on train/eval mode, so the policy
that is optimised would not be the one that acted. The lite trunk has no normalisation at all.
Initialisation follows cleanrl: orthogonal with gain sqrt(2) for the head's hidden layers (and the
lite convolutions), 0.01 for the actor (near-uniform first policy), 1 for the critic, zero biases.
"""

from __future__ import annotations

import itertools
import math

import torch
from torch import nn

from semantic_exploration.actions import NUM_ACTIONS
from semantic_exploration.config import NetworkConfig
from semantic_exploration.networks.resnet import ResNet, group_norm, halved_size, resnet18

REDUCED_CHANNELS = 32
"""Channels of the 1x1 conv between the trunk and the flatten."""
HIDDEN_UNITS = 512
"""Width of the hidden layer shared by actor and critic."""
ACTOR_GAIN = 0.01
CRITIC_GAIN = 1.0
HIDDEN_GAIN = math.sqrt(2.0)


def _orthogonal(layer: nn.Conv2d | nn.Linear, gain: float, generator: torch.Generator | None) -> None:
    """Orthogonal weights with ``gain`` and zero bias (cleanrl's ``layer_init``)."""
    nn.init.orthogonal_(layer.weight, gain, generator=generator)
    if layer.bias is not None:
        nn.init.zeros_(layer.bias)


class LiteConvTrunk(nn.Module):
    """Four 3x3 stride-2 convs with ReLU; each maps n cells to ceil(n / 2), so odd crops keep a centre."""

    def __init__(self, in_channels: int, width: int, generator: torch.Generator | None = None) -> None:
        super().__init__()
        channels = (in_channels, width, 2 * width, 4 * width, 4 * width)
        layers: list[nn.Module] = []
        for layer_in, layer_out in itertools.pairwise(channels):
            conv = nn.Conv2d(layer_in, layer_out, 3, stride=2, padding=1)
            _orthogonal(conv, HIDDEN_GAIN, generator)
            layers += [conv, nn.ReLU(inplace=True)]
        self.layers = nn.Sequential(*layers)
        self.num_downsamplings = len(channels) - 1
        self.out_channels = channels[-1]
        """Channels of the returned feature map."""

    def output_size(self, input_size: int) -> int:
        """Edge of the feature map for a square input of edge ``input_size``."""
        return halved_size(input_size, self.num_downsamplings)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """[B, in_channels, C, C] -> [B, out_channels, C', C'] with C' = output_size(C)."""
        return self.layers(x)


class ActorCritic(nn.Module):
    """Trunk -> 1x1 reduce -> flatten -> hidden layer -> (action logits, state value)."""

    def __init__(
        self,
        trunk: ResNet | LiteConvTrunk,
        crop_cells: int,
        num_actions: int = NUM_ACTIONS,
        generator: torch.Generator | None = None,
    ) -> None:
        """Wrap an initialised ``trunk`` for crops of edge ``crop_cells``; the head is initialised here."""
        super().__init__()
        self.trunk = trunk
        reduce = nn.Conv2d(trunk.out_channels, REDUCED_CHANNELS, 1)
        hidden = nn.Linear(REDUCED_CHANNELS * trunk.output_size(crop_cells) ** 2, HIDDEN_UNITS)
        self.actor = nn.Linear(HIDDEN_UNITS, num_actions)
        self.critic = nn.Linear(HIDDEN_UNITS, 1)
        for layer in (reduce, hidden):
            _orthogonal(layer, HIDDEN_GAIN, generator)
        _orthogonal(self.actor, ACTOR_GAIN, generator)
        _orthogonal(self.critic, CRITIC_GAIN, generator)
        self.head = nn.Sequential(reduce, nn.ReLU(inplace=True), nn.Flatten(), hidden, nn.ReLU(inplace=True))

    def forward(self, crops: torch.Tensor, bfloat16: bool = False) -> tuple[torch.Tensor, torch.Tensor]:
        """Crops [B, n_scales, C, C] in [-1, 1] -> (action logits [B, num_actions], value [B]).

        ``bfloat16`` runs the trunk under autocast in channels-last memory (oneDNN's fast layout for it); the
        head, whose outputs are the log-probabilities and values of the loss, stays float32."""
        if bfloat16:
            with torch.autocast(crops.device.type, dtype=torch.bfloat16):
                trunk = self.trunk(crops.contiguous(memory_format=torch.channels_last))
            trunk = trunk.float()
        else:
            trunk = self.trunk(crops)
        features = self.head(trunk)
        return self.actor(features), self.critic(features).squeeze(-1)


def build_policy(
    cfg: NetworkConfig, crop_cells: int, num_scales: int, generator: torch.Generator | None = None
) -> ActorCritic:
    """The actor-critic of ``cfg.policy_trunk`` ('resnet18' or 'lite') for crops [B, num_scales, C, C].

    ``generator=None`` draws from torch's global RNG, so ``torch.manual_seed`` also makes it repeatable.
    """
    trunk: ResNet | LiteConvTrunk
    if cfg.policy_trunk == "resnet18":
        trunk = resnet18(in_channels=num_scales, norm_layer=group_norm, generator=generator)
    elif cfg.policy_trunk == "lite":
        trunk = LiteConvTrunk(num_scales, cfg.policy_width, generator)
    else:
        raise ValueError(f"unknown policy_trunk {cfg.policy_trunk!r}; expected 'resnet18' or 'lite'")
    return ActorCritic(trunk, crop_cells, generator=generator)
