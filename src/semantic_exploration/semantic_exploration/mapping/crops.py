"""Egocentric multi-scale crops of the allocentric maps: the policy's view of the AEM.

This is where the paper's transform T_t (the robot's motion) is applied: the maps stay allocentric
(:mod:`.maps`) and each crop is sampled in the robot's frame. Crop layout, per scale ``s``:

* ``C = crop_cells`` (odd) square, crop cell = ``s x s`` map cells, value = the mean of those cells;
* rotated so the robot faces up: row 0 is the far end AHEAD of the robot, column 0 is the robot's LEFT,
  and the robot sits on the centre cell ``[(C-1)/2, (C-1)/2]``;
* outside the map reads as 0 (unknown).

Each crop cell's centre is located in the map, snapped to the exact cell centre when it is within 1e-4
cells of one, and the s x s block means (summed in map-axis order, the same for every heading) are
interpolated bilinearly. So with perfect odometry (poses on multiples of 8 cells and 90 deg) a turn or a
step moves the crop exactly, with no interpolation blur, and with noisy odometry the crop follows the
reported pose smoothly. Differentiable wrt the map.
"""

from __future__ import annotations

import ctypes
import math
from _ctypes import CFuncPtr
from collections.abc import Callable
from typing import Any

import torch
import torch.nn.functional as F

from semantic_exploration import native
from semantic_exploration.config import MapConfig
from semantic_exploration.mapping.grid import cell_coordinates

# Sampling positions this close to a cell centre (in cells) are treated as exactly on it.
_SNAP_CELLS = 1e-4


def _crop_body_offsets(crop_cells: int, scale: int, cell_m: float, device: torch.device) -> torch.Tensor:
    """[C, C, 2] (forward, left) in metres of each crop cell's centre relative to the robot."""
    centre = (crop_cells - 1) / 2.0
    steps = (centre - torch.arange(crop_cells, dtype=torch.float64, device=device)) * scale * cell_m
    forward = steps[:, None].expand(crop_cells, crop_cells)
    left = steps[None, :].expand(crop_cells, crop_cells)
    return torch.stack((forward, left), dim=-1)


def _snap(coordinate: torch.Tensor) -> torch.Tensor:
    """Coordinates within _SNAP_CELLS of an integer, set to that integer."""
    nearest = torch.round(coordinate)
    return torch.where((coordinate - nearest).abs() < _SNAP_CELLS, nearest, coordinate)


def _block_means(maps: torch.Tensor, row: torch.Tensor, col: torch.Tensor, scale: int) -> torch.Tensor:
    """Bilinear interpolation of the s x s block means of ``maps`` [B, S, S] at continuous (row, col) [B, N]."""
    batch, size, _ = maps.shape
    half = (scale - 1) // 2
    row0, col0 = torch.floor(row), torch.floor(col)
    row_frac, col_frac = (row - row0).to(maps.dtype), (col - col0).to(maps.dtype)
    # The (s+1) x (s+1) patch that holds the s x s blocks of all four bilinear corners, laid out
    # [B, patch row, patch col, N] so that every slice summed below is a contiguous [B, N] block.
    patch = torch.arange(-half, half + 2, device=maps.device)[None, :, None]
    patch_row = row0.long()[:, None, :] + patch  # [B, s+1, N]
    patch_col = col0.long()[:, None, :] + patch
    row_ok = (patch_row >= 0) & (patch_row < size)
    col_ok = (patch_col >= 0) & (patch_col < size)
    flat = (patch_row.clamp(0, size - 1) * size)[:, :, None, :] + patch_col.clamp(0, size - 1)[:, None, :, :]
    values = maps.reshape(batch, -1).gather(1, flat.reshape(batch, -1)).view(flat.shape)
    if not (bool(row_ok.all()) and bool(col_ok.all())):  # only crops reaching past the map's border need it
        values = values * (row_ok[:, :, None, :] & col_ok[:, None, :, :])

    # Sum in a fixed map-axis order (columns, then rows) so a block's mean is bit-identical for any heading.
    def row_sums(first_col: int) -> torch.Tensor:
        total = values[:, :, first_col]
        for offset in range(1, scale):
            total = total + values[:, :, first_col + offset]
        return total  # [B, s+1, N]

    def block_sum(first_row: int, sums: torch.Tensor) -> torch.Tensor:
        total = sums[:, first_row]
        for offset in range(1, scale):
            total = total + sums[:, first_row + offset]
        return total  # [B, N]

    left_columns, right_columns = row_sums(0), row_sums(1)
    area = float(scale * scale)
    low_left, low_right = block_sum(0, left_columns) / area, block_sum(0, right_columns) / area
    high_left, high_right = block_sum(1, left_columns) / area, block_sum(1, right_columns) / area
    return (1 - row_frac) * ((1 - col_frac) * low_left + col_frac * low_right) + row_frac * (
        (1 - col_frac) * high_left + col_frac * high_right
    )


def _grid_aligned(
    pose: torch.Tensor, map_cfg: MapConfig, origin: tuple[torch.Tensor, torch.Tensor] | None
) -> tuple[list[int], list[int], list[int]] | None:
    """(rows, cols, quarter turns) of robots that all sit on cell centres facing a multiple of 90 deg, else None."""
    row, col = cell_coordinates(pose[:, 0], pose[:, 1], map_cfg)
    if origin is not None:
        row, col = row - origin[0].to(row), col - origin[1].to(col)
    turns = pose[:, 2] / (math.pi / 2)
    snapped = [torch.round(v) for v in (row, col, turns)]
    if any(bool(((v - r).abs() > _SNAP_CELLS).any()) for v, r in zip((row, col, turns), snapped, strict=True)):
        return None
    rows, cols, quarter_turns = (r.long().tolist() for r in snapped)
    return rows, cols, [t % 4 for t in quarter_turns]


def _blocks_inside(start: int, size: int, crop_cells: int, scale: int) -> tuple[int, int]:
    """The crop's blocks [lo, hi) along one axis that overlap map cells 0 .. size - 1, for a crop whose first
    cell is ``start`` (blocks of ``scale`` cells)."""
    lo = min(max(-start, 0) // scale, crop_cells)
    hi = max(min(-(-(size - start) // scale), crop_cells), lo)
    return lo, hi


def _aligned_crops(
    maps: torch.Tensor, rows: list[int], cols: list[int], quarter_turns: list[int], crop_cells: int, scale: int
) -> torch.Tensor:
    """Crops of robots on cell centres at 90 deg headings: a slice, an s x s mean pool, a rotation.

    Exact (no interpolation) and an order of magnitude cheaper than sampling each crop cell: the case of
    perfect odometry, where every pose is a lattice pose."""
    half = (crop_cells * scale - 1) // 2
    size_rows, size_cols = maps.shape[1:]
    crops = []
    # One unbind, not maps[index] per robot: each select's backward would write a zero gradient of the whole
    # batch of maps, so a rollout's backward grew with the square of the batch.
    for robot_map, row, col, turns in zip(maps.unbind(0), rows, cols, quarter_turns, strict=True):
        top, left = row - half, col - half
        row_lo, row_hi = _blocks_inside(top, size_rows, crop_cells, scale)
        col_lo, col_hi = _blocks_inside(left, size_cols, crop_cells, scale)
        if row_lo == row_hi or col_lo == col_hi:  # entirely off the map
            pooled = maps.new_zeros((crop_cells, crop_cells))
        else:
            # Pool only the blocks that overlap the map (outside reads as 0): for a window of one frame's
            # evidence a fraction of the crop. Every block sums its cells in the same order as when pooling
            # the zero-padded crop, so the values are the same bits.
            first_row, last_row = top + row_lo * scale, top + row_hi * scale
            first_col, last_col = left + col_lo * scale, left + col_hi * scale
            rows_in = slice(max(first_row, 0), min(last_row, size_rows))
            window = robot_map[rows_in, max(first_col, 0) : min(last_col, size_cols)]
            margins = (
                max(-first_col, 0),
                max(last_col - size_cols, 0),
                max(-first_row, 0),
                max(last_row - size_rows, 0),
            )
            if any(margins):
                window = F.pad(window, margins)
            pooled = F.avg_pool2d(window[None, None], scale)[0, 0] if scale > 1 else window
            if pooled.shape != (crop_cells, crop_cells):
                pooled = F.pad(pooled, (col_lo, crop_cells - col_hi, row_lo, crop_cells - row_hi))
        # pooled is indexed [north, east]: transposed it is [east, north], i.e. [ahead, left] at yaw 0 with
        # ahead growing downwards; half a turn puts ahead at row 0 and left at column 0, each quarter turn
        # of the robot takes one quarter turn back.
        crops.append(torch.rot90(pooled.T, (2 - turns) % 4, dims=(0, 1)))
    return torch.stack(crops)


@native.mirror("Crops")
class _Crops(ctypes.Structure):
    """Mirror of ``crops_kernel.c``'s ``Crops``."""

    _fields_ = [
        ("size_rows", ctypes.c_int64),
        ("size_cols", ctypes.c_int64),
        ("crop_cells", ctypes.c_int64),
        ("num_scales", ctypes.c_int64),
        ("maps", ctypes.POINTER(ctypes.c_float)),
        ("rows", ctypes.POINTER(ctypes.c_int64)),
        ("cols", ctypes.POINTER(ctypes.c_int64)),
        ("turns", ctypes.POINTER(ctypes.c_int64)),
        ("scales", ctypes.POINTER(ctypes.c_int64)),
        ("crops", ctypes.POINTER(ctypes.c_float)),
    ]


@native.mirror("CropsGrad")
class _CropsGrad(ctypes.Structure):
    """Mirror of ``crops_kernel.c``'s ``CropsGrad``."""

    _fields_ = [
        ("window_cells", ctypes.c_int64),
        ("crop_cells", ctypes.c_int64),
        ("num_scales", ctypes.c_int64),
        ("rows", ctypes.POINTER(ctypes.c_int64)),
        ("cols", ctypes.POINTER(ctypes.c_int64)),
        ("turns", ctypes.POINTER(ctypes.c_int64)),
        ("scales", ctypes.POINTER(ctypes.c_int64)),
        ("grad_crops", ctypes.POINTER(ctypes.c_float)),
        ("grad_window", ctypes.POINTER(ctypes.c_float)),
    ]


_MIN_CHUNK_ROBOTS = 8
"""Fewest robots the crops kernel gives one thread (a smaller hand-off costs more than it gains)."""


def _lattice_tensors(
    aligned: tuple[list[int], list[int], list[int]], scales: tuple[int, ...]
) -> tuple[torch.Tensor, ...]:
    """The kernels' int64 inputs: robot rows, columns, rot90 turns k = (2 - quarter turns) % 4, and scales."""
    rows, cols, quarter_turns = aligned
    turns = [(2 - t) % 4 for t in quarter_turns]
    return tuple(torch.tensor(v, dtype=torch.int64) for v in (rows, cols, turns, scales))


def _aligned_crops_native(
    maps: torch.Tensor,
    aligned: tuple[list[int], list[int], list[int]],
    map_cfg: MapConfig,
    kernel: CFuncPtr,
) -> torch.Tensor:
    """All scales of ``_aligned_crops`` in one pass of the C kernel (``crops_kernel.c``), same bits."""
    batch, size_rows, size_cols = maps.shape
    crop_cells, scales = map_cfg.crop_cells, map_cfg.crop_scales
    maps = maps.contiguous()
    rows_t, cols_t, turns_t, scales_t = _lattice_tensors(aligned, scales)
    crops = torch.empty((batch, len(scales), crop_cells, crop_cells), dtype=torch.float32)
    i64 = ctypes.c_int64
    call = _Crops(
        size_rows=size_rows,
        size_cols=size_cols,
        crop_cells=crop_cells,
        num_scales=len(scales),
        maps=native.pointer(maps, ctypes.c_float),
        rows=native.pointer(rows_t, i64),
        cols=native.pointer(cols_t, i64),
        turns=native.pointer(turns_t, i64),
        scales=native.pointer(scales_t, i64),
        crops=native.pointer(crops, ctypes.c_float),
    )
    native.run_ranges(kernel, call, batch, batch // _MIN_CHUNK_ROBOTS)
    return crops


def egocentric_crops(
    maps: torch.Tensor,
    pose: torch.Tensor,
    map_cfg: MapConfig,
    origin: tuple[torch.Tensor, torch.Tensor] | None = None,
    use_kernel: bool = True,
) -> torch.Tensor:
    """[B, n_scales, C, C] crops of ``maps`` [B, S, S] around odom ``pose`` [B, 3], one per ``crop_scales``.

    Float maps (the AEM) give block means; bool maps (the BEM, for visualisation) give the free fraction.

    ``origin`` = (row0 [B], col0 [B]): ``maps`` is then a window [B, K, K] whose cell [0, 0] is map cell
    [row0, col0] (zero elsewhere), e.g. one frame's projected evidence. Crops are linear in the map, so
    crops of the AEM plus crops of a frame's window equal the crops of the AEM with that frame added.

    Lattice crops of float32 CPU maps that autograd does not track come from the C kernel (same bits as the
    torch ops); ``use_kernel=False`` keeps them on torch ops.
    """
    if not maps.is_floating_point():
        maps = maps.float()
    batch = maps.shape[0]
    crop_cells = map_cfg.crop_cells
    pose = pose.to(device=maps.device, dtype=torch.float64)
    aligned = _grid_aligned(pose, map_cfg, origin)
    if aligned is not None:
        kernel = native.range_function("aligned_crops", _Crops) if use_kernel else None
        untracked = not (maps.requires_grad and torch.is_grad_enabled())
        if kernel is not None and untracked and maps.device.type == "cpu" and maps.dtype == torch.float32:
            return _aligned_crops_native(maps, aligned, map_cfg, kernel)
        return torch.stack([_aligned_crops(maps, *aligned, crop_cells, s) for s in map_cfg.crop_scales], dim=1)
    cos_yaw, sin_yaw = torch.cos(pose[:, 2])[:, None], torch.sin(pose[:, 2])[:, None]
    crops = []
    for scale in map_cfg.crop_scales:
        offsets = _crop_body_offsets(crop_cells, scale, map_cfg.cell_m, maps.device).reshape(1, -1, 2)
        forward, left = offsets[..., 0], offsets[..., 1]
        x = pose[:, :1] + cos_yaw * forward - sin_yaw * left
        y = pose[:, 1:2] + sin_yaw * forward + cos_yaw * left
        row, col = cell_coordinates(x, y, map_cfg)
        if origin is not None:
            row = row - origin[0].to(row)[:, None]
            col = col - origin[1].to(col)[:, None]
        crops.append(_block_means(maps, _snap(row), _snap(col), scale).view(batch, crop_cells, crop_cells))
    return torch.stack(crops, dim=1)


def window_crop_gradient(
    window: torch.Tensor,
    pose: torch.Tensor,
    map_cfg: MapConfig,
    origin: tuple[torch.Tensor, torch.Tensor],
    use_kernel: bool = True,
) -> torch.Tensor:
    """Zeros [B, n_scales, C, C] whose gradient wrt ``window`` [B, K, K] (at map cell ``origin``, as in
    :func:`egocentric_crops`) is that of ``egocentric_crops(window, pose, map_cfg, origin)``.

    The policy input takes the gradient of the current frame's crops but not their values (see
    ``ExplorationAgent.map_step``). For lattice poses the crops are linear index maps of the window (each
    window cell lies in at most one crop cell per scale), so the backward is a gather of the crops'
    gradient and the forward computes nothing; other poses take ``crops - crops.detach()``."""
    aligned = _grid_aligned(pose.to(device=window.device, dtype=torch.float64), map_cfg, origin)
    if aligned is None:
        crops = egocentric_crops(window, pose, map_cfg, origin)
        return crops - crops.detach()
    native_window = use_kernel and window.device.type == "cpu" and window.dtype == torch.float32
    kernel = native.range_function("crops_backward", _CropsGrad) if native_window else None
    if kernel is not None:
        scatter = _window_gradient_native(aligned, window.shape, map_cfg, kernel)
    else:
        scatter = _window_gradient(aligned, window.shape[-1], map_cfg, window.device)
    crop_cells = map_cfg.crop_cells
    return _CropGradient.apply(window, scatter, (window.shape[0], len(map_cfg.crop_scales), crop_cells, crop_cells))


def crops_with_window_gradient(
    maps: torch.Tensor,
    window: torch.Tensor | None,
    pose: torch.Tensor,
    map_cfg: MapConfig,
    origin: tuple[torch.Tensor, torch.Tensor],
    gradient_scale: float,
) -> torch.Tensor:
    """The policy input's crops: the values of ``egocentric_crops(maps, ...)`` (the map with this frame already
    added, untracked) and, where ``window`` (the frame's evidence at ``origin``) is tracked, ``gradient_scale``
    times the gradient of the window's crops, so the segmenter learns from the current frame only."""
    with torch.no_grad():
        crops = egocentric_crops(maps, pose, map_cfg)
    if window is not None and window.requires_grad:
        crops.add_(window_crop_gradient(window, pose, map_cfg, origin), alpha=gradient_scale)  # a fresh tensor
    return crops


def _crop_cell_of_window_cell(
    aligned: tuple[list[int], list[int], list[int]], window_cells: int, map_cfg: MapConfig, device: torch.device
) -> list[tuple[torch.Tensor, torch.Tensor, torch.Tensor]]:
    """Per scale, which crop cell each window cell falls in, for robots at window cells ``aligned`` = (rows,
    cols, turns): (by_row [B, K], by_col [B, K], transposed [B]). Window cell (i, j) of robot b falls in crop
    cell [by_row[b, i], by_col[b, j]] of the crop, transposed where ``transposed[b]``; index C (one past the
    crop) where it falls in none."""
    rows, cols, quarter_turns = (torch.tensor(v, device=device) for v in aligned)
    crop_cells = map_cfg.crop_cells
    cells = torch.arange(window_cells, device=device)[None, :]
    # _aligned_crops: block (q, p) of the region around the robot (q by window row, p by window column) is
    # pooled, transposed to (p, q) and turned k = (2 - turns) % 4 times by rot90, which takes (r, c) to
    # (C - 1 - c, r). So crop cell (r, c) is (p, q), (C-1-q, p), (C-1-p, C-1-q), (q, C-1-p) for k = 0 .. 3:
    # a window row decides r for odd k and c (of the crop transposed back) for even k.
    turns = ((2 - quarter_turns) % 4)[:, None]
    last = crop_cells - 1
    maps = []
    for scale in map_cfg.crop_scales:
        half = (crop_cells * scale - 1) // 2
        q = torch.div(cells - (rows[:, None] - half), scale, rounding_mode="floor")
        p = torch.div(cells - (cols[:, None] - half), scale, rounding_mode="floor")
        by_row = torch.where((turns == 0) | (turns == 3), q, last - q)
        by_col = torch.where((turns == 0) | (turns == 1), p, last - p)
        by_row = torch.where((q >= 0) & (q < crop_cells), by_row, crop_cells)
        by_col = torch.where((p >= 0) & (p < crop_cells), by_col, crop_cells)
        maps.append((by_row, by_col, turns[:, 0] % 2 == 0))
    return maps


def _window_gradient(
    aligned: tuple[list[int], list[int], list[int]], window_cells: int, map_cfg: MapConfig, device: torch.device
) -> Callable[[torch.Tensor], torch.Tensor]:
    """The window's gradient from the crops' gradient, by the index maps of ``_crop_cell_of_window_cell``."""
    maps = _crop_cell_of_window_cell(aligned, window_cells, map_cfg, device)

    def scatter(grad: torch.Tensor) -> torch.Tensor:
        window_grad = None
        for scale_index, (index_maps, scale) in enumerate(zip(maps, map_cfg.crop_scales, strict=True)):
            by_row, by_col, transposed = index_maps
            # A block mean's gradient: the crop cell's gradient over the block's s * s cells.
            crop_grad = grad[:, scale_index] / float(scale * scale)
            crop_grad = torch.where(transposed[:, None, None], crop_grad.transpose(1, 2), crop_grad)
            crop_grad = F.pad(crop_grad, (0, 1, 0, 1))  # index C reads 0
            # Separable: pick the window's rows of the small crop first, then its columns.
            picked_rows = crop_grad.gather(1, by_row[:, :, None].expand(-1, -1, crop_grad.shape[-1]))
            share = picked_rows.gather(2, by_col[:, None, :].expand(-1, by_row.shape[1], -1))
            window_grad = share if window_grad is None else window_grad + share
        assert window_grad is not None
        return window_grad

    return scatter


def _window_gradient_native(
    aligned: tuple[list[int], list[int], list[int]],
    window_shape: torch.Size,
    map_cfg: MapConfig,
    kernel: CFuncPtr,
) -> Callable[[torch.Tensor], torch.Tensor]:
    """``_window_gradient`` in the C kernel (``crops_kernel.c``), same bits."""
    rows, cols, turns, scales = _lattice_tensors(aligned, map_cfg.crop_scales)

    def scatter(grad: torch.Tensor) -> torch.Tensor:
        grad = grad.contiguous()
        grad_window = torch.empty(window_shape, dtype=torch.float32)
        i64, f32 = ctypes.c_int64, ctypes.c_float
        call = _CropsGrad(
            window_cells=window_shape[-1],
            crop_cells=grad.shape[-1],
            num_scales=grad.shape[1],
            rows=native.pointer(rows, i64),
            cols=native.pointer(cols, i64),
            turns=native.pointer(turns, i64),
            scales=native.pointer(scales, i64),
            grad_crops=native.pointer(grad, f32),
            grad_window=native.pointer(grad_window, f32),
        )
        native.run_ranges(kernel, call, window_shape[0], window_shape[0] // _MIN_CHUNK_ROBOTS)
        return grad_window

    return scatter


class _CropGradient(torch.autograd.Function):
    """Zero crops forward; backward, each window cell's share of its crop cells' gradients (``scatter``)."""

    @staticmethod
    def forward(
        ctx: Any,  # autograd's context object (torch types it Any): forward leaves backward's inputs on it
        window: torch.Tensor,
        scatter: Callable[[torch.Tensor], torch.Tensor],
        crops_shape: tuple[int, ...],
    ) -> torch.Tensor:
        ctx.scatter = scatter
        return window.new_zeros(crops_shape)

    @staticmethod
    def backward(ctx: Any, grad: torch.Tensor) -> tuple[torch.Tensor | None, ...]:
        return ctx.scatter(grad), None, None
