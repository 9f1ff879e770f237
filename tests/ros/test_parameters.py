"""The checkpoint parameter: the shipped model by default, untrained only when asked, clear errors otherwise."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import torch
from rclpy.node import Node
from ros_harness import Harness

from policy_node.node import PolicyNode
from sem_seg_node.node import SemSegNode
from semantic_exploration.agent import build_agent
from semantic_exploration.checkpoint import CheckpointError, resolve_checkpoint, shipped_checkpoint
from semantic_exploration.config import LITE
from semantic_exploration.ros.launch import default_params_file
from semantic_exploration.ros.parameters import declare_float, declare_int

pytestmark = pytest.mark.ros

SHIPPED = shipped_checkpoint("lite")


def floor_confidence(node: SemSegNode, rgb: np.ndarray) -> np.ndarray:
    with torch.no_grad():
        return node.agent.perceive(torch.from_numpy(rgb).unsqueeze(0))[1][0].numpy()


def test_the_lite_model_is_shipped() -> None:
    assert SHIPPED is not None and SHIPPED.is_file()


@pytest.mark.parametrize("setting", ["shipped", "", " shipped "])
def test_shipped_and_empty_name_the_shipped_model(setting: str) -> None:
    assert resolve_checkpoint(setting, "lite") == SHIPPED


@pytest.mark.parametrize("setting", ["none", "None", "NONE"])
def test_none_means_untrained(setting: str) -> None:
    assert resolve_checkpoint(setting, "lite") is None


def test_a_preset_without_a_shipped_model_and_a_missing_file_are_errors(tmp_path: Path) -> None:
    with pytest.raises(CheckpointError, match="no trained model is shipped for preset 'paper'.*'none'"):
        resolve_checkpoint("shipped", "paper")
    with pytest.raises(CheckpointError, match="does not exist"):
        resolve_checkpoint(str(tmp_path / "missing.pt"), "lite")


def test_nodes_load_the_shipped_model_by_default_and_untrained_weights_only_when_asked(ros: Harness) -> None:
    trained = ros.add(SemSegNode(cli_args=["--ros-args", "-p", "seed:=4"]))
    untrained_args = ["--ros-args", "-p", "seed:=4", "-p", "checkpoint:=none", "-r", "__ns:=/untrained"]
    untrained = ros.add(SemSegNode(cli_args=untrained_args))
    assert trained.get_parameter("checkpoint").value == "shipped"
    rgb = np.random.default_rng(0).integers(0, 256, (LITE.camera.height, LITE.camera.width, 3), dtype=np.uint8)
    with torch.no_grad():
        expected_trained = build_agent(LITE, seed=4, checkpoint=str(SHIPPED)).perceive(torch.from_numpy(rgb)[None])[1]
        expected_untrained = build_agent(LITE, seed=4).perceive(torch.from_numpy(rgb)[None])[1]
    np.testing.assert_array_equal(floor_confidence(trained, rgb), expected_trained[0].numpy())
    np.testing.assert_array_equal(floor_confidence(untrained, rgb), expected_untrained[0].numpy())
    assert not np.array_equal(expected_trained.numpy(), expected_untrained.numpy())


def test_the_shipped_model_on_a_preset_it_does_not_fit_names_the_way_out(ros: Harness) -> None:
    with pytest.raises(CheckpointError, match=r"camera.width.*the shipped model; checkpoint:=none"):
        PolicyNode(cli_args=["--ros-args", "-p", "camera.width:=64"])


def test_the_launchers_params_file_asks_for_the_shipped_model() -> None:
    text = default_params_file().read_text()
    assert "checkpoint: shipped" in text


@pytest.mark.parametrize(
    ("declare_number", "setting", "expected"),
    [(declare_int, "7", 7), (declare_int, "-3", -3), (declare_float, "2.5", 2.5), (declare_float, "2", 2.0)],
)
def test_number_parameters_come_back_as_their_type(
    ros: Harness, declare_number: Callable[..., float], setting: str, expected: float
) -> None:
    node = ros.add(Node("numbers", cli_args=["--ros-args", "-p", f"value:={setting}"]))
    value = declare_number(node, "value", 1, "a number")
    assert value == expected and type(value) is type(expected)


@pytest.mark.parametrize("declare_number", [declare_int, declare_float])
@pytest.mark.parametrize("setting", ["[1, 2]", "abc", "true"])
def test_a_number_parameter_of_another_type_is_one_value_error_naming_it(
    ros: Harness, declare_number: Callable[..., float], setting: str
) -> None:
    node = ros.add(Node("numbers", cli_args=["--ros-args", "-p", f"value:={setting}"]))
    with pytest.raises(ValueError, match=r"numbers: parameter value must be"):
        declare_number(node, "value", 1, "a number")
