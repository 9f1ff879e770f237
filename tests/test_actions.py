"""The action table and its Twist encoding."""

import math

import pytest

from semantic_exploration.actions import NUM_ACTIONS, Action, action_from_twist, body_delta, twist_of_action


@pytest.mark.parametrize("action", list(Action))
def test_twist_round_trip(action: Action) -> None:
    assert action_from_twist(*twist_of_action(action)) == action


def test_paper_step_sizes() -> None:
    assert twist_of_action(Action.FORWARD) == (0.4, 0.0, 0.0)
    assert twist_of_action(Action.LEFT) == (0.0, 0.4, 0.0)
    assert twist_of_action(Action.TURN_RIGHT) == (0.0, 0.0, -math.pi / 2)
    assert body_delta(Action.BACKWARD, 0.25, 1.0) == (-0.25, 0.0, 0.0)
    assert NUM_ACTIONS == 6


@pytest.mark.parametrize(
    "twist", [(0.2, 0.0, 0.0), (0.4, 0.4, 0.0), (0.0, 0.0, 1.0), (float("nan"), 0.0, 0.0), (0.0, 0.0, float("inf"))]
)
def test_unknown_twists_are_rejected(twist: tuple[float, float, float]) -> None:
    assert action_from_twist(*twist) is None
