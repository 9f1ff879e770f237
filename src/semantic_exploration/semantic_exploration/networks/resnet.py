"""Residual networks (He et al. 2016) written from scratch, shared by the segmenter and the policy.

The layout follows torchvision's ResNet v1.5 (stride on the 3x3 conv of a Bottleneck, 1x1 projection
shortcuts), so ``resnet18`` and ``resnet50`` have torchvision's parameter counts. Differences that the
method needs: any number of input channels (the policy reads 2-channel map crops), a configurable
width, stage count and stem kernel (for the small ``lite`` backbones), a pluggable normalisation layer,
and ``replace_stride_with_dilation`` for DeepLab's dense features. There is no classifier head: the
networks return their last feature map.

Hand-written rather than torchvision's because (1) torchvision's BasicBlock refuses dilation, which the ``lite``
segmenter's last stage uses, and its ResNet fixes the 64-512 widths the small backbones change, and (2) the only
torchvision 0.28 wheel on this project's index is the CUDA build, which does not import against torch's CPU build.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import ClassVar

import torch
from torch import nn

NormLayer = Callable[[int], nn.Module]
"""Builds a normalisation layer for a given channel count, e.g. ``nn.BatchNorm2d``."""


def group_norm(channels: int) -> nn.GroupNorm:
    """GroupNorm with up to 32 groups (Wu & He 2018): batch-independent, same parameters as BatchNorm."""
    groups = 32
    while channels % groups:
        groups //= 2
    return nn.GroupNorm(groups, channels)


def conv3x3(in_channels: int, out_channels: int, stride: int = 1, dilation: int = 1) -> nn.Conv2d:
    """3x3 convolution without bias (a norm layer follows); padding keeps the size at stride 1."""
    return nn.Conv2d(in_channels, out_channels, 3, stride=stride, padding=dilation, dilation=dilation, bias=False)


def conv1x1(in_channels: int, out_channels: int, stride: int = 1) -> nn.Conv2d:
    """1x1 convolution without bias."""
    return nn.Conv2d(in_channels, out_channels, 1, stride=stride, bias=False)


class BasicBlock(nn.Module):
    """Two 3x3 convolutions with an identity (or 1x1 projection) shortcut."""

    expansion: ClassVar[int] = 1

    def __init__(
        self,
        in_channels: int,
        channels: int,
        stride: int = 1,
        dilation: int = 1,
        norm_layer: NormLayer = nn.BatchNorm2d,
    ) -> None:
        super().__init__()
        out_channels = channels * self.expansion
        self.conv1 = conv3x3(in_channels, channels, stride, dilation)
        self.bn1 = norm_layer(channels)
        self.conv2 = conv3x3(channels, out_channels, dilation=dilation)
        self.bn2 = norm_layer(out_channels)
        self.relu = nn.ReLU(inplace=True)
        self.shortcut = _shortcut(in_channels, out_channels, stride, norm_layer)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """ReLU(shortcut(x) + bn2(conv2(ReLU(bn1(conv1(x))))))."""
        out = self.relu(self.bn1(self.conv1(x)))
        out = self.bn2(self.conv2(out))
        return self.relu(out + self.shortcut(x))


class Bottleneck(nn.Module):
    """1x1 reduce, 3x3 (strided or dilated), 1x1 expand by 4, with a shortcut."""

    expansion: ClassVar[int] = 4

    def __init__(
        self,
        in_channels: int,
        channels: int,
        stride: int = 1,
        dilation: int = 1,
        norm_layer: NormLayer = nn.BatchNorm2d,
    ) -> None:
        super().__init__()
        out_channels = channels * self.expansion
        self.conv1 = conv1x1(in_channels, channels)
        self.bn1 = norm_layer(channels)
        self.conv2 = conv3x3(channels, channels, stride, dilation)
        self.bn2 = norm_layer(channels)
        self.conv3 = conv1x1(channels, out_channels)
        self.bn3 = norm_layer(out_channels)
        self.relu = nn.ReLU(inplace=True)
        self.shortcut = _shortcut(in_channels, out_channels, stride, norm_layer)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """ReLU(shortcut(x) + bn3(conv3(ReLU(bn2(conv2(ReLU(bn1(conv1(x)))))))))."""
        out = self.relu(self.bn1(self.conv1(x)))
        out = self.relu(self.bn2(self.conv2(out)))
        out = self.bn3(self.conv3(out))
        return self.relu(out + self.shortcut(x))


Block = type[BasicBlock] | type[Bottleneck]


def _shortcut(in_channels: int, out_channels: int, stride: int, norm_layer: NormLayer) -> nn.Module:
    """Identity when shapes match, else a strided 1x1 projection + norm (torchvision's ``downsample``)."""
    if stride == 1 and in_channels == out_channels:
        return nn.Identity()
    return nn.Sequential(conv1x1(in_channels, out_channels, stride), norm_layer(out_channels))


def halved_size(size: int, num_halvings: int) -> int:
    """Edge of a square map after ``num_halvings`` stride-2 layers with "same" padding.

    A k x k conv with padding k // 2 or a 3x3 max-pool with padding 1, at stride 2, maps n to ceil(n / 2),
    so odd sizes keep a centre cell.
    """
    for _ in range(num_halvings):
        size = (size + 1) // 2
    return size


class ResNet(nn.Module):
    """Stem (k x k conv stride 2 + 3x3 max-pool stride 2) followed by residual stages; returns features.

    Stage ``i`` has ``width * 2**i`` channels (times the block's expansion at its output). Every stage
    after the first halves the resolution, unless ``replace_stride_with_dilation[i - 1]`` is set: then it
    keeps the resolution and multiplies the dilation instead, exactly like torchvision (the first block of
    such a stage still uses the previous dilation), which is how DeepLab gets output stride 8 or 16.
    """

    def __init__(
        self,
        block: Block,
        blocks_per_stage: Sequence[int],
        in_channels: int = 3,
        width: int = 64,
        replace_stride_with_dilation: Sequence[bool] | None = None,
        norm_layer: NormLayer = nn.BatchNorm2d,
        stem_kernel: int = 7,
        generator: torch.Generator | None = None,
    ) -> None:
        """Build the network and initialise it (He normal convs, unit norms) from ``generator``.

        ``generator=None`` draws from torch's global RNG, so ``torch.manual_seed`` also makes it repeatable.
        """
        super().__init__()
        num_dilatable = len(blocks_per_stage) - 1
        dilate = tuple(replace_stride_with_dilation or (False,) * num_dilatable)
        if len(dilate) != num_dilatable:
            raise ValueError(f"replace_stride_with_dilation needs {num_dilatable} entries, got {len(dilate)}")
        self.stem = nn.Sequential(
            nn.Conv2d(in_channels, width, stem_kernel, stride=2, padding=stem_kernel // 2, bias=False),
            norm_layer(width),
            nn.ReLU(inplace=True),
            nn.MaxPool2d(3, stride=2, padding=1),
        )
        self.output_stride = 4
        """Input pixels per feature cell."""
        dilation = 1
        stage_in = width
        stages: list[nn.Sequential] = []
        for index, num_blocks in enumerate(blocks_per_stage):
            channels = width * 2**index
            stride = 1 if index == 0 else 2
            previous_dilation = dilation
            if index > 0 and dilate[index - 1]:
                dilation *= stride
                stride = 1
            elif stride == 2:
                self.output_stride *= 2
            blocks = [block(stage_in, channels, stride, previous_dilation, norm_layer)]
            stage_in = channels * block.expansion
            blocks += [block(stage_in, channels, 1, dilation, norm_layer) for _ in range(num_blocks - 1)]
            stages.append(nn.Sequential(*blocks))
        self.stages = nn.Sequential(*stages)
        self.out_channels = stage_in
        """Channels of the returned feature map."""
        reset_resnet_parameters(self, generator)

    def output_size(self, input_size: int) -> int:
        """Edge of the feature map for a square input of edge ``input_size``."""
        return halved_size(input_size, self.output_stride.bit_length() - 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """[B, in_channels, H, W] -> [B, out_channels, H', W'] with H' = output_size(H)."""
        return self.stages(self.stem(x))


def reset_resnet_parameters(module: nn.Module, generator: torch.Generator | None = None) -> None:
    """torchvision's ResNet init: He normal (fan_out) convs, norm scale 1 and shift 0."""
    for layer in module.modules():
        if isinstance(layer, nn.Conv2d):
            nn.init.kaiming_normal_(layer.weight, mode="fan_out", nonlinearity="relu", generator=generator)
            if layer.bias is not None:
                nn.init.zeros_(layer.bias)
        elif isinstance(layer, (nn.BatchNorm2d, nn.GroupNorm)):
            nn.init.ones_(layer.weight)
            nn.init.zeros_(layer.bias)


def resnet18(
    in_channels: int = 3,
    replace_stride_with_dilation: Sequence[bool] | None = None,
    norm_layer: NormLayer = nn.BatchNorm2d,
    generator: torch.Generator | None = None,
) -> ResNet:
    """ResNet-18 trunk: 11,176,512 parameters for 3 input channels (torchvision's 11,689,512 minus the fc)."""
    return ResNet(BasicBlock, (2, 2, 2, 2), in_channels, 64, replace_stride_with_dilation, norm_layer, 7, generator)


def resnet50(
    in_channels: int = 3,
    replace_stride_with_dilation: Sequence[bool] | None = None,
    norm_layer: NormLayer = nn.BatchNorm2d,
    generator: torch.Generator | None = None,
) -> ResNet:
    """ResNet-50 trunk: 23,508,032 parameters for 3 input channels (torchvision's 25,557,032 minus the fc)."""
    return ResNet(Bottleneck, (3, 4, 6, 3), in_channels, 64, replace_stride_with_dilation, norm_layer, 7, generator)
