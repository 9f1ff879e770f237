"""Frontier exploration: detection on hand-made grids, blacklisting, and plans that are safe to execute."""

from __future__ import annotations

import math

import numpy as np
import pytest

from semantic_exploration.actions import Action
from semantic_exploration.baselines.frontier import FrontierConfig, FrontierExplorer, _shortest_paths, find_frontiers
from semantic_exploration.config import LITE, MapConfig

CELL = 0.1


def test_frontier_of_an_open_edge() -> None:
    free = np.zeros((20, 20), bool)
    free[5:15, 5:10] = True  # a free strip whose east edge (col 10) is unknown
    occupied = np.zeros_like(free)
    occupied[4, :] = occupied[15, :] = True
    occupied[:, 4] = True
    groups = find_frontiers(free, occupied, np.array([10, 7]), CELL, min_size_m=0.5)
    assert len(groups) == 1
    group = groups[0]
    assert sorted(map(tuple, group.cells)) == [(r, 10) for r in range(5, 15)]
    assert group.size_m == pytest.approx(1.0)
    assert group.distance_m == pytest.approx(0.3)
    assert group.centroid_rc == pytest.approx((9.5, 10.0))


def test_small_and_unreachable_frontiers_are_dropped() -> None:
    free = np.zeros((20, 20), bool)
    free[5:8, 5:8] = True  # the robot's area: a 3x3 room closed but for one cell
    occupied = ~free
    occupied[6, 8] = False  # a one-cell gap: a frontier of size 0.1 m
    free[12:18, 12:18] = True  # a free area not connected to the robot, with open edges
    occupied[11, 12:18] = False
    groups = find_frontiers(free, occupied, np.array([6, 6]), CELL, min_size_m=0.5)
    assert groups == []
    assert len(find_frontiers(free, occupied, np.array([6, 6]), CELL, min_size_m=0.1)) == 1


def test_blind_cells_connect_but_are_no_frontier() -> None:
    free = np.zeros((20, 20), bool)
    free[5:15, 12:16] = True
    occupied = np.zeros_like(free)
    blind = np.zeros_like(free)
    blind[8:12, 8:12] = True  # around the robot at (10, 10), unknown to the camera
    groups = find_frontiers(free, occupied, np.array([10, 10]), CELL, min_size_m=0.3, blind=blind)
    assert groups, "the free area next to the blind zone is reachable through it"
    for group in groups:
        assert not blind[tuple(group.cells.T)].any()


def test_shortest_paths_on_a_grid_with_a_wall() -> None:
    shape = (5, 5)
    inf = np.inf
    step = {(0, 1): np.ones((4, 5)), (0, -1): np.ones((4, 5)), (1, 1): np.ones((5, 4)), (1, -1): np.ones((5, 4))}
    # A wall between columns 1 and 2 in rows 0-3: only row 4 lets the path through.
    for key in ((1, 1), (1, -1)):
        step[key][:4, 1] = inf
    cost, came_from = _shortest_paths(step, shape, (0, 0))
    assert cost[0, 0] == 0
    assert cost[0, 2] == 2 + 4 + 4  # down 4, across 2, up 4
    assert cost[4, 4] == 8
    assert came_from[0, 0] == -1


def _open_floor_explorer() -> tuple[FrontierExplorer, np.ndarray, np.ndarray]:
    map_cfg = MapConfig(cell_m=CELL, size_cells=81, projection_range_m=3.0)
    explorer = FrontierExplorer(1, LITE.camera, map_cfg, LITE.robot, FrontierConfig())
    size = map_cfg.size_cells
    bem = np.zeros((1, size, size), bool)
    bem[0, 30:51, 40:60] = True  # free floor ahead (east) of the robot at the centre (40, 40)
    return explorer, bem, np.zeros_like(bem)


def test_plan_moves_towards_the_frontier_and_never_through_occupied_cells() -> None:
    explorer, bem, bumped = _open_floor_explorer()
    floor = np.ones((1, LITE.camera.height, LITE.camera.width), bool)  # no boundary in view
    pose = np.zeros((1, 3))
    action = explorer.act(bem, bumped, floor, pose)[0]
    plan = explorer.last_plans[0]
    assert plan is not None and plan.target_xy is not None
    assert action in (Action.FORWARD, Action.LEFT, Action.RIGHT, Action.TURN_LEFT, Action.TURN_RIGHT)
    # Put a wall of bumped cells across the whole free area east of the robot: no path may cross it.
    bumped[0, :, 44] = True
    explorer.reset()
    explorer.act(bem, bumped, floor, pose)
    plan = explorer.last_plans[0]
    assert plan is not None
    cols = plan.path_xy[:, 0] / CELL + 40
    assert (cols < 44 - (LITE.robot.radius_m / CELL)).all()


def test_goal_without_progress_is_blacklisted() -> None:
    explorer, bem, bumped = _open_floor_explorer()
    floor = np.ones((1, LITE.camera.height, LITE.camera.width), bool)
    pose = np.zeros((1, 3))
    targets, blacklisted, actions = [], [], []
    for _ in range(explorer.config.progress_timeout_steps + 3):
        explorer.act(bem, bumped, floor, pose)  # the robot never moves: no progress
        plan = explorer.last_plans[0]
        assert plan is not None
        targets.append(plan.target_xy)
        actions.append(plan.action)
        blacklisted.append(list(explorer._states[0].blacklist))
    timeout = explorer.config.progress_timeout_steps
    assert all(t == targets[0] for t in targets[: timeout + 1]), "the goal is kept until the timeout"
    assert targets[timeout + 1] != targets[0], "then it is given up"
    # Its only frontier given up, the explorer turns and clears the blacklist to retry later.
    assert targets[timeout + 1] is None and actions[timeout + 1] == Action.TURN_LEFT
    assert blacklisted[timeout + 1] == []


def test_boundary_points_of_a_level_camera() -> None:
    explorer, _, _ = _open_floor_explorer()
    camera = LITE.camera
    floor = np.ones((camera.height, camera.width), bool)
    floor[: camera.height - 4, :] = False  # floor only in the bottom 4 rows: a wall close ahead
    points = explorer.boundary_points(floor)
    assert len(points) == camera.width * explorer.config.boundary_samples
    b = (camera.height - 4 - 0.5 - camera.cy) / camera.fy
    assert points[:, 0] == pytest.approx(np.full(len(points), camera.mount_height_m / b))
    assert np.all(np.diff(points[:, 1]) < 0), "columns left to right map to points left to right (y decreasing)"
    assert len(explorer.boundary_points(np.ones_like(floor))) == 0, "floor up to the horizon: no boundary"
    assert math.isfinite(points.sum())


@pytest.mark.parametrize("seed", range(6))
def test_shortest_paths_kernel_equals_numpy(seed: int) -> None:
    from semantic_exploration.baselines.frontier import _kernel

    if _kernel() is None:
        pytest.skip("no C compiler: only the numpy path exists")
    rng = np.random.default_rng(seed)
    rows, cols = int(rng.integers(1, 40)), int(rng.integers(1, 40))
    choices = np.array([1.0, 3.0, np.inf])

    def costs(shape: tuple[int, int]) -> np.ndarray:
        return rng.choice(choices, size=shape, p=[0.6, 0.25, 0.15])

    step = {(0, 1): costs((rows - 1, cols)), (0, -1): costs((rows - 1, cols)),
            (1, 1): costs((rows, cols - 1)), (1, -1): costs((rows, cols - 1))}
    start = (int(rng.integers(rows)), int(rng.integers(cols)))
    cost_c, came_c = _shortest_paths(step, (rows, cols), start, use_kernel=True)
    cost_np, came_np = _shortest_paths(step, (rows, cols), start, use_kernel=False)
    np.testing.assert_array_equal(cost_c, cost_np)
    np.testing.assert_array_equal(came_c, came_np)
