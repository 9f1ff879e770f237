"""Building blocks shared by the segmenter and the policy: residual networks and a FLOP counter."""

from semantic_exploration.networks.flops import count_flops
from semantic_exploration.networks.resnet import (
    BasicBlock,
    Bottleneck,
    ResNet,
    group_norm,
    halved_size,
    reset_resnet_parameters,
    resnet18,
    resnet50,
)

__all__ = [
    "BasicBlock",
    "Bottleneck",
    "ResNet",
    "count_flops",
    "group_norm",
    "halved_size",
    "reset_resnet_parameters",
    "resnet18",
    "resnet50",
]
