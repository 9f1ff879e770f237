"""The methods the evaluation compares, by name: how each perceives (our segmenter, or ground truth where the name
says so) and how it chooses actions. Each takes exactly the robot's inputs: RGB, reported odometry, bump flag.

A method is a :class:`Method`: its ``perception`` builds the floor confidence the maps are made of, and
``make_controller`` a :class:`Controller` for one batch of robots. Learned baselines register here the same way.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import torch

from semantic_exploration.actions import NUM_ACTIONS
from semantic_exploration.agent import select_actions
from semantic_exploration.baselines.frontier import FrontierConfig, FrontierExplorer
from semantic_exploration.config import Preset
from semantic_exploration.mapping.maps import MapState

SEGMENTER = "segmenter"
"""Maps from our segmentation network's floor confidence."""
GROUND_TRUTH = "ground_truth"
"""Maps from the ground-truth floor segmentation (the paper's Random)."""
OWN = "own"
"""A learned baseline's own perception and maps (its agent's ``observe``), driven by its own checkpoint."""


@dataclass
class StepInputs:
    """What a controller sees at one step, for a batch of robots."""

    step: int
    """Actions taken so far in this episode."""
    poses: np.ndarray
    """[B, 3] reported odom poses (x, y, yaw)."""
    collided: np.ndarray
    """[B] bool: the last move was refused."""
    maps: MapState
    """The maps after this frame."""
    floor: np.ndarray
    """[B, H, W] bool: the floor mask the maps were built from (segmenter argmax, or ground truth)."""
    logits: torch.Tensor | None
    """[B, 6] the agent's policy logits (only for controllers with ``uses_policy``)."""
    generator: torch.Generator
    """The episode's action-sampling generator."""


class Controller(Protocol):
    """Chooses one action per robot per step."""

    uses_policy: bool
    """Whether the agent's policy network must run (its logits fill StepInputs.logits)."""

    def act(self, inputs: StepInputs) -> np.ndarray:
        """Actions [B] int64."""
        ...


class PolicyController:
    """Ours: the actor-critic's actions (sampled, as the nodes do, or most likely)."""

    uses_policy = True

    def __init__(self, greedy: bool = False) -> None:
        self.greedy = greedy

    def act(self, inputs: StepInputs) -> np.ndarray:
        assert inputs.logits is not None
        return select_actions(inputs.logits, inputs.generator, self.greedy).numpy().astype(np.int64)


class UniformRandomController:
    """The paper's Random: every action equally likely."""

    uses_policy = False

    def act(self, inputs: StepInputs) -> np.ndarray:
        batch = inputs.poses.shape[0]
        return torch.randint(0, NUM_ACTIONS, (batch,), generator=inputs.generator).numpy().astype(np.int64)


class FrontierController:
    """Classical frontier exploration (baselines.frontier) on the maps the method builds."""

    uses_policy = False

    def __init__(self, batch: int, preset: Preset, config: FrontierConfig | None = None) -> None:
        self.explorer = FrontierExplorer(batch, preset.camera, preset.map, preset.robot, config)

    def act(self, inputs: StepInputs) -> np.ndarray:
        if inputs.step == 0:
            self.explorer.reset()
        maps = inputs.maps
        return self.explorer.act(maps.bem.cpu().numpy(), maps.bumped.cpu().numpy(), inputs.floor, inputs.poses)


@dataclass(frozen=True)
class Method:
    """One named entry of the comparison."""

    name: str
    perception: str
    """SEGMENTER or GROUND_TRUTH."""
    make_controller: Callable[[int, Preset], Controller]
    """(batch, preset) -> a controller for one batch of robots."""
    uses_checkpoint: bool
    """Whether its scores depend on the agent checkpoint (segmenter or policy)."""
    description: str
    learned_agent: str | None = None
    """For OWN perception: the trainable method (baselines.learned.AGENT_BUILDERS) whose checkpoint drives it."""


METHODS: dict[str, Method] = {
    method.name: method
    for method in (
        Method("ours", SEGMENTER, lambda batch, preset: PolicyController(), True,
               "the agent: segmentation, floor projection, AEM/BEM, actor-critic (sampled actions)"),
        Method("ours-gt", GROUND_TRUTH, lambda batch, preset: PolicyController(), True,
               "diagnostic: ours' policy on maps from ground-truth floor segmentation (what perception costs)"),
        Method("random", GROUND_TRUTH, lambda batch, preset: UniformRandomController(), False,
               "the paper's Random: uniform actions, maps from ground-truth floor segmentation"),
        Method("random-seg", SEGMENTER, lambda batch, preset: UniformRandomController(), True,
               "uniform actions, maps from our segmenter"),
        Method("frontier", SEGMENTER, lambda batch, preset: FrontierController(batch, preset), True,
               "frontier exploration (explore_lite) on the maps from our segmenter"),
        Method("frontier-gt", GROUND_TRUTH, lambda batch, preset: FrontierController(batch, preset), False,
               "frontier exploration on maps from ground-truth floor segmentation (classical upper reference)"),
        *(Method(name, OWN, lambda batch, preset: PolicyController(), False, description, learned_agent=name)
          for name, description in (
              ("rgb-lstm", "the paper's RGB+LSTM: current RGB frame -> CNN -> LSTM; maps from ground-truth floor"),
              ("depth-lstm", "the paper's depth+LSTM: current depth frame -> CNN -> LSTM; maps from depth free "
                             "space at the simulator's full range"),
              ("depth-lstm-8m", "the paper's depth+LSTM (8m): as depth-lstm with depth limited to 8 m"),
              ("projecting-features", "ablation: all four class probabilities projected and mapped, not floor alone"),
              ("cnn-projection", "ablation: a CNN learns the image-to-grid projection instead of the calibration"),
          )),
    )
}
"""Every method the evaluation can run, by name."""


def get_method(name: str) -> Method:
    """The method called ``name``; ValueError listing the known ones."""
    try:
        return METHODS[name]
    except KeyError:
        raise ValueError(f"unknown method {name!r}; known methods: {', '.join(METHODS)}") from None
