"""Batched voxel-space renderer of level cameras in grid buildings (torch, CPU or CUDA).

Each image column is one vertical plane through the camera; its ray is marched exactly through the
grid's cells. The cells are visited as two sorted event sequences, the crossings of vertical grid
lines and of horizontal grid lines (each cell except the start cell is entered by exactly one
crossing), so no sort or per-step Python loop is needed: a window of crossings is computed in closed
form for all rays at once. For every cell the image row where its top becomes visible is computed
(near edge for cells at least as tall as the camera, far edge for lower ones); a running minimum of
these rows along the ray, searched with ``searchsorted``, gives every pixel row its first hit in each
sequence, and the nearer of the two wins. Floor cells take part as cells of height 0, so floor pixels
come out of the same search; rows no cell covers see the ceiling. Rays stop at the first full-height
cell (nothing behind a wall that reaches the ceiling is visible), at max depth, or once the column's
top row is covered. Texture, labels and shading are computed once per pixel after the hits are known.

Only level cameras (``pitch_deg == 0``) are rendered; a pitched camera is refused at construction.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch

from ..config import CameraConfig
from .appearance import NUM_MIP_LEVELS, TEXEL_M, TEXTURE_SIZE, texture_atlas
from .building import INSET_BANDS_M, Building
from .classes import NUM_FINE_CLASSES, FineClass

SURFACE_TOP = 0
"""Pixel sees a horizontal upward surface: the floor or the top of an object."""
SURFACE_X_FACE = 1
"""Pixel sees a vertical face whose normal points along world x."""
SURFACE_Y_FACE = 2
"""Pixel sees a vertical face whose normal points along world y."""
SURFACE_CEILING = 3
"""Pixel sees the ceiling (or nothing within max depth above the horizon)."""

_WINDOW_M = 1.5
"""Ray length processed per marching step for all active rays at once."""
_PADDING_HEIGHT_M = 1000.0
"""Height of the solid cells that pad smaller buildings to the common grid size."""
_SURFACE_BRIGHTNESS = (1.0, 0.82, 0.68, 0.9)
"""Face-orientation shading per SURFACE_* code (light mostly from above, slightly from +x)."""
_NO_HIT = torch.iinfo(torch.int64).max
# A hit key packs (entry depth, face family, flat cell) so that the smallest key is the nearest hit.
_KEY_DEPTH_UNIT_M = 1e-5
_KEY_DEPTH_SHIFT = 29
_KEY_FACE_SHIFT = 28
_KEY_CELL_MASK = (1 << _KEY_FACE_SHIFT) - 1
_NOISE_WINDOWS = 256
_NOISE_STRIDE = 4099


@dataclass
class RenderOutput:
    """One batch of rendered views, images row-major [B, H, W]."""

    rgb: torch.Tensor
    """uint8 [B, H, W, 3]."""
    labels: torch.Tensor
    """uint8 [B, H, W]: FineClass ids."""
    depth: torch.Tensor
    """float32 [B, H, W]: z-depth (m); max_depth where nothing is seen within it."""
    material: torch.Tensor
    """uint8 [B, H, W]: appearance material of the seen surface."""
    surface: torch.Tensor
    """uint8 [B, H, W]: SURFACE_* code of the seen surface (orientation used for shading)."""


class Renderer:
    """Renders RGB, fine labels and depth of robots in any of ``buildings``, batched."""

    def __init__(
        self,
        buildings: list[Building],
        camera: CameraConfig,
        device: str | torch.device = "cpu",
        compile_kernels: bool = False,
    ) -> None:
        """``compile_kernels`` fuses the per-cell and per-pixel stages with ``torch.compile`` (about half a
        minute of compilation on first use, then roughly 1.5x faster on CPU)."""
        if camera.pitch_deg != 0.0:
            raise ValueError("the renderer draws level cameras only (pitch_deg == 0)")
        if not buildings:
            raise ValueError("the renderer needs at least one building")
        self.camera = camera
        self.device = torch.device(device)
        self.cell_m = buildings[0].cell_m
        if any(b.cell_m != self.cell_m for b in buildings):
            raise ValueError("all buildings of one renderer must share the cell size")
        self.rows = max(b.shape[0] for b in buildings)
        self.cols = max(b.shape[1] for b in buildings)
        if len(buildings) * self.rows * self.cols > _KEY_CELL_MASK:
            raise ValueError("too many or too large buildings for one renderer")
        self._pack(buildings)
        if compile_kernels:
            self._events = torch.compile(self._events, dynamic=True)
            self._shade = torch.compile(self._shade, dynamic=True)
        atlas, offsets = texture_atlas()
        self.atlas = torch.from_numpy(atlas).to(self.device)
        self.mip_offsets = torch.from_numpy(offsets.reshape(-1).astype(np.int32)).to(self.device)
        self.surface_brightness = torch.tensor(_SURFACE_BRIGHTNESS, dtype=torch.float32, device=self.device)
        lo = np.zeros(NUM_FINE_CLASSES, np.float32)
        hi = np.zeros(NUM_FINE_CLASSES, np.float32)
        for fine, (band_lo, band_hi) in INSET_BANDS_M.items():
            lo[fine], hi[fine] = band_lo, band_hi
        self.inset_lo = torch.from_numpy(lo).to(self.device)
        self.inset_hi = torch.from_numpy(hi).to(self.device)
        f = camera.fx
        u = torch.arange(camera.width, dtype=torch.float32, device=self.device)
        self.column_slope = (u - camera.cx) / f
        v = torch.arange(camera.height, dtype=torch.float32, device=self.device)
        self.row_slope = (v - camera.cy) / f
        # Rows at or below the horizon that see no cell look at the floor; the horizon row's slope is
        # nudged positive so its depth comes out as max depth.
        self.inv_row_slope = 1.0 / torch.where(self.row_slope.abs() < 1e-9, 1e-9, self.row_slope)
        self.neg_rows = -v
        frame = camera.width * camera.height * 3
        noise_rng = np.random.default_rng(7)
        bank = noise_rng.normal(0.0, camera.pixel_noise_std, frame + (_NOISE_WINDOWS - 1) * _NOISE_STRIDE)
        self.noise_bank = torch.from_numpy(np.clip(np.round(bank), -127, 127).astype(np.int8)).to(self.device)

    def _pack(self, buildings: list[Building]) -> None:
        """All buildings in one padded stack, flattened so one index reaches any cell of any building."""
        count = len(buildings)
        height = np.full((count, self.rows, self.cols), _PADDING_HEIGHT_M, np.float32)
        fine = np.full((count, self.rows, self.cols), FineClass.WALL, np.uint8)
        material = np.zeros((count, self.rows, self.cols), np.uint8)
        inset_class = np.zeros((count, self.rows, self.cols), np.uint8)
        inset_material = np.zeros((count, self.rows, self.cols), np.uint8)
        for i, b in enumerate(buildings):
            r, c = b.shape
            height[i, :r, :c] = b.height_m
            fine[i, :r, :c] = b.fine_class
            material[i, :r, :c] = b.material
            inset_class[i, :r, :c] = b.inset_class
            inset_material[i, :r, :c] = b.inset_material
        # Appearance attributes of a cell packed in one int32 (material | inset class << 8 | inset
        # material << 16 | fine class << 24), so the per-pixel stage needs one gather for all of them.
        attributes = (
            material.astype(np.int32)
            | (inset_class.astype(np.int32) << 8)
            | (inset_material.astype(np.int32) << 16)
            | (fine.astype(np.int32) << 24)
        )
        dev = self.device
        self.height = torch.from_numpy(height.reshape(-1)).to(dev)
        self.attributes = torch.from_numpy(attributes.reshape(-1)).to(dev)
        self.ceiling = torch.tensor([b.ceiling_m for b in buildings], dtype=torch.float32, device=dev)
        self.ceiling_material = torch.tensor([b.ceiling_material for b in buildings], dtype=torch.int64, device=dev)
        # Mild lighting variation: per building a gain and a slow brightness wave over the floor plan,
        # stored per cell so shading a pixel costs one gather.
        light = np.ones((count, self.rows, self.cols), np.float32)
        y, x = (np.mgrid[0 : self.rows, 0 : self.cols] + 0.5) * self.cell_m
        for i, b in enumerate(buildings):
            gain, phase_x, phase_y = np.random.default_rng(b.seed).uniform([0.85, 0, 0], [1.1, 2 * np.pi, 2 * np.pi])
            light[i] = gain * (1.0 + 0.08 * np.sin(0.45 * x + phase_x) * np.sin(0.37 * y + phase_y))
        self.light = torch.from_numpy(light.reshape(-1)).to(dev)

    @torch.no_grad()
    def render(
        self, building_index: torch.Tensor, poses: torch.Tensor, generator: torch.Generator | None = None
    ) -> RenderOutput:
        """Views of robots at ``poses`` [B, 3] (world x, y, yaw) in buildings ``building_index`` [B].

        ``generator`` draws the sensor noise and exposure jitter; None renders noise-free images.
        """
        cam = self.camera
        dev = self.device
        bidx = building_index.to(dev, torch.int64)
        poses = poses.to(dev, torch.float32)
        batch, width, height = poses.shape[0], cam.width, cam.height
        yaw = poses[:, 2:3]
        cos_yaw, sin_yaw = torch.cos(yaw), torch.sin(yaw)
        slope = self.column_slope[None, :]
        # Ray of column u at z-depth s: pose + s * (forward + slope_u * right), right = (sin, -cos).
        dir_x = (cos_yaw + slope * sin_yaw).reshape(-1)
        dir_y = (sin_yaw - slope * cos_yaw).reshape(-1)
        ray_building = bidx.repeat_interleave(width)
        px = poses[:, 0].repeat_interleave(width)
        py = poses[:, 1].repeat_interleave(width)
        hit_s, hit_cell, hit_face, found = self._march(ray_building, px, py, dir_x, dir_y)
        num_rays = batch * width
        exposure = torch.ones(num_rays, device=dev)
        if generator is not None:
            frame_gain = torch.empty(batch, device=dev).uniform_(0.9, 1.1, generator=generator)
            exposure = frame_gain.repeat_interleave(width)
        start_cell = ray_building * (self.rows * self.cols) + (
            torch.floor(py / self.cell_m) * self.cols + torch.floor(px / self.cell_m)
        ).long()
        # Per-ray constants as [B, 1, W] so they broadcast over the image rows.
        rays = torch.stack([px, py, dir_x, dir_y, self.ceiling[ray_building], exposure]).view(6, batch, 1, width)
        ray_materials = torch.stack([self.ceiling_material[ray_building], (self.attributes[start_cell] & 0xFF).long()])
        ray_materials = ray_materials.view(2, batch, 1, width)
        rgb = torch.empty((batch, height, width, 3), dtype=torch.uint8, device=dev)
        labels = torch.empty((batch, height, width), dtype=torch.uint8, device=dev)
        depth = torch.empty((batch, height, width), dtype=torch.float32, device=dev)
        material = torch.empty_like(labels)
        surface = torch.empty_like(labels)
        noise = None
        if generator is not None:
            # Sensor noise: per frame a window of one fixed bank of Gaussian noise, picked by the
            # generator; far cheaper than fresh normals per pixel and still deterministic by seed.
            window = torch.randint(0, _NOISE_WINDOWS, (batch,), device=dev, generator=generator)
            noise = self.noise_bank.unfold(0, width * height * 3, _NOISE_STRIDE)[window].view(batch, height, width, 3)
        # Shade a few frames at a time: bounded temporaries, same result.
        step = max(1, (1 << 21) // (height * width))
        for lo in range(0, batch, step):
            sl = slice(lo, min(lo + step, batch))
            hits = (hit_s[sl], hit_cell[sl], hit_face[sl], found[sl])
            colour, labels[sl], depth[sl], material[sl], surface[sl] = self._shade(
                rays[:, sl], ray_materials[:, sl], *hits
            )
            if noise is not None:
                colour += noise[sl]
            rgb[sl] = colour.clamp_(0.0, 255.0)
        return RenderOutput(rgb, labels, depth, material, surface)

    def _march(
        self, ray_building: torch.Tensor, px: torch.Tensor, py: torch.Tensor, dir_x: torch.Tensor, dir_y: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """Per pixel [B, H, W]: entry z-depth of the hit cell, its flat index, x-face flag, found."""
        c = self.cell_m
        cam = self.camera
        rows_plus = cam.height + 1
        num_rays = px.shape[0]
        dev = self.device
        abs_x = dir_x.abs().clamp_min(1e-6)
        abs_y = dir_y.abs().clamp_min(1e-6)
        step_x, step_y = c / abs_x, c / abs_y
        cell_x, cell_y = torch.floor(px / c), torch.floor(py / c)
        # z-depth of the first crossing of a vertical (x) and a horizontal (y) grid line.
        first_x = torch.where(dir_x > 0, (cell_x + 1) * c - px, px - cell_x * c) / abs_x
        first_y = torch.where(dir_y > 0, (cell_y + 1) * c - py, py - cell_y * c) / abs_y
        sign_x, sign_y = torch.where(dir_x > 0, 1.0, -1.0), torch.where(dir_y > 0, 1.0, -1.0)
        ceiling = self.ceiling[ray_building]
        families = (
            torch.stack([first_x, step_x, cell_x, sign_x, py, dir_y, first_y, step_y, ceiling], 1),
            torch.stack([first_y, step_y, cell_y, sign_y, px, dir_x, first_x, step_x, ceiling], 1),
        )
        # Integer offsets of each ray's building in the packed cells and of its column in ``best``,
        # which is laid out [B, H + 1, W] so that the per-pixel stage works in image layout.
        ray_base = ray_building * (self.rows * self.cols)
        ray_index = torch.arange(num_rays, device=dev)
        width = cam.width
        ray_slot = (ray_index // width) * (rows_plus * width) + ray_index % width
        offsets_long = torch.stack([ray_base, ray_slot], 1)
        # Crossing counters; -1 on the x family stands for the start cell (entered at depth 0).
        counters = [torch.full((num_rays,), -1.0, device=dev), torch.zeros(num_rays, device=dev)]
        # Per ray and image row (plus one overflow column): the smallest hit key of any covering cell.
        best = torch.full((num_rays * rows_plus,), _NO_HIT, dtype=torch.int64, device=dev)
        top_row_min = torch.full((num_rays,), math.inf, device=dev)
        active = torch.arange(num_rays, device=dev)
        params = (*families, offsets_long)
        start = 0.0
        while active.numel() > 0 and start < cam.max_depth_m:
            end = min(start + _WINDOW_M, cam.max_depth_m)
            done = torch.zeros(active.numel(), dtype=torch.bool, device=dev)
            for axis in (0, 1):
                family = params[axis]
                begin = counters[axis]
                stop = torch.ceil((end - family[:, 0]) / family[:, 1]).clamp_min(0.0)
                count = int((stop - begin).max().item())
                if count > 0:
                    offsets = torch.arange(count, device=dev, dtype=torch.float32)
                    slot, key, full, top_min = self._events(family, params[2], begin, stop, offsets, axis)
                    best.scatter_reduce_(0, slot.reshape(-1), key.reshape(-1), "amin")
                    top_row_min = torch.minimum(top_row_min, top_min)
                    done |= full
                counters[axis] = torch.maximum(stop, begin)
            done |= top_row_min <= 0.0
            if bool(done.any()):
                keep = ~done
                active, top_row_min = active[keep], top_row_min[keep]
                counters = [counter[keep] for counter in counters]
                params = tuple(p[keep] for p in params)
            start = end
        # A row is covered by the first cell whose visible top is at or above it: min over rows below.
        key = best.view(-1, rows_plus, width)[:, : cam.height]
        # Row by row over contiguous [B, W] planes: much faster than a strided cummin along dim 1.
        for row in range(1, cam.height):
            torch.minimum(key[:, row], key[:, row - 1], out=key[:, row])
        found = key != _NO_HIT
        hit_s = (key >> _KEY_DEPTH_SHIFT).float() * _KEY_DEPTH_UNIT_M
        hit_x_face = ((key >> _KEY_FACE_SHIFT) & 1).bool()
        hit_cell = torch.where(found, key & _KEY_CELL_MASK, 0)
        return hit_s, hit_cell, hit_x_face, found

    def _events(
        self,
        family: torch.Tensor,
        offsets_long: torch.Tensor,
        begin: torch.Tensor,
        stop: torch.Tensor,
        offsets: torch.Tensor,
        axis: int,
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """The cells entered by crossings ``begin + offsets`` of one grid-line family, for active rays.

        Returns per crossing the (ray, image row) slot where the cell's visible top starts and the cell's
        hit key (entry depth, face family, flat cell index), and per ray whether a full-height cell was
        entered (the ray can stop there) and the highest visible top row.
        """
        cam = self.camera
        c = self.cell_m
        first, step, own_cell, own_sign, across_pos, across_dir, across_first, across_step, ceiling = (
            family[:, i : i + 1] for i in range(9)
        )
        base, ray_row = offsets_long[:, 0:1], offsets_long[:, 1:2]
        index = begin[:, None] + offsets[None, :]
        valid = index < stop[:, None]
        raw = first + index * step
        entry = raw.clamp_min(0.0)
        # Exit: the next crossing of either family; the cell is read at the middle of the segment.
        across_next = across_first + (torch.floor((entry - across_first) / across_step) + 1.0) * across_step
        exit_ = torch.minimum(raw + step, across_next)
        across_cell = torch.floor((across_pos + 0.5 * (entry + exit_) * across_dir) * (1.0 / c))
        own = own_cell + own_sign * (index + 1.0)
        row, col = (across_cell, own) if axis == 0 else (own, across_cell)
        cell = base + (row.clamp(0, self.rows - 1) * self.cols + col.clamp(0, self.cols - 1)).long()
        top = self.height.index_select(0, cell.view(-1)).view(cell.shape)
        above_camera = top - cam.mount_height_m
        # Cells at least as tall as the camera show their near top edge, lower ones their far top edge.
        edge_depth = torch.where(above_camera >= 0, entry, exit_).clamp_min(1e-6)
        top_row = torch.where(valid, cam.cy - cam.fx * above_camera / edge_depth, math.inf)
        level = torch.ceil(top_row).clamp(0, cam.height)
        slot = ray_row + level.long() * cam.width
        key = ((entry * (1.0 / _KEY_DEPTH_UNIT_M)).round().long() << _KEY_DEPTH_SHIFT) | cell
        if axis == 0:
            key = key | (1 << _KEY_FACE_SHIFT)
        full = ((top >= ceiling) & valid).any(dim=1)
        return slot, key, full, top_row.min(dim=1).values

    def _shade(
        self,
        rays: torch.Tensor,
        ray_materials: torch.Tensor,
        hit_s: torch.Tensor,
        hit_cell: torch.Tensor,
        hit_x_face: torch.Tensor,
        found: torch.Tensor,
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """Noise-free colour (float [B, H, W, 3]), labels, depth, material and surface per pixel.

        ``rays`` [6, B, 1, W] holds (x, y, direction x, direction y, ceiling height, exposure) per ray
        and ``ray_materials`` [2, B, 1, W] the ceiling material and the floor material under the camera.
        """
        cam = self.camera
        hc = cam.mount_height_m
        px, py, dir_x, dir_y, ceiling, exposure = rays
        slope, inv_slope = self.row_slope[None, :, None], self.inv_row_slope[None, :, None]
        flat_cell = hit_cell.view(-1)
        top = self.height.index_select(0, flat_cell).view(hit_cell.shape)
        attributes = self.attributes.index_select(0, flat_cell).view(hit_cell.shape)
        face = found & (hc - hit_s * slope <= top)
        sees_ceiling = ~found & (slope < 0)
        # Height of the horizontal surface a non-face pixel sees: a top, the ceiling or the far floor.
        plane = torch.where(found, top, torch.where(slope < 0, ceiling, 0.0))
        depth = torch.where(face, hit_s, (hc - plane) * inv_slope).clamp_max(cam.max_depth_m)
        hit_z = hc - depth * slope
        inset = (attributes >> 8) & 0xFF
        band_lo = self.inset_lo.index_select(0, inset.view(-1)).view(inset.shape)
        band_hi = self.inset_hi.index_select(0, inset.view(-1)).view(inset.shape)
        in_band = face & (hit_z >= band_lo) & (hit_z < band_hi)
        labels = torch.where(in_band, inset, attributes >> 24)
        labels = torch.where(found, labels, torch.where(sees_ceiling, int(FineClass.CEILING), int(FineClass.FLOOR)))
        material = torch.where(in_band, (attributes >> 16) & 0xFF, attributes & 0xFF)
        material = torch.where(found, material, torch.where(sees_ceiling, ray_materials[0], ray_materials[1]))
        surface = torch.where(face, torch.where(hit_x_face, SURFACE_X_FACE, SURFACE_Y_FACE), SURFACE_TOP)
        surface = torch.where(sees_ceiling, SURFACE_CEILING, surface)
        hit_x = px + depth * dir_x
        hit_y = py + depth * dir_y
        # Texture coordinates: (x, y) on horizontal surfaces, (along-face, height) on vertical faces.
        tex_u = torch.where(face & hit_x_face, hit_y, hit_x)
        tex_v = torch.where(face, hit_z, hit_y)
        # Mip level from the pixel footprint; horizontal surfaces are seen at a grazing angle.
        grazing = torch.where(face, 1.0, depth / (hc - hit_z).abs().clamp_min(0.05))
        level = torch.log2(depth * grazing * (1.0 / (cam.fx * TEXEL_M))).floor_().clamp_(0, NUM_MIP_LEVELS - 1)
        scale = torch.exp2(-level) * (1.0 / TEXEL_M)
        level = level.int()
        mask = (TEXTURE_SIZE >> level) - 1
        texel_u = (tex_u * scale).floor_().int() & mask
        texel_v = (tex_v * scale).floor_().int() & mask
        texel = self.mip_offsets[material * NUM_MIP_LEVELS + level] + texel_v * (mask + 1) + texel_u
        albedo = self.atlas.index_select(0, texel.view(-1)).view(*texel.shape, 3)
        face_light = self.surface_brightness.index_select(0, surface.view(-1)).view(surface.shape)
        cell_light = self.light.index_select(0, flat_cell).view(hit_cell.shape)
        brightness = face_light * cell_light * exposure / (1.0 + 0.035 * depth)
        colour = albedo * brightness[..., None]
        return colour, labels.to(torch.uint8), depth, material.to(torch.uint8), surface.to(torch.uint8)
