"""Procedural office floors in the spirit of S3DIS, on a 5 cm grid.

A building is one or two east-west corridors (1.5-3 m wide) lined by rows of rooms (3-10 m), joined
by a north-south corridor, every room opening onto a corridor through a doorway (gap in the wall,
door jambs, often an open door leaf). Rooms are furnished by type (office, conference, lounge,
storage) with tables, chairs, sofas, bookcases, clutter and plants, plus boards and windows inset in
walls and some columns. Every piece of furniture is kept only if the robot-sized free space of its
room stays one connected piece, so all start cells of a building are mutually reachable.
Deterministic from the seed; the splits use disjoint seed ranges.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import cv2
import numpy as np

from .appearance import (
    BOARD_MATERIALS,
    CEILING_MATERIALS,
    DOOR_MATERIALS,
    FLOOR_MATERIALS,
    FURNITURE_MATERIALS,
    WALL_MATERIALS,
    WINDOW_MATERIAL,
)
from .classes import FineClass

CELL_M = 0.05
"""Grid cell edge of every building (m)."""
WALL_CELLS = 4
"""Wall thickness in cells (20 cm)."""
DOOR_LEAF_HEIGHT_M = 2.1
"""Top of an open door leaf (m)."""

SPLIT_SEEDS: dict[str, range] = {
    "train": range(0, 100_000),
    "val": range(100_000, 101_000),
    "test": range(200_000, 201_000),
}

REGION_OUTSIDE = 0
REGION_ROOM = 1
REGION_CORRIDOR = 2
REGION_KINDS = {"room": REGION_ROOM, "corridor": REGION_CORRIDOR}

INSET_BANDS_M = {FineClass.WINDOW: (0.9, 2.2), FineClass.BOARD: (1.0, 2.0)}
"""Height range (m) in which a wall cell's inset (window, board) replaces the wall on its faces."""


def split_seed(split: str, index: int) -> int:
    """The building seed of the ``index``-th building of ``split`` ('train', 'val' or 'test')."""
    seeds = SPLIT_SEEDS[split]
    if not 0 <= index < len(seeds):
        raise IndexError(f"split {split!r} has {len(seeds)} buildings; index {index} is out of range")
    return seeds[index]


def disk_offsets(radius_m: float, cell_m: float) -> np.ndarray:
    """[K, 2] (drow, dcol) of the cells whose square comes closer than ``radius_m`` to a cell's centre."""
    reach = int(np.ceil(radius_m / cell_m + 0.5))
    d = np.arange(-reach, reach + 1)
    dr, dc = np.meshgrid(d, d, indexing="ij")
    gap_r = np.maximum(np.abs(dr) * cell_m - cell_m / 2, 0.0)
    gap_c = np.maximum(np.abs(dc) * cell_m - cell_m / 2, 0.0)
    inside = gap_r**2 + gap_c**2 < radius_m**2
    return np.stack([dr[inside], dc[inside]], axis=1)


def _disk_kernel(radius_m: float, cell_m: float) -> np.ndarray:
    offsets = disk_offsets(radius_m, cell_m)
    reach = int(np.abs(offsets).max())
    kernel = np.zeros((2 * reach + 1, 2 * reach + 1), np.uint8)
    kernel[offsets[:, 0] + reach, offsets[:, 1] + reach] = 1
    return kernel


def robot_centres(free: np.ndarray, radius_m: float, cell_m: float) -> np.ndarray:
    """bool [H, W]: cells whose centre can hold the robot's disk without touching a non-free cell."""
    return cv2.erode(free.astype(np.uint8), _disk_kernel(radius_m, cell_m), borderValue=0).astype(bool)


@dataclass(eq=False)
class Building:
    """One procedural floor. Cell [row, col] = [y, x]; world (0, 0) is the corner of cell [0, 0]."""

    seed: int
    cell_m: float
    ceiling_m: float
    height_m: np.ndarray
    """float32 [H, W]: top of what stands in the cell (0 = bare floor; walls and columns = ceiling)."""
    fine_class: np.ndarray
    """uint8 [H, W]: FineClass of what stands in the cell (FLOOR on bare floor)."""
    material: np.ndarray
    """uint8 [H, W]: appearance material of the cell's surface (floor, wall face, furniture)."""
    inset_class: np.ndarray
    """uint8 [H, W]: WINDOW or BOARD shown on the cell's vertical faces within INSET_BANDS_M, else FLOOR."""
    inset_material: np.ndarray
    """uint8 [H, W]: material of the inset."""
    region_kind: np.ndarray
    """uint8 [H, W]: REGION_ROOM or REGION_CORRIDOR on every free cell, REGION_OUTSIDE elsewhere."""
    region_id: np.ndarray
    """int16 [H, W]: index of the room or corridor of a free cell, -1 elsewhere."""
    ceiling_material: int
    _centres: dict[float, np.ndarray] = field(default_factory=dict, repr=False)

    @property
    def shape(self) -> tuple[int, int]:
        """(rows, cols) of the grid."""
        return self.height_m.shape

    @property
    def free(self) -> np.ndarray:
        """bool [H, W]: bare floor inside the building."""
        return self.fine_class == FineClass.FLOOR

    def world_to_cell(self, xy: np.ndarray) -> np.ndarray:
        """int64 [..., 2] (row, col) of world points [..., 2] (x, y)."""
        xy = np.asarray(xy, dtype=np.float64)
        return np.floor(xy[..., ::-1] / self.cell_m).astype(np.int64)

    def cell_centre(self, cells: np.ndarray) -> np.ndarray:
        """float64 [..., 2] world (x, y) of the centres of cells [..., 2] (row, col)."""
        cells = np.asarray(cells, dtype=np.float64)
        return (cells[..., ::-1] + 0.5) * self.cell_m

    def reachable_centres(self, robot_radius_m: float) -> np.ndarray:
        """bool [H, W]: robot-centre cells of the largest connected area where the robot's disk fits."""
        if robot_radius_m not in self._centres:
            centres = robot_centres(self.free, robot_radius_m, self.cell_m)
            count, labels, stats, _ = cv2.connectedComponentsWithStats(centres.astype(np.uint8), connectivity=4)
            if count > 1:
                largest = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
                centres = labels == largest
            self._centres[robot_radius_m] = centres
        return self._centres[robot_radius_m]

    def start_cells(self, kind: str, robot_radius_m: float) -> np.ndarray:
        """int64 [N, 2] (row, col) of reachable robot-centre cells in rooms, corridors or 'any'."""
        centres = self.reachable_centres(robot_radius_m)
        if kind != "any":
            centres = centres & (self.region_kind == REGION_KINDS[kind])
        return np.argwhere(centres)


@dataclass
class _Region:
    kind: int
    r0: int
    r1: int
    c0: int
    c1: int
    floor_material: int
    wall_material: int
    doors: list[tuple[int, int, int, int]] = field(default_factory=list)
    """Rects (r0, r1, c0, c1) in front of the region's doorways, kept clear of furniture."""
    index: int = -1


class _FloorPlan:
    """Mutable grids of a building under construction."""

    def __init__(self, rng: np.random.Generator, rows: int, cols: int, ceiling_m: float) -> None:
        self.rng = rng
        self.ceiling_m = ceiling_m
        self.height = np.full((rows, cols), ceiling_m, np.float32)
        self.fine = np.full((rows, cols), FineClass.WALL, np.uint8)
        self.material = np.full((rows, cols), WALL_MATERIALS[0], np.uint8)
        self.inset_class = np.zeros((rows, cols), np.uint8)
        self.inset_material = np.zeros((rows, cols), np.uint8)
        self.region_kind = np.zeros((rows, cols), np.uint8)
        self.region_id = np.full((rows, cols), -1, np.int16)
        self.reserved = np.zeros((rows, cols), bool)
        self.regions: list[_Region] = []
        self.robot_kernel = _disk_kernel(0.2, CELL_M)

    def carve(self, region: _Region) -> None:
        """Open a rectangular room or corridor; its wall ring takes the region's wall material."""
        region.index = len(self.regions)
        self.regions.append(region)
        self.material[region.r0 - 1 : region.r1 + 1, region.c0 - 1 : region.c1 + 1] = region.wall_material
        self._open(region, region.r0, region.r1, region.c0, region.c1)

    def _open(self, region: _Region, r0: int, r1: int, c0: int, c1: int) -> None:
        self.height[r0:r1, c0:c1] = 0.0
        self.fine[r0:r1, c0:c1] = FineClass.FLOOR
        self.material[r0:r1, c0:c1] = region.floor_material
        self.region_kind[r0:r1, c0:c1] = region.kind
        self.region_id[r0:r1, c0:c1] = region.index

    def door(self, room: _Region, side: str, start: int, width: int) -> None:
        """A doorway through the room's wall on ``side`` ('n', 's', 'e', 'w'), jambs and maybe a leaf."""
        t = WALL_CELLS
        depth = 20
        if side in "ns":
            r0, r1 = (room.r1, room.r1 + t) if side == "n" else (room.r0 - t, room.r0)
            c0, c1 = start, start + width
            jambs = [(r0, r1, c0 - 1, c0), (r0, r1, c1, c1 + 1)]
            front = (room.r1 - depth, room.r1) if side == "n" else (room.r0, room.r0 + depth)
            outside = (r1, r1 + depth) if side == "n" else (r0 - depth, r0)
            room.doors.append((front[0], front[1], c0 - 4, c1 + 4))
            self.reserved[outside[0] : outside[1], c0 - 4 : c1 + 4] = True
        else:
            c0, c1 = (room.c1, room.c1 + t) if side == "e" else (room.c0 - t, room.c0)
            r0, r1 = start, start + width
            jambs = [(r0 - 1, r0, c0, c1), (r1, r1 + 1, c0, c1)]
            front = (room.c1 - depth, room.c1) if side == "e" else (room.c0, room.c0 + depth)
            outside = (c1, c1 + depth) if side == "e" else (c0 - depth, c0)
            room.doors.append((r0 - 4, r1 + 4, front[0], front[1]))
            self.reserved[r0 - 4 : r1 + 4, outside[0] : outside[1]] = True
        self._open(room, r0, r1, c0, c1)
        door_material = int(self.rng.choice(DOOR_MATERIALS))
        for jr0, jr1, jc0, jc1 in jambs:
            self.fine[jr0:jr1, jc0:jc1] = FineClass.DOOR
            self.material[jr0:jr1, jc0:jc1] = door_material
        fr0, fr1, fc0, fc1 = room.doors[-1]
        self.reserved[fr0:fr1, fc0:fc1] = True
        if self.rng.random() < 0.6:
            self._door_leaf(room, side, start, width, door_material)

    def _door_leaf(self, room: _Region, side: str, start: int, width: int, material: int) -> None:
        """An open door leaf standing against the wall next to the doorway, inside the room."""
        along = start + width + 1 if self.rng.random() < 0.5 else start - width - 1
        if side in "ns":
            row = room.r1 - 1 if side == "n" else room.r0
            rect = (row, row + 1, along, along + width)
            if along < room.c0 or along + width > room.c1:
                return
        else:
            col = room.c1 - 1 if side == "e" else room.c0
            rect = (along, along + width, col, col + 1)
            if along < room.r0 or along + width > room.r1:
                return
        r0, r1, c0, c1 = rect
        if (self.fine[r0:r1, c0:c1] != FineClass.FLOOR).any() or self.reserved[r0:r1, c0:c1].any():
            return
        self.height[r0:r1, c0:c1] = DOOR_LEAF_HEIGHT_M
        self.fine[r0:r1, c0:c1] = FineClass.DOOR
        self.material[r0:r1, c0:c1] = material
        self.reserved[max(r0 - 2, 0) : r1 + 2, max(c0 - 2, 0) : c1 + 2] = True

    def inset(self, room: _Region, side: str, start: int, length: int, fine: FineClass, material: int) -> None:
        """A window or board on the inner face of the room's wall on ``side``."""
        if side in "ns":
            row = room.r1 if side == "n" else room.r0 - 1
            sl = (slice(row, row + 1), slice(start, start + length))
        else:
            col = room.c1 if side == "e" else room.c0 - 1
            sl = (slice(start, start + length), slice(col, col + 1))
        wall = self.fine[sl] == FineClass.WALL
        self.inset_class[sl] = np.where(wall, fine, self.inset_class[sl])
        self.inset_material[sl] = np.where(wall, material, self.inset_material[sl])

    def place(
        self, room: _Region, r0: int, c0: int, rows: int, cols: int, height: float, fine: int, material: int
    ) -> bool:
        """Put a box in the room if it fits, keeps doors clear and keeps the room's free space connected."""
        r1, c1 = r0 + rows, c0 + cols
        if r0 < room.r0 or c0 < room.c0 or r1 > room.r1 or c1 > room.c1 or rows <= 0 or cols <= 0:
            return False
        if (self.fine[r0:r1, c0:c1] != FineClass.FLOOR).any() or self.reserved[r0:r1, c0:c1].any():
            return False
        before = (self.height[r0:r1, c0:c1].copy(), self.fine[r0:r1, c0:c1].copy(), self.material[r0:r1, c0:c1].copy())
        self.height[r0:r1, c0:c1] = height
        self.fine[r0:r1, c0:c1] = fine
        self.material[r0:r1, c0:c1] = material
        if self._room_connected(room):
            return True
        self.height[r0:r1, c0:c1], self.fine[r0:r1, c0:c1], self.material[r0:r1, c0:c1] = before
        return False

    def _room_connected(self, room: _Region) -> bool:
        # One cell of margin lets the doorways (outside the room rect) take part in the test.
        pad = WALL_CELLS + 1
        r_lo, c_lo = max(room.r0 - pad, 0), max(room.c0 - pad, 0)
        free = (self.fine[r_lo : room.r1 + pad, c_lo : room.c1 + pad] == FineClass.FLOOR).astype(np.uint8)
        centres = cv2.erode(free, self.robot_kernel, borderValue=0)
        count, _ = cv2.connectedComponents(centres, connectivity=4)
        if count != 2:
            return False
        # Every doorway approach must still hold a robot centre of the one component.
        return all(centres[fr0 - r_lo : fr1 - r_lo, fc0 - c_lo : fc1 - c_lo].any() for fr0, fr1, fc0, fc1 in room.doors)


def _split_length(rng: np.random.Generator, total: int, lo: int, hi: int) -> list[int]:
    """Lengths (cells) of consecutive rooms filling ``total`` cells, with a wall between neighbours."""
    lengths: list[int] = []
    remaining = total
    while remaining > hi:
        length = int(rng.integers(lo, hi + 1))
        if remaining - length - WALL_CELLS < lo:
            length = remaining - WALL_CELLS - lo
        lengths.append(length)
        remaining -= length + WALL_CELLS
    lengths.append(remaining)
    return lengths


def _layout(rng: np.random.Generator) -> tuple[int, int, list[tuple[int, int, int]], tuple[int, int, int, int] | None]:
    """Grid size, bands (kind, r0, r1) south to north, and the north-south corridor rect or None."""
    t = WALL_CELLS
    while True:
        corridors = int(rng.integers(1, 3))
        pattern = ["room", "corridor", "room"] * corridors
        depths = [int(rng.integers(30, 61)) if k == "corridor" else int(rng.integers(60, 161)) for k in pattern]
        cols = int(rng.integers(300, 901))
        rows = sum(depths) + t * (len(depths) + 1)
        area = (cols * rows) * CELL_M**2
        if 250.0 <= area <= 1500.0:
            break
    bands = []
    r = t
    for kind, depth in zip(pattern, depths, strict=True):
        bands.append((REGION_CORRIDOR if kind == "corridor" else REGION_ROOM, r, r + depth))
        r += depth + t
    spine = None
    spans_needed = corridors == 2
    if spans_needed or rng.random() < 0.6:
        width = int(rng.integers(30, 61))
        c0 = int(rng.integers(2 * t + 60, cols - 2 * t - 60 - width))
        corridor_bands = [i for i, b in enumerate(bands) if b[0] == REGION_CORRIDOR]
        first, last = corridor_bands[0], corridor_bands[-1]
        if not spans_needed:
            # A T-junction: the spine runs from the corridor through the rooms to one outer wall.
            first, last = (0, first) if rng.random() < 0.5 else (first, len(bands) - 1)
        spine = (bands[first][1], bands[last][2], c0, c0 + width)
    return rows, cols, bands, spine


def _furnish(plan: _FloorPlan, room: _Region) -> None:
    """Fill a room with furniture by room type."""
    rng = plan.rng
    rows, cols = room.r1 - room.r0, room.c1 - room.c0
    area = rows * cols * CELL_M**2
    room_type = rng.choice(["office", "conference", "lounge", "storage"], p=[0.5, 0.2, 0.15, 0.15])

    def colour() -> int:
        # Furniture sometimes wears the floor's or the walls' material to defeat colour-only segmentation.
        u = rng.random()
        if u < 0.2:
            return room.floor_material
        if u < 0.28:
            return room.wall_material
        return int(rng.choice(FURNITURE_MATERIALS))

    def against_wall(depth: int, length: int, height: float, fine: int, material: int, tries: int = 8) -> bool:
        for _ in range(tries):
            side = rng.integers(4)
            if side < 2:
                r0 = room.r0 if side == 0 else room.r1 - depth
                c0 = int(rng.integers(room.c0, max(room.c1 - length, room.c0) + 1))
                if plan.place(room, r0, c0, depth, length, height, fine, material):
                    return True
            else:
                c0 = room.c0 if side == 2 else room.c1 - depth
                r0 = int(rng.integers(room.r0, max(room.r1 - length, room.r0) + 1))
                if plan.place(room, r0, c0, length, depth, height, fine, material):
                    return True
        return False

    def anywhere(
        rows_: int, cols_: int, height: float, fine: int, material: int, tries: int = 8
    ) -> tuple[int, int] | None:
        for _ in range(tries):
            r0 = int(rng.integers(room.r0, max(room.r1 - rows_, room.r0) + 1))
            c0 = int(rng.integers(room.c0, max(room.c1 - cols_, room.c0) + 1))
            if plan.place(room, r0, c0, rows_, cols_, height, fine, material):
                return r0, c0
        return None

    def chairs_around(r0: int, c0: int, rows_: int, cols_: int, count: int) -> None:
        material = colour()
        for _ in range(count):
            size = int(rng.integers(9, 13))
            gap = int(rng.integers(1, 5))
            side = rng.integers(4)
            if side == 0:
                cr, cc = r0 - gap - size, int(rng.integers(c0, c0 + max(cols_ - size, 1)))
            elif side == 1:
                cr, cc = r0 + rows_ + gap, int(rng.integers(c0, c0 + max(cols_ - size, 1)))
            elif side == 2:
                cr, cc = int(rng.integers(r0, r0 + max(rows_ - size, 1))), c0 - gap - size
            else:
                cr, cc = int(rng.integers(r0, r0 + max(rows_ - size, 1))), c0 + cols_ + gap
            plan.place(room, cr, cc, size, size, float(rng.uniform(0.8, 1.05)), FineClass.CHAIR, material)

    def table(rows_: int, cols_: int, height: float, chairs: int) -> None:
        spot = anywhere(rows_, cols_, height, FineClass.TABLE, colour())
        if spot is not None:
            chairs_around(spot[0], spot[1], rows_, cols_, chairs)

    if room_type == "office":
        for _ in range(max(1, int(area / 10))):
            long_, short = int(rng.integers(24, 37)), int(rng.integers(12, 17))
            dims = (short, long_) if rng.random() < 0.5 else (long_, short)
            table(dims[0], dims[1], float(rng.uniform(0.72, 0.78)), chairs=int(rng.integers(1, 3)))
        for _ in range(int(rng.integers(0, 3))):
            against_wall(int(rng.integers(6, 10)), int(rng.integers(16, 41)), float(rng.uniform(1.0, 2.2)),
                         FineClass.BOOKCASE, colour())
    elif room_type == "conference":
        long_ = min(max(cols, rows) - 50, int(rng.integers(40, 81)))
        short = int(rng.integers(20, 33))
        dims = (short, long_) if cols >= rows else (long_, short)
        table(dims[0], dims[1], float(rng.uniform(0.72, 0.78)), chairs=int(rng.integers(4, 12)))
    elif room_type == "lounge":
        for _ in range(int(rng.integers(1, 4))):
            against_wall(int(rng.integers(16, 20)), int(rng.integers(28, 49)), float(rng.uniform(0.75, 0.9)),
                         FineClass.SOFA, colour())
        table(int(rng.integers(10, 17)), int(rng.integers(16, 25)), float(rng.uniform(0.4, 0.5)), chairs=0)
    else:
        for _ in range(int(rng.integers(2, 7))):
            against_wall(int(rng.integers(6, 10)), int(rng.integers(16, 41)), float(rng.uniform(1.0, 2.2)),
                         FineClass.BOOKCASE, colour())
    for _ in range(int(rng.integers(1, int(4 + area / 8)))):  # numpy truncates a float bound the same way
        size = int(rng.integers(4, 13)), int(rng.integers(4, 13))
        fine = FineClass.OTHER if rng.random() < 0.3 else FineClass.CLUTTER
        place = against_wall if rng.random() < 0.6 else anywhere
        place(size[0], size[1], float(rng.uniform(0.1, 1.2)), fine, colour())
    if rng.random() < 0.4:
        _column(plan, room)
    if rng.random() < 0.5:
        side = str(rng.choice(["n", "s", "e", "w"]))
        length = int(rng.integers(20, 61))
        span = (room.c0, room.c1) if side in "ns" else (room.r0, room.r1)
        if span[1] - span[0] > length:
            start = int(rng.integers(span[0], span[1] - length))
            plan.inset(room, side, start, length, FineClass.BOARD, int(rng.choice(BOARD_MATERIALS)))


def _column(plan: _FloorPlan, room: _Region) -> None:
    """A square column standing out of one of the room's walls."""
    rng = plan.rng
    size = int(rng.integers(8, 13))
    depth = int(rng.integers(4, size + 1))
    side = rng.integers(4)
    if side < 2:
        r0 = room.r0 if side == 0 else room.r1 - depth
        c0 = int(rng.integers(room.c0, room.c1 - size))
        rows, cols = depth, size
    else:
        c0 = room.c0 if side == 2 else room.c1 - depth
        r0 = int(rng.integers(room.r0, room.r1 - size))
        rows, cols = size, depth
    plan.place(room, r0, c0, rows, cols, plan.ceiling_m, FineClass.COLUMN, room.wall_material)


def _windows(plan: _FloorPlan, room: _Region, grid_rows: int) -> None:
    """Windows on the outer walls of the room."""
    rng = plan.rng
    for side, outer in (("s", room.r0 == WALL_CELLS), ("n", room.r1 == grid_rows - WALL_CELLS)):
        if not outer:
            continue
        for _ in range(int(rng.integers(1, 4))):
            length = int(rng.integers(20, 41))
            if room.c1 - room.c0 > length + 10:
                start = int(rng.integers(room.c0 + 5, room.c1 - length - 5))
                plan.inset(room, side, start, length, FineClass.WINDOW, WINDOW_MATERIAL)


def generate_building(seed: int) -> Building:
    """The building of ``seed`` (same seed, same building)."""
    rng = np.random.default_rng(seed)
    t = WALL_CELLS
    rows, cols, bands, spine = _layout(rng)
    plan = _FloorPlan(rng, rows, cols, ceiling_m=float(rng.uniform(2.6, 3.0)))
    corridor_floor = int(rng.choice(FLOOR_MATERIALS))
    corridor_wall = int(rng.choice(WALL_MATERIALS))

    def corridor(r0: int, r1: int, c0: int, c1: int) -> None:
        plan.carve(_Region(REGION_CORRIDOR, r0, r1, c0, c1, corridor_floor, corridor_wall))

    for kind, r0, r1 in bands:
        if kind == REGION_CORRIDOR:
            corridor(r0, r1, t, cols - t)
    if spine is not None:
        corridor(*spine)
    rooms: list[tuple[_Region, int]] = []
    for band_index, (kind, r0, r1) in enumerate(bands):
        if kind != REGION_ROOM:
            continue
        faces_north = band_index + 1 < len(bands) and bands[band_index + 1][0] == REGION_CORRIDOR
        crossing = spine if spine is not None and spine[0] <= r0 and r1 <= spine[1] else None  # spine across the band
        segments = [(t, crossing[2] - t), (crossing[3] + t, cols - t)] if crossing is not None else [(t, cols - t)]
        for seg0, seg1 in segments:
            c = seg0
            for length in _split_length(rng, seg1 - seg0, 60, 200):
                room = _Region(REGION_ROOM, r0, r1, c, c + length, int(rng.choice(FLOOR_MATERIALS)),
                               int(rng.choice(WALL_MATERIALS)))
                plan.carve(room)
                rooms.append((room, band_index))
                c += length + t
        for room, _ in (rb for rb in rooms if rb[1] == band_index):
            width = int(rng.integers(16, 25))
            start = int(rng.integers(room.c0 + 6, room.c1 - width - 5))
            plan.door(room, "n" if faces_north else "s", start, width)
            if crossing is not None and rng.random() < 0.5 and room.c1 + t == crossing[2]:
                plan.door(room, "e", int(rng.integers(room.r0 + 6, room.r1 - width - 5)), width)
            elif crossing is not None and rng.random() < 0.5 and room.c0 - t == crossing[3]:
                plan.door(room, "w", int(rng.integers(room.r0 + 6, room.r1 - width - 5)), width)
    for room, _ in rooms:
        _windows(plan, room, rows)
        _furnish(plan, room)
    for region in plan.regions:
        if region.kind == REGION_CORRIDOR:
            _corridor_clutter(plan, region)
    return Building(
        seed=seed,
        cell_m=CELL_M,
        ceiling_m=plan.ceiling_m,
        height_m=plan.height,
        fine_class=plan.fine,
        material=plan.material,
        inset_class=plan.inset_class,
        inset_material=plan.inset_material,
        region_kind=np.where(plan.fine == FineClass.FLOOR, plan.region_kind, REGION_OUTSIDE).astype(np.uint8),
        region_id=np.where(plan.fine == FineClass.FLOOR, plan.region_id, -1).astype(np.int16),
        ceiling_material=int(rng.choice(CEILING_MATERIALS)),
    )


def _corridor_clutter(plan: _FloorPlan, corridor: _Region) -> None:
    """Bins, plants and boxes along corridor walls, and boards on them."""
    rng = plan.rng
    length = max(corridor.r1 - corridor.r0, corridor.c1 - corridor.c0)
    along_x = corridor.c1 - corridor.c0 >= corridor.r1 - corridor.r0
    for _ in range(int(rng.integers(0, 2 + length // 200))):
        size = int(rng.integers(5, 10))
        fine = FineClass.OTHER if rng.random() < 0.5 else FineClass.CLUTTER
        material = int(rng.choice(FURNITURE_MATERIALS))
        if along_x:
            r0 = corridor.r0 if rng.random() < 0.5 else corridor.r1 - size
            c0 = int(rng.integers(corridor.c0, corridor.c1 - size))
        else:
            c0 = corridor.c0 if rng.random() < 0.5 else corridor.c1 - size
            r0 = int(rng.integers(corridor.r0, corridor.r1 - size))
        plan.place(corridor, r0, c0, size, size, float(rng.uniform(0.3, 1.2)), fine, material)
    for _ in range(int(rng.integers(0, 3))):
        side = ("n" if rng.random() < 0.5 else "s") if along_x else ("e" if rng.random() < 0.5 else "w")
        span = (corridor.c0, corridor.c1) if along_x else (corridor.r0, corridor.r1)
        board = int(rng.integers(20, 41))
        plan.inset(corridor, side, int(rng.integers(span[0], span[1] - board)), board, FineClass.BOARD,
                   int(rng.choice(BOARD_MATERIALS)))


def rectangular_room(
    width_m: float,
    depth_m: float,
    ceiling_m: float = 2.8,
    boxes: tuple[tuple[float, float, float, float, float, FineClass], ...] = (),
    seed: int = 0,
) -> Building:
    """A hand-made building: one empty room of ``width_m`` x ``depth_m`` inside one-cell walls.

    The room's floor spans world [CELL_M, CELL_M + width_m) x [CELL_M, CELL_M + depth_m); ``boxes``
    are (x0, y0, x1, y1, height, fine class) world rectangles (snapped to cells) standing in it.
    """
    cols = round(width_m / CELL_M) + 2
    rows = round(depth_m / CELL_M) + 2
    height = np.full((rows, cols), ceiling_m, np.float32)
    fine = np.full((rows, cols), FineClass.WALL, np.uint8)
    height[1:-1, 1:-1] = 0.0
    fine[1:-1, 1:-1] = FineClass.FLOOR
    for x0, y0, x1, y1, box_height, box_class in boxes:
        r0, r1 = round(y0 / CELL_M), round(y1 / CELL_M)
        c0, c1 = round(x0 / CELL_M), round(x1 / CELL_M)
        height[r0:r1, c0:c1] = box_height
        fine[r0:r1, c0:c1] = box_class
    free = fine == FineClass.FLOOR
    material = np.where(free, FLOOR_MATERIALS[0], WALL_MATERIALS[0]).astype(np.uint8)
    return Building(
        seed=seed,
        cell_m=CELL_M,
        ceiling_m=ceiling_m,
        height_m=height,
        fine_class=fine,
        material=material,
        inset_class=np.zeros((rows, cols), np.uint8),
        inset_material=np.zeros((rows, cols), np.uint8),
        region_kind=np.where(free, REGION_ROOM, REGION_OUTSIDE).astype(np.uint8),
        region_id=np.where(free, 0, -1).astype(np.int16),
        ceiling_material=CEILING_MATERIALS[0],
    )


@functools.lru_cache(maxsize=64)
def building_of_split(split: str, index: int) -> Building:
    """The ``index``-th building of ``split``, cached."""
    return generate_building(split_seed(split, index))
