"""The accumulative evidence map (AEM) and the binary exploration map (BEM) of each robot.

The paper keeps egocentric maps and writes ``A_t = T_t(A_{t-1}) + M_t`` with T_t the motion since the last
frame. Here the maps are stored allocentric in the odom frame (layout in :mod:`.grid`), so the update is a
plain sum ``A_t = A_{t-1} + M_t`` and T_t is applied when cropping (:mod:`.crops`), which is exact for
grid-aligned motion and never resamples the stored evidence.

Per step, with M_t the projected floor confidence c on the observed cells (0 elsewhere), or c - w (1 - c) where
``map_cfg.non_floor_evidence`` w > 0 (cells seen as not floor then go negative, unseen ones stay 0):

* ``A_t = A_{t-1} + M_t``, plus ``visit_bonus`` on the cells under the robot's footprint disk at each new
  position and minus ``bump_penalty`` on the cells of a refused move's target footprint that the robot did
  not reach (not normalised);
* ``B_t = B_{t-1} or (M_t > free_threshold)``: a cell turns free once and stays free;
* ``bumped``: the cells that received a bump penalty, known to be occupied.

The AEM is differentiable wrt the confidence (out-of-place updates); the BEM and ``bumped`` are not.
The AEM update is one ``index_add`` over the flattened batch of maps. Measured at B = 32, S = 641 with a
203 x 203 window on one CPU core: 35 ms forward, 28 ms of which is the copy of the maps that an out-of-place
update needs anyway; per-robot slice assignment is as fast forward, but its backward copies the whole batch
of maps once per robot (about 3 s), and padding each window to the full map costs 90 ms forward. At B = 1,
S = 1025 every variant takes about 0.5 ms each way.
"""

from __future__ import annotations

import ctypes
import math
from _ctypes import CFuncPtr
from dataclasses import dataclass

import numpy as np
import torch

from semantic_exploration import native
from semantic_exploration.config import MapConfig, RobotConfig
from semantic_exploration.mapping.grid import cell_centre_xy, nearest_cell
from semantic_exploration.mapping.projection import ProjectedFrame


@native.mirror("MapUpdate")
class _MapUpdate(ctypes.Structure):
    """Mirror of ``maps_kernel.c``'s ``MapUpdate``."""

    _fields_ = [
        ("size", ctypes.c_int64),
        ("window", ctypes.c_int64),
        ("free_threshold", ctypes.c_float),
        ("evidence_gain", ctypes.c_float),
        ("evidence_offset", ctypes.c_float),
        ("aem", ctypes.POINTER(ctypes.c_float)),
        ("bem", ctypes.POINTER(ctypes.c_uint8)),
        ("confidence", ctypes.POINTER(ctypes.c_float)),
        ("observed", ctypes.POINTER(ctypes.c_uint8)),
        ("row0", ctypes.POINTER(ctypes.c_int64)),
        ("col0", ctypes.POINTER(ctypes.c_int64)),
        ("newly_free", ctypes.POINTER(ctypes.c_int64)),
    ]


_MIN_CHUNK_ROBOTS = 8
"""Fewest robots the map-update kernel gives one thread."""


@dataclass(frozen=True)
class MapState:
    """The maps of B robots, allocentric in each robot's odom frame."""

    aem: torch.Tensor
    """[B, S, S] float: accumulated floor evidence, visit bonuses and bump penalties."""
    bem: torch.Tensor
    """[B, S, S] bool: cells seen as floor with confidence above the threshold at least once."""
    bumped: torch.Tensor
    """[B, S, S] bool: cells a refused move tried to enter (known occupied)."""
    features: torch.Tensor | None = None
    """[B, K, S, S] float: accumulated projected semantic features, for a method that maps them (the
    ``projecting-features`` ablation); None for the AEM/BEM alone."""

    def detached(self) -> MapState:
        """The same maps cut from the autograd graph (e.g. at the start of a rollout)."""
        features = None if self.features is None else self.features.detach()
        return MapState(aem=self.aem.detach(), bem=self.bem, bumped=self.bumped, features=features)


def init_maps(batch: int, map_cfg: MapConfig, device: torch.device | str = "cpu") -> MapState:
    """Empty (all unknown) maps for ``batch`` robots."""
    shape = (batch, map_cfg.size_cells, map_cfg.size_cells)
    return MapState(
        aem=torch.zeros(shape, dtype=torch.float32, device=device),
        bem=torch.zeros(shape, dtype=torch.bool, device=device),
        bumped=torch.zeros(shape, dtype=torch.bool, device=device),
    )


def reset_maps(state: MapState, mask: torch.Tensor, in_place: bool = False) -> MapState:
    """Empty the maps of the robots where ``mask`` [B] bool is set (a new episode); the others are kept.

    ``in_place=True`` clears those robots' rows of ``state`` itself (and costs nothing when none starts)."""
    mask = mask.to(device=state.aem.device, dtype=torch.bool)
    if in_place:
        if bool(mask.any()):
            state.aem[mask] = 0.0
            state.bem[mask] = False
            state.bumped[mask] = False
            if state.features is not None:
                state.features[mask] = 0.0
        return state
    keep = ~mask[:, None, None]
    features = None if state.features is None else state.features * keep[:, None]
    return MapState(aem=state.aem * keep, bem=state.bem & keep, bumped=state.bumped & keep, features=features)


@dataclass(frozen=True)
class _Cells:
    """A batch of rectangular windows of map cells, as flat indices into the flattened [B * S * S] maps."""

    row: torch.Tensor
    """[B, rows, 1] int64 map row of each window row (may lie outside the map)."""
    col: torch.Tensor
    """[B, 1, cols] int64 map column of each window column."""
    flat: torch.Tensor
    """[B, rows * cols] int64, row-major; cells outside the map are clamped onto its border (see ``in_map``)."""
    in_map: torch.Tensor
    """[B, rows * cols] bool."""


def _window_cells(row0: torch.Tensor, col0: torch.Tensor, rows: int, cols: int, size: int) -> _Cells:
    """The cells of a rows x cols window starting at map cell (row0, col0) [B]."""
    batch = row0.shape[0]
    row = row0[:, None, None] + torch.arange(rows, device=row0.device)[None, :, None]
    col = col0[:, None, None] + torch.arange(cols, device=row0.device)[None, None, :]
    in_map = ((row >= 0) & (row < size)) & ((col >= 0) & (col < size))
    robot = torch.arange(batch, device=row0.device)[:, None, None]
    flat = (robot * size + row.clamp(0, size - 1)) * size + col.clamp(0, size - 1)
    return _Cells(row=row, col=col, flat=flat.reshape(batch, -1), in_map=in_map.reshape(batch, -1))


def _within(cells: _Cells, xy: torch.Tensor, radius_m: float, map_cfg: MapConfig) -> torch.Tensor:
    """[B, N] whether the cells' centres lie within ``radius_m`` of the odom positions ``xy`` [B, 2]."""
    x, y = cell_centre_xy(cells.row.double(), cells.col.double(), map_cfg)
    xy = xy.double()
    inside = (x - xy[:, 0, None, None]).square() + (y - xy[:, 1, None, None]).square() <= radius_m**2
    return inside.reshape(len(xy), -1)


def _footprint_cells(xy: torch.Tensor, radius_m: float, map_cfg: MapConfig) -> tuple[_Cells, torch.Tensor]:
    """The cells of a square around odom positions ``xy`` [B, 2], and [B, N] whether each is under the disk."""
    half = math.ceil(radius_m / map_cfg.cell_m + 0.5)
    row_c, col_c = nearest_cell(xy[:, 0], xy[:, 1], map_cfg)
    cells = _window_cells(row_c - half, col_c - half, 2 * half + 1, 2 * half + 1, map_cfg.size_cells)
    return cells, _within(cells, xy, radius_m, map_cfg)


def _evidence_constants(map_cfg: MapConfig) -> tuple[np.float32, np.float32]:
    """(gain, offset) of M_t = c * gain - offset, w = ``map_cfg.non_floor_evidence``: float32, as the C kernel
    takes them, so the torch path multiplies by the same rounded values."""
    return np.float32(1.0 + map_cfg.non_floor_evidence), np.float32(map_cfg.non_floor_evidence)


def evidence_gain(map_cfg: MapConfig) -> float:
    """dM_t/dc, the slope of :func:`floor_evidence`: 1 + w (1, the paper's, where w = 0)."""
    return float(_evidence_constants(map_cfg)[0])


def floor_evidence(confidence: torch.Tensor, map_cfg: MapConfig) -> torch.Tensor:
    """M_t of an observed cell of floor confidence c: c * (1 + w) - w with w = ``map_cfg.non_floor_evidence``
    (c itself, the paper's, where w = 0), in float32 as the C kernel computes it."""
    if map_cfg.non_floor_evidence == 0.0:
        return confidence
    gain, offset = _evidence_constants(map_cfg)
    return confidence * float(gain) - float(offset)


def update_maps(
    state: MapState,
    frame: ProjectedFrame,
    pose: torch.Tensor,
    moved: torch.Tensor,
    collided: torch.Tensor,
    attempted_pose: torch.Tensor,
    robot_cfg: RobotConfig,
    map_cfg: MapConfig,
    in_place: bool = False,
    use_kernel: bool = True,
) -> tuple[MapState, torch.Tensor]:
    """Fold one step into the maps; returns (new maps, [B] int64 count of BEM cells that turned free).

    ``in_place=True`` writes into ``state``'s tensors instead of copying them (no full-map copy per step;
    only for maps that autograd does not track, see :meth:`ExplorationAgent.map_step`). On the CPU the
    frame's part of it runs in the C kernel (same bits); ``use_kernel=False`` keeps it on torch ops.

    ``pose`` [B, 3] is the (odom) pose the frame was taken from. ``moved`` [B] bool: the robot stands at a
    new position, i.e. a translation succeeded or the episode just started (pass True on the first step so
    the start position gets its visit bonus). ``collided`` [B] bool: a move was refused and the robot stayed
    at ``pose``; ``attempted_pose`` [B, 3] is where that move would have put it (ignored elsewhere).
    """
    size = map_cfg.size_cells
    batch = state.aem.shape[0]
    device = state.aem.device
    marks = footprints(pose, moved, collided, attempted_pose, robot_cfg, map_cfg, device)
    if in_place:
        return fold_in_place(state, frame, marks, map_cfg, use_kernel)
    here, visited, target, hit = marks.here, marks.visited, marks.target, marks.hit
    window = frame.confidence.shape[-1]
    seen = _window_cells(frame.row0.to(device), frame.col0.to(device), window, window, size)
    confidence = frame.confidence.reshape(batch, -1)
    valid = seen.in_map & frame.observed.reshape(batch, -1)
    evidence = floor_evidence(confidence, map_cfg) * valid
    # Out of place for the frame (autograd may hold the old map); the footprint stencils then go into the
    # fresh copy in place, which saves concatenating them with the big window.
    flat_aem = state.aem.reshape(-1)
    aem = flat_aem.index_add(0, seen.flat.reshape(-1), evidence.reshape(-1))
    _add_footprints(aem, here, visited, target, hit, map_cfg)

    free_now = valid & (confidence.detach() > map_cfg.free_threshold)
    old_bem = state.bem.reshape(-1)
    newly_free = (free_now & ~old_bem[seen.flat]).sum(dim=1)
    bem = old_bem.clone()
    bem[seen.flat[free_now]] = True
    bumped = state.bumped
    if bool(hit.any()):  # refused moves are rare: copy the map only when one happened
        bumped = bumped.reshape(-1).clone()
        bumped[target.flat[hit]] = True
    new_state = MapState(aem=aem.view_as(state.aem), bem=bem.view_as(state.bem), bumped=bumped.view_as(state.bumped))
    return new_state, newly_free


@dataclass(frozen=True)
class Footprints:
    """Where one step's visit bonus and bump penalty go: they depend on the poses and the base's report only, so
    they can be worked out before the frame's image is segmented (see ``Mapper.plan``)."""

    here: _Cells
    """The cells around the robots."""
    visited: torch.Tensor
    """[B, N] bool: which of ``here`` get the visit bonus."""
    target: _Cells
    """The cells around the attempted poses."""
    hit: torch.Tensor
    """[B, N] bool: which of ``target`` get the bump penalty."""


def footprints(
    pose: torch.Tensor,
    moved: torch.Tensor,
    collided: torch.Tensor,
    attempted_pose: torch.Tensor,
    robot_cfg: RobotConfig,
    map_cfg: MapConfig,
    device: torch.device,
) -> Footprints:
    """The visit bonus's and bump penalty's cells of one step, on ``device``: see ``update_maps``."""
    xy = pose[:, :2].to(device)
    here, under_robot = _footprint_cells(xy, robot_cfg.radius_m, map_cfg)
    visited = under_robot & here.in_map & moved.to(device)[:, None]
    target, under_target = _footprint_cells(attempted_pose[:, :2].to(device), robot_cfg.radius_m, map_cfg)
    not_reached = ~_within(target, xy, robot_cfg.radius_m, map_cfg)
    hit = under_target & not_reached & target.in_map & collided.to(device)[:, None]
    return Footprints(here, visited, target, hit)


def fold_in_place(
    state: MapState, frame: ProjectedFrame, marks: Footprints, map_cfg: MapConfig, use_kernel: bool = True
) -> tuple[MapState, torch.Tensor]:
    """``update_maps(in_place=True)`` with the step's :func:`footprints` (``marks``) worked out already."""
    kernel = native.range_function("update_window", _MapUpdate) if use_kernel else None
    if kernel is not None and _kernel_can_update(state, frame):
        newly_free = _update_window_native(state, frame, map_cfg, kernel)
    else:
        newly_free = _update_window_by_slices(state, frame, map_cfg)
    _add_footprints(state.aem.view(-1), marks.here, marks.visited, marks.target, marks.hit, map_cfg)
    if bool(marks.hit.any()):
        state.bumped.view(-1)[marks.target.flat[marks.hit]] = True
    return state, newly_free


def _kernel_can_update(state: MapState, frame: ProjectedFrame) -> bool:
    """Whether the C kernel can update these maps in place (contiguous CPU float32 / bool tensors)."""
    tensors = (state.aem, state.bem, frame.confidence, frame.observed)
    return (
        all(t.device.type == "cpu" and t.is_contiguous() for t in tensors)
        and state.aem.dtype == frame.confidence.dtype == torch.float32
        and state.bem.dtype == frame.observed.dtype == torch.bool
    )


def _update_window_native(
    state: MapState, frame: ProjectedFrame, map_cfg: MapConfig, kernel: CFuncPtr
) -> torch.Tensor:
    """``_update_window_by_slices`` in the C kernel (``maps_kernel.c``), same maps."""
    batch = state.aem.shape[0]
    newly_free = torch.empty(batch, dtype=torch.int64)
    row0, col0 = (v.to(torch.int64).contiguous() for v in (frame.row0, frame.col0))
    confidence = frame.confidence.detach()
    gain, offset = _evidence_constants(map_cfg)
    u8, i64 = ctypes.c_uint8, ctypes.c_int64
    call = _MapUpdate(
        size=map_cfg.size_cells,
        window=confidence.shape[-1],
        free_threshold=np.float32(map_cfg.free_threshold),
        evidence_gain=gain,
        evidence_offset=offset,
        aem=native.pointer(state.aem, ctypes.c_float),
        bem=native.pointer(state.bem, u8),
        confidence=native.pointer(confidence, ctypes.c_float),
        observed=native.pointer(frame.observed, u8),
        row0=native.pointer(row0, i64),
        col0=native.pointer(col0, i64),
        newly_free=native.pointer(newly_free, i64),
    )
    native.run_ranges(kernel, call, batch, batch // _MIN_CHUNK_ROBOTS)
    return newly_free


def _add_footprints(
    flat_aem: torch.Tensor, here: _Cells, visited: torch.Tensor, target: _Cells, hit: torch.Tensor, map_cfg: MapConfig
) -> None:
    """Add the visit bonus under the robots' footprints and the bump penalty under refused targets, in place."""
    cells = torch.cat((here.flat, target.flat), dim=1).reshape(-1)
    values = torch.cat((visited * map_cfg.visit_bonus, hit * -map_cfg.bump_penalty), dim=1).reshape(-1)
    flat_aem.index_add_(0, cells, values.to(flat_aem.dtype))


def _update_window_by_slices(state: MapState, frame: ProjectedFrame, map_cfg: MapConfig) -> torch.Tensor:
    """The frame's part of ``update_maps(in_place=True)``: each robot's window added to its maps through
    slices, not flat indices (a few small ops per robot instead of gathers and scatters over the batch). Same
    bits as the out-of-place update: every map cell receives at most one value per step either way. Returns
    [B] int64 cells turned free."""
    size = map_cfg.size_cells
    window = frame.confidence.shape[-1]
    valid = frame.inside(size)
    confidence = frame.confidence.detach()
    evidence = floor_evidence(confidence, map_cfg) * valid
    free_now = valid & (confidence > map_cfg.free_threshold)
    newly_free = torch.zeros(len(evidence), dtype=torch.int64, device=evidence.device)
    for robot, (row0, col0) in enumerate(zip(frame.row0.tolist(), frame.col0.tolist(), strict=True)):
        rows = slice(max(row0, 0), min(row0 + window, size))
        cols = slice(max(col0, 0), min(col0 + window, size))
        if rows.start >= rows.stop or cols.start >= cols.stop:
            continue
        inner = (slice(rows.start - row0, rows.stop - row0), slice(cols.start - col0, cols.stop - col0))
        state.aem[robot, rows, cols] += evidence[robot][inner]
        seen_free, bem = free_now[robot][inner], state.bem[robot, rows, cols]
        newly_free[robot] = (seen_free & ~bem).sum()
        bem |= seen_free
    return newly_free
