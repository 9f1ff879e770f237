"""Depth-camera free space against the ground truth of hand-made rooms rendered by the simulator, an
independent float64 model of the same rules, the range limit, the AEM/BEM update and bad input."""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np
import pytest
import torch
from scipy import ndimage

from semantic_exploration.config import LITE, CameraConfig, MapConfig
from semantic_exploration.mapping import DepthFreeSpaceProjector
from semantic_exploration.mapping.depth_free_space import FLOOR_TOLERANCE_M, OBSTACLE_HEADROOM_M
from semantic_exploration.mapping.maps import init_maps, update_maps
from semantic_exploration.mapping.projection import ProjectedFrame
from semantic_exploration.sim.building import Building, building_of_split, rectangular_room
from semantic_exploration.sim.classes import FineClass
from semantic_exploration.sim.render import Renderer
from semantic_exploration.sim.score import gt_free_at, odom_cells_to_world

CAMERA = LITE.camera
MAP = LITE.map
FULL_RANGE_M = CAMERA.max_depth_m
SHORT_RANGE_M = 8.0
RANGES = [FULL_RANGE_M, SHORT_RANGE_M]

EMPTY_ROOM = rectangular_room(6.0, 5.0)
FURNISHED_ROOM = rectangular_room(
    6.0,
    5.0,
    boxes=(
        (3.0, 2.0, 3.5, 2.6, 0.1, FineClass.CLUTTER),  # the lowest clutter the generator makes
        (4.5, 1.0, 5.0, 4.0, 0.75, FineClass.TABLE),
        (2.0, 3.5, 2.4, 3.9, 0.4, FineClass.CHAIR),
        (1.2, 0.6, 1.6, 1.0, 1.8, FineClass.BOOKCASE),
    ),
)
CORRIDOR = rectangular_room(25.0, 2.0)
"""25 m long, 2 m wide: looking along it, the end wall is beyond 20 m."""

MAX_FALSE_FRACTION = 0.005
"""Bound on the share of marked cells whose centre is not bare floor."""
MAX_FALSE_DEPTH_M = 0.15
"""A falsely marked cell of a hand-made room is a boundary cell: its centre lies in an obstacle cell at most this
far (3 building cells) from the nearest bare-floor cell ..."""
LOW_CLUTTER_M = 0.15
"""... or inside an obstacle no taller than this: low clutter can hide under a pixel row's ray between the floor
points of two rows (the 32 x 32 camera's rows are 0.3-2 m apart on the floor at 2-5 m)."""


def random_poses(building: Building, count: int, seed: int) -> np.ndarray:
    """[count, 3] world poses where the robot fits, off the cell centres, at any heading."""
    rng = np.random.default_rng(seed)
    cells = building.start_cells("any", LITE.robot.radius_m)
    xy = building.cell_centre(cells[rng.choice(len(cells), count)]) + rng.uniform(-0.02, 0.02, (count, 2))
    return np.concatenate([xy, rng.uniform(-math.pi, math.pi, (count, 1))], axis=1)


def to_odom(world: np.ndarray, start: np.ndarray) -> torch.Tensor:
    """Odom poses [N, 3] of world poses ``world`` in the odom frame of an episode that started at ``start``."""
    dx, dy = world[:, 0] - start[0], world[:, 1] - start[1]
    cos, sin = math.cos(start[2]), math.sin(start[2])
    return torch.from_numpy(np.stack([cos * dx + sin * dy, -sin * dx + cos * dy, world[:, 2] - start[2]], axis=1))


def render_depth(building: Building, world: np.ndarray, camera: CameraConfig = CAMERA) -> torch.Tensor:
    renderer = Renderer([building], camera)
    return renderer.render(torch.zeros(len(world), dtype=torch.int64), torch.from_numpy(world).float()).depth


def marked_world(frame: ProjectedFrame, robot: int, start: np.ndarray, map_cfg: MapConfig = MAP) -> np.ndarray:
    """World (x, y) [N, 2] of the centres of the cells the frame marks free for ``robot``."""
    rows, cols = torch.nonzero(frame.observed[robot], as_tuple=True)
    rows, cols = (rows + frame.row0[robot]).numpy(), (cols + frame.col0[robot]).numpy()
    return odom_cells_to_world(rows, cols, map_cfg.size_cells, map_cfg.cell_m, start)


def project(building: Building, world: np.ndarray, start: np.ndarray, max_range_m: float, camera=CAMERA):
    projector = DepthFreeSpaceProjector(camera, MAP, max_range_m)
    return projector.project(render_depth(building, world, camera), to_odom(world, start))


START = np.array([2.0, 1.5, 0.4])
"""The episode's start pose (world), so odom and world frames differ in position and heading."""


# --- (1) marked cells are truly free -------------------------------------------------------------------------


ROOMS = {"empty": EMPTY_ROOM, "furnished": FURNISHED_ROOM}


@functools.cache
def room_views(room: str, pitch_deg: float) -> tuple[np.ndarray, torch.Tensor]:
    """World poses and depth images of robots in a hand-made room (the pitched renderer is slow: fewer)."""
    world = random_poses(ROOMS[room], 32 if pitch_deg == 0.0 else 12, seed=1)
    return world, render_depth(ROOMS[room], world, dataclasses.replace(CAMERA, pitch_deg=pitch_deg))


@pytest.mark.parametrize("max_range_m", RANGES)
@pytest.mark.parametrize("pitch_deg", [0.0, 20.0])
@pytest.mark.parametrize("room", ROOMS)
def test_marked_cells_are_truly_free(room: str, pitch_deg: float, max_range_m: float) -> None:
    building = ROOMS[room]
    world, depth = room_views(room, pitch_deg)
    camera = dataclasses.replace(CAMERA, pitch_deg=pitch_deg)
    frame = DepthFreeSpaceProjector(camera, MAP, max_range_m).project(depth, to_odom(world, START))
    depth_into_obstacle = ndimage.distance_transform_edt(~building.free) * building.cell_m
    marked = false = 0
    for robot in range(len(world)):
        centres = marked_world(frame, robot, START)
        truly_free = gt_free_at(building, centres)
        marked, false = marked + len(centres), false + int((~truly_free).sum())
        cells = building.world_to_cell(centres[~truly_free])
        boundary = depth_into_obstacle[cells[:, 0], cells[:, 1]] <= MAX_FALSE_DEPTH_M + 1e-9
        assert (boundary | (building.height_m[cells[:, 0], cells[:, 1]] <= LOW_CLUTTER_M)).all()
    assert marked > 200 * len(world)
    assert false <= MAX_FALSE_FRACTION * marked, (false, marked)


@pytest.mark.parametrize("max_range_m", RANGES)
def test_marked_cells_are_truly_free_in_generated_buildings(max_range_m: float) -> None:
    # Generated buildings also hold low clutter that can sit unseen between two pixel rows' rays at range (the
    # 32 x 32 camera's vertical sampling), so only the share of false cells is bounded here.
    for index in range(3):
        building = building_of_split("val", index)
        world = random_poses(building, 32, seed=index)
        frame = project(building, world, world[0], max_range_m)
        marked = sum(len(marked_world(frame, robot, world[0])) for robot in range(len(world)))
        false = sum(int((~gt_free_at(building, marked_world(frame, r, world[0]))).sum()) for r in range(len(world)))
        assert marked > 200 * len(world)
        assert false <= MAX_FALSE_FRACTION * marked, (index, false, marked)


# --- (2) most of the visible floor is marked ----------------------------------------------------------------------


@pytest.mark.parametrize("yaw", [0.0, 0.3, -0.7])
def test_most_of_the_visible_floor_of_an_empty_room_is_marked(yaw: float) -> None:
    world = np.array([[0.6, 2.55, yaw]])
    frame = project(EMPTY_ROOM, world, START, FULL_RANGE_M)
    marked = {tuple(c) for c in np.round(marked_world(frame, 0, START), 6)}
    # Every map cell whose centre is bare floor at least 15 cm from any wall and inside the view's wedge
    # (between the outermost pixel columns' bearings).
    rows, cols = np.indices((MAP.size_cells, MAP.size_cells)).reshape(2, -1)
    centres = odom_cells_to_world(rows, cols, MAP.size_cells, MAP.cell_m, START)
    clear = ndimage.distance_transform_edt(EMPTY_ROOM.free) * EMPTY_ROOM.cell_m
    cells = np.clip(EMPTY_ROOM.world_to_cell(centres), 0, np.array(EMPTY_ROOM.shape) - 1)
    away_from_walls = gt_free_at(EMPTY_ROOM, centres) & (clear[cells[:, 0], cells[:, 1]] >= 0.15)
    offset = centres - world[0, :2]
    bearing = np.arctan2(offset[:, 1], offset[:, 0]) - yaw
    bearing = (bearing + math.pi) % (2 * math.pi) - math.pi
    half_view = math.atan((CAMERA.width - 1 - CAMERA.cx) / CAMERA.fx)
    visible = away_from_walls & (np.abs(bearing) <= half_view) & (np.hypot(*offset.T) > 0.05)
    assert visible.sum() > 500
    hits = sum(tuple(c) in marked for c in np.round(centres[visible], 6))
    assert hits >= 0.95 * visible.sum(), (hits, visible.sum())


# --- (3) the range limit ------------------------------------------------------------------------------------------


def test_corridor_range_limit_is_honoured() -> None:
    world = np.array([[0.4, 1.05, 0.0], [0.4, 0.6, 0.05], [0.4, 1.5, -0.05]])
    start = world[0]
    farthest = {}
    for max_range_m in RANGES:
        frame = project(CORRIDOR, world, start, max_range_m)
        distances = [np.hypot(*(marked_world(frame, r, start) - world[r, :2]).T).max() for r in range(len(world))]
        farthest[max_range_m] = max(distances)
    assert farthest[SHORT_RANGE_M] <= SHORT_RANGE_M + 0.5 * MAP.cell_m
    assert farthest[SHORT_RANGE_M] > 5.0
    assert farthest[FULL_RANGE_M] > SHORT_RANGE_M + 2.0


@pytest.mark.parametrize("max_range_m", [*RANGES, 3.0])
def test_nothing_beyond_the_range_is_marked_whatever_the_readings(max_range_m: float) -> None:
    generator = torch.Generator().manual_seed(7)
    batch = 16
    depth = torch.rand((batch, CAMERA.height, CAMERA.width), generator=generator) * 25.0
    # Smooth floors and far walls too: each image row at its floor depth, some rows cut off by a wall.
    depth[: batch // 2] = render_depth(CORRIDOR, random_poses(CORRIDOR, batch // 2, seed=3))
    depth[torch.rand(depth.shape, generator=generator) < 0.05] = math.nan
    pose = torch.cat([torch.rand((batch, 2), generator=generator) * 20.0 - 10.0, torch.rand((batch, 1)) * 7.0], 1)
    frame = DepthFreeSpaceProjector(CAMERA, MAP, max_range_m).project(depth, pose)
    assert int(frame.observed.sum()) > 0
    for robot in range(batch):
        rows, cols = torch.nonzero(frame.observed[robot], as_tuple=True)
        centre = (MAP.size_cells - 1) / 2
        x = (cols + frame.col0[robot] - centre).double() * MAP.cell_m - pose[robot, 0]
        y = (rows + frame.row0[robot] - centre).double() * MAP.cell_m - pose[robot, 1]
        assert rows.numel() == 0 or float(torch.hypot(x, y).max()) <= max_range_m


# --- the same rules, written independently in float64 ---------------------------------------------------------


def reference_free(depth: np.ndarray, pose: np.ndarray, max_range_m: float, window: tuple[int, int, int], slack: float):
    """bool [K, K] free cells of a level camera by the module docstring's rules, cell by cell; ``slack`` > 0
    grows and < 0 shrinks every sector (m of radius, pixels of bearing) so floating-point ties go either way."""
    cam, cell, size = CAMERA, MAP.cell_m, MAP.size_cells
    row0, col0, k = window
    v, u = np.mgrid[0 : cam.height, 0 : cam.width].astype(np.float64)
    forward, left = depth, -depth * (u - cam.cx) / cam.fx
    height = cam.mount_height_m - depth * (v - cam.cy) / cam.fy
    returned = np.isfinite(depth) & (depth > 0) & (depth < max_range_m)
    floor = returned & (np.abs(height) <= FLOOR_TOLERANCE_M)
    obstacle = returned & (height > FLOOR_TOLERANCE_M) & (height <= cam.mount_height_m + OBSTACLE_HEADROOM_M)
    distance = np.hypot(forward, left)
    reach = np.where(
        obstacle.any(axis=0),
        np.where(obstacle, distance, np.inf).min(axis=0),
        np.where(floor, distance, 0.0).max(axis=0),
    )
    radius = np.minimum(np.minimum(reach[:-1], reach[1:]), max_range_m) - cell / 2  # sector s: columns s, s + 1

    centre = (size - 1) / 2
    rows, cols = np.mgrid[row0 : row0 + k, col0 : col0 + k]
    dx, dy = (cols - centre) * cell - pose[0], (rows - centre) * cell - pose[1]
    c, s = math.cos(pose[2]), math.sin(pose[2])
    cell_forward, cell_left = c * dx + s * dy, -s * dx + c * dy
    ahead = cell_forward > 1e-9
    column = cam.cx - cam.fx * cell_left / np.where(ahead, cell_forward, 1.0)
    cell_distance = np.hypot(dx, dy)
    free = np.zeros((k, k), dtype=bool)
    for sector, r in enumerate(radius):
        in_sector = ahead & (column >= sector - slack) & (column <= sector + 1 + slack)
        free |= in_sector & (r > 0) & (cell_distance <= r + slack)

    # Floor points whose 8 neighbours are floor (not on the image border) mark the cell they fall in.
    interior = floor & ~ndimage.binary_dilation(~floor, structure=np.ones((3, 3)), border_value=1)
    px = pose[0] + c * forward[interior] - s * left[interior]
    py = pose[1] + s * forward[interior] + c * left[interior]
    point_rows = np.floor(py / cell + centre + 0.5).astype(np.int64)
    point_cols = np.floor(px / cell + centre + 0.5).astype(np.int64)
    in_range = np.hypot((point_cols - centre) * cell - pose[0], (point_rows - centre) * cell - pose[1]) <= max_range_m
    local_rows, local_cols = point_rows - row0, point_cols - col0
    inside = in_range & (local_rows >= 0) & (local_rows < k) & (local_cols >= 0) & (local_cols < k)
    free[local_rows[inside], local_cols[inside]] = True
    return free


@pytest.mark.parametrize("max_range_m", RANGES)
def test_agrees_with_an_independent_cell_by_cell_model(max_range_m: float) -> None:
    world = random_poses(FURNISHED_ROOM, 6, seed=4)
    depth = render_depth(FURNISHED_ROOM, world)
    depth[0, 3:9, 20:25] = math.nan  # no returns in part of one image
    odom = to_odom(world, START)
    frame = DepthFreeSpaceProjector(CAMERA, MAP, max_range_m).project(depth, odom)
    total = 0
    for robot in range(len(world)):
        window = (int(frame.row0[robot]), int(frame.col0[robot]), frame.observed.shape[-1])
        args = (depth[robot].double().numpy(), odom[robot].numpy(), max_range_m, window)
        inner, outer = reference_free(*args, slack=-1e-6), reference_free(*args, slack=1e-6)
        free = frame.observed[robot].numpy()
        assert not (inner & ~free).any() and not (free & ~outer).any()
        assert (outer & ~inner).sum() <= 0.01 * inner.sum()
        total += int(inner.sum())
    assert total > 200 * len(world)


def test_batched_equals_one_by_one() -> None:
    world = random_poses(FURNISHED_ROOM, 5, seed=8)
    depth, odom = render_depth(FURNISHED_ROOM, world), to_odom(world, START)
    projector = DepthFreeSpaceProjector(CAMERA, MAP, SHORT_RANGE_M)
    batched = projector.project(depth, odom)
    for robot in range(len(world)):
        single = projector.project(depth[robot : robot + 1], odom[robot : robot + 1])
        assert torch.equal(batched.observed[robot : robot + 1], single.observed)
        assert int(batched.row0[robot]) == int(single.row0[0]) and int(batched.col0[robot]) == int(single.col0[0])


# --- (4) frames fold into the maps -------------------------------------------------------------------------------


@pytest.mark.parametrize("max_range_m", RANGES)
def test_frame_folds_into_the_bem_exactly_on_its_free_cells(max_range_m: float) -> None:
    # Robots 20 m down the corridor from the start: their window (centred for 8 m) hangs over the map's edge.
    world = np.array([[20.4, 1.05, math.pi], [1.0, 1.05, 0.0], [12.0, 0.6, 2.6]])
    start = np.array([0.4, 1.05, 0.0])
    projector = DepthFreeSpaceProjector(CAMERA, MAP, max_range_m)
    frame = project(CORRIDOR, world, start, max_range_m)
    k = projector.window_cells
    assert k == (MAP.size_cells if max_range_m == FULL_RANGE_M else 2 * math.ceil(max_range_m / MAP.cell_m + 0.5) + 1)
    assert frame.confidence.shape == frame.observed.shape == (len(world), k, k)
    assert frame.confidence.dtype == torch.float32 and frame.observed.dtype == torch.bool
    assert frame.row0.dtype == frame.col0.dtype == torch.int64 and frame.row0.shape == (len(world),)
    assert torch.equal(frame.confidence, frame.observed.float())
    assert not frame.confidence.requires_grad

    pose = to_odom(world, start).float()
    state = init_maps(len(world), MAP)
    no = torch.zeros(len(world), dtype=torch.bool)
    state, newly_free = update_maps(state, frame, pose, no, no, pose, LITE.robot, MAP, in_place=True)
    # The expected BEM: the frame's free cells pasted at (row0, col0), cut to the map.
    expected = torch.zeros((len(world), MAP.size_cells + 2 * k, MAP.size_cells + 2 * k), dtype=torch.bool)
    for robot in range(len(world)):
        r, c = int(frame.row0[robot]) + k, int(frame.col0[robot]) + k
        expected[robot, r : r + k, c : c + k] = frame.observed[robot]
    expected = expected[:, k:-k, k:-k]
    assert torch.equal(state.bem, expected)
    assert torch.equal(state.aem, expected.float())  # confidence 1.0 on free cells, no visit bonus (not moved)
    assert torch.equal(newly_free, expected.flatten(1).sum(1))
    if projector.whole_map:  # the window is the map itself
        assert not frame.row0.any() and not frame.col0.any()
    else:  # robot 0 stands outside the map: part of its centred window lies beyond the map's edge
        assert int(expected[0].sum()) < int(frame.observed[0].sum())
    assert (newly_free > 100).all()


# --- (5) bad input ----------------------------------------------------------------------------------------------


def test_bad_shapes_and_ranges_are_refused() -> None:
    projector = DepthFreeSpaceProjector(CAMERA, MAP, SHORT_RANGE_M)
    pose = torch.zeros(2, 3)
    with pytest.raises(ValueError, match="depth must be"):
        projector.project(torch.ones(2, CAMERA.height, CAMERA.width + 1), pose)
    with pytest.raises(ValueError, match="depth must be"):
        projector.project(torch.ones(CAMERA.height, CAMERA.width), pose)
    with pytest.raises(ValueError, match="pose must be"):
        projector.project(torch.ones(3, CAMERA.height, CAMERA.width), pose)
    with pytest.raises(ValueError, match="pose must be"):
        projector.project(torch.ones(2, CAMERA.height, CAMERA.width), torch.zeros(2, 2))
    for max_range_m in (0.0, -1.0, CAMERA.max_depth_m + 0.1, math.nan):
        with pytest.raises(ValueError, match="max_range_m"):
            DepthFreeSpaceProjector(CAMERA, MAP, max_range_m)


@pytest.mark.parametrize("bad_value", [math.nan, math.inf, -math.inf, 0.0, -2.0])
def test_invalid_readings_are_no_returns(bad_value: float) -> None:
    world = random_poses(FURNISHED_ROOM, 4, seed=2)
    depth, odom = render_depth(FURNISHED_ROOM, world), to_odom(world, START)
    holes = torch.rand(depth.shape, generator=torch.Generator().manual_seed(5)) < 0.1
    projector = DepthFreeSpaceProjector(CAMERA, MAP, FULL_RANGE_M)
    as_bad = projector.project(torch.where(holes, bad_value, depth), odom)
    as_nothing_seen = projector.project(torch.where(holes, CAMERA.max_depth_m, depth), odom)
    assert torch.equal(as_bad.observed, as_nothing_seen.observed)
    assert int(as_bad.observed.sum()) > 0
    nothing = projector.project(torch.full_like(depth, bad_value), odom)
    assert not nothing.observed.any()
