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


def _bits(mask: ArrayLike) -> np.ndarray:
    """A uint8 0 / 1 view (or, for a non-bool mask, copy) of a mask's nonzero cells."""
    values = np.asarray(mask)
    return (values if values.dtype == np.bool_ else values != 0).view(np.uint8)


def encode_bem(bem: ArrayLike, bumped: ArrayLike) -> ArrayLike:
    """int8 OccupancyGrid values of a BEM and its bumped cells (same shapes, bool)."""
    if not isinstance(bem, torch.Tensor):  # numpy is several times faster for whole maps on the CPU
        # free - 1 (free 0, else unknown -1), then the bumped cells: ~1.7x (a window) to 2.4x (a whole map)
        # faster than where(bumped, ...) followed by a masked assignment of the free ones.
        codes = np.subtract(_bits(bem).view(np.int8), np.int8(1))
        np.copyto(codes, np.int8(OCCUPIED), where=_bits(bumped).view(np.bool_))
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


class KnownMapCodes:
    """One robot's /map, kept up to date frame by frame: the int8 codes of its BEM and bumped maps
    (:func:`encode_bem`, ``codes`` [S, S]) and the window of their known cells (:func:`known_window`), worked
    out from the part of the maps a frame changed instead of from both whole maps each frame.

    Within an episode a known cell stays known (a BEM cell turns free once and stays free, a bumped one stays
    bumped), so the window only grows, and cells change only where the frame was folded in: inside its
    projection window and, where a move was refused, around its target (``FramePlan.changed_cells``). Scanning and
    encoding that window (76 x 76 cells in lite) instead of the whole 321 x 321 maps (out of cache by then) about
    halves /map's cost in the composed graph (measured on a busy host: 190-250 us a step, ~2.5 %, to 95-135)."""

    def __init__(self, size: int) -> None:
        self.codes = np.full((size, size), UNKNOWN, dtype=np.int8)
        self.bounds: tuple[int, int, int, int] | None = None
        """(first row, last row + 1, first col, last col + 1) of the known cells; None while none is known."""

    @property
    def window(self) -> tuple[slice, slice]:
        """:func:`known_window` of the maps last folded in."""
        if self.bounds is None:
            centre = self.codes.shape[0] // 2
            return slice(centre, centre + 1), slice(centre, centre + 1)
        row0, row1, col0, col1 = self.bounds
        return slice(row0, row1), slice(col0, col1)

    def update(self, bem: np.ndarray, bumped: np.ndarray, changed: tuple[slice, slice] | None) -> tuple[slice, slice]:
        """Fold in the [S, S] maps after a frame; returns the known window. ``changed`` (rows, cols, may reach
        outside the map) holds every cell that changed since the last update, with no known cell turned unknown;
        None: anything may have changed (e.g. the maps were emptied for a new episode)."""
        if changed is None:
            rows, cols = self.window
            self.codes[rows, cols] = UNKNOWN  # outside the window every code is unknown already
            self.bounds = None
            rows, cols = known_window(bem, bumped)  # the centre cell, unknown, while none is known
        else:
            size = self.codes.shape[0]
            rows = slice(max(changed[0].start, 0), min(changed[0].stop, size))
            cols = slice(max(changed[1].start, 0), min(changed[1].stop, size))
            if rows.start >= rows.stop or cols.start >= cols.stop:
                return self.window
        self.codes[rows, cols] = encode_bem(bem[rows, cols], bumped[rows, cols])
        bounds = self.bounds
        if bounds is not None and (
            bounds[0] <= rows.start and rows.stop <= bounds[1] and bounds[2] <= cols.start and cols.stop <= bounds[3]
        ):
            return self.window  # changed inside the window: it cannot grow
        known = self.codes[rows, cols] != UNKNOWN
        known_rows = np.flatnonzero(known.any(axis=1))
        if known_rows.size:
            known_cols = np.flatnonzero(known.any(axis=0))
            found = (rows.start + int(known_rows[0]), rows.start + int(known_rows[-1]) + 1,
                     cols.start + int(known_cols[0]), cols.start + int(known_cols[-1]) + 1)  # fmt: skip
            if bounds is not None:
                found = (min(found[0], bounds[0]), max(found[1], bounds[1]),
                         min(found[2], bounds[2]), max(found[3], bounds[3]))  # fmt: skip
            self.bounds = found
        return self.window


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
