"""FLOPs of a forward pass, counted from the multiply-accumulates of its convolution and linear layers.

Only ``nn.Conv1d/2d/3d``, their transposed versions and ``nn.Linear`` are counted (2 FLOPs per MAC);
biases, norms, activations, pooling and interpolation are left out, as in the usual published counts
(e.g. 4.1 GMACs for ResNet-50 at 224x224).
"""

from __future__ import annotations

import math

import torch
from torch import nn
from torch.nn.modules.conv import _ConvNd


def _layer_macs(layer: nn.Module, inputs: tuple[torch.Tensor, ...], output: torch.Tensor) -> int:
    """Multiply-accumulates of one call of a conv or linear layer."""
    if isinstance(layer, nn.Linear):
        return output.numel() * layer.in_features
    assert isinstance(layer, _ConvNd)
    taps_per_output = (layer.in_channels // layer.groups) * math.prod(layer.kernel_size)
    if layer.transposed:
        # A transposed conv scatters each input element into out_channels / groups * kernel outputs.
        taps_per_input = (layer.out_channels // layer.groups) * math.prod(layer.kernel_size)
        return inputs[0].numel() * taps_per_input
    return output.numel() * taps_per_output


def count_flops(module: nn.Module, example_input: torch.Tensor | tuple[torch.Tensor, ...]) -> int:
    """FLOPs (2 per multiply-accumulate) of ``module(example_input)``, for the whole batch.

    Runs one forward pass under ``torch.no_grad`` in eval mode (so BatchNorm statistics are untouched)
    and restores every submodule's train/eval mode afterwards. Divide by the batch size for per-frame FLOPs.
    """
    arguments = example_input if isinstance(example_input, tuple) else (example_input,)
    total_macs = 0

    def accumulate(layer: nn.Module, inputs: tuple[torch.Tensor, ...], output: torch.Tensor) -> None:
        nonlocal total_macs
        total_macs += _layer_macs(layer, inputs, output)

    modes = {layer: layer.training for layer in module.modules()}
    handles = [
        layer.register_forward_hook(accumulate) for layer in module.modules() if isinstance(layer, (nn.Linear, _ConvNd))
    ]
    try:
        module.eval()
        with torch.no_grad():
            module(*arguments)
    finally:
        for handle in handles:
            handle.remove()
        for layer, training in modes.items():
            layer.training = training
    return 2 * total_macs
