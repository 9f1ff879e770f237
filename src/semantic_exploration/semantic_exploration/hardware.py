"""What the machine can do: CPU model and vector/matrix capability, and the training precision that follows.

bfloat16 convolutions are fast only where the CPU has native bfloat16 arithmetic (AMX or AVX-512 BF16) or on
a CUDA device that supports it; on an AVX2-only CPU oneDNN emulates them and a training step is ~3x slower
than in float32. ``TrainConfig.precision = "auto"`` picks by this probe; benchmarks record it.
"""

from __future__ import annotations

import os
import platform
from functools import cache

import torch

_BF16_FLAGS = ("amx_bf16", "avx512_bf16")
_ONEDNN_BF16_ISAS = ("AVX512_CORE_BF16", "AVX512_CORE_FP16", "AVX512_CORE_AMX", "AVX512_CORE_AMX_FP16", "AVX10_1_512",
                     "AVX10_1_512_AMX", "AVX10_1_512_AMX_FP16", "ALL", "DEFAULT")
"""ONEDNN_MAX_CPU_ISA values that still let oneDNN use native bfloat16 instructions."""


@cache
def cpu_flags() -> frozenset[str]:
    """The CPU's feature flags from /proc/cpuinfo (empty where it cannot be read)."""
    try:
        with open("/proc/cpuinfo") as cpuinfo:
            for line in cpuinfo:
                if line.startswith("flags"):
                    return frozenset(line.split(":", 1)[1].split())
    except OSError:
        pass
    return frozenset()


def cpu_model() -> str:
    """The CPU's model name."""
    try:
        with open("/proc/cpuinfo") as cpuinfo:
            return next(line.split(":", 1)[1].strip() for line in cpuinfo if line.startswith("model name"))
    except (OSError, StopIteration):
        return platform.processor() or "unknown"


def native_bfloat16_cpu() -> bool:
    """Whether oneDNN runs bfloat16 convolutions natively here (AMX or AVX-512 BF16, not capped by
    ONEDNN_MAX_CPU_ISA or ATEN_CPU_CAPABILITY)."""
    if not any(flag in cpu_flags() for flag in _BF16_FLAGS):
        return False
    isa = os.environ.get("ONEDNN_MAX_CPU_ISA", "ALL").upper()
    aten = os.environ.get("ATEN_CPU_CAPABILITY", "").lower()
    return isa in _ONEDNN_BF16_ISAS and aten not in {"default", "avx2"}


def resolve_precision(precision: str, device: torch.device | str = "cpu") -> str:
    """'float32' or 'bfloat16': ``precision`` itself, or for 'auto' what is fast on ``device``."""
    if precision != "auto":
        return precision
    device = torch.device(device)
    if device.type == "cuda":
        return "bfloat16" if torch.cuda.is_bf16_supported() else "float32"
    return "bfloat16" if native_bfloat16_cpu() else "float32"


def cpu_time_split(stat_path: str = "/proc/stat") -> tuple[int, int] | None:
    """(steal, total) CPU time in clock ticks over all CPUs since boot; None where it cannot be read."""
    try:
        with open(stat_path) as stat:
            fields = stat.readline().split()
    except OSError:
        return None
    if len(fields) < 9 or fields[0] != "cpu":
        return None
    # user nice system idle iowait irq softirq steal (guest time is counted in user and nice already)
    ticks = [int(value) for value in fields[1:9]]
    return ticks[7], sum(ticks)


def steal_fraction(since: tuple[int, int] | None) -> float | None:
    """Share of the CPU time since the :func:`cpu_time_split` reading ``since`` that the hypervisor gave to other
    guests (steal). A figure measured while it is high says as much about the neighbours as about the code."""
    now = cpu_time_split()
    if since is None or now is None or now[1] <= since[1]:
        return None
    return round((now[0] - since[0]) / (now[1] - since[1]), 3)


def capability() -> dict[str, object]:
    """The machine facts every benchmark and evaluation JSON records."""
    flags = cpu_flags()
    return {
        "cpu": cpu_model(),
        "cores": os.cpu_count(),
        "avx2": "avx2" in flags,
        "avx512": "avx512f" in flags,
        "avx512_bf16": "avx512_bf16" in flags,
        "amx": "amx_tile" in flags,
        "aten_cpu_capability": torch.backends.cpu.get_cpu_capability(),
        "onednn_max_cpu_isa": os.environ.get("ONEDNN_MAX_CPU_ISA"),
        "auto_precision": resolve_precision("auto"),
        "torch": torch.__version__,
        "torch_threads": torch.get_num_threads(),
        "cuda": torch.cuda.get_device_name(0) if torch.cuda.is_available() else None,
        "python": platform.python_version(),
    }
