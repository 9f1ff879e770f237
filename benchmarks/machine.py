"""A description of the machine a benchmark ran on, stored with every result."""

from __future__ import annotations

import os
from typing import Any

from semantic_exploration.hardware import capability, cpu_time_split, steal_fraction

STARTED = cpu_time_split()
"""CPU time split when the benchmark began (its script imports this module first)."""


def machine_info(**details: Any) -> dict[str, Any]:
    """The CPU, its vector/matrix capability, cores, memory and torch (:func:`capability`), the share of CPU time
    the hypervisor took from this VM since the benchmark began, the load at the end, and ``details``."""
    try:
        memory_gib = round(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**30, 1)
    except (ValueError, OSError):
        memory_gib = None
    return {
        **capability(),
        "memory_gib": memory_gib,
        "cpu_steal_fraction": steal_fraction(STARTED),
        "load_average_at_end": os.getloadavg()[0],
        **details,
    }
