"""Data-parallel training over processes (``torchrun``): each rank simulates its own robots, gradients are averaged.

Why not ``DistributedDataParallel``: one A2C update runs the agent ``n_steps`` times before a single backward
(the maps chain the steps together), which DDP's per-forward reducer bookkeeping does not support without
``no_sync`` gymnastics; averaging the flattened gradients once after the backward is the same arithmetic.
BatchNorm running statistics (segmenter) are averaged after every update too, so all ranks hold identical
weights *and* buffers, which is what rank 0 checkpoints. Backend: NCCL on CUDA, gloo on CPU.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any

import torch
import torch.distributed as dist
from torch import nn


@dataclass(frozen=True)
class DistContext:
    """Where this process sits in the job."""

    rank: int
    """Global rank; 0 logs, evaluates and checkpoints."""
    world_size: int
    """Number of processes."""
    local_rank: int
    """Rank on this machine: picks the CUDA device."""

    @property
    def is_main(self) -> bool:
        """True on rank 0."""
        return self.rank == 0

    @property
    def enabled(self) -> bool:
        """True when more than one process trains."""
        return self.world_size > 1


def init_distributed(device: str) -> tuple[DistContext, torch.device]:
    """Join the process group described by torchrun's environment (RANK, WORLD_SIZE, LOCAL_RANK, MASTER_*).

    Without those variables this is a single process. Returns the context and the device this rank uses
    (``cuda`` becomes ``cuda:<local_rank>``).
    """
    world_size = int(os.environ.get("WORLD_SIZE", "1"))
    rank = int(os.environ.get("RANK", "0"))
    local_rank = int(os.environ.get("LOCAL_RANK", "0"))
    torch_device = torch.device(device)
    if torch_device.type == "cuda":
        # torch's stubs type device.index as int; it is None for a device named without one, e.g. "cuda".
        index = local_rank if torch_device.index is None else torch_device.index  # type: ignore[redundant-expr]
        torch_device = torch.device("cuda", index)
        torch.cuda.set_device(torch_device)
    if world_size > 1 and not dist.is_initialized():
        dist.init_process_group(backend="nccl" if torch_device.type == "cuda" else "gloo")
    return DistContext(rank=rank, world_size=world_size, local_rank=local_rank), torch_device


def shutdown_distributed(context: DistContext) -> None:
    """Leave the process group (a no-op for a single process)."""
    if context.enabled and dist.is_initialized():
        dist.destroy_process_group()


def broadcast_module(module: nn.Module, context: DistContext) -> None:
    """Copy rank 0's parameters and buffers to every rank."""
    if not context.enabled:
        return
    for tensor in list(module.parameters()) + list(module.buffers()):
        dist.broadcast(tensor.data, src=0)


def average_gradients(parameters: list[nn.Parameter], context: DistContext) -> None:
    """Replace every gradient by its mean over ranks, in one all-reduce of the flattened gradients."""
    if not context.enabled:
        return
    grads: list[torch.Tensor] = []
    for parameter in parameters:
        if parameter.grad is None:
            # A parameter unused on this rank still takes part, or the flattened buffers would not line up.
            parameter.grad = torch.zeros_like(parameter)
        grads.append(parameter.grad)
    flat = torch.cat([grad.reshape(-1) for grad in grads])
    dist.all_reduce(flat)
    flat /= context.world_size
    offset = 0
    for grad in grads:
        grad.copy_(flat[offset : offset + grad.numel()].view_as(grad))
        offset += grad.numel()


def average_float_buffers(module: nn.Module, context: DistContext) -> None:
    """Average floating-point buffers (BatchNorm running statistics) over ranks."""
    if not context.enabled:
        return
    for buffer in module.buffers():
        if buffer.is_floating_point():
            dist.all_reduce(buffer)
            buffer /= context.world_size


def mean_over_ranks(values: torch.Tensor, context: DistContext) -> torch.Tensor:
    """The element-wise mean of ``values`` over ranks (a copy; the input is untouched)."""
    values = values.detach().clone()
    if context.enabled:
        dist.all_reduce(values)
        values /= context.world_size
    return values


def gather_objects(value: Any, context: DistContext) -> list[Any]:
    """Every rank's ``value`` (picklable), in rank order, on every rank."""
    if not context.enabled:
        return [value]
    gathered: list[Any] = [None] * context.world_size
    dist.all_gather_object(gathered, value)
    return gathered
