"""DeepLab-v3-style semantic segmentation into the four super-classes, and the floor confidence.

Dilated residual backbone -> atrous spatial pyramid pooling (1x1 branch, one dilated 3x3 branch per
``NetworkConfig.aspp_rates``, image-pooling branch) -> 1x1 classifier -> bilinear upsampling of the
logits to the input size. No CRF.

* ``paper``: ResNet-50 at output stride 8 (layer3 and layer4 dilated by 2 and 4), as the config
  documents. At 257x257 the features are 33x33, where the rates 6/12/18 still see real pixels;
  at output stride 16 (17x17) the rate-18 branch would only see padding outside its centre tap.
* ``lite``: a three-stage ResNet of BasicBlocks (one per stage, widths w/2w/4w with
  w = ``seg_width``) with a 3x3 stem, its last stage dilated: output stride 8, 8x8 features at 64x64.

Images enter as float [B, 3, H, W] in [0, 1] (see :func:`rgb_to_input`); the network subtracts the
ImageNet mean and divides by the std itself, so every caller feeds the same thing.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

from semantic_exploration.config import NetworkConfig
from semantic_exploration.networks.resnet import BasicBlock, ResNet, reset_resnet_parameters, resnet50

FLOOR_CLASS = 0
"""Index of FLOOR in the logits (``sim.classes.SuperClass.FLOOR``)."""

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


class ASPP(nn.Module):
    """Atrous spatial pyramid pooling: parallel 1x1, dilated 3x3 and image-pooling branches, fused by 1x1."""

    def __init__(self, in_channels: int, channels: int, rates: Sequence[int]) -> None:
        super().__init__()
        self.branches = nn.ModuleList([_conv_bn_relu(in_channels, channels, 1, 1)])
        self.branches.extend(_conv_bn_relu(in_channels, channels, 3, rate) for rate in rates)
        # No norm layer after the pooled 1x1 conv: BatchNorm of a 1x1 map fails in training at batch 1.
        self.image_pooling = nn.Sequential(
            nn.AdaptiveAvgPool2d(1), nn.Conv2d(in_channels, channels, 1), nn.ReLU(inplace=True)
        )
        self.project = _conv_bn_relu(channels * (len(rates) + 2), channels, 1, 1)

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        """[B, in_channels, h, w] -> [B, channels, h, w]."""
        pooled = self.image_pooling(features).expand(-1, -1, features.shape[-2], features.shape[-1])
        if features.is_contiguous(memory_format=torch.channels_last):
            # Else the broadcast branch makes the concatenation NCHW, and the next conv transposes it back.
            pooled = pooled.contiguous(memory_format=torch.channels_last)
        return self.project(torch.cat([branch(features) for branch in self.branches] + [pooled], dim=1))


def _conv_bn_relu(in_channels: int, out_channels: int, kernel: int, dilation: int) -> nn.Sequential:
    """A bias-free conv (size-preserving padding) followed by BatchNorm and ReLU."""
    padding = dilation * (kernel // 2)
    return nn.Sequential(
        nn.Conv2d(in_channels, out_channels, kernel, padding=padding, dilation=dilation, bias=False),
        nn.BatchNorm2d(out_channels),
        nn.ReLU(inplace=True),
    )


class SegmentationNet(nn.Module):
    """Backbone + ASPP + 1x1 classifier; logits are upsampled bilinearly to the input size."""

    mean: torch.Tensor  # buffers [1, 3, 1, 1]: the ImageNet normalisation
    std: torch.Tensor

    def __init__(
        self,
        backbone: ResNet,
        aspp_channels: int,
        aspp_rates: Sequence[int],
        num_classes: int,
        generator: torch.Generator | None = None,
    ) -> None:
        """Wrap an already initialised ``backbone``; the new layers are initialised from ``generator``."""
        super().__init__()
        self.register_buffer("mean", torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(IMAGENET_STD).view(1, 3, 1, 1), persistent=False)
        self.backbone = backbone
        self.aspp = ASPP(backbone.out_channels, aspp_channels, aspp_rates)
        self.classifier = nn.Conv2d(aspp_channels, num_classes, 1)
        reset_resnet_parameters(self.aspp, generator)
        nn.init.normal_(self.classifier.weight, std=0.01, generator=generator)
        if self.classifier.bias is not None:
            nn.init.zeros_(self.classifier.bias)

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        """Float images [B, 3, H, W] in [0, 1] -> class logits [B, num_classes, H, W]."""
        height, width = images.shape[-2:]
        features = self.backbone((images - self.mean) / self.std)
        logits = self.classifier(self.aspp(features))
        stride = self.backbone.output_stride
        # Feature cell i is centred on input pixel stride * i. For sizes stride * k + 1 (DeepLab's 257, 513)
        # align_corners=True maps the cells exactly onto those pixels; for other sizes align_corners=False
        # is off by a constant (stride - 1) / 2 pixels, less than the growing error of align_corners=True.
        exact_corners = (height - 1) % stride == 0 and (width - 1) % stride == 0
        return upsample_bilinear(logits, (height, width), exact_corners)


def bilinear_weights(in_size: int, out_size: int, align_corners: bool) -> torch.Tensor:
    """[out_size, in_size] float32 weights of 1-D bilinear resampling, as ``F.interpolate`` computes them
    (source index (i + 0.5) * in / out - 0.5 clamped at 0, or i * (in - 1) / (out - 1) with aligned corners)."""
    out_index = torch.arange(out_size, dtype=torch.float64)
    if align_corners:
        source = out_index * ((in_size - 1) / (out_size - 1) if out_size > 1 else 0.0)
    else:
        source = ((out_index + 0.5) * (in_size / out_size) - 0.5).clamp_min(0.0)
    low = source.floor().long().clamp_max(in_size - 1)
    high = (low + 1).clamp_max(in_size - 1)
    frac = source - low
    weights = torch.zeros((out_size, in_size), dtype=torch.float64)
    weights[torch.arange(out_size), low] += 1.0 - frac
    weights[torch.arange(out_size), high] += frac
    return weights.float()


_WEIGHTS: dict[tuple[int, int, bool, torch.device], torch.Tensor] = {}


def upsample_bilinear(maps: torch.Tensor, size: tuple[int, int], align_corners: bool) -> torch.Tensor:
    """``F.interpolate(maps, size, mode="bilinear")`` as two matrix products with fixed weights: the same
    values up to float rounding, and on the CPU several times faster, backward above all (torch's
    upsample backward took 2.8 ms per step of 16 lite frames, 3% of a training update). NCHW output."""
    rows = _weights(maps.shape[-2], size[0], align_corners, maps.device)
    cols = _weights(maps.shape[-1], size[1], align_corners, maps.device)
    return rows @ (maps.contiguous() @ cols.T)


def _weights(in_size: int, out_size: int, align_corners: bool, device: torch.device) -> torch.Tensor:
    key = (in_size, out_size, align_corners, device)
    if key not in _WEIGHTS:
        _WEIGHTS[key] = bilinear_weights(in_size, out_size, align_corners).to(device)
    return _WEIGHTS[key]


def build_segmenter(cfg: NetworkConfig, generator: torch.Generator | None = None) -> SegmentationNet:
    """The segmentation network of ``cfg.seg_backbone`` ('resnet50' or 'lite'), initialised from ``generator``.

    ``generator=None`` draws from torch's global RNG, so ``torch.manual_seed`` also makes it repeatable.
    """
    if cfg.seg_backbone == "resnet50":
        if cfg.seg_output_stride not in (8, 16):
            raise ValueError(f"seg_output_stride must be 8 or 16, got {cfg.seg_output_stride}")
        dilate_layer3 = cfg.seg_output_stride == 8
        backbone = resnet50(replace_stride_with_dilation=(False, dilate_layer3, True), generator=generator)
    elif cfg.seg_backbone == "lite":
        backbone = ResNet(
            BasicBlock,
            (1, 1, 1),
            width=cfg.seg_width,
            replace_stride_with_dilation=(False, True),
            stem_kernel=3,
            generator=generator,
        )
    else:
        raise ValueError(f"unknown seg_backbone {cfg.seg_backbone!r}; expected 'resnet50' or 'lite'")
    net = SegmentationNet(backbone, cfg.aspp_channels, cfg.aspp_rates, cfg.num_classes, generator)
    # NHWC, like the RGB frames it reads: oneDNN's CPU convolutions run a quarter to a third faster so.
    return net.to(memory_format=torch.channels_last)  # type: ignore[call-overload]  # torch's stubs lack memory_format


def rgb_to_input(rgb: torch.Tensor) -> torch.Tensor:
    """uint8 RGB [B, H, W, 3] -> float [B, 3, H, W] in [0, 1], channels-last in memory (as the segmenter's
    weights are): the one conversion of training and ROS."""
    if rgb.dtype != torch.uint8 or rgb.dim() != 4 or rgb.shape[-1] != 3:
        raise ValueError(f"expected uint8 [B, H, W, 3], got {rgb.dtype} {tuple(rgb.shape)}")
    return rgb.permute(0, 3, 1, 2).float().div_(255.0).contiguous(memory_format=torch.channels_last)


def floor_confidence(logits: torch.Tensor) -> torch.Tensor:
    """Softmax probability of FLOOR, [B, H, W], from logits [B, num_classes, H, W]; differentiable."""
    return torch.softmax(logits, dim=1)[:, FLOOR_CLASS]


def predicted_classes(logits: torch.Tensor) -> torch.Tensor:
    """int64 [B, H, W]: the most likely class of each pixel (the first one on a tie, as argmax)."""
    # max().indices, not argmax(): on the CPU argmax over the class dim of [B, C, H, W] is ~15x slower.
    return logits.max(dim=1).indices


def predicted_floor(logits: torch.Tensor) -> torch.Tensor:
    """Bool [B, H, W]: pixels whose most likely class is FLOOR (the reward's false-free-pixel term)."""
    return predicted_classes(logits) == FLOOR_CLASS
