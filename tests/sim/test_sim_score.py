"""The paper's map score on hand-made maps."""

import math

import numpy as np
import pytest
import torch

from semantic_exploration.sim.building import rectangular_room
from semantic_exploration.sim.score import FreeGridStack, OdomMapScorer, score_odom_map

ROOM = rectangular_room(4.0, 3.0)
START = np.array([2.075, 1.575, 0.0])
CELL = 0.05


def _map_with(points_odom, size=201):
    free = np.zeros((size, size), bool)
    for x, y in points_odom:
        free[round(y / CELL) + size // 2, round(x / CELL) + size // 2] = True
    return free


def test_all_free_map():
    result = score_odom_map(np.ones((201, 201), bool), CELL, START, ROOM)
    assert math.isclose(result.correct_m2, 12.0)
    assert math.isclose(result.false_m2, 201 * 201 * CELL**2 - 12.0)
    assert math.isclose(result.score_m2, result.correct_m2 - result.false_m2)
    rotated = score_odom_map(np.ones((201, 201), bool), CELL, np.array([2.075, 1.575, math.pi / 2]), ROOM)
    assert math.isclose(rotated.correct_m2, 12.0)


def test_map_frame_follows_the_start_pose():
    facing_north = np.array([2.075, 1.575, math.pi / 2])
    # 1 m forward is inside the room, 2 m forward is beyond the north wall; 1.5 m to the left is inside.
    inside = score_odom_map(_map_with([(0.0, 0.0), (1.0, 0.0), (0.0, 1.5)]), CELL, facing_north, ROOM)
    assert math.isclose(inside.correct_m2, 3 * CELL**2) and inside.false_m2 == 0.0
    beyond = score_odom_map(_map_with([(2.0, 0.0)]), CELL, facing_north, ROOM)
    assert beyond.correct_m2 == 0.0 and math.isclose(beyond.false_m2, CELL**2)
    # Facing east, 2 m forward is still inside the 4 m wide room.
    east = score_odom_map(_map_with([(1.9, 0.0)]), CELL, START, ROOM)
    assert math.isclose(east.correct_m2, CELL**2)
    assert score_odom_map(np.zeros((201, 201), bool), CELL, START, ROOM).score_m2 == 0.0


def test_batched_matches_numpy():
    rng = np.random.default_rng(0)
    rooms = [ROOM, rectangular_room(3.0, 5.0)]
    maps = rng.random((3, 101, 101)) < 0.3
    poses = np.array([START, [1.575, 2.025, 1.0], [2.0, 1.0, -2.0]])
    index = np.array([0, 1, 0])
    correct, false, score = FreeGridStack(rooms).score(torch.from_numpy(maps), CELL, torch.from_numpy(poses),
                                                       torch.from_numpy(index))
    for i in range(3):
        expected = score_odom_map(maps[i], CELL, poses[i], rooms[index[i]])
        assert math.isclose(float(correct[i]), expected.correct_m2, abs_tol=1e-9)
        assert math.isclose(float(false[i]), expected.false_m2, abs_tol=1e-9)
        assert math.isclose(float(score[i]), expected.score_m2, abs_tol=1e-9)


def test_episode_scorer_matches_the_per_map_score():
    rng = np.random.default_rng(1)
    pose = np.array([1.575, 2.025, 1.0])
    scorer = OdomMapScorer(ROOM, pose, 101, CELL)
    for density in (0.0, 0.05, 0.5, 1.0):
        free = rng.random((101, 101)) < density
        expected = score_odom_map(free, CELL, pose, ROOM)
        assert scorer.score(free) == expected
    # A window of the map (as /map carries) scores as the whole map with only that window known.
    window = rng.random((23, 40)) < 0.5
    whole = np.zeros((101, 101), bool)
    whole[30:53, 50:90] = window
    assert scorer.score(window, 30, 50) == score_odom_map(whole, CELL, pose, ROOM)
    with pytest.raises(ValueError, match="does not fit the 101x101 map"):
        scorer.score(np.zeros((99, 99), bool), 5, 0)
