"""The paper's recurrent baselines' actor-critic: the current camera frame -> CNN -> LSTM -> (logits, value).

The paper's RGB+LSTM and depth+LSTM "simply use the current frame as the state of the actor-critic network,
inside which is ResNet-50 followed by LSTM". Here:

* ``paper``: a ResNet-50 trunk (GroupNorm, for the reason given in :mod:`.actor_critic`), globally pooled.
* ``lite``: :class:`~.actor_critic.LiteConvTrunk` (four 3x3 stride-2 convs), flattened (32 -> 2x2 cells).

Then one hidden layer, an ``LSTMCell`` and the actor and critic heads (cleanrl's initialisation, as the
feed-forward policy). The LSTM state is carried from step to step by the caller and zeroed where an episode
starts (``starts``), so one call per step and :meth:`RecurrentActorCritic.unroll` over a sequence agree.
"""

from __future__ import annotations

import torch
from torch import nn

from semantic_exploration.actions import NUM_ACTIONS
from semantic_exploration.config import NetworkConfig
from semantic_exploration.networks.resnet import group_norm, resnet50
from semantic_exploration.policy.actor_critic import (
    ACTOR_GAIN,
    CRITIC_GAIN,
    HIDDEN_GAIN,
    LiteConvTrunk,
    _orthogonal,
)

LSTM_UNITS = 256
"""Width of the LSTM state (h and c)."""

LSTMState = tuple[torch.Tensor, torch.Tensor]
"""(h, c), each [B, LSTM_UNITS]."""


class RecurrentActorCritic(nn.Module):
    """Image trunk -> hidden layer -> LSTMCell -> (action logits, state value)."""

    def __init__(
        self,
        trunk: nn.Module,
        feature_size: int,
        pool: bool,
        num_actions: int = NUM_ACTIONS,
        generator: torch.Generator | None = None,
    ) -> None:
        """``feature_size``: length of the trunk's output once pooled (``pool``) or flattened."""
        super().__init__()
        self.trunk = trunk
        self.pool = pool
        hidden = nn.Linear(feature_size, LSTM_UNITS)
        _orthogonal(hidden, HIDDEN_GAIN, generator)
        self.encoder = nn.Sequential(hidden, nn.ReLU(inplace=True))
        self.lstm = nn.LSTMCell(LSTM_UNITS, LSTM_UNITS)
        for name, parameter in self.lstm.named_parameters():
            if name.startswith("weight"):
                nn.init.orthogonal_(parameter, 1.0, generator=generator)
            else:
                nn.init.zeros_(parameter)
        self.actor = nn.Linear(LSTM_UNITS, num_actions)
        self.critic = nn.Linear(LSTM_UNITS, 1)
        _orthogonal(self.actor, ACTOR_GAIN, generator)
        _orthogonal(self.critic, CRITIC_GAIN, generator)

    @staticmethod
    def initial_state(batch: int, device: torch.device | str = "cpu") -> LSTMState:
        """Zero (h, c) for ``batch`` robots: the state at an episode's first frame."""
        zeros = torch.zeros(batch, LSTM_UNITS, device=device)
        return zeros, zeros.clone()

    def forward(
        self, images: torch.Tensor, state: LSTMState, starts: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, torch.Tensor, LSTMState]:
        """One step: images [B, C, H, W], the state after the previous step, and [B] bool ``starts`` (this frame
        begins an episode, so the state is zeroed first) -> (logits [B, 6], value [B], next state)."""
        h, c = state
        if starts is not None:
            keep = (~starts.to(device=h.device, dtype=torch.bool)).to(h.dtype)[:, None]
            h, c = h * keep, c * keep
        features = self.trunk(images)
        features = features.mean(dim=(2, 3)) if self.pool else features.flatten(1)
        h, c = self.lstm(self.encoder(features), (h, c))
        return self.actor(h), self.critic(h).squeeze(-1), (h, c)

    def unroll(
        self, images: torch.Tensor, state: LSTMState, starts: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, LSTMState]:
        """A sequence: images [T, B, C, H, W], starts [T, B] -> (logits [T, B, 6], values [T, B], final state).
        The trunk runs once over all T * B frames; the LSTM steps through time."""
        steps, batch = images.shape[:2]
        features = self.trunk(images.flatten(0, 1))
        features = features.mean(dim=(2, 3)) if self.pool else features.flatten(1)
        encoded = self.encoder(features).view(steps, batch, -1)
        h, c = state
        outputs = []
        for t in range(steps):
            keep = (~starts[t].to(device=h.device, dtype=torch.bool)).to(h.dtype)[:, None]
            h, c = self.lstm(encoded[t], (h * keep, c * keep))
            outputs.append(h)
        hidden = torch.stack(outputs)
        return self.actor(hidden), self.critic(hidden).squeeze(-1), (h, c)


def build_recurrent_policy(
    cfg: NetworkConfig, in_channels: int, image_size: tuple[int, int], generator: torch.Generator | None = None
) -> RecurrentActorCritic:
    """The recurrent actor-critic of ``cfg.policy_trunk`` ('resnet18' selects the paper's ResNet-50, as the
    paper's baselines use; 'lite' the small CNN) for images [B, in_channels, H, W] of ``image_size``."""
    if cfg.policy_trunk == "resnet18":
        resnet = resnet50(in_channels=in_channels, norm_layer=group_norm, generator=generator)
        return RecurrentActorCritic(resnet, resnet.out_channels, pool=True, generator=generator)
    if cfg.policy_trunk == "lite":
        trunk = LiteConvTrunk(in_channels, cfg.policy_width, generator)
        height, width = (trunk.output_size(size) for size in image_size)
        return RecurrentActorCritic(trunk, trunk.out_channels * height * width, pool=False, generator=generator)
    raise ValueError(f"unknown policy_trunk {cfg.policy_trunk!r}; expected 'resnet18' or 'lite'")
