"""Differentiable projection P(F_t) of the floor confidence image onto the bird-view grid.

The floor is assumed planar (z = 0 in the odom frame) and the camera sits ``mount_height_m`` above it at the
robot's centre, looking along the heading, pitched down by ``pitch_deg`` (docs/conventions.md). Rather than
pushing pixels to the ground (which leaves holes far away and piles up near the robot), every grid cell near
the robot is pulled from the image: its centre is projected into the image and the confidence is sampled
bilinearly there. Only the floor plane is ever projected, so objects above the floor never leave a footprint;
cells behind the camera, outside the image or beyond ``projection_range_m`` are *unobserved*, which is
reported as a separate mask rather than as zero evidence.

The cells form a square window aligned to the allocentric map (see :mod:`.grid`), so adding a frame into the
map is plain index arithmetic.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch.nn.functional import grid_sample

from semantic_exploration.config import CameraConfig, MapConfig
from semantic_exploration.mapping.grid import cell_centre_xy, nearest_cell

# A cell centre must be at least this far in front of the optical centre (m) to be projected; it only keeps
# the perspective division away from zero (the floor near the camera is out of view long before this).
_MIN_DEPTH_M = 1e-3


@dataclass(frozen=True)
class ProjectedFrame:
    """One projected frame per robot, on a K x K window of the allocentric map.

    Window cell ``[i, j]`` is map cell ``[row0 + i, col0 + j]``; parts of the window may lie outside the map.
    """

    confidence: torch.Tensor
    """[B, K, K] float: sampled floor confidence, 0 where not observed (differentiable wrt the image)."""
    observed: torch.Tensor
    """[B, K, K] bool: the cell centre is in front of the camera, inside the image and within range."""
    row0: torch.Tensor
    """[B] int64: map row of the window's first row."""
    col0: torch.Tensor
    """[B] int64: map column of the window's first column."""


def ground_to_camera(
    forward: torch.Tensor, left: torch.Tensor, camera: CameraConfig
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Camera optical-frame coordinates (x right, y down, z forward) of floor points given in the body frame."""
    pitch = math.radians(camera.pitch_deg)
    height = camera.mount_height_m
    # The floor point is `height` below the optical centre; pitching down turns the optical axis towards it.
    x_cam = -left
    y_cam = height * math.cos(pitch) - forward * math.sin(pitch)
    z_cam = forward * math.cos(pitch) + height * math.sin(pitch)
    return x_cam, y_cam, z_cam


class FloorProjector:
    """Projects floor confidence images into map-aligned windows around each robot.

    The window's cell offsets and the camera constants are computed once; each call costs a few element-wise
    operations and one ``grid_sample`` over B x K x K cells.
    """

    def __init__(self, camera: CameraConfig, map_cfg: MapConfig) -> None:
        self.camera = camera
        self.map_cfg = map_cfg
        # Cells up to range + half a cell away can hold a centre within range, whatever the sub-cell pose.
        self.half_window = math.ceil(map_cfg.projection_range_m / map_cfg.cell_m + 0.5)
        self.window_cells = 2 * self.half_window + 1
        self._offsets_m = torch.arange(-self.half_window, self.half_window + 1, dtype=torch.float32) * map_cfg.cell_m

    def project(self, confidence: torch.Tensor, pose: torch.Tensor) -> ProjectedFrame:
        """Project ``confidence`` [B, H, W] (floor probability in [0, 1]) seen from odom ``pose`` [B, 3]."""
        _, height, width = confidence.shape
        if (height, width) != (self.camera.height, self.camera.width):
            raise ValueError(f"confidence is {height}x{width}, camera is {self.camera.height}x{self.camera.width}")
        dtype, device = confidence.dtype, confidence.device
        pose = pose.to(device=device, dtype=torch.float64)
        x, y, yaw = pose.unbind(dim=1)
        centre_row, centre_col = nearest_cell(x, y, self.map_cfg)
        # Offsets from the robot to the window's cell centres: the sub-cell part is per robot, the rest shared.
        centre_x, centre_y = cell_centre_xy(centre_row.double(), centre_col.double(), self.map_cfg)
        # float64 for the per-robot scalars (poses may be far from the origin), float32 for the window.
        offsets = self._offsets_m.to(device)
        dx = (centre_x - x).float()[:, None, None] + offsets[None, None, :]
        dy = (centre_y - y).float()[:, None, None] + offsets[None, :, None]
        cos_yaw, sin_yaw = torch.cos(yaw).float()[:, None, None], torch.sin(yaw).float()[:, None, None]
        forward = cos_yaw * dx + sin_yaw * dy
        left = cos_yaw * dy - sin_yaw * dx

        x_cam, y_cam, z_cam = ground_to_camera(forward, left, self.camera)
        in_front = z_cam > _MIN_DEPTH_M
        z_safe = torch.where(in_front, z_cam, torch.ones_like(z_cam))
        u = self.camera.fx * x_cam / z_safe + self.camera.cx
        v = self.camera.fy * y_cam / z_safe + self.camera.cy
        in_range = dx.square() + dy.square() <= self.map_cfg.projection_range_m**2
        # A pixel covers [centre - 0.5, centre + 0.5], so the outer half-pixel rim is still inside the image.
        in_image = (u >= -0.5) & (u <= width - 0.5) & (v >= -0.5) & (v <= height - 0.5)
        observed = in_front & in_range & in_image

        # align_corners=True puts pixel centres at -1 and +1; the rim samples the edge pixel (clamped).
        grid_u = 2.0 * u.clamp(0.0, width - 1) / max(width - 1, 1) - 1.0
        grid_v = 2.0 * v.clamp(0.0, height - 1) / max(height - 1, 1) - 1.0
        grid = torch.stack((grid_u, grid_v), dim=-1).to(dtype)
        sampled = grid_sample(confidence[:, None], grid, mode="bilinear", padding_mode="border", align_corners=True)[
            :, 0
        ]
        return ProjectedFrame(
            confidence=torch.where(observed, sampled, torch.zeros_like(sampled)),
            observed=observed,
            row0=centre_row - self.half_window,
            col0=centre_col - self.half_window,
        )
