"""Robot moves: no accepted move overlaps an obstacle; odometry noise drifts, zero noise is exact."""

import math

import numpy as np

from semantic_exploration.actions import Action
from semantic_exploration.config import RobotConfig
from semantic_exploration.sim.building import generate_building, rectangular_room, split_seed
from semantic_exploration.sim.robot import Odometry, relative_pose, try_move


def _disk_overlaps(blocked: np.ndarray, cell_m: float, xy: np.ndarray, radius: float) -> bool:
    """Independent check by dense sampling of the disk."""
    angles = np.linspace(0, 2 * math.pi, 64, endpoint=False)
    radii = np.linspace(0, radius * 0.999, 12)
    pts = xy + np.stack([np.outer(radii, np.cos(angles)).ravel(), np.outer(radii, np.sin(angles)).ravel()], 1)
    cells = np.floor(pts[:, ::-1] / cell_m).astype(int)
    outside = (cells < 0).any(1) | (cells[:, 0] >= blocked.shape[0]) | (cells[:, 1] >= blocked.shape[1])
    if outside.any():
        return True
    return bool(blocked[cells[:, 0], cells[:, 1]].any())


def test_random_walks_never_overlap_obstacles():
    robot = RobotConfig()
    rng = np.random.default_rng(0)
    collisions = 0
    for index in range(3):
        b = generate_building(split_seed("train", index))
        blocked = ~b.free
        starts = b.start_cells("any", robot.radius_m)
        poses = np.array([[*b.cell_centre(starts[i]), rng.integers(4) * math.pi / 2]
                          for i in rng.integers(len(starts), size=12)])
        for _ in range(60):
            actions = rng.integers(6, size=len(poses))
            new, collided = try_move(blocked, b.cell_m, poses, actions, robot)
            collisions += int(collided.sum())
            assert np.array_equal(new[collided], poses[collided])
            for before, after in zip(poses[~collided], new[~collided], strict=True):
                for t in (0.5, 1.0):
                    assert not _disk_overlaps(blocked, b.cell_m, before[:2] + t * (after[:2] - before[:2]),
                                              robot.radius_m)
            poses = new
    assert collisions > 0


def test_wall_refuses_and_turns_pass():
    robot = RobotConfig()
    b = rectangular_room(2.0, 2.0)
    blocked = ~b.free
    # 0.3 m from the east wall face (x = 2.05): a 0.4 m step forward would overlap the wall.
    poses = np.array([[1.75, 1.0, 0.0], [1.75, 1.0, 0.0], [1.75, 1.0, 0.0], [1.0, 1.0, 0.0]])
    actions = np.array([Action.FORWARD, Action.TURN_LEFT, Action.BACKWARD, Action.LEFT])
    new, collided = try_move(blocked, b.cell_m, poses, actions, robot)
    assert collided.tolist() == [True, False, False, False]
    assert np.allclose(new[0], poses[0])
    assert np.allclose(new[1], [1.75, 1.0, math.pi / 2])
    assert np.allclose(new[2], [1.35, 1.0, 0.0])
    assert np.allclose(new[3], [1.0, 1.4, 0.0])
    # A move that ends right before the wall but whose disk would reach into it is refused too.
    edge, hit = try_move(blocked, b.cell_m, np.array([[1.5, 1.0, 0.0]]), np.array([Action.FORWARD]), robot)
    assert hit[0] and np.allclose(edge[0], [1.5, 1.0, 0.0])


def _walk(robot: RobotConfig, steps: int, seed: int):
    b = rectangular_room(20.0, 20.0)
    rng = np.random.default_rng(seed)
    odom = Odometry(robot, 4)
    rngs = [np.random.default_rng(seed + i) for i in range(4)]
    start = np.array([[10.0, 10.0, 0.0], [5.0, 5.0, math.pi / 2], [12.0, 8.0, math.pi], [8.0, 12.0, -math.pi / 2]])
    poses = start.copy()
    for _ in range(steps):
        actions = rng.integers(6, size=4)
        poses, collided = try_move(~b.free, b.cell_m, poses, actions, robot)
        odom.step(actions, collided, rngs)
    return start, poses, odom.poses


def test_zero_noise_odometry_is_exact():
    start, true, reported = _walk(RobotConfig(), 100, 1)
    assert np.allclose(reported, relative_pose(start, true), atol=1e-9)


def test_noisy_odometry_drifts_but_true_pose_is_exact():
    noisy = RobotConfig(odom_trans_std_m=0.02, odom_rot_std_deg=1.0, odom_rot_mean_deg=0.2)
    start, true_noisy, reported = _walk(noisy, 100, 1)
    _, true_clean, _ = _walk(RobotConfig(), 100, 1)
    assert np.allclose(true_noisy, true_clean)
    error = np.hypot(*(reported - relative_pose(start, true_noisy))[:, :2].T)
    assert (error > 0.05).all()


def test_swept_disk_hits_equals_the_distance_to_every_blocked_cell():
    from semantic_exploration.sim.robot import _segment_box_distance, swept_disk_hits

    rng = np.random.default_rng(3)
    blocked = rng.random((60, 60)) < 0.03
    cell, radius = 0.05, 0.18
    start = rng.uniform(-0.2, 3.2, (400, 2))  # some near or past the grid's border, which counts as blocked
    end = start + rng.choice([-0.4, 0.0, 0.4], (400, 2))
    hits = swept_disk_hits(blocked, cell, start, end, radius)
    rows, cols = np.mgrid[-10:70, -10:70]
    outside = (rows < 0) | (rows >= 60) | (cols < 0) | (cols >= 60)
    is_blocked = outside | blocked[rows.clip(0, 59), cols.clip(0, 59)]
    lo = np.stack([cols[is_blocked] * cell, rows[is_blocked] * cell], axis=-1)
    for i in range(len(start)):
        distance = _segment_box_distance(start[i], end[i], lo, lo + cell)
        assert hits[i] == bool((distance < radius).any()), i
    assert 0 < hits.sum() < len(hits)
