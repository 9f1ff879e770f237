"""Differentiable projection P(F_t) of the floor confidence image onto the bird-view grid.

The floor is assumed planar (z = 0 in the odom frame) and the camera sits ``mount_height_m`` above it at the
robot's centre, looking along the heading, pitched down by ``pitch_deg`` (docs/conventions.md). Rather than
pushing pixels to the ground (which leaves holes far away and piles up near the robot), every grid cell near
the robot is pulled from the image: its centre is projected into the image and the confidence is sampled
bilinearly there. Only the floor plane is ever projected, so objects above the floor never leave a footprint;
cells behind the camera, outside the image or beyond ``projection_range_m`` are *unobserved*, which is
reported as a separate mask rather than as zero evidence.

The cells form a square window aligned to the allocentric map (see :mod:`.grid`), so adding a frame into the
map is plain index arithmetic. For a level camera the window covers just the bounding box of the view's wedge
(apex at the robot, the horizontal field of view, ``projection_range_m``): about half the cells of a window
centred on the robot, with the same observed cells and bit-identical values, since every cell's offset from
the robot's cell enters the arithmetic exactly as before. A pitched camera sees floor points beyond its
horizontal field of view near the image's bottom corners, so its window stays centred on the robot.
"""

from __future__ import annotations

import ctypes
import math
from _ctypes import CFuncPtr
from dataclasses import dataclass, fields
from typing import Any

import numpy as np
import torch
from torch.nn.functional import grid_sample

from semantic_exploration import native
from semantic_exploration.config import CameraConfig, MapConfig
from semantic_exploration.mapping.grid import cell_centre_xy, nearest_cell

# A cell centre must be at least this far in front of the optical centre (m) to be projected; it only keeps
# the perspective division away from zero (the floor near the camera is out of view long before this).
_MIN_DEPTH_M = 1e-3
_MIN_CHUNK_CELLS = 1 << 18
"""Fewest window cells the C kernel gives one thread (smaller hand-offs cost more than they gain)."""


@dataclass(frozen=True)
class _Window:
    """Per robot, what places its window's cells in the image (float32): the inputs of either geometry path."""

    homography: torch.Tensor
    """[B, 3, 3]: a cell's offset (dx, dy, 1) from the robot's cell -> homogeneous grid_sample coordinates."""
    row_offsets: torch.Tensor
    """[B, K]: dy of each window row from the robot's cell (m)."""
    col_offsets: torch.Tensor
    """[B, K]: dx of each window column."""
    to_centre_x: torch.Tensor
    """[B]: the robot's cell centre minus the robot's position (m)."""
    to_centre_y: torch.Tensor
    """[B]."""


_PROJECTION_INPUTS = tuple(field.name for field in fields(_Window))


@native.mirror("Projection")
class _Projection(ctypes.Structure):
    """Mirror of ``projection_kernel.c``'s ``Projection``."""

    _fields_ = [
        ("robots", ctypes.c_int64),
        ("cells", ctypes.c_int64),
        *((name, ctypes.POINTER(ctypes.c_float)) for name in _PROJECTION_INPUTS),
        *((name, ctypes.c_float) for name in ("min_depth", "range_sq", "rim_u", "rim_v")),
        ("grid", ctypes.POINTER(ctypes.c_float)),
        ("observed", ctypes.POINTER(ctypes.c_uint8)),
    ]


@native.mirror("SampleGrad")
class _SampleGrad(ctypes.Structure):
    """Mirror of ``projection_kernel.c``'s ``SampleGrad``."""

    _fields_ = [
        ("cells", ctypes.c_int64),
        ("height", ctypes.c_int64),
        ("width", ctypes.c_int64),
        ("grid", ctypes.POINTER(ctypes.c_float)),
        ("observed", ctypes.POINTER(ctypes.c_uint8)),
        ("grad_cells", ctypes.POINTER(ctypes.c_float)),
        ("grad_image", ctypes.POINTER(ctypes.c_float)),
    ]


def _sample_observed(confidence: torch.Tensor, grid: torch.Tensor, observed: torch.Tensor) -> torch.Tensor:
    """[B, K, K] confidence [B, H, W] (or [B, C, K, K] of [B, C, H, W]) sampled at ``grid`` [B, K, K, 2] where
    ``observed``, else 0."""
    # padding_mode="border" clamps the rim onto the edge pixels, which cover it.
    channels = confidence if confidence.dim() == 4 else confidence[:, None]
    sampled = grid_sample(channels, grid, mode="bilinear", padding_mode="border", align_corners=True)
    sampled = torch.where(observed[:, None], sampled, 0.0)
    return sampled if confidence.dim() == 4 else sampled[:, 0]


class _SampleObserved(torch.autograd.Function):
    """``_sample_observed`` whose backward scatters only the observed cells' gradients, in the C kernel
    (torch's grid_sample backward walks every cell of the window, most of which see nothing)."""

    @staticmethod
    def forward(
        ctx: Any,  # autograd's context object (torch types it Any): forward leaves backward's inputs on it
        confidence: torch.Tensor,
        grid: torch.Tensor,
        observed: torch.Tensor,
        kernel: CFuncPtr,
    ) -> torch.Tensor:
        ctx.save_for_backward(grid, observed)
        ctx.kernel, ctx.image_shape = kernel, confidence.shape
        return _sample_observed(confidence, grid, observed)

    @staticmethod
    def backward(ctx: Any, grad: torch.Tensor) -> tuple[torch.Tensor | None, ...]:
        grid, observed = ctx.saved_tensors
        image_shape: torch.Size = ctx.image_shape
        robots, height, width = image_shape[0], image_shape[-2], image_shape[-1]
        # A [B, C, H, W] image shares one grid per robot: the kernel runs once per channel.
        per_channel = grad[:, None] if grad.dim() == 3 else grad
        grad_image = torch.zeros((per_channel.shape[1], robots, height, width), dtype=torch.float32)
        f32 = ctypes.c_float
        for channel in range(per_channel.shape[1]):
            channel_grad = per_channel[:, channel].contiguous()
            call = _SampleGrad(
                cells=grid.shape[1],
                height=height,
                width=width,
                grid=native.pointer(grid, f32),
                observed=native.pointer(observed, ctypes.c_uint8),
                grad_cells=native.pointer(channel_grad, f32),
                grad_image=native.pointer(grad_image[channel], f32),
            )
            native.run_ranges(ctx.kernel, call, robots, robots * grid.shape[1] ** 2 // _MIN_CHUNK_CELLS)
        grad_image = grad_image[0] if grad.dim() == 3 else grad_image.transpose(0, 1)
        return grad_image, None, None, None


@dataclass(frozen=True)
class ViewGeometry:
    """Where one frame's pixels land on a K x K window of the allocentric map, per robot: what the projection
    works out from the pose alone (see :meth:`FloorProjector.view`)."""

    grid: torch.Tensor
    """[B, K, K, 2] float32: grid_sample coordinates of each window cell's centre in the image."""
    observed: torch.Tensor
    """[B, K, K] bool: the cell centre is in front of the camera, inside the image and within range."""
    row0: torch.Tensor
    """[B] int64: map row of the window's first row."""
    col0: torch.Tensor
    """[B] int64: map column of the window's first column."""


@dataclass(frozen=True)
class ProjectedFrame:
    """One projected frame per robot, on a K x K window of the allocentric map.

    Window cell ``[i, j]`` is map cell ``[row0 + i, col0 + j]``; parts of the window may lie outside the map.
    """

    confidence: torch.Tensor
    """[B, K, K] float: sampled floor confidence, 0 where not observed (differentiable wrt the image); [B, C, K, K]
    for a C-channel image, until :meth:`select` takes channels out."""
    observed: torch.Tensor
    """[B, K, K] bool: the cell centre is in front of the camera, inside the image and within range."""
    row0: torch.Tensor
    """[B] int64: map row of the window's first row."""
    col0: torch.Tensor
    """[B] int64: map column of the window's first column."""

    def detached(self) -> ProjectedFrame:
        """The same frame cut from the autograd graph."""
        return ProjectedFrame(self.confidence.detach(), self.observed, self.row0, self.col0)

    def select(self, channels: int | list[int]) -> ProjectedFrame:
        """The frame of one channel of a C-channel frame ([B, K, K]), or of several as B * len(channels) windows,
        robot-major ([B * n, K, K]: robot b's channels at rows b * n .. b * n + n - 1)."""
        if isinstance(channels, int):
            return ProjectedFrame(self.confidence[:, channels], self.observed, self.row0, self.col0)
        count, cells = len(channels), self.observed.shape[-1]
        observed = self.observed[:, None].expand(-1, count, -1, -1).reshape(-1, cells, cells)
        return ProjectedFrame(self.confidence[:, channels].flatten(0, 1), observed,
                              self.row0.repeat_interleave(count), self.col0.repeat_interleave(count))

    def inside(self, size: int) -> torch.Tensor:
        """[B, K, K] bool: the observed cells that lie in a map of ``size`` cells."""
        cells = torch.arange(self.confidence.shape[-1], device=self.confidence.device)
        rows_in = ((self.row0[:, None] + cells) >= 0) & ((self.row0[:, None] + cells) < size)
        cols_in = ((self.col0[:, None] + cells) >= 0) & ((self.col0[:, None] + cells) < size)
        return self.observed & rows_in[:, :, None] & cols_in[:, None, :]

    def evidence(self, size: int) -> torch.Tensor:
        """[B, K, K] what this frame adds to a map of ``size`` cells: confidence where observed and inside."""
        return self.confidence * self.inside(size)


def ground_to_camera_matrix(camera: CameraConfig) -> torch.Tensor:
    """[3, 3] float64 map from body-frame floor points (forward, left, 1) to optical-frame (x right, y down, z)."""
    pitch = math.radians(camera.pitch_deg)
    height = camera.mount_height_m
    # The floor point is `height` below the optical centre; pitching down turns the optical axis towards it.
    return torch.tensor(
        [
            [0.0, -1.0, 0.0],
            [-math.sin(pitch), 0.0, height * math.cos(pitch)],
            [math.cos(pitch), 0.0, height * math.sin(pitch)],
        ],
        dtype=torch.float64,
    )


def _normalised_intrinsics(camera: CameraConfig) -> torch.Tensor:
    """K followed by grid_sample's align_corners=True normalisation (pixel centres 0 and W-1 at -1 and +1)."""
    scale_u, scale_v = 2.0 / max(camera.width - 1, 1), 2.0 / max(camera.height - 1, 1)
    return torch.tensor(
        [
            [scale_u * camera.fx, 0.0, scale_u * camera.cx - 1.0],
            [0.0, scale_v * camera.fy, scale_v * camera.cy - 1.0],
            [0.0, 0.0, 1.0],
        ],
        dtype=torch.float64,
    )


class FloorProjector:
    """Projects floor confidence images into map-aligned windows around each robot.

    The window's cell offsets and the camera constants are computed once; each call costs a few element-wise
    operations and one ``grid_sample`` over B x K x K cells.
    """

    def __init__(
        self, camera: CameraConfig, map_cfg: MapConfig, fit_to_view: bool = True, use_kernel: bool = True
    ) -> None:
        """``fit_to_view=False`` keeps the window centred on the robot for any camera (the reference the
        fitted window is tested against); ``use_kernel=False`` computes the window's geometry with torch ops
        on the CPU too (the C kernel gives the same bits, faster)."""
        self.camera = camera
        self.map_cfg = map_cfg
        # Cells up to range + half a cell away can hold a centre within range, whatever the sub-cell pose.
        self.half_window = math.ceil(map_cfg.projection_range_m / map_cfg.cell_m + 0.5)
        self.window_cells = 2 * self.half_window + 1
        self._body_to_image = _normalised_intrinsics(camera) @ ground_to_camera_matrix(camera)
        # A pixel covers [centre - 0.5, centre + 0.5], so the outer half-pixel rim is still inside the image.
        self._rim_u = 1.0 + 1.0 / max(camera.width - 1, 1)
        self._rim_v = 1.0 + 1.0 / max(camera.height - 1, 1)
        # Half-angle of the horizontal view, rim included: lateral / forward of the outermost pixel edges.
        widest = max(camera.cx + 0.5, camera.width - 0.5 - camera.cx) / camera.fx
        self._half_fov = math.atan(widest)
        self._fitted = False
        if fit_to_view and camera.pitch_deg == 0.0 and self._half_fov < math.pi / 2:
            # The wedge's bounding box is at most max(R, 2 R sin(half fov)) on a side at any heading;
            # two cells of margin on each side absorb the rounding of the cell tests.
            side_m = map_cfg.projection_range_m * max(1.0, 2.0 * math.sin(self._half_fov))
            fitted = math.ceil(side_m / map_cfg.cell_m) + 5
            if fitted < self.window_cells:
                self.window_cells, self._fitted = fitted, True
        self._kernel = native.range_function("project_window", _Projection) if use_kernel else None
        self._sample_backward = native.range_function("sample_backward", _SampleGrad) if use_kernel else None

    def _window_start(self, yaw: torch.Tensor, to_centre_x: torch.Tensor, to_centre_y: torch.Tensor) -> torch.Tensor:
        """[B, 2] (row, col) offset in cells of the window's first cell from the robot's cell."""
        if not self._fitted:
            return torch.full((len(yaw), 2), -self.half_window, dtype=torch.int64, device=yaw.device)
        # The wedge's extreme points: the apex, the arc's two ends and the arc's crossings of the axes.
        radius, half_fov = self.map_cfg.projection_range_m, self._half_fov
        edges = torch.stack((yaw - half_fov, yaw + half_fov), dim=1)
        axes = torch.arange(4, dtype=yaw.dtype, device=yaw.device) * (math.pi / 2)
        off_axis = torch.remainder(axes[None, :] - yaw[:, None] + math.pi, 2 * math.pi) - math.pi
        on_arc = off_axis.abs() <= half_fov
        angles = torch.cat((edges, axes.expand(len(yaw), 4)), dim=1)
        keep = torch.cat((torch.ones_like(edges, dtype=torch.bool), on_arc), dim=1)
        points_x = torch.where(keep, radius * torch.cos(angles), 0.0)  # dropped points fall back to the apex
        points_y = torch.where(keep, radius * torch.sin(angles), 0.0)
        low_x, low_y = points_x.min(dim=1).values.clamp_max(0.0), points_y.min(dim=1).values.clamp_max(0.0)
        # Offsets k of cell centres (to_centre + k * cell) from the robot, two cells of margin.
        cell = self.map_cfg.cell_m
        first_col = torch.floor((low_x - to_centre_x) / cell).long() - 2
        first_row = torch.floor((low_y - to_centre_y) / cell).long() - 2
        return torch.stack((first_row, first_col), dim=1)

    def _geometry(self, window: _Window) -> tuple[torch.Tensor, torch.Tensor]:
        """grid_sample coordinates [B, K, K, 2] of the window's cell centres and whether each is observed."""
        row_offsets, col_offsets = window.row_offsets, window.col_offsets

        def on_window(coefficients: torch.Tensor) -> torch.Tensor:
            column_term = coefficients[:, 0, None] * col_offsets + coefficients[:, 2, None]
            return (coefficients[:, 1, None] * row_offsets)[:, :, None] + column_term[:, None, :]

        homography = window.homography
        depth = on_window(homography[:, 2])
        in_front = depth > _MIN_DEPTH_M
        depth = torch.where(in_front, depth, 1.0)
        grid = torch.empty((*depth.shape, 2), dtype=torch.float32, device=depth.device)
        grid_u, grid_v = grid[..., 0], grid[..., 1]
        torch.div(on_window(homography[:, 0]), depth, out=grid_u)
        torch.div(on_window(homography[:, 1]), depth, out=grid_v)
        cell_dx, cell_dy = window.to_centre_x[:, None] + col_offsets, window.to_centre_y[:, None] + row_offsets
        in_range = cell_dy.square()[:, :, None] + cell_dx.square()[:, None, :] <= self.map_cfg.projection_range_m**2
        in_image = (grid_u.abs() <= self._rim_u) & (grid_v.abs() <= self._rim_v)
        return grid, in_front & in_range & in_image

    def _geometry_native(self, window: _Window) -> tuple[torch.Tensor, torch.Tensor]:
        """``_geometry`` in one pass of the C kernel (``projection_kernel.c``), same bits."""
        assert self._kernel is not None  # called only where the kernel was built
        robots, cells = window.row_offsets.shape
        grid = torch.empty((robots, cells, cells, 2), dtype=torch.float32)
        observed = torch.empty((robots, cells, cells), dtype=torch.bool)
        inputs = {name: getattr(window, name).contiguous() for name in _PROJECTION_INPUTS}
        f32 = ctypes.c_float
        call = _Projection(
            robots=robots,
            cells=cells,
            **{name: native.pointer(tensor, f32) for name, tensor in inputs.items()},
            # The float32 values torch's comparisons convert these Python scalars to.
            min_depth=np.float32(_MIN_DEPTH_M),
            range_sq=np.float32(self.map_cfg.projection_range_m**2),
            rim_u=np.float32(self._rim_u),
            rim_v=np.float32(self._rim_v),
            grid=native.pointer(grid, f32),
            observed=native.pointer(observed, ctypes.c_uint8),
        )
        native.run_ranges(self._kernel, call, robots, robots * cells * cells // _MIN_CHUNK_CELLS)
        return grid, observed

    def project(self, confidence: torch.Tensor, pose: torch.Tensor) -> ProjectedFrame:
        """Project ``confidence`` [B, H, W] (floor probability in [0, 1]) seen from odom ``pose`` [B, 3].

        ``confidence`` [B, C, H, W] (e.g. every class's probability) projects all C channels on one geometry:
        the frame's ``confidence`` is then [B, C, K, K] (:meth:`ProjectedFrame.select` takes channels out)."""
        return self.sample(confidence, self.view(pose.to(confidence.device)))

    def view(self, pose: torch.Tensor) -> ViewGeometry:
        """Where the camera's pixels land on the map seen from odom ``pose`` [B, 3] (on its device): everything
        :meth:`project` works out before it looks at the image."""
        device = pose.device
        pose = pose.to(dtype=torch.float64)
        x, y, yaw = pose.unbind(dim=1)
        centre_row, centre_col = nearest_cell(x, y, self.map_cfg)
        centre_x, centre_y = cell_centre_xy(centre_row.double(), centre_col.double(), self.map_cfg)
        # Per robot, the homography from a window cell's offset (dx, dy, 1) from the window's centre cell to
        # homogeneous normalised image coordinates: odom offset -> body frame -> camera -> grid_sample units.
        cos_yaw, sin_yaw = torch.cos(yaw), torch.sin(yaw)
        to_centre_x, to_centre_y = centre_x - x, centre_y - y
        offset_to_body = torch.zeros((len(pose), 3, 3), dtype=torch.float64, device=device)
        offset_to_body[:, 0, 0], offset_to_body[:, 0, 1] = cos_yaw, sin_yaw
        offset_to_body[:, 1, 0], offset_to_body[:, 1, 1] = -sin_yaw, cos_yaw
        offset_to_body[:, 0, 2] = cos_yaw * to_centre_x + sin_yaw * to_centre_y
        offset_to_body[:, 1, 2] = cos_yaw * to_centre_y - sin_yaw * to_centre_x
        offset_to_body[:, 2, 2] = 1.0
        homography = (self._body_to_image.to(device) @ offset_to_body).float()

        # Every quantity is affine in (dx, dy): one broadcast sum of a column term and a row term per cell.
        # Offsets are whole cells from the robot's cell, as float32 products k * cell whatever the window.
        start = self._window_start(yaw, to_centre_x, to_centre_y)
        cells = torch.arange(self.window_cells, device=device)
        row_offsets = (start[:, 0, None] + cells).float() * self.map_cfg.cell_m
        col_offsets = (start[:, 1, None] + cells).float() * self.map_cfg.cell_m

        window = _Window(homography, row_offsets, col_offsets, to_centre_x.float(), to_centre_y.float())
        native_kernel = self._kernel is not None and device.type == "cpu"
        grid, observed = self._geometry_native(window) if native_kernel else self._geometry(window)
        return ViewGeometry(grid, observed, row0=centre_row + start[:, 0], col0=centre_col + start[:, 1])

    def sample(self, confidence: torch.Tensor, view: ViewGeometry) -> ProjectedFrame:
        """:meth:`project` of ``confidence`` from a pose whose :meth:`view` is ``view`` (on its device)."""
        if confidence.dim() not in (3, 4):
            raise ValueError(f"confidence must be [B, H, W] or [B, C, H, W], got shape {tuple(confidence.shape)}")
        height, width = confidence.shape[-2:]
        if (height, width) != (self.camera.height, self.camera.width):
            raise ValueError(f"confidence is {height}x{width}, camera is {self.camera.height}x{self.camera.width}")
        native_kernel = self._kernel is not None and confidence.device.type == "cpu"
        if native_kernel and confidence.requires_grad and confidence.dtype == torch.float32:
            sampled = _SampleObserved.apply(confidence, view.grid, view.observed, self._sample_backward)
        else:
            sampled = _sample_observed(confidence, view.grid, view.observed)
        return ProjectedFrame(confidence=sampled, observed=view.observed, row0=view.row0, col0=view.col0)
