"""The six discrete actions of the omni-directional robot, and their Twist encoding.

One constant table shared by the simulator, the policy and the ROS nodes: sim_node decodes a Twist
with :func:`action_from_twist` and policy_node encodes an action with :func:`twist_of_action`.
Body frame follows REP-103: x forward, y left, yaw counter-clockwise.
"""

from __future__ import annotations

import enum
import math

import numpy as np


class Action(enum.IntEnum):
    """Discrete actions, in the order of the policy's logits."""

    FORWARD = 0
    BACKWARD = 1
    LEFT = 2
    RIGHT = 3
    TURN_LEFT = 4
    TURN_RIGHT = 5


NUM_ACTIONS = len(Action)

# (forward, left, yaw) multipliers of (step_m, step_m, turn_rad) per action.
ACTION_UNIT_DELTAS = np.array(
    [
        [1.0, 0.0, 0.0],
        [-1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, -1.0, 0.0],
        [0.0, 0.0, 1.0],
        [0.0, 0.0, -1.0],
    ],
    dtype=np.float64,
)

# The Twist that stands for one action: linear.x / linear.y in metres per step, angular.z in
# radians per step. A Twist is one whole discrete step, not a velocity held over time.
TWIST_STEP_M = 0.4
TWIST_TURN_RAD = math.pi / 2


def body_delta(action: int, step_m: float, turn_rad: float) -> tuple[float, float, float]:
    """(forward m, left m, yaw rad) of one action for the given step sizes."""
    dx, dy, dyaw = ACTION_UNIT_DELTAS[int(action)]
    return float(dx * step_m), float(dy * step_m), float(dyaw * turn_rad)


def twist_of_action(action: int) -> tuple[float, float, float]:
    """(linear.x, linear.y, angular.z) of the Twist that encodes ``action``."""
    return _ACTION_TWISTS[int(action)]


def action_from_twist(linear_x: float, linear_y: float, angular_z: float, tol: float = 1e-3) -> int | None:
    """The action whose Twist this is, or None when it matches no action (within ``tol``)."""
    # Plain floats, not numpy: on three numbers numpy's per-call costs were ~1 % of a lock-step graph's step.
    if not (math.isfinite(linear_x) and math.isfinite(linear_y) and math.isfinite(angular_z)):
        return None
    errors = [max(abs(x - linear_x), abs(y - linear_y), abs(z - angular_z)) for x, y, z in _ACTION_TWISTS]
    best = errors.index(min(errors))
    return best if errors[best] <= tol else None


_ACTION_TWISTS = tuple(body_delta(action, TWIST_STEP_M, TWIST_TURN_RAD) for action in range(NUM_ACTIONS))
"""The Twist (linear.x, linear.y, angular.z) of each action."""
