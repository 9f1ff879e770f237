"""Checkpoint I/O lives in :mod:`semantic_exploration.checkpoint` (below the agent); this name stays for scripts."""

from semantic_exploration.checkpoint import (  # noqa: F401
    FORMAT,
    NETWORK_SECTIONS,
    SHIPPED,
    UNTRAINED,
    CheckpointError,
    check_preset,
    load_agent_part,
    load_checkpoint,
    load_module_weights,
    preset_fingerprint,
    resolve_checkpoint,
    save_checkpoint,
    shipped_checkpoint,
)
