"""Actor-critic: shapes for both presets, head initialisation, seeding, batch independence."""

from __future__ import annotations

import dataclasses

import pytest
import torch

from semantic_exploration.actions import NUM_ACTIONS
from semantic_exploration.config import LITE, PAPER, Preset
from semantic_exploration.policy import build_policy


def _crops(batch: int, num_scales: int, cells: int, seed: int = 0) -> torch.Tensor:
    return torch.rand(batch, num_scales, cells, cells, generator=torch.Generator().manual_seed(seed)) * 2 - 1


@pytest.mark.parametrize(("preset", "cells"), [(LITE, LITE.map.crop_cells), (PAPER, 65), (PAPER, PAPER.map.crop_cells)])
def test_logits_and_value_shapes(preset: Preset, cells: int) -> None:
    num_scales = len(preset.map.crop_scales)
    policy = build_policy(preset.network, cells, num_scales, torch.Generator().manual_seed(0))
    with torch.no_grad():
        logits, value = policy(_crops(2, num_scales, cells))
    assert logits.shape == (2, NUM_ACTIONS) == (2, 6)
    assert value.shape == (2,)
    assert torch.isfinite(logits).all() and torch.isfinite(value).all()


def test_lite_features_keep_the_robot_on_the_centre_cell() -> None:
    policy = build_policy(LITE.network, 65, 2)
    assert policy.trunk.output_size(65) == 5
    assert policy.head[3].in_features == 32 * 5 * 5


def test_actor_head_starts_near_uniform() -> None:
    policy = build_policy(LITE.network, 65, 2, torch.Generator().manual_seed(1))
    with torch.no_grad():
        logits, _ = policy(_crops(4, 2, 65))
    probabilities = torch.softmax(logits, dim=-1)
    assert (probabilities - 1 / NUM_ACTIONS).abs().max() < 0.02
    assert torch.all(policy.actor.bias == 0) and torch.all(policy.critic.bias == 0)
    # Orthogonal rows scaled by the gain: W W^T = gain^2 I for the 6 x 512 actor matrix.
    gram = policy.actor.weight @ policy.actor.weight.T
    torch.testing.assert_close(gram, 0.01**2 * torch.eye(NUM_ACTIONS), atol=1e-7, rtol=1e-4)


def test_same_seed_same_weights_and_outputs() -> None:
    crops = _crops(3, 2, 65)
    outputs = []
    for _ in range(2):
        torch.manual_seed(11)
        with torch.no_grad():
            outputs.append(build_policy(LITE.network, 65, 2)(crops))
    assert torch.equal(outputs[0][0], outputs[1][0]) and torch.equal(outputs[0][1], outputs[1][1])
    seeded = [build_policy(PAPER.network, 65, 2, torch.Generator().manual_seed(2)) for _ in range(2)]
    for first, second in zip(seeded[0].state_dict().values(), seeded[1].state_dict().values(), strict=True):
        assert torch.equal(first, second)


@pytest.mark.parametrize("preset", [LITE, PAPER])
def test_outputs_do_not_depend_on_the_batch_or_mode(preset: Preset) -> None:
    policy = build_policy(preset.network, 33, 2, torch.Generator().manual_seed(3))
    crops = _crops(4, 2, 33)
    with torch.no_grad():
        batched_logits, batched_value = policy.train()(crops)
        single_logits, single_value = policy.eval()(crops[:1])
    torch.testing.assert_close(single_logits, batched_logits[:1])
    torch.testing.assert_close(single_value, batched_value[:1])


def test_unknown_trunk_is_rejected() -> None:
    with pytest.raises(ValueError, match="policy_trunk"):
        build_policy(dataclasses.replace(LITE.network, policy_trunk="vgg"), 65, 2)
