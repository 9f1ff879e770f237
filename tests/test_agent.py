"""The composed agent: shapes, gradient flow from the policy into segmentation, determinism."""

import math

import pytest
import torch

from semantic_exploration.agent import NO_ACTION, MoveReport, attempted_poses, build_agent, select_actions
from semantic_exploration.config import LITE, with_overrides

PRESET = with_overrides(
    LITE,
    {"camera.width": 32, "camera.height": 32, "map.size_cells": 161, "map.crop_cells": 33,
     "train.segmenter_policy_grad": 1.0},
)  # fmt: skip


def first_step(batch: int) -> MoveReport:
    return MoveReport(
        last_action=torch.full((batch,), NO_ACTION),
        collided=torch.zeros(batch, dtype=torch.bool),
        episode_start=torch.ones(batch, dtype=torch.bool),
    )


def test_step_shapes() -> None:
    agent = build_agent(PRESET)
    rgb = torch.randint(0, 256, (3, 32, 32, 3), dtype=torch.uint8)
    step = agent(rgb, torch.zeros(3, 3, dtype=torch.float64), first_step(3), agent.init_maps(3))
    assert step.seg_logits.shape == (3, 4, 32, 32)
    assert step.floor_confidence.shape == (3, 32, 32)
    assert step.policy_input.shape == (3, 2, 33, 33)
    assert step.action_logits.shape == (3, 6) and step.value.shape == (3,)
    assert step.maps.aem.shape == (3, 161, 161)
    assert (step.newly_free >= 0).all()


def test_policy_gradient_reaches_the_segmenter() -> None:
    agent = build_agent(PRESET).train()
    rgb = torch.randint(0, 256, (2, 32, 32, 3), dtype=torch.uint8)
    step = agent(rgb, torch.zeros(2, 3), first_step(2), agent.init_maps(2))
    log_prob = torch.log_softmax(step.action_logits, dim=-1)[:, 0]
    (-log_prob.sum() - step.value.sum()).backward()
    grads = [p.grad for p in agent.segmenter.parameters() if p.grad is not None]
    assert grads and sum(float(g.abs().sum()) for g in grads) > 0


def test_bfloat16_perception_and_policy_are_float32_close_to_float32_and_train() -> None:
    agent = build_agent(PRESET).train()
    rgb = torch.randint(0, 256, (2, 32, 32, 3), dtype=torch.uint8)
    logits, confidence = agent.perceive(rgb, bfloat16=True)
    reference, reference_confidence = agent.perceive(rgb)
    assert logits.dtype == confidence.dtype == torch.float32
    assert not torch.equal(logits, reference)  # it did run in bfloat16
    torch.testing.assert_close(confidence, reference_confidence, rtol=0, atol=0.05)
    cross_entropy = torch.nn.functional.cross_entropy(logits, torch.zeros(2, 32, 32, dtype=torch.long))
    cross_entropy.backward()
    assert all(p.grad is not None and p.grad.dtype == torch.float32 for p in agent.segmenter.parameters())
    crops = torch.rand((2, 2, 33, 33), requires_grad=True)
    logits, value = agent.act(crops, bfloat16=True)
    reference_logits, reference_value = agent.act(crops)
    assert logits.dtype == value.dtype == torch.float32 and not torch.equal(logits, reference_logits)
    torch.testing.assert_close(value, reference_value, rtol=0.05, atol=0.05)
    (value.sum() + logits.sum()).backward()
    assert crops.grad is not None and all(p.grad is not None for p in agent.policy.parameters())


def test_same_seed_same_agent_and_actions() -> None:
    rgb = torch.randint(0, 256, (2, 32, 32, 3), dtype=torch.uint8, generator=torch.Generator().manual_seed(0))
    outputs = []
    for _ in range(2):
        agent = build_agent(PRESET, seed=11)
        step = agent(rgb, torch.zeros(2, 3), first_step(2), agent.init_maps(2))
        outputs.append((step.action_logits, select_actions(step.action_logits, torch.Generator().manual_seed(1))))
    assert torch.equal(outputs[0][0], outputs[1][0]) and torch.equal(outputs[0][1], outputs[1][1])
    other = build_agent(PRESET, seed=12)
    assert not torch.equal(
        other(rgb, torch.zeros(2, 3), first_step(2), other.init_maps(2)).action_logits, outputs[0][0]
    )


def test_attempted_poses_follow_the_body_frame() -> None:
    poses = torch.tensor([[1.0, 2.0, math.pi / 2], [0.0, 0.0, 0.0]], dtype=torch.float64)
    target = attempted_poses(poses, torch.tensor([0, 2]), 0.4, math.pi / 2)  # forward, left
    torch.testing.assert_close(target, torch.tensor([[1.0, 2.4, math.pi / 2], [0.0, 0.4, 0.0]], dtype=torch.float64))


@pytest.mark.parametrize("non_floor_evidence", [0.0, 0.5])  # the paper's AEM (slope 1 in c) and lite's (1.5)
def test_map_step_gradient_equals_that_of_cropping_the_updated_map(non_floor_evidence: float) -> None:
    """The in-place maps pass the gradient of crop(A_{t-1} + M_t) through this frame's evidence."""
    from semantic_exploration.mapping.crops import egocentric_crops
    from semantic_exploration.mapping.maps import update_maps

    preset = with_overrides(PRESET, {"map.non_floor_evidence": non_floor_evidence})
    agent = build_agent(preset)
    poses = torch.tensor([[0.4, -0.4, math.pi / 2], [0.0, 0.8, 0.0]])
    start = first_step(2)
    maps = agent.init_maps(2)
    maps.aem.uniform_(0.0, 30.0)  # earlier evidence
    confidence = torch.rand(2, 32, 32, generator=torch.Generator().manual_seed(0), requires_grad=True)
    weights = torch.randn(2, 2, 33, 33, generator=torch.Generator().manual_seed(1))
    before = maps.aem.clone()

    reference_maps = type(maps)(before.clone(), maps.bem.clone(), maps.bumped.clone())
    frame = agent.projector.project(confidence, poses)
    updated, _ = update_maps(reference_maps, frame, poses, start.episode_start, start.collided, poses,
                             preset.robot, preset.map)  # fmt: skip
    (reference_grad,) = torch.autograd.grad(
        (egocentric_crops(updated.aem, poses, preset.map) * weights).sum(), confidence
    )

    no_reset = MoveReport(start.last_action, start.collided, torch.zeros(2, dtype=torch.bool))
    _, _, crops = agent.map_step(maps, confidence, poses, no_reset)
    saturation = preset.map.aem_saturation
    # Undo the tanh's local slope to compare the crops' own gradient.
    slope = 1 - torch.tanh(egocentric_crops(maps.aem, poses, preset.map) / saturation) ** 2
    (grad,) = torch.autograd.grad((crops * weights * saturation / slope).sum(), confidence)
    torch.testing.assert_close(grad, reference_grad, rtol=1e-4, atol=1e-6)
    assert not torch.equal(maps.aem, before)  # updated in place

    scaled = build_agent(with_overrides(preset, {"train.segmenter_policy_grad": 0.1}))
    scaled_maps = scaled.init_maps(2)
    scaled_maps.aem.copy_(before)
    _, _, scaled_crops = scaled.map_step(scaled_maps, confidence, poses, no_reset)
    assert torch.equal(scaled_crops.detach(), crops.detach())  # the value does not depend on the scale
    (scaled_grad,) = torch.autograd.grad((scaled_crops * weights * saturation / slope).sum(), confidence)
    torch.testing.assert_close(scaled_grad, 0.1 * grad, rtol=1e-4, atol=1e-7)
