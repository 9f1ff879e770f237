"""The free space a calibrated depth camera sees, on the allocentric map grid: the map of the depth+LSTM baselines.

Every pixel's z-depth is back-projected with the camera's intrinsics, mount height and pitch (the geometry of
:func:`.projection.ground_to_camera_matrix`) to a point with a height above the floor and a horizontal
distance and bearing from the camera. A reading is a *return* when it is finite and ``0 < depth <
max_range_m``; anything else (the simulator's ``max_depth_m`` for "nothing seen", NaN, inf, zero or negative
readings, anything at or beyond the range limit) is *no return* and says nothing. Returns are:

* **floor** points: height within ``floor_tolerance_m`` of the floor (the simulator's depth is exact, so the
  tolerance only has to absorb float32 rounding, about 1e-5 m at 20 m, and stay below the 10 cm of the lowest
  clutter);
* **obstacle** points: above the floor tolerance and at most ``obstacle_headroom_m`` above the camera, i.e.
  what a robot about as tall as its camera mount would run into. The ceiling (the renderer gives ceiling
  pixels their true depth to the ceiling plane, at 2.6-3 m) and wall faces seen above the robot are neither.
  Buildings are height fields, so every obstacle is also seen below the camera unless something nearer
  hides it;
* anything else (points below the floor, high points) is ignored.

The free cells are (a) the cells holding a floor point, and (b) free space along rays. Each pixel belongs to
the *virtual column* of its bearing (for a level camera exactly its image column; a pitched camera's column is
not a vertical plane, so its pixels are binned by bearing, rounded to the nearest level-camera column). A
column's ray reaches

* the nearest obstacle point of the column when it has one (lower rows of a level camera hit nearer, so
  every row below the hit saw floor), else
* its farthest floor point (the conservative no-return rule: a column with no obstacle return is free only as
  far as its floor is seen to reach, never out to the range limit on trust, and not at all without floor).

Between two neighbouring columns every bearing is a sub-ray (infinitely many, so there are no gaps at long
range) that reaches the nearer of the two columns' reaches, so a corner between two columns shortens the rays
beside it. A cell is ray-free when its centre lies in such a sector (between the outermost columns' bearings)
at least half a cell short of the reach. The rays start at the camera: the floor of the camera's blind band
(0.18-0.52 m in front for the lite camera) counts as free, as a depth ray through it says; an obstacle low
enough to hide under the lowest pixel's ray there is what this can mark wrongly. Straight faces come out
exact; a convex corner between two columns at long range can put the centre of a cell a few cm inside it.

(a) A floor point marks the cell holding it only when its 8 neighbouring pixels are floor too: a floor point
next to anything else (the base of a wall face within the tolerance, the edge of a box top) lies at an
obstacle's edge, and the centre of its cell may lie inside the obstacle. These cells add the floor seen beyond
a column's ray (behind low obstacles, past a neighbour's shorter reach).

Range: no cell whose centre is farther than ``max_range_m`` from the camera is ever marked, whatever the
readings (a z-depth below the range can lie farther away horizontally towards the image's edges).

Window: the cells within ``max_range_m`` of the camera, a square centred on the robot's cell; when that
square is larger than the map (the lite map spans 32 m, the full 20 m range needs 40 m) the window is the
whole map instead (row0 = col0 = 0), since nothing outside the map is ever kept (:mod:`.grid`).

Cost: per-pixel and per-column work on B x H x W elements, then each sector is intersected with the window
rows its bounding box spans in closed form (one interval per row, a sector being convex) and only the cells
inside are written; no gradient.
"""

from __future__ import annotations

import math

import torch

from semantic_exploration.config import CameraConfig, MapConfig
from semantic_exploration.mapping.grid import cell_centre_xy, nearest_cell
from semantic_exploration.mapping.projection import ProjectedFrame

FLOOR_TOLERANCE_M = 0.02
"""Default height band (m) around the floor plane within which a depth point counts as floor."""
OBSTACLE_HEADROOM_M = 0.3
"""Default height (m) above the camera up to which a depth point counts as an obstacle to the robot."""


class DepthFreeSpaceProjector:
    """Turns depth images into free-space frames on map-aligned windows, batched (see the module docstring).

    ``project`` returns a :class:`.projection.ProjectedFrame` whose ``confidence`` is 1.0 on the free cells and
    0 elsewhere and whose ``observed`` is True on exactly the free cells, so :func:`.maps.update_maps` and
    :meth:`.mapper.Mapper.step_frame` write only free space.

    Measured on the 2-core dev VM (AMD EPYC, AVX2, torch 2.13 CPU), B = 32, 32 x 32 depth from a val building,
    lite map, median of 200 calls on one thread: 5.1 ms at 20 m (the whole 321 x 321 map as window) and 4.1 ms
    at 8 m (163 x 163), about 2 ms of which is zeroing the two output windows (the floor projector: 1.6 ms).
    On two threads, with other jobs oversubscribing the VM's cores, medians ranged from 9 to 250 ms (the floor
    projector's from 1.7 to 52 ms in the same runs): each of the many small torch ops may wait for a core.
    """

    def __init__(
        self,
        camera: CameraConfig,
        map_cfg: MapConfig,
        max_range_m: float,
        *,
        floor_tolerance_m: float = FLOOR_TOLERANCE_M,
        obstacle_headroom_m: float = OBSTACLE_HEADROOM_M,
    ) -> None:
        if not 0.0 < max_range_m <= camera.max_depth_m:
            raise ValueError(
                f"max_range_m must be in (0, camera.max_depth_m = {camera.max_depth_m}] m, got {max_range_m}"
            )
        if not floor_tolerance_m > 0.0 or not obstacle_headroom_m >= 0.0:
            raise ValueError(
                f"floor_tolerance_m must be > 0 and obstacle_headroom_m >= 0, got {floor_tolerance_m}, "
                f"{obstacle_headroom_m}"
            )
        self.camera = camera
        self.map_cfg = map_cfg
        self.max_range_m = float(max_range_m)
        self.floor_tolerance_m = float(floor_tolerance_m)
        self.obstacle_top_m = camera.mount_height_m + float(obstacle_headroom_m)

        # Window: every cell whose centre can lie within range, whatever the robot's sub-cell position.
        half = math.ceil(self.max_range_m / map_cfg.cell_m + 0.5)
        self.whole_map = 2 * half + 1 >= map_cfg.size_cells
        self.half_window = half
        self.window_cells = map_cfg.size_cells if self.whole_map else 2 * half + 1

        # Per pixel, per metre of z-depth: forward and left offsets (body frame) and descent below the camera.
        pitch = math.radians(camera.pitch_deg)
        v, u = torch.meshgrid(
            torch.arange(camera.height, dtype=torch.float64),
            torch.arange(camera.width, dtype=torch.float64),
            indexing="ij",
        )
        ray_x, ray_y = (u - camera.cx) / camera.fx, (v - camera.cy) / camera.fy
        forward = math.cos(pitch) - math.sin(pitch) * ray_y
        left = -ray_x
        self._forward = forward.float()
        self._left = left.float()
        self._descent = (math.cos(pitch) * ray_y + math.sin(pitch)).float()
        self._horizontal = torch.hypot(forward, left).float()
        # Virtual column of each pixel: the level-camera column of its bearing (u itself at pitch 0).
        ahead = forward > 1e-6
        bearing_u = camera.cx - camera.fx * left / torch.where(ahead, forward, 1.0)
        column = torch.round(bearing_u).long()
        self._first_column = int(column[ahead].min())
        self.columns = int(column[ahead].max()) - self._first_column + 1
        if self.columns < 2:
            raise ValueError("the camera must look ahead across at least two pixel columns")
        # Bearing (rad, counter-clockwise from the heading) of each virtual column's ray.
        virtual_u = torch.arange(self.columns, dtype=torch.float64) + self._first_column
        self._column_bearing = torch.atan2(camera.cx - virtual_u, torch.full_like(virtual_u, camera.fx))
        # Pixels looking backwards (steep pitch) go to a spare bin that no ray reads.
        self._pixel_column = torch.where(ahead, column - self._first_column, self.columns).reshape(-1)

    def project(self, depth: torch.Tensor, pose: torch.Tensor) -> ProjectedFrame:
        """Free cells seen in ``depth`` [B, H, W] (z-depth, m) from odom ``pose`` [B, 3] (x, y, yaw)."""
        cam = self.camera
        if depth.ndim != 3 or tuple(depth.shape[1:]) != (cam.height, cam.width):
            raise ValueError(f"depth must be [B, {cam.height}, {cam.width}] for this camera, got {list(depth.shape)}")
        if pose.ndim != 2 or pose.shape != (depth.shape[0], 3):
            raise ValueError(f"pose must be [{depth.shape[0]}, 3] (x, y, yaw per depth image), got {list(pose.shape)}")
        with torch.no_grad():
            return self._project(depth, pose)

    def _project(self, depth: torch.Tensor, pose: torch.Tensor) -> ProjectedFrame:
        cam, map_cfg = self.camera, self.map_cfg
        device = depth.device
        batch = depth.shape[0]
        cell = map_cfg.cell_m
        depth = depth.to(torch.float32)
        pose = pose.to(device=device, dtype=torch.float64)
        x, y, yaw = pose.unbind(dim=1)

        # --- Per pixel: returns, their height and horizontal distance, floor / obstacle classes.
        returned = torch.isfinite(depth) & (depth > 0.0) & (depth < self.max_range_m)
        z = torch.where(returned, depth, 0.0)
        height = cam.mount_height_m - z * self._descent.to(device)
        distance = z * self._horizontal.to(device)
        floor = returned & (height.abs() <= self.floor_tolerance_m)
        obstacle = returned & (height > self.floor_tolerance_m) & (height <= self.obstacle_top_m)

        # --- Per virtual column: nearest obstacle, farthest floor; the reach of its ray.
        bins = self._pixel_column.to(device).expand(batch, -1)
        nearest_obstacle = torch.full((batch, self.columns + 1), math.inf, device=device).scatter_reduce(
            1, bins, torch.where(obstacle, distance, math.inf).reshape(batch, -1), reduce="amin"
        )[:, :-1]
        farthest_floor = torch.zeros((batch, self.columns + 1), device=device).scatter_reduce(
            1, bins, torch.where(floor, distance, 0.0).reshape(batch, -1), reduce="amax"
        )[:, :-1]
        reach = torch.where(torch.isfinite(nearest_obstacle), nearest_obstacle, farthest_floor)
        # Sub-rays between neighbouring columns reach the nearer of the two, half a cell short of it.
        between = torch.minimum(reach[:, :-1], reach[:, 1:]).clamp_max(self.max_range_m) - 0.5 * cell

        # --- Window placement.
        window = self.window_cells
        if self.whole_map:
            row0 = torch.zeros(batch, dtype=torch.int64, device=device)
            col0 = torch.zeros(batch, dtype=torch.int64, device=device)
        else:
            robot_row, robot_col = nearest_cell(x, y, map_cfg)
            row0, col0 = robot_row - self.half_window, robot_col - self.half_window

        # --- (b) ray-free cells: the cells whose centre lies in one of the sectors between neighbouring columns
        # (apex at the camera, radius `between`). A sector is convex, so each window row meets it in one
        # interval of x, found in closed form per (robot, row, sector); only the cells inside are written.
        ray_cells = self._sector_cells(between.double(), x, y, yaw, row0, col0)
        # --- (a) cells holding an interior floor point: all 8 neighbouring pixels are floor too (the image
        # border counts as not floor).
        interior = torch.zeros_like(floor)
        core = interior[:, 1:-1, 1:-1]
        core.copy_(floor[:, 1:-1, 1:-1])
        for dv in range(3):
            for du in range(3):
                core &= floor[:, dv : dv + cam.height - 2, du : du + cam.width - 2]
        forward_p = (z * self._forward.to(device)).double().view(batch, -1)
        left_p = (z * self._left.to(device)).double().view(batch, -1)
        cos_yaw, sin_yaw = torch.cos(yaw)[:, None], torch.sin(yaw)[:, None]
        point_row, point_col = nearest_cell(
            x[:, None] + cos_yaw * forward_p - sin_yaw * left_p,
            y[:, None] + sin_yaw * forward_p + cos_yaw * left_p,
            map_cfg,
        )
        centre_x, centre_y = cell_centre_xy(point_row.double(), point_col.double(), map_cfg)
        in_range = (centre_x - x[:, None]).square() + (centre_y - y[:, None]).square() <= self.max_range_m**2
        local_row, local_col = point_row - row0[:, None], point_col - col0[:, None]
        inside = (local_row >= 0) & (local_row < window) & (local_col >= 0) & (local_col < window)
        marks = interior.view(batch, -1) & in_range & inside
        robot = torch.arange(batch, device=device)[:, None]
        floor_cells = ((robot * window + local_row) * window + local_col)[marks]

        # Both maps written at the flat indices of the free cells (cheaper than casting a whole bool window).
        cells = torch.cat((ray_cells, floor_cells))
        free = torch.zeros((batch, window, window), dtype=torch.bool, device=device)
        confidence = torch.zeros((batch, window, window), dtype=torch.float32, device=device)
        free.view(-1)[cells] = True
        confidence.view(-1)[cells] = 1.0
        return ProjectedFrame(confidence=confidence, observed=free, row0=row0, col0=col0)

    def _sector_cells(
        self,
        radius: torch.Tensor,
        x: torch.Tensor,
        y: torch.Tensor,
        yaw: torch.Tensor,
        row0: torch.Tensor,
        col0: torch.Tensor,
    ) -> torch.Tensor:
        """Flat indices into the [B, K, K] windows of the cells whose centre lies in a sector: between the
        bearings of columns s and s + 1, within ``radius`` [B, C - 1] (float64, m; none where <= 0) of the camera
        at odom (x, y) [B] heading ``yaw`` [B]; the windows start at map cells (row0, col0) [B]; cells lying in
        two sectors come twice.

        Only the window rows a sector's bounding box spans are visited, as a flat list of (sector, row) pairs,
        and only the cells inside are written, so the cost follows the free area, not the window's."""
        map_cfg, device = self.map_cfg, radius.device
        batch, window = radius.shape[0], self.window_cells
        none = torch.zeros(0, dtype=torch.int64, device=device)
        centre, cell = (map_cfg.size_cells - 1) / 2.0, map_cfg.cell_m
        sectors = radius.shape[1]
        bearing = self._column_bearing.to(device)
        # World directions of each sector's boundaries [B * S]: `first` the counter-clockwise one (column s, the
        # leftmost column comes first), `second` the clockwise one (column s + 1).
        first = (yaw[:, None] + bearing[None, :-1]).reshape(-1)
        second = (yaw[:, None] + bearing[None, 1:]).reshape(-1)
        radius = radius.reshape(-1)
        robot = torch.arange(batch, device=device).repeat_interleave(sectors)
        cos_first, sin_first, cos_second, sin_second = first.cos(), first.sin(), second.cos(), second.sin()

        # Rows of each sector's bounding box: apex, the two arc ends and, when the arc crosses north or south
        # (sin of the direction, angles unwrapped relative to `second`), the arc's top or bottom.
        span = first - second
        north = torch.remainder(math.pi / 2 - second, 2 * math.pi) <= span
        south = torch.remainder(-math.pi / 2 - second, 2 * math.pi) <= span
        top = torch.where(north, radius, (radius * torch.maximum(sin_first, sin_second)).clamp_min(0.0))
        bottom = torch.where(south, -radius, (radius * torch.minimum(sin_first, sin_second)).clamp_max(0.0))
        to_row = y[robot] / cell + centre - row0[robot].double()
        first_row = torch.ceil(bottom / cell + to_row).clamp_min(0.0)
        last_row = torch.floor(top / cell + to_row).clamp_max(window - 1.0)
        rows = torch.where(radius > 0.0, (last_row - first_row + 1.0).clamp_min(0.0), 0.0).long()
        pairs = int(rows.sum())
        if pairs == 0:
            return none
        sector = torch.repeat_interleave(torch.arange(len(rows), device=device), rows, output_size=pairs)
        row = first_row.long()[sector] + (
            torch.arange(pairs, device=device) - torch.repeat_interleave(rows.cumsum(0) - rows, rows, output_size=pairs)
        )
        pair_robot = robot[sector]
        dy = (row0[pair_robot] + row - centre) * cell - y[pair_robot]

        # A point (t, dy) is in the sector when it is clockwise of `first` (cross(first, p) <= 0), counter-
        # clockwise of `second` (cross(second, p) >= 0) and within the radius; cross(u, p) = cos * dy - sin * t.
        # Each boundary is a constraint a * t <= b on the x offset t.
        low = torch.full_like(dy, -math.inf)
        high = torch.full_like(dy, math.inf)
        feasible = radius[sector] > 0.0
        for a, b in (
            (-sin_first[sector], -cos_first[sector] * dy),
            (sin_second[sector], cos_second[sector] * dy),
        ):
            bound = b / torch.where(a == 0.0, 1.0, a)
            high = torch.where(a > 0.0, torch.minimum(high, bound), high)
            low = torch.where(a < 0.0, torch.maximum(low, bound), low)
            feasible &= (a != 0.0) | (b >= 0.0)
        chord_sq = radius[sector].square() - dy.square()
        feasible &= chord_sq >= 0.0
        half_chord = chord_sq.clamp_min(0.0).sqrt()
        # Window columns whose centre's x offset (col0 + j - centre) * cell - x lies in [low, high].
        to_column = x[pair_robot] / cell + centre - col0[pair_robot].double()
        first_col = torch.ceil(torch.maximum(low, -half_chord) / cell + to_column).clamp_min(0.0)
        last_col = torch.floor(torch.minimum(high, half_chord) / cell + to_column).clamp_max(window - 1.0)
        count = torch.where(feasible, (last_col - first_col + 1.0).clamp_min(0.0), 0.0).long()
        total = int(count.sum())
        if total == 0:
            return none
        start = (pair_robot * window + row) * window + first_col.long()
        offsets = torch.arange(total, device=device) - torch.repeat_interleave(
            count.cumsum(0) - count, count, output_size=total
        )
        return torch.repeat_interleave(start, count, output_size=total) + offsets
