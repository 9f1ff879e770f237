"""ROS parameters shared by every node: the preset, its per-field overrides, device and checkpoint.

Each preset field is a parameter ``<section>.<field>`` (e.g. ``camera.width``, ``map.size_cells``),
declared with the chosen preset's value as default and the field's docstring as description, so one
params file configures the whole graph consistently.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node

from semantic_exploration.agent import ExplorationAgent, build_agent
from semantic_exploration.checkpoint import SHIPPED, UNTRAINED, CheckpointError, resolve_checkpoint
from semantic_exploration.config import SECTIONS, Preset, field_docs, get_preset, with_overrides


def declare(node: Node, name: str, default: object, description: str) -> object:
    """Declare one parameter with a description and return its value."""
    descriptor = ParameterDescriptor(description=description, dynamic_typing=True)
    return node.declare_parameter(name, default, descriptor).value


def declare_int(node: Node, name: str, default: int, description: str) -> int:
    """``declare`` of an integer parameter; ValueError naming it when its value is no integer (a bool neither)."""
    value = declare(node, name, default, description)
    if isinstance(value, int | float | str) and not isinstance(value, bool):
        try:
            return int(value)
        except ValueError:
            pass
    raise ValueError(f"{node.get_name()}: parameter {name} must be an integer, got {value!r}")


def declare_float(node: Node, name: str, default: float, description: str) -> float:
    """``declare`` of a number parameter; ValueError naming it when its value is no number (a bool neither)."""
    value = declare(node, name, default, description)
    if isinstance(value, int | float | str) and not isinstance(value, bool):
        try:
            return float(value)
        except ValueError:
            pass
    raise ValueError(f"{node.get_name()}: parameter {name} must be a number, got {value!r}")


def declare_preset(node: Node, sections: tuple[str, ...] = SECTIONS) -> Preset:
    """Declare ``preset`` and the ``<section>.<field>`` overrides of ``sections``; return the result."""
    name = str(declare(node, "preset", "lite", "Configuration preset: 'paper' (the paper's sizes) or 'lite'."))
    preset = get_preset(name)
    overrides: dict[str, object] = {}
    for section in sections:
        values = getattr(preset, section)
        docs = field_docs(type(values))
        for field in dataclasses.fields(values):
            default = getattr(values, field.name)
            if isinstance(default, tuple):
                default = list(default)
            key = f"{section}.{field.name}"
            value = declare(node, key, default, docs.get(field.name, key))
            overrides[key] = value
    return with_overrides(preset, overrides)


def declare_device(node: Node) -> str:
    """Declare ``device`` (torch device of the networks)."""
    return str(declare(node, "device", "cpu", "Torch device for the networks, e.g. 'cpu' or 'cuda:0'."))


def declare_checkpoint(node: Node) -> str:
    """Declare ``checkpoint``: a trained checkpoint (.pt), ``shipped`` (the default: the model shipped for the
    preset) or ``none`` (untrained weights from ``seed``)."""
    description = (
        f"Trained checkpoint (.pt); '{SHIPPED}' (default, also empty) = the model shipped for the preset; "
        f"'{UNTRAINED}' = UNTRAINED weights initialised from 'seed'."
    )
    return str(declare(node, "checkpoint", SHIPPED, description))


def declare_seed(node: Node) -> int:
    """Declare ``seed`` (weight initialisation, action sampling, simulator)."""
    return declare_int(node, "seed", 0, "Seed of weight initialisation, action sampling and the simulator.")


@dataclass
class NodeAgent:
    """What a network-running node declares and builds: its preset, device, seed and the shared agent."""

    preset: Preset
    device: str
    seed: int
    agent: ExplorationAgent


def declare_agent(node: Node, sections: tuple[str, ...], role: str) -> NodeAgent:
    """Declare preset, device, checkpoint and seed; build the agent (loudly warning when untrained).
    CheckpointError if the checkpoint cannot be found or does not fit the preset."""
    preset = declare_preset(node, sections)
    device = declare_device(node)
    setting = declare_checkpoint(node)
    seed = declare_seed(node)
    checkpoint = resolve_checkpoint(setting, preset.name)
    try:
        agent = build_agent(preset, seed, str(checkpoint) if checkpoint else None, device)
    except CheckpointError as error:
        if setting.strip() in ("", SHIPPED):
            hint = f"the shipped model; checkpoint:={UNTRAINED} for untrained networks"
            raise CheckpointError(f"{error} ({hint})") from None
        raise
    if checkpoint is None:
        node.get_logger().warning(
            f"checkpoint:={UNTRAINED}: the {role} is UNTRAINED (weights from seed {seed}); "
            "it will not explore well"
        )
    else:
        node.get_logger().info(f"{role}: trained weights from {checkpoint}")
    return NodeAgent(preset, device, seed, agent)
