"""ResNet trunks (parameter counts, dilation, shapes, seeding) and the FLOP counter."""

from __future__ import annotations

import torch
from torch import nn

from semantic_exploration.networks import BasicBlock, ResNet, count_flops, group_norm, resnet18, resnet50

# torchvision's counts include the 1000-way fc head: 512 * 1000 + 1000 and 2048 * 1000 + 1000 parameters.
TORCHVISION_RESNET18_PARAMETERS = 11_689_512
TORCHVISION_RESNET50_PARAMETERS = 25_557_032


def _num_parameters(module: nn.Module) -> int:
    return sum(parameter.numel() for parameter in module.parameters())


def test_resnet18_matches_torchvision_parameter_count() -> None:
    assert _num_parameters(resnet18()) == TORCHVISION_RESNET18_PARAMETERS - (512 * 1000 + 1000)


def test_resnet50_matches_torchvision_parameter_count() -> None:
    assert _num_parameters(resnet50()) == TORCHVISION_RESNET50_PARAMETERS - (2048 * 1000 + 1000)


def test_group_norm_keeps_parameter_count_and_input_channels_change_only_the_stem() -> None:
    trunk = resnet18(in_channels=2, norm_layer=group_norm)
    stem_difference = 64 * 7 * 7 * (3 - 2)
    assert _num_parameters(trunk) == _num_parameters(resnet18()) - stem_difference
    assert not any(isinstance(layer, nn.BatchNorm2d) for layer in trunk.modules())


def test_dilation_replaces_stride() -> None:
    images = torch.rand(1, 3, 65, 65)
    plain = resnet50()
    dilated = resnet50(replace_stride_with_dilation=(False, True, True))
    assert (plain.output_stride, dilated.output_stride) == (32, 8)
    with torch.no_grad():
        assert dilated(images).shape == (1, 2048, 9, 9) == (1, 2048, dilated.output_size(65), dilated.output_size(65))
        assert plain(images).shape == (1, 2048, 3, 3)
    # torchvision: the first block of a dilated stage keeps the previous dilation.
    assert dilated.stages[3][0].conv2.dilation == (2, 2)
    assert dilated.stages[3][1].conv2.dilation == (4, 4)


def test_output_size_matches_forward_for_odd_and_even_inputs() -> None:
    trunk = ResNet(BasicBlock, (1, 1, 1), width=8, stem_kernel=3)
    for size in (17, 32, 33):
        with torch.no_grad():
            assert trunk(torch.zeros(1, 3, size, size)).shape[-1] == trunk.output_size(size)


def test_same_seed_same_weights() -> None:
    first = resnet18(generator=torch.Generator().manual_seed(3))
    second = resnet18(generator=torch.Generator().manual_seed(3))
    other = resnet18(generator=torch.Generator().manual_seed(4))
    for a, b, _ in zip(first.parameters(), second.parameters(), other.parameters(), strict=True):
        assert torch.equal(a, b)
    assert not torch.equal(first.stem[0].weight, other.stem[0].weight)


def test_count_flops_of_a_conv_is_analytic() -> None:
    conv = nn.Conv2d(3, 8, 3, stride=2, padding=1, groups=1)
    images = torch.zeros(2, 3, 9, 9)
    assert count_flops(conv, images) == 2 * (2 * 8 * 5 * 5) * (3 * 3 * 3)
    grouped = nn.Conv2d(4, 8, 3, padding=1, groups=2)
    assert count_flops(grouped, torch.zeros(1, 4, 6, 6)) == 2 * (8 * 6 * 6) * (2 * 3 * 3)


def test_count_flops_of_linear_and_transposed_conv_are_analytic() -> None:
    assert count_flops(nn.Linear(10, 7), torch.zeros(3, 10)) == 2 * 3 * 7 * 10
    transposed = nn.ConvTranspose2d(4, 6, 2, stride=2)
    assert count_flops(transposed, torch.zeros(1, 4, 5, 5)) == 2 * (4 * 5 * 5) * (6 * 2 * 2)


def test_count_flops_restores_modes_and_batch_norm_statistics() -> None:
    model = nn.Sequential(nn.Conv2d(1, 2, 1), nn.BatchNorm2d(2), nn.Linear(4, 3))
    model[1].eval()
    before = model[1].running_mean.clone()
    assert count_flops(model, torch.ones(1, 1, 4, 4)) == 2 * (2 * 16 * 1 + 2 * 4 * 3 * 4)
    assert model.training and model[0].training and not model[1].training
    assert torch.equal(model[1].running_mean, before)
