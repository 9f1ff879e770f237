"""The robot base as the graph sees it, for bases that take velocities (a real robot, or the simulator in
continuous mode): pure Python and numpy, no ROS.

* :mod:`.executor` executes one of the six actions closed-loop on odometry (profiles, tolerances, stall,
  bumper, timeout, non-holonomic sideways moves, drive back after a refusal),
* :mod:`.odometry` keeps the recent odometry stream and interpolates it at a camera frame's stamp,
* :mod:`.frames` numbers the frames the base hands to the graph: which camera image follows which move.
"""

from semantic_exploration.base.executor import BaseConfig, MoveExecutor, MoveResult, Outcome, Velocity
from semantic_exploration.base.frames import NO_ACTION, FrameGate, FrameReport
from semantic_exploration.base.odometry import OdomHistory

__all__ = [
    "NO_ACTION",
    "BaseConfig",
    "FrameGate",
    "FrameReport",
    "MoveExecutor",
    "MoveResult",
    "OdomHistory",
    "Outcome",
    "Velocity",
]
