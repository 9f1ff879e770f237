"""The library's layers import only downhill, and only the ROS glue and the node packages import rclpy."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"
LIBRARY = SRC / "semantic_exploration" / "semantic_exploration"

LAYERS = {
    "config": 0, "cli": 0, "hardware": 0, "actions": 0, "native": 0, "checkpoint": 0,
    "networks": 1,
    "sim": 2, "mapping": 2, "perception": 2, "policy": 2,
    "base": 2,
    "agent": 3, "baselines": 3,
    "training": 4, "evaluation": 4, "gym": 4,
    "ros": 5,
    "demo": 6,
}
"""Layer of each top-level module or subpackage: a module may import its own layer and those below."""


def _imports(path: Path) -> list[str]:
    tree = ast.parse(path.read_text())
    names = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names += [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                package = path.relative_to(LIBRARY.parent).with_suffix("").parts[: -node.level]
                names.append(".".join([*package, *([node.module] if node.module else [])]))
            elif node.module:
                names.append(node.module)
    return names


def _layer(module: str) -> int | None:
    parts = module.split(".")
    if parts[0] != "semantic_exploration" or len(parts) < 2:
        return None
    return LAYERS[parts[1]]


LIBRARY_FILES = sorted(p for p in LIBRARY.rglob("*.py") if p.name != "__init__.py" or p.parent != LIBRARY)


def test_every_part_of_the_library_has_a_layer() -> None:
    parts = {p.relative_to(LIBRARY).parts[0].removesuffix(".py") for p in LIBRARY_FILES}
    assert parts <= set(LAYERS), f"no layer for {sorted(parts - set(LAYERS))}"


@pytest.mark.parametrize("path", LIBRARY_FILES, ids=lambda p: str(p.relative_to(LIBRARY)))
def test_imports_go_downhill(path: Path) -> None:
    own = LAYERS[path.relative_to(LIBRARY).parts[0].removesuffix(".py")]
    upward = [m for m in _imports(path) if (layer := _layer(m)) is not None and layer > own]
    assert not upward, f"{path.relative_to(LIBRARY)} (layer {own}) imports upward: {upward}"


@pytest.mark.parametrize("path", sorted(SRC.rglob("*.py")), ids=lambda p: str(p.relative_to(SRC)))
def test_rclpy_only_in_ros_glue_and_nodes(path: Path) -> None:
    relative = path.relative_to(SRC)
    allowed = relative.parts[0].endswith("_node") or relative.parts[0] == "bag_tools" or relative.parts[:3] == (
        "semantic_exploration", "semantic_exploration", "ros")
    uses_ros = [m for m in _imports(path) if m.split(".")[0] in ("rclpy", "launch", "launch_ros")]
    assert allowed or not uses_ros, f"{relative} imports {uses_ros} outside ros/ and the node packages"


@pytest.mark.parametrize("path", sorted((SRC / "bag_tools").rglob("*.py")), ids=lambda p: p.name)
def test_bag_tools_import_nothing_of_the_exploration_graph(path: Path) -> None:
    graph = ("semantic_exploration", "exploration_msgs", *(p.name for p in SRC.glob("*_node")))
    assert not [m for m in _imports(path) if m.split(".")[0] in graph]


def test_mapper_node_holds_no_network() -> None:
    node = SRC / "mapper_node" / "mapper_node" / "node.py"
    networks = ("semantic_exploration.agent", "semantic_exploration.perception", "semantic_exploration.policy",
                "semantic_exploration.networks")
    assert not [m for m in _imports(node) if m.startswith(networks)]
    from semantic_exploration.config import LITE
    from semantic_exploration.mapping.mapper import Mapper

    mapper = Mapper(LITE)
    assert not any(isinstance(value, __import__("torch").nn.Module) for value in vars(mapper).values())
