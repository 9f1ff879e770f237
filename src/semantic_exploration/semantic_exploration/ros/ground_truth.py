"""The simulator's ground-truth floor plan as an OccupancyGrid in the episode's odom frame."""

from __future__ import annotations

import math

import numpy as np

from semantic_exploration.sim.building import Building

FREE, OCCUPIED, OUTSIDE = 0, 100, -1


def ground_truth_grid(
    building: Building, start_pose_world: np.ndarray
) -> tuple[np.ndarray, float, tuple[float, float, float]]:
    """(int8 data, resolution, origin (x, y, yaw) in odom) of the building's free/occupied cells.

    The odom frame is the robot's true start pose, so the building grid keeps its cells and only its
    origin moves: no resampling, RViz draws it exactly under the robot's maps.
    """
    data = np.full(building.free.shape, OUTSIDE, dtype=np.int8)
    data[building.height_m > 0] = OCCUPIED
    data[building.free] = FREE
    x0, y0, yaw0 = (float(v) for v in start_pose_world[:3])
    cos, sin = math.cos(-yaw0), math.sin(-yaw0)
    origin = (cos * -x0 - sin * -y0, sin * -x0 + cos * -y0, -yaw0)
    return data, float(building.cell_m), origin
