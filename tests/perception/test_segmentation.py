"""DeepLab-style segmenter: shapes for both presets, seeding, gradients, floor confidence, RGB conversion."""

from __future__ import annotations

import dataclasses

import pytest
import torch
import torch.nn.functional as F

from semantic_exploration.config import LITE, PAPER, Preset
from semantic_exploration.perception import (
    FLOOR_CLASS,
    build_segmenter,
    floor_confidence,
    predicted_classes,
    predicted_floor,
    rgb_to_input,
)
from semantic_exploration.perception.segmentation import upsample_bilinear


@pytest.mark.parametrize(("preset", "size"), [(LITE, 64), (LITE, 65), (PAPER, 65)])
def test_logits_have_input_size_and_four_classes(preset: Preset, size: int) -> None:
    net = build_segmenter(preset.network, torch.Generator().manual_seed(0)).eval()
    with torch.no_grad():
        logits = net(torch.rand(2, 3, size, size))
    assert logits.shape == (2, preset.network.num_classes, size, size) == (2, 4, size, size)
    assert torch.isfinite(logits).all()


@pytest.mark.parametrize(("output_stride", "features"), [(16, 17), (8, 33)])
def test_paper_backbone_is_resnet50_at_the_configured_output_stride(output_stride: int, features: int) -> None:
    network = dataclasses.replace(PAPER.network, seg_output_stride=output_stride)
    net = build_segmenter(network)
    assert net.backbone.out_channels == 2048
    assert net.backbone.output_stride == output_stride
    assert net.backbone.output_size(PAPER.camera.width) == features


def test_aspp_has_one_dilated_branch_per_rate_plus_1x1_and_pooling() -> None:
    aspp = build_segmenter(LITE.network).aspp
    dilations = [branch[0].dilation[0] for branch in aspp.branches]
    assert dilations == [1, *LITE.network.aspp_rates]
    assert aspp.branches[0][0].kernel_size == (1, 1)
    assert aspp.project[0].in_channels == LITE.network.aspp_channels * (len(LITE.network.aspp_rates) + 2)


def test_same_seed_same_weights_and_outputs() -> None:
    images = torch.rand(2, 3, 32, 32)
    outputs = []
    for _ in range(2):
        torch.manual_seed(7)
        net = build_segmenter(LITE.network).eval()
        with torch.no_grad():
            outputs.append(net(images))
    assert torch.equal(outputs[0], outputs[1])
    seeded = [build_segmenter(LITE.network, torch.Generator().manual_seed(5)) for _ in range(2)]
    for first, second in zip(seeded[0].state_dict().values(), seeded[1].state_dict().values(), strict=True):
        assert torch.equal(first, second)


def test_floor_confidence_loss_reaches_the_first_conv() -> None:
    net = build_segmenter(LITE.network, torch.Generator().manual_seed(1)).train()
    floor_confidence(net(torch.rand(2, 3, 32, 32))).mean().backward()
    first_conv = net.backbone.stem[0]
    assert first_conv.weight.grad is not None
    assert first_conv.weight.grad.abs().sum() > 0


def test_floor_confidence_is_the_floor_probability() -> None:
    logits = torch.randn(3, 4, 5, 6) * 5
    confidence = floor_confidence(logits)
    assert confidence.shape == (3, 5, 6)
    assert ((confidence >= 0) & (confidence <= 1)).all()
    others = torch.softmax(logits, dim=1)[:, 1:].sum(dim=1)
    torch.testing.assert_close(confidence + others, torch.ones(3, 5, 6))


def test_predicted_floor_is_argmax_floor() -> None:
    logits = torch.zeros(1, 4, 1, 3)
    logits[0, FLOOR_CLASS, 0, 0] = 2.0
    logits[0, 2, 0, 1] = 2.0
    logits[0, FLOOR_CLASS, 0, 2] = 1.0
    logits[0, 3, 0, 2] = 1.5
    assert predicted_floor(logits).tolist() == [[[True, False, False]]]


def test_predicted_classes_match_argmax_including_ties() -> None:
    logits = torch.randn(3, 4, 8, 9, generator=torch.Generator().manual_seed(0))
    logits[0, :, 0, 0] = 0.0  # a four-way tie: the first class, as argmax
    logits[1, 1:3, 2, 2] = 5.0  # a tie of classes 1 and 2
    assert torch.equal(predicted_classes(logits), logits.argmax(dim=1))
    assert predicted_classes(logits)[0, 0, 0] == 0 and predicted_classes(logits)[1, 2, 2] == 1


def test_rgb_to_input_scales_and_moves_channels_first() -> None:
    rgb = torch.tensor([[[[0, 128, 255]]]], dtype=torch.uint8)
    images = rgb_to_input(rgb)
    assert images.shape == (1, 3, 1, 1) and images.dtype == torch.float32
    torch.testing.assert_close(images.flatten(), torch.tensor([0.0, 128 / 255, 1.0]))
    with pytest.raises(ValueError):
        rgb_to_input(rgb.float())


@pytest.mark.parametrize(
    ("shape", "size", "align_corners"),
    [((4, 4, 8, 8), (64, 64), False), ((2, 4, 33, 33), (257, 257), True), ((3, 2, 9, 7), (65, 50), False),
     ((1, 4, 5, 5), (33, 33), True), ((2, 3, 8, 8), (8, 8), False), ((1, 1, 1, 1), (5, 5), False)],
)  # fmt: skip
def test_upsampling_by_matrices_is_torchs_bilinear_interpolation(shape, size, align_corners) -> None:
    maps = torch.randn(shape, generator=torch.Generator().manual_seed(3), requires_grad=True)
    ours = upsample_bilinear(maps.contiguous(memory_format=torch.channels_last), size, align_corners)
    reference = F.interpolate(maps, size=size, mode="bilinear", align_corners=align_corners)
    torch.testing.assert_close(ours, reference, rtol=0, atol=1e-5)
    upstream = torch.randn(reference.shape, generator=torch.Generator().manual_seed(4))
    (ours_grad,) = torch.autograd.grad(ours, maps, upstream)
    (reference_grad,) = torch.autograd.grad(reference, maps, upstream)
    torch.testing.assert_close(ours_grad, reference_grad, rtol=0, atol=1e-4)
