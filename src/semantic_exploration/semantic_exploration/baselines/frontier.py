"""Classical frontier exploration (Yamauchi 1997) as explore_lite does it, on the robot's own maps.

What the robot has: its reported odometry, the bump flag, the BEM built from its floor segmentation, and the
segmentation itself. From these each robot keeps a three-state grid in its odom frame:

- **free**: BEM cells (less the cells refused moves tried to enter), plus the footprints where it has stood;
- **occupied**: cells refused moves tried to enter, and the floor/obstacle boundary seen in the segmentation:
  per image column (sampled ``boundary_samples`` times across each pixel column) the ground point under the
  edge above the column's bottom run of floor pixels, when that point is within the projection range;
- **unknown**: everything else.

Frontiers follow explore_lite's ``frontier_search.cpp``: frontier cells are unknown cells with a free
4-neighbour, taken from the free area that is 4-connected to the robot; they are grouped 8-connected; groups
smaller than ``min_frontier_size_m`` are dropped; each costs ``potential_scale * distance - gain_scale * size``
(distance from the robot to the group's nearest cell and the group's size, both in metres; explore_lite multiplies
its distance once more by the map resolution, which we do not). The cheapest group that is not blacklisted is the
goal, its centroid the target point. A goal is blacklisted when the distance to it has not shrunk for
``progress_timeout_steps`` steps (explore_lite's ``progress_timeout``), when it cannot be approached, and when it
has been reached; with no goal left the blacklist is cleared.

Where explore_lite hands a goal to Nav2 (continuous motion, a costmap with inflation), this robot has six
discrete actions, so the planner is a shortest path over its own action lattice: positions ``step_m`` apart on the
map's axes through the robot (all four translations are single actions, so position and heading decouple), a move
allowed when the robot's disk swept along it stays ``radius`` clear of occupied cells, and through unknown cells
only when ``allow_unknown`` (Nav2's default, at ``unknown_cost`` per move). As in explore_lite the robot is sent to
the target itself (the reachable lattice position nearest it). With ``face_travel`` it turns to face each move
before making it, as a differential-drive base on a Nav2 path does, so its forward camera sees where it goes
(explore_lite's robot maps with a 360 degree laser). The camera sees the floor only from about 0.5 m, so unknown
cells next to the trail (``blind_zone_m``) are no frontier; small enclosed unknown patches (``hole_max_m2``) are
holes of an uncertain segmentation, not frontiers. The plan is recomputed at every step (explore_lite replans at
``planner_frequency``). With no frontier left explore_lite stops; here the robot turns in place and retries its
blacklisted goals.

Parameters default to explore_lite's documented defaults (potential_scale 1e-3, gain_scale 1.0,
min_frontier_size 0.5 m, progress_timeout 30 s), chosen over m-explore-ros2's shipped ``params.yaml``
(potential_scale 3.0, min_frontier_size 0.75 m) on the validation buildings (8 starts per kind, lite, our
segmenter: 27.5 / 33.4 against 27.1 / 31.8 m^2 from rooms / corridors). 30 s of a base moving 40 cm at
0.2 m/s (or turning 90 deg at 0.8 rad/s) with its stops is about 10 actions.
"""

from __future__ import annotations

import ctypes
import functools
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import cv2
import numpy as np

from semantic_exploration import native
from semantic_exploration.actions import Action
from semantic_exploration.config import CameraConfig, MapConfig, RobotConfig


@dataclass(frozen=True)
class FrontierConfig:
    """Parameters of the frontier explorer (names after explore_lite where it has one)."""

    potential_scale: float = 1e-3
    """Weight of the distance to a frontier in its cost (explore_lite's potential_scale default; m-explore-ros2
    ships 3.0, which scored lower on the validation buildings here)."""
    gain_scale: float = 1.0
    """Weight of a frontier's size in its cost (explore_lite gain_scale)."""
    min_frontier_size_m: float = 0.5
    """Frontiers smaller than this are ignored (explore_lite's min_frontier_size default; m-explore-ros2 ships
    0.75 m)."""
    progress_timeout_steps: int = 10
    """A goal whose distance has not shrunk for this many steps is blacklisted (explore_lite progress_timeout 30 s)."""
    travel_point: str = "middle"
    """The target point of a frontier (explore_lite's frontier_travel_point): 'centroid', 'closest' (its cell nearest
    the robot) or 'middle' (its cell nearest its centroid; a ring-shaped frontier's centroid lies in free space)."""
    blacklist_radius_m: float = 0.5
    """Frontiers whose target lies this close to a blacklisted target are skipped."""
    same_goal_m: float = 0.3
    """Targets closer than this count as the same goal (for the progress timer)."""
    allow_unknown: bool = True
    """Plan through unknown cells (Nav2's allow_unknown default); occupied cells are never entered."""
    unknown_cost: float = 3.0
    """Path cost of a move that crosses unknown cells (a move over known free cells costs 1)."""
    goal_tolerance_m: float = 0.45
    """A goal is reached when the robot stands this close to its target (a bit more than one 40 cm step)."""
    face_travel: bool = True
    """Before a sideways or backward move that enters cells not known free, turn to face it, so the forward camera
    sees where the robot goes (a laser robot sees all around; over known free cells the move is made directly)."""
    boundary_min_pixels: int = 2
    """A column's boundary counts only where at least this many non-floor pixels sit above its floor run (single
    misclassified pixels on the floor are segmentation noise, not obstacles)."""
    hole_max_m2: float = 1.0
    """Unknown areas enclosed by known cells and smaller than this are holes in the map, not frontiers (an
    uncertain patch of floor inside a mapped room; explore_lite's costmap smooths such patches over)."""
    boundary_samples: int = 4
    """Boundary points per image column (the wall is marked between the columns' ground points too)."""
    margin_m: float = 2.0
    """The planning window is the known part of the map plus this margin."""
    blind_zone_m: float = 0.6
    """Unknown cells this close to where the robot has stood are no frontier: the camera sees the floor only from
    about 0.5 m on, so they stay unknown next to every trail (a laser's robot has no such blind zone)."""


@dataclass
class _RobotState:
    occupied: np.ndarray
    visited: np.ndarray
    blacklist: list[tuple[float, float]] = field(default_factory=list)
    goal: tuple[float, float] | None = None
    goal_distance: float = math.inf
    steps_without_progress: int = 0


@dataclass(frozen=True)
class Plan:
    """One robot's decision at one step (for tests and pictures)."""

    action: int
    target_xy: tuple[float, float] | None
    """Odom-frame target point of the goal frontier, None when there is no frontier."""
    path_xy: np.ndarray
    """[K, 2] odom-frame lattice positions of the planned path (start first)."""
    frontiers: int
    """Frontier groups found (after the size filter, before the blacklist)."""


class FrontierExplorer:
    """Frontier exploration for a batch of robots; :meth:`act` takes what the robots sense and returns actions."""

    def __init__(
        self, batch: int, camera: CameraConfig, map_cfg: MapConfig, robot: RobotConfig,
        config: FrontierConfig | None = None,
    ) -> None:
        self.config = config or FrontierConfig()
        self.camera, self.map_cfg, self.robot = camera, map_cfg, robot
        self.batch = batch
        size = map_cfg.size_cells
        self._states = [_RobotState(np.zeros((size, size), bool), np.zeros((size, size), bool)) for _ in range(batch)]
        self._boundary_rays = self._column_rays()
        cell, half = map_cfg.cell_m, math.ceil(robot.radius_m / map_cfg.cell_m)
        offsets = np.arange(-half, half + 1)
        dr, dc = np.meshgrid(offsets, offsets, indexing="ij")
        disk = dr**2 + dc**2 <= (robot.radius_m / cell) ** 2
        self._footprint = (dr[disk], dc[disk])
        """Cell offsets of the robot's disk, marked visited where it stands."""
        self.last_plans: list[Plan | None] = [None] * batch

    def reset(self, robots: np.ndarray | None = None) -> None:
        """Forget everything of ``robots`` (all by default): a new episode."""
        for i in range(self.batch) if robots is None else np.asarray(robots).tolist():
            state = self._states[i]
            state.occupied[:] = False
            state.visited[:] = False
            state.blacklist.clear()
            state.goal, state.goal_distance, state.steps_without_progress = None, math.inf, 0

    def act(self, bem: np.ndarray, bumped: np.ndarray, floor: np.ndarray, poses: np.ndarray) -> np.ndarray:
        """Actions [B] from the BEM and bumped maps [B, S, S], floor masks [B, H, W] and odom poses [B, 3]."""
        actions = np.empty(self.batch, np.int64)
        forward, left, valid = self._boundary(floor)
        for i in range(self.batch):
            self.observe(i, floor[i], poses[i], np.stack([forward[i][valid[i]], left[i][valid[i]]], axis=1))
            plan = self.plan(i, bem[i] & ~bumped[i], bumped[i], poses[i])
            self.last_plans[i] = plan
            actions[i] = plan.action
        return actions

    # --- sensing -------------------------------------------------------------------------------------------

    def _column_rays(self) -> tuple[np.ndarray, np.ndarray]:
        """Image column positions u [N] of the boundary samples and their ray slopes a = (u - cx) / fx."""
        cam = self.camera
        samples = self.config.boundary_samples
        u = (np.arange(cam.width * samples) + 0.5) / samples - 0.5
        return u, (u - cam.cx) / cam.fx

    def boundary_points(self, floor: np.ndarray) -> np.ndarray:
        """Robot-frame ground points (x forward, y left) [N, 2] of the floor/obstacle boundary in one floor mask
        [H, W] (True = floor): per sampled column, the edge above its bottom run of floor pixels."""
        forward, left, valid = self._boundary(floor[None])
        return np.stack([forward[0][valid[0]], left[0][valid[0]]], axis=1)

    def _boundary(self, floor: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(forward, left, valid) [B, N] of the boundary samples of floor masks [B, H, W]."""
        cam, height = self.camera, floor.shape[1]
        u, slope = self._boundary_rays
        columns = np.clip(np.floor(u + 0.5).astype(np.int64), 0, floor.shape[2] - 1)
        not_floor = ~floor[:, :, columns]  # [B, H, N]
        # Lowest non-floor pixel row per column (-1: floor all the way up).
        lowest = np.where(not_floor.any(axis=1), height - 1 - np.argmax(not_floor[:, ::-1], axis=1), -1)
        # ... that starts a run of at least boundary_min_pixels non-floor pixels (pixels above the image count).
        run = self.config.boundary_min_pixels
        batch, samples = lowest.shape
        padded = np.concatenate([np.ones((batch, run, samples), bool), not_floor], axis=1)
        rows = lowest[:, None, :] + run - np.arange(run)[None, :, None]  # padded rows of lowest, lowest-1, ...
        solid = np.take_along_axis(padded, rows.clip(0, None), axis=1).all(axis=1)
        has_edge = (lowest >= 0) & solid
        v_edge = lowest + 0.5  # the edge between that pixel and the floor pixel below it
        b = (v_edge - cam.cy) / cam.fy
        pitch = math.radians(cam.pitch_deg)
        down = b * math.cos(pitch) + math.sin(pitch)
        valid = has_edge & (down > 1e-6)
        t = cam.mount_height_m / np.where(valid, down, 1.0)
        forward = t * (math.cos(pitch) - b * math.sin(pitch))
        left = -t * slope[None, :]
        valid &= np.hypot(forward, left) <= self.map_cfg.projection_range_m
        return forward, left, valid

    def observe(self, i: int, floor: np.ndarray, pose: np.ndarray, points: np.ndarray | None = None) -> None:
        """Fold one frame of robot ``i`` into its occupied and visited layers (``points``: its boundary points,
        if already computed)."""
        state = self._states[i]
        points = self.boundary_points(floor) if points is None else points
        size = self.map_cfg.size_cells
        if len(points):
            cos, sin = math.cos(pose[2]), math.sin(pose[2])
            x = pose[0] + cos * points[:, 0] - sin * points[:, 1]
            y = pose[1] + sin * points[:, 0] + cos * points[:, 1]
            rows, cols = self._cells(x, y)
            inside = (rows >= 0) & (rows < size) & (cols >= 0) & (cols < size)
            state.occupied[rows[inside], cols[inside]] = True
        r0, c0 = self._cells(np.array([pose[0]]), np.array([pose[1]]))
        rows, cols = r0[0] + self._footprint[0], c0[0] + self._footprint[1]
        inside = (rows >= 0) & (rows < size) & (cols >= 0) & (cols < size)
        state.visited[rows[inside], cols[inside]] = True

    def _cells(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        centre = (self.map_cfg.size_cells - 1) / 2.0
        cell = self.map_cfg.cell_m
        return np.floor(y / cell + centre + 0.5).astype(np.int64), np.floor(x / cell + centre + 0.5).astype(np.int64)

    # --- deciding ------------------------------------------------------------------------------------------

    def grids(self, i: int, free_bem: np.ndarray, bumped: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(free, occupied) [S, S] of robot ``i``: the three-state grid (unknown = neither)."""
        state = self._states[i]
        occupied = state.occupied | bumped
        free = (free_bem | state.visited) & ~occupied
        return free, occupied

    def plan(self, i: int, free_bem: np.ndarray, bumped: np.ndarray, pose: np.ndarray) -> Plan:
        """Robot ``i``'s next action from its maps and reported pose."""
        cfg, cell, state = self.config, self.map_cfg.cell_m, self._states[i]
        free_all, occupied_all = self.grids(i, free_bem, bumped)
        window = _window(free_all | occupied_all, pose, self._cells, math.ceil(cfg.margin_m / cell),
                         self.map_cfg.size_cells)
        free, occupied = free_all[window], occupied_all[window]
        origin = (window[0].start, window[1].start)
        robot_rc = np.array(self._cells(np.array([pose[0]]), np.array([pose[1]]))).ravel() - np.array(origin)
        visited = state.visited[window]
        near_trail = within(visited, cfg.blind_zone_m, cell, strict=False)
        holes = enclosed_unknown(free | occupied | near_trail, cfg.hole_max_m2 / cell**2)
        groups = find_frontiers(free, occupied, robot_rc, cell, cfg.min_frontier_size_m, blind=near_trail, holes=holes)
        lattice = _Lattice(free, occupied, robot_rc, pose, self.map_cfg, self.robot, cfg)
        lattice.set_origin(origin)
        ordered = sorted(groups, key=lambda g: cfg.potential_scale * g.distance_m - cfg.gain_scale * g.size_m)
        centre = (self.map_cfg.size_cells - 1) / 2.0
        for group in ordered:
            point = group.travel_point(cfg.travel_point, robot_rc)
            target = ((point[1] + origin[1] - centre) * cell, (point[0] + origin[0] - centre) * cell)
            if any(math.dist(target, b) < cfg.blacklist_radius_m for b in state.blacklist):
                continue
            distance = group.distance_m
            if state.goal is None or math.dist(target, state.goal) > cfg.same_goal_m or distance < state.goal_distance:
                state.steps_without_progress = 0
                state.goal_distance = distance
            else:
                state.steps_without_progress += 1
            state.goal = target
            if state.steps_without_progress > cfg.progress_timeout_steps:
                state.blacklist.append(target)
                state.goal, state.goal_distance = None, math.inf
                continue
            step = lattice.first_step(target)
            if step is None:  # reached, or it cannot be approached: this goal is done
                state.blacklist.append(target)
                state.goal, state.goal_distance = None, math.inf
                continue
            action, path = step
            return Plan(int(action), target, path, len(groups))
        # No frontier left (explore_lite would stop here): turn to look around, and let blacklisted goals be tried
        # again, since a frontier the segmentation did not map from one view may map from another.
        state.blacklist.clear()
        return Plan(int(Action.TURN_LEFT), None, np.asarray(pose[None, :2]), len(groups))


@dataclass(frozen=True)
class FrontierGroup:
    """One 8-connected group of frontier cells (window coordinates)."""

    cells: np.ndarray
    """[N, 2] (row, col)."""
    centroid_rc: tuple[float, float]
    size_m: float
    """Cells x cell edge, as explore_lite measures size."""
    distance_m: float
    """From the robot's cell to the group's nearest cell."""

    def travel_point(self, kind: str, robot_rc: np.ndarray) -> tuple[float, float]:
        """(row, col) of the group's target point: 'centroid', 'closest' or 'middle' (FrontierConfig.travel_point)."""
        if kind == "centroid":
            return self.centroid_rc
        anchor = np.asarray(robot_rc if kind == "closest" else self.centroid_rc, np.float64)
        if kind not in ("closest", "middle"):
            raise ValueError(f"travel_point must be 'centroid', 'closest' or 'middle', not {kind!r}")
        nearest = self.cells[int(np.argmin(((self.cells - anchor) ** 2).sum(axis=1)))]
        return float(nearest[0]), float(nearest[1])


def enclosed_unknown(known: np.ndarray, max_cells: float) -> np.ndarray:
    """bool mask of the unknown areas (4-connected) that do not reach the grid's border and have fewer than
    ``max_cells`` cells."""
    count, labels, stats, _ = cv2.connectedComponentsWithStats((~known).astype(np.uint8), connectivity=4)
    if count <= 1:
        return np.zeros_like(known)
    x, y, w, h, area = (stats[:, i] for i in range(5))
    inner = (x > 0) & (y > 0) & (x + w < known.shape[1]) & (y + h < known.shape[0]) & (area < max_cells)
    inner[0] = False
    return inner[labels]


_CROSS = np.array([[0, 1, 0], [1, 1, 1], [0, 1, 0]], np.uint8)


def find_frontiers(
    free: np.ndarray, occupied: np.ndarray, robot_rc: np.ndarray, cell_m: float, min_size_m: float,
    blind: np.ndarray | None = None, holes: np.ndarray | None = None,
) -> list[FrontierGroup]:
    """Frontier groups of a three-state grid: unknown cells 4-adjacent to the free area 4-connected to the robot
    (its nearest free cell where it stands on none), grouped 8-connected, at least ``min_size_m`` long. Unknown
    cells of ``blind`` (the camera's blind zone along the trail) connect free areas but are no frontier cells, and
    neither are cells of ``holes``."""
    blind = np.zeros_like(free) if blind is None else blind & ~occupied
    count, labels = cv2.connectedComponents((free | blind).astype(np.uint8), connectivity=4)
    if count <= 1:
        return []
    r, c = int(robot_rc[0]), int(robot_rc[1])
    inside = 0 <= r < free.shape[0] and 0 <= c < free.shape[1]
    if inside and labels[r, c]:
        component = labels == labels[r, c]
    else:
        rows, cols = np.nonzero(labels)
        nearest = int(np.argmin((rows - r) ** 2 + (cols - c) ** 2))
        component = labels == labels[rows[nearest], cols[nearest]]
    unknown = ~free & ~occupied & ~blind
    if holes is not None:
        unknown &= ~holes
    frontier = unknown & cv2.dilate(component.astype(np.uint8), _CROSS).astype(bool)
    groups, groups_map = cv2.connectedComponents(frontier.astype(np.uint8), connectivity=8)
    groups -= 1  # label 0 is the background
    if groups == 0:
        return []
    rows, cols = np.nonzero(groups_map)
    ids = groups_map[rows, cols] - 1
    sizes = np.bincount(ids, minlength=groups)
    distance = np.hypot(rows - r, cols - c) * cell_m
    order = np.argsort(ids, kind="stable")  # cells grouped by frontier, each group in scan order
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    nearest_distance = np.minimum.reduceat(distance[order], starts)
    sum_r = np.bincount(ids, weights=rows, minlength=groups)
    sum_c = np.bincount(ids, weights=cols, minlength=groups)
    cells = np.stack([rows[order], cols[order]], axis=1)
    result = []
    for g in np.nonzero(sizes * cell_m >= min_size_m)[0]:
        result.append(FrontierGroup(
            cells=cells[starts[g]: starts[g] + sizes[g]],
            centroid_rc=(float(sum_r[g] / sizes[g]), float(sum_c[g] / sizes[g])),
            size_m=float(sizes[g] * cell_m),
            distance_m=float(nearest_distance[g]),
        ))
    return result


def within(mask: np.ndarray, radius_m: float, cell_m: float, strict: bool) -> np.ndarray:
    """bool mask of the cells whose centre lies closer than (``strict``) or at most ``radius_m`` from a cell of
    ``mask``: a dilation by the exact disk (the same cells as a Euclidean distance transform, much faster)."""
    kernel = _disk_kernel(radius_m, cell_m, strict)
    return cv2.dilate(mask.view(np.uint8), kernel, borderType=cv2.BORDER_CONSTANT, borderValue=0).view(bool)


@functools.cache
def _disk_kernel(radius_m: float, cell_m: float, strict: bool) -> np.ndarray:
    reach = int(math.floor(radius_m / cell_m))
    offsets = np.arange(-reach, reach + 1)
    d2 = (offsets[:, None] ** 2 + offsets[None, :] ** 2) * cell_m**2
    return ((d2 < radius_m**2) if strict else (d2 <= radius_m**2 + 1e-12)).astype(np.uint8)


def _shortest_paths(
    step_cost: dict[tuple[int, int], np.ndarray], shape: tuple[int, int], start: tuple[int, int] | None,
    use_kernel: bool = True,
) -> tuple[np.ndarray, np.ndarray]:
    """Path costs from ``start`` over a 4-connected node grid and, per node, the move it was reached by (0: +row,
    1: -row, 2: +col, 3: -col). ``step_cost[(axis, sign)]`` is [rows - 1, cols] (axis 0) or [rows, cols - 1]
    (axis 1): the cost of the move between neighbours along that axis in that direction. Vectorised Bellman-Ford:
    each sweep relaxes every edge at once; a few dozen sweeps settle a window (faster here than a heap)."""
    cost = np.full(shape, np.inf)
    came_from = np.full(shape, -1, np.int8)
    if start is None:
        return cost, came_from
    cost[start] = 0.0
    kernel = _kernel() if use_kernel else None
    if kernel is not None:
        edges = [np.ascontiguousarray(step_cost[key], np.float64) for key in ((0, 1), (0, -1), (1, 1), (1, -1))]
        kernel(shape[0], shape[1], *(e.ctypes.data for e in edges), cost.ctypes.data, came_from.ctypes.data)
        return cost, came_from
    big = 1e6  # stands for a forbidden move, so cumulative sums stay finite; sums past it mean unreachable
    passes = []
    for code, (axis, sign) in enumerate(((0, 1), (0, -1), (1, 1), (1, -1))):
        edge = np.where(np.isfinite(step_cost[(axis, sign)]), step_cost[(axis, sign)], big)
        edge = edge if axis == 1 else edge.T  # lines along the last axis
        if sign < 0:
            edge = edge[:, ::-1]
        prefix = np.concatenate([np.zeros((len(edge), 1)), np.cumsum(edge, axis=1)], axis=1)
        lines = cost if axis == 1 else cost.T  # views: relaxing them writes into cost and came_from
        codes = came_from if axis == 1 else came_from.T
        if sign < 0:
            lines, codes = lines[:, ::-1], codes[:, ::-1]
        passes.append((code, prefix, lines, codes, np.empty_like(prefix), np.empty_like(prefix),
                       np.empty(prefix.shape, bool)))
    while True:
        changed = False
        for code, prefix, lines, codes, relaxed, threshold, better in passes:
            # Relaxing a whole line at once: d[j] = C[j] + min_{k <= j} (d[k] - C[k]).
            np.subtract(lines, prefix, out=relaxed)
            np.minimum.accumulate(relaxed, axis=1, out=relaxed)
            relaxed += prefix
            np.subtract(lines, 1e-9, out=threshold)
            np.less(relaxed, threshold, out=better)
            if better.any():
                changed = True
                lines[better] = relaxed[better]
                codes[better] = code
        if not changed:
            cost[cost >= big] = np.inf
            return cost, came_from


@functools.cache
def _kernel() -> Callable[..., None] | None:
    """The C relaxation (frontier_kernel.c), or None where the kernels cannot be built (the numpy path runs)."""
    library = native.load()
    if library is None:
        return None
    function = library.frontier_shortest_paths
    function.argtypes = [ctypes.c_int64, ctypes.c_int64, *([ctypes.c_void_p] * 6)]
    function.restype = None
    return function


def _window(
    known: np.ndarray, pose: np.ndarray, to_cells: Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]],
    margin: int, size: int,
) -> tuple[slice, slice]:
    r, c = (int(v[0]) for v in to_cells(np.array([pose[0]]), np.array([pose[1]])))
    known_rows, known_cols = np.flatnonzero(known.any(axis=1)), np.flatnonzero(known.any(axis=0))
    lo_r, hi_r, lo_c, hi_c = r, r, c, c
    if known_rows.size:
        lo_r, hi_r = min(lo_r, int(known_rows[0])), max(hi_r, int(known_rows[-1]))
        lo_c, hi_c = min(lo_c, int(known_cols[0])), max(hi_c, int(known_cols[-1]))
    lo_r, hi_r, lo_c, hi_c = lo_r - margin, hi_r + margin + 1, lo_c - margin, hi_c + margin + 1
    return slice(max(lo_r, 0), min(hi_r, size)), slice(max(lo_c, 0), min(hi_c, size))


class _Lattice:
    """Positions ``step_m`` apart on the map's axes through the robot's cell, over a planning window, with the
    moves between them that keep the robot's disk clear of occupied cells (and of unknown ones unless allowed).

    The lattice follows the map's axes, not the robot's reported heading: they agree on every lattice pose, and
    with heading noise (a few degrees after many steps) the plan is replanned at every step anyway."""

    def __init__(self, free: np.ndarray, occupied: np.ndarray, robot_rc: np.ndarray, pose: np.ndarray,
                 map_cfg: MapConfig, robot: RobotConfig, cfg: FrontierConfig) -> None:
        cell = map_cfg.cell_m
        self.pose, self.cfg = pose, cfg
        stride = max(1, round(robot.step_m / cell))
        need = robot.radius_m + cell / 2
        blocked = within(occupied, need, cell, strict=True)
        uncertain = within(~free, need, cell, strict=True)
        r0, c0 = int(robot_rc[0]), int(robot_rc[1])
        rows = np.arange(r0 % stride, free.shape[0], stride)
        cols = np.arange(c0 % stride, free.shape[1], stride)
        self.rows, self.cols, self.stride = rows, cols, stride
        shape = (len(rows), len(cols))
        index = np.arange(shape[0] * shape[1]).reshape(shape)
        start = (int(np.searchsorted(rows, r0)), int(np.searchsorted(cols, c0)))
        self.start_index = int(index[start]) if 0 <= r0 < free.shape[0] and 0 <= c0 < free.shape[1] else -1
        # Cost of the move from each lattice node one step along +axis / -axis (inf: not allowed).
        step_cost: dict[tuple[int, int], np.ndarray] = {}
        for axis in (0, 1):
            # Cells swept by a move of one lattice step along ``axis``, excluding the cell it starts from.
            lines_b = blocked[rows, :] if axis == 1 else blocked[:, cols].T
            lines_u = uncertain[rows, :] if axis == 1 else uncertain[:, cols].T
            along = cols if axis == 1 else rows
            cb = np.concatenate([np.zeros((len(lines_b), 1), np.int64), np.cumsum(lines_b, axis=1)], axis=1)
            cu = np.concatenate([np.zeros((len(lines_u), 1), np.int64), np.cumsum(lines_u, axis=1)], axis=1)
            a = along[:-1]
            # forward (+axis) from a: cells a+1 .. a+stride; backward (-axis) from a+stride: cells a .. a+stride-1
            for sign, nb, nu in ((1, cb[:, a + stride + 1] - cb[:, a + 1], cu[:, a + stride + 1] - cu[:, a + 1]),
                                 (-1, cb[:, a + stride] - cb[:, a], cu[:, a + stride] - cu[:, a])):
                ok = (nb == 0) & ((nu == 0) | cfg.allow_unknown)
                costs = np.where(ok, np.where(nu > 0, cfg.unknown_cost, 1.0), np.inf)
                step_cost[(axis, sign)] = costs if axis == 1 else costs.T
        self.cost, self.came_from = _shortest_paths(step_cost, shape, start if self.start_index >= 0 else None)
        self.cost = self.cost.ravel()
        self.came_from = self.came_from.ravel()
        centre = (map_cfg.size_cells - 1) / 2.0
        grid_r, grid_c = np.meshgrid(rows, cols, indexing="ij")
        self._centre = centre
        self._cell = cell
        self.grid_r, self.grid_c = grid_r.ravel(), grid_c.ravel()
        self.uncertain = uncertain

    def set_origin(self, origin: tuple[int, int]) -> None:
        """The window's first map cell, so lattice cells convert to odom coordinates."""
        self.x = (self.grid_c + origin[1] - self._centre) * self._cell
        self.y = (self.grid_r + origin[0] - self._centre) * self._cell

    def first_step(self, target: tuple[float, float]) -> tuple[int, np.ndarray] | None:
        """(action, path) towards the reachable lattice position nearest ``target`` (explore_lite sends the robot to
        the frontier itself); None when no position is reachable or the robot already stands within the goal
        tolerance of it."""
        cfg = self.cfg
        distance = np.hypot(self.x - target[0], self.y - target[1])
        reachable = np.isfinite(self.cost)
        if not reachable.any():
            return None
        goal = int(np.argmin(np.where(reachable, distance + 1e-3 * self.cost, np.inf)))
        if goal == self.start_index and distance[goal] <= cfg.goal_tolerance_m:
            return None
        if goal == self.start_index:
            return None  # the nearest reachable position is where the robot stands: the goal cannot be approached
        width = len(self.cols)
        offsets = {0: -width, 1: width, 2: -1, 3: 1}  # came_from codes: reached by a move of +row, -row, +col, -col
        path = [goal]
        while path[-1] != self.start_index:
            path.append(path[-1] + offsets[int(self.came_from[path[-1]])])
        path.reverse()
        path_xy = np.stack([self.x[path], self.y[path]], axis=1)
        dx, dy = path_xy[1] - path_xy[0]
        yaw = self.pose[2]
        turn = math.remainder(math.atan2(dy, dx) - yaw, 2 * math.pi)
        if cfg.face_travel and abs(turn) > math.pi / 4 and self._enters_unknown(path[0], path[1]):
            return int(Action.TURN_LEFT if turn > 0 else Action.TURN_RIGHT), path_xy
        forward = math.cos(yaw) * dx + math.sin(yaw) * dy
        left = -math.sin(yaw) * dx + math.cos(yaw) * dy
        if abs(forward) >= abs(left):
            return int(Action.FORWARD if forward > 0 else Action.BACKWARD), path_xy
        return int(Action.LEFT if left > 0 else Action.RIGHT), path_xy

    def _enters_unknown(self, source: int, target: int) -> bool:
        """Whether the move between two neighbouring lattice nodes sweeps cells that are not known free."""
        r0, c0, r1, c1 = self.grid_r[source], self.grid_c[source], self.grid_r[target], self.grid_c[target]
        rows = np.linspace(r0, r1, self.stride + 1).round().astype(np.int64)[1:]
        cols = np.linspace(c0, c1, self.stride + 1).round().astype(np.int64)[1:]
        inside = (rows >= 0) & (rows < self.uncertain.shape[0]) & (cols >= 0) & (cols < self.uncertain.shape[1])
        return bool((~inside).any() or self.uncertain[rows[inside], cols[inside]].any())
