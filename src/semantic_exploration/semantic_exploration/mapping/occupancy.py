"""The int8 encodings of the maps and crops that travel as ``nav_msgs/OccupancyGrid``, and their geometry.

Training feeds the policy exactly what the ROS policy node decodes from the crop topics:

* BEM: ternary, ``0`` free, ``100`` known occupied (a refused move's target, ``bumped``), ``-1`` unknown;
  a bumped cell is occupied even if it was once seen as floor.
* AEM: the saturating signed code ``round(127 * tanh(a / aem_saturation))`` in [-127, 127]; decoded as
  ``code / 127`` in [-1, 1]. :func:`policy_input` is that encode->decode in training, with a straight-through
  gradient, so the policy's input is bit-identical in training and in the ROS node.

All codecs take numpy arrays or torch tensors and return the same kind; numpy goes through the same torch
operations so both give identical bits. Rounding is torch's (half to even).
"""

from __future__ import annotations

import math
from typing import Any, TypeVar

import numpy as np
import torch

from semantic_exploration.config import MapConfig

FREE = 0
"""OccupancyGrid value of a free cell."""
OCCUPIED = 100
"""OccupancyGrid value of a known-occupied cell."""
UNKNOWN = -1
"""OccupancyGrid value of an unknown cell."""
AEM_CODE_MAX = 127
"""Largest magnitude of the AEM code."""

ArrayLike = TypeVar("ArrayLike", np.ndarray, torch.Tensor)


def _to_tensor(values: np.ndarray | torch.Tensor) -> torch.Tensor:
    """A tensor view of ``values`` (numpy arrays are shared where contiguous and writable, else copied)."""
    if isinstance(values, torch.Tensor):
        return values
    array = np.ascontiguousarray(values)
    return torch.from_numpy(array if array.flags.writeable else array.copy())


def _like(result: torch.Tensor, template: np.ndarray | torch.Tensor) -> np.ndarray | torch.Tensor:
    """``result`` as the same kind (numpy or torch) as ``template``."""
    return result if isinstance(template, torch.Tensor) else result.numpy()


def encode_bem(bem: ArrayLike, bumped: ArrayLike) -> ArrayLike:
    """int8 OccupancyGrid values of a BEM and its bumped cells (same shapes, bool)."""
    if not isinstance(bem, torch.Tensor):  # numpy is several times faster for whole maps on the CPU
        codes = np.where(np.asarray(bumped, bool), np.int8(OCCUPIED), np.int8(UNKNOWN))
        codes[np.asarray(bem, bool) & ~np.asarray(bumped, bool)] = FREE
        return codes
    free, occupied = _to_tensor(bem).bool(), _to_tensor(bumped).bool()
    codes = torch.full(free.shape, UNKNOWN, dtype=torch.int8, device=free.device)
    codes = codes.masked_fill(free, FREE).masked_fill(occupied, OCCUPIED)
    return _like(codes, bem)  # type: ignore[return-value]


def decode_bem(codes: ArrayLike) -> tuple[ArrayLike, ArrayLike]:
    """(free, occupied) bool masks of int8 OccupancyGrid values; anything else is unknown."""
    if not isinstance(codes, torch.Tensor):  # numpy: no copy of a read-only message buffer, 20x faster
        values = np.asarray(codes)
        return values == FREE, values == OCCUPIED
    values = _to_tensor(codes)
    return _like(values == FREE, codes), _like(values == OCCUPIED, codes)  # type: ignore[return-value]


def encode_aem(aem: ArrayLike, saturation: float) -> ArrayLike:
    """int8 code ``round(127 * tanh(a / saturation))`` of AEM values (computed in float32).

    The policy's input always takes the torch path (:func:`policy_input`), in training and in
    mapper_node alike; numpy input (whole maps for display) uses numpy, which may differ in the last
    bit of tanh and so, rarely, by one code."""
    if not isinstance(aem, torch.Tensor):
        values = np.asarray(aem, dtype=np.float32)
        scaled = np.float32(AEM_CODE_MAX) * np.tanh(values / np.float32(saturation))
        return np.round(scaled).astype(np.int8)
    values = _to_tensor(aem).float()
    codes = _rounded_code(torch.tanh(values / saturation)).to(torch.int8)
    return _like(codes, aem)  # type: ignore[return-value]


def _rounded_code(smooth: torch.Tensor) -> torch.Tensor:
    """The AEM code of ``tanh(a / saturation)`` as whole float32 values in [-127, 127]."""
    return torch.round(AEM_CODE_MAX * smooth)


def decode_aem_code(codes: ArrayLike) -> ArrayLike:
    """float32 ``code / 127`` in [-1, 1] of int8 AEM codes."""
    return _like(_to_tensor(codes).float() / AEM_CODE_MAX, codes)  # type: ignore[return-value]


def policy_input_codes(policy_input_crops: torch.Tensor) -> torch.Tensor:
    """int8 AEM codes of a policy input (the values :func:`policy_input` returns are ``code / 127`` exactly):
    what mapper_node sends as crops and :func:`decode_aem_code` turns back into the same policy input."""
    return torch.round(policy_input_crops.detach() * AEM_CODE_MAX).to(torch.int8)


class _StraightThroughCode(torch.autograd.Function):
    """Forward ``decode_aem_code(encode_aem(crops))``, backward the gradient of ``tanh(crops / saturation)``.

    One tanh serves both: ``round(127 * t) / 127`` is that encode->decode without the int8 round trip (the
    rounded values are whole numbers in [-127, 127], exact in float32), half the elementwise passes of writing
    it as ``quantised + (smooth - smooth.detach())``; the crops of the projecting-features ablation made that
    the largest part of its map step."""

    @staticmethod
    def forward(ctx: Any, crops: torch.Tensor, saturation: float) -> torch.Tensor:  # ctx: autograd's context
        smooth = torch.tanh(crops.float() / saturation)
        ctx.save_for_backward(smooth)
        ctx.saturation = saturation
        return _rounded_code(smooth) / AEM_CODE_MAX

    @staticmethod
    def backward(ctx: Any, grad: torch.Tensor) -> tuple[torch.Tensor, None]:
        (smooth,) = ctx.saved_tensors
        return grad * (1 - smooth * smooth) / ctx.saturation, None


def policy_input(crops: torch.Tensor, saturation: float) -> torch.Tensor:
    """The policy's input from float AEM crops: forward exactly ``decode_aem_code(encode_aem(crops))``,
    backward the gradient of ``tanh(crops / saturation)`` (straight through the rounding)."""
    return _StraightThroughCode.apply(crops, saturation)


def map_origin_xy(map_cfg: MapConfig) -> tuple[float, float]:
    """OccupancyGrid origin (odom-frame corner of cell [0, 0], yaw 0) of the allocentric map."""
    corner = -map_cfg.size_cells * map_cfg.cell_m / 2.0
    return corner, corner


def known_window(bem: np.ndarray, bumped: np.ndarray) -> tuple[slice, slice]:
    """(rows, cols) of the smallest window of [S, S] maps that holds every known (free or bumped) cell; the
    centre cell, where the episode started, while none is known. /map carries only this window."""
    known = np.logical_or(bem, bumped)  # nonzero cells, without a bool copy of either map first
    rows = np.flatnonzero(known.any(axis=1))
    if rows.size == 0:
        centre_row, centre_col = known.shape[0] // 2, known.shape[1] // 2
        return slice(centre_row, centre_row + 1), slice(centre_col, centre_col + 1)
    row_span = slice(int(rows[0]), int(rows[-1]) + 1)
    cols = np.flatnonzero(known[row_span].any(axis=0))  # only the known rows can hold known columns
    return row_span, slice(int(cols[0]), int(cols[-1]) + 1)


def window_origin_xy(map_cfg: MapConfig, row0: int, col0: int) -> tuple[float, float]:
    """OccupancyGrid origin of the window of the allocentric map whose first cell is [row0, col0]."""
    corner_x, corner_y = map_origin_xy(map_cfg)
    return corner_x + col0 * map_cfg.cell_m, corner_y + row0 * map_cfg.cell_m


def paste_window(codes: np.ndarray, row0: int, col0: int, size: int) -> np.ndarray:
    """int8 [S, S] map codes, unknown except for the window ``codes`` placed at [row0, col0]."""
    full = np.full((size, size), UNKNOWN, dtype=np.int8)
    full[row0 : row0 + codes.shape[0], col0 : col0 + codes.shape[1]] = codes
    return full


def crop_grid_geometry(
    pose: tuple[float, float, float] | np.ndarray, crop_cells: int, scale: int, cell_m: float
) -> tuple[float, float, float]:
    """(origin_x, origin_y, origin_yaw) of the OccupancyGrid that shows a crop in place over the odom map.

    The grid's +x axis points to the robot's right and its +y axis forward, so its row 0 is the crop's last
    (rearmost) row: publish ``crop_to_grid_rows(crop)`` with resolution ``scale * cell_m``. The origin is the
    rear-left corner of the crop.
    """
    x, y, yaw = (float(value) for value in pose)
    half_extent = (crop_cells / 2.0) * scale * cell_m
    forward, left = -half_extent, half_extent
    origin_x = x + math.cos(yaw) * forward - math.sin(yaw) * left
    origin_y = y + math.sin(yaw) * forward + math.cos(yaw) * left
    return origin_x, origin_y, yaw - math.pi / 2.0


def crop_to_grid_rows(crop: ArrayLike) -> ArrayLike:
    """A crop [..., C, C] (row 0 ahead) in OccupancyGrid row order (row 0 behind), and back (its own inverse)."""
    if isinstance(crop, torch.Tensor):
        return torch.flip(crop, dims=(-2,))
    return np.ascontiguousarray(crop[..., ::-1, :])
