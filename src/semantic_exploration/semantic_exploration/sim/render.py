"""Batched renderer of cameras in grid buildings (torch, CPU or CUDA): voxel-space columns for a level
camera, rays marched per pixel for a pitched one.

Level camera (``pitch_deg == 0``): each image column is one vertical plane through the camera; its ray
is marched exactly through the grid's cells. The cells are visited as two sorted event sequences, the
crossings of vertical grid lines and of horizontal grid lines (each cell except the start cell is entered
by exactly one crossing), so no sort or per-step Python loop is needed: a window of crossings is computed
in closed form for all rays at once. For every cell the image row where its top becomes visible is
computed (near edge for cells at least as tall as the camera, far edge for lower ones); a running minimum
of these rows along the ray, searched with ``searchsorted``, gives every pixel row its first hit in each
sequence, and the nearer of the two wins. Floor cells take part as cells of height 0, so floor pixels
come out of the same search; rows no cell covers see the ceiling. Rays stop at the first full-height
cell (nothing behind a wall that reaches the ceiling is visible), at max depth, or once the column's
top row is covered. Texture, labels and shading are computed once per pixel after the hits are known.

Pitched camera: the pixels of a column no longer share a vertical plane, so every pixel's ray is marched on its
own through the same closed-form crossing sequences, in 2D on the floor plan, the ray's height falling
linearly with its z-depth. A crossing's cell is hit where the ray is at or below the cell's top anywhere in
the cell (at entry: its vertical face; further in: its top); the hit of the smallest entry depth is the
first one. Rays that rise leave through the ceiling plane; the floor is the top of the floor cells. The
pixels' hit keys are shaded by the same code as the level path's (the per-row tables generalise: a row's
slope becomes its ray's descent per metre of z-depth), so both paths agree exactly at pitch 0. It is 10-30
times slower than the level path.

Backends: on the CPU the level path runs as one fused C kernel (``level_kernel.c``, built and loaded by
``native``) that repeats the torch operations below in the same float32 order, so both backends render
identical images; the torch operations serve CUDA, pitched cameras and machines without a C compiler.
"""

from __future__ import annotations

import ctypes
import math
from _ctypes import CFuncPtr
from dataclasses import dataclass

import numpy as np
import torch
from numpy.typing import ArrayLike

from .. import native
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
_CUMMIN_MAX_COLUMNS = 512
"""Up to this many image columns (batch x width) one cummin over the rows beats a loop of row minima."""
_PIXEL_WINDOW_M = 0.25
"""z-depth processed per marching step of the per-pixel path (many more rays, so a shorter window)."""
_PIXEL_CHUNK = 1 << 18
"""Rays marched together by the per-pixel path (bounded temporaries)."""
_TOP_SLACK_M = 2e-6
"""Height tolerance of the per-pixel hit test (float32 rounding of the ray's height is about 1e-7 m)."""
_NO_HIT = (1 << 63) - 1
"""Key of a crossing whose cell the ray passes over (larger than any hit or sentinel key)."""
_PADDING_HEIGHT_M = 1000.0
"""Height of the solid cells that pad smaller buildings to the common grid size."""
_SURFACE_BRIGHTNESS = (1.0, 0.82, 0.68, 0.9)
"""Face-orientation shading per SURFACE_* code (light mostly from above, slightly from +x)."""
# A hit key packs (entry depth, flat cell, face family) so that the smallest key is the nearest hit.
# The high 32-bit word holds the entry depth in _KEY_DEPTH_UNIT_M (below _KEY_SENTINEL), the low word
# the hit id ``cell << 1 | x-face``. Rows no cell covers keep a sentinel key: the sentinel bit makes
# it larger than any real hit, its decoded depth is 0 and its cell is a virtual ceiling or far-floor
# cell of the building, so every pixel decodes the same way.
_KEY_DEPTH_UNIT_M = 1e-5
_KEY_DEPTH_SHIFT = 32
_KEY_SENTINEL = 1 << 24
_KEY_DEPTH_MASK = _KEY_SENTINEL - 1
_NOISE_WINDOWS = 256
_NOISE_STRIDE = 4099
_TEXTURE_MASK = TEXTURE_SIZE - 1
_MIP_ROWS = sum(TEXTURE_SIZE >> level for level in range(NUM_MIP_LEVELS))
"""Texel rows of one material in the renderer's atlas: all mip levels stacked, row stride TEXTURE_SIZE."""
_FLOAT_EXPONENT_SHIFT = 23
_FLOAT_EXPONENT_BIAS = 127
_DEPTH_FALLOFF_PER_M = 0.035
"""Brightness falls as 1 / (1 + falloff * depth)."""
BACKENDS = ("auto", "native", "torch")
"""Renderer backends: the fused C kernel (``native``, level cameras on the CPU), torch ops (``torch``, any
device and camera) or the kernel where it applies and builds (``auto``)."""


_f32, _f64, _i32, _i64 = ctypes.c_float, ctypes.c_double, ctypes.c_int32, ctypes.c_int64
_pf32, _pi32, _pi64, _pu8 = (ctypes.POINTER(t) for t in (_f32, _i32, _i64, ctypes.c_uint8))


@native.mirror("Scene")
class Scene(ctypes.Structure):
    """Mirror of the kernel's ``Scene``: camera, grid and the renderer's lookup tables."""

    _fields_ = [
        *((name, _i32) for name in ("width", "height", "rows", "cols", "texture_bits", "mip_levels")),
        *(
            (name, _f32)
            for name in (
                "fx", "cy", "mount_height", "max_depth", "inv_cell", "key_scale", "key_unit", "texel_scale",
                "face_footprint", "depth_falloff",
            )
        ),
        ("window", _f64),
        ("max_depth_loop", _f64),
        ("key_depth_mask", _i64),
        ("key_depth_shift", _i64),
        ("cell_height", _pf32),
        ("cell_plane", _pf32),
        ("cell_light", _pf32),
        ("hid_state", _pi32),
        ("band_lo", _pf32),
        ("band_hi", _pf32),
        ("state_brightness", _pf32),
        ("state_label", _pu8),
        ("state_material", _pu8),
        ("state_surface", _pu8),
        ("state_mip", _pi32),
        ("mip_offsets", _pi32),
        ("atlas", _pi32),
        ("inv_row_slope", _pf32),
        ("neg_row_slope", _pf32),
        ("top_footprint", _pf32),
        ("sentinel_row", _pi64),
    ]  # fmt: skip


@native.mirror("Batch")
class Batch(ctypes.Structure):
    """Mirror of the kernel's ``Batch``: one render call's rays and output images."""

    _fields_ = [
        ("rays", _i64),
        ("family_x", _pf32),
        ("family_y", _pf32),
        ("ray_base", _pi64),
        ("ray_sentinel", _pi64),
        ("px", _pf32),
        ("py", _pf32),
        ("dir_x", _pf32),
        ("dir_y", _pf32),
        ("exposure", _pf32),
        ("noise", _pf32),
        ("noise_start", _pi64),
        ("rgb", _pu8),
        ("labels", _pu8),
        ("material", _pu8),
        ("surface", _pu8),
        ("depth", _pf32),
    ]


@native.mirror("RenderCall")
class RenderCall(ctypes.Structure):
    """Mirror of the kernel's ``RenderCall``: the scene and the batch of one call."""

    _fields_ = [("scene", ctypes.POINTER(Scene)), ("batch", ctypes.POINTER(Batch))]


_MIN_CHUNK_PIXELS = 1 << 13
"""Fewest pixels per thread the kernel is given: below this a hand-off to another thread costs more than it
gains. Measured on the 2-core VM with the kernel on torch's OpenMP threads (medians of 60 renders, ms on one
thread -> two): one 128x128 frame 0.75 -> 0.62-0.80, one 257x257 frame 1.24 -> 0.92, 8 frames of 64x64
1.19 -> 0.86, 32 frames of 64x64 (a lite training step) 3.07 -> 1.96-2.00."""


@dataclass
class RenderOutput:
    """One batch of rendered views, images row-major [B, H, W]."""

    rgb: torch.Tensor
    """uint8 [B, H, W, 3]."""
    labels: torch.Tensor
    """uint8 [B, H, W]: FineClass ids."""
    depth: torch.Tensor
    """float32 [B, H, W]: z-depth (m); max_depth where nothing is seen within it."""
    material: torch.Tensor | None
    """uint8 [B, H, W]: appearance material of the seen surface (None unless ``Renderer(appearance_maps=True)``)."""
    surface: torch.Tensor | None
    """uint8 [B, H, W]: SURFACE_* code of the seen surface, the orientation used for shading (None unless
    ``Renderer(appearance_maps=True)``)."""


def _padded_atlas() -> tuple[np.ndarray, np.ndarray]:
    """The texture atlas as packed RGBA int32 texels [M * _MIP_ROWS * S] with every mip level stored at
    row stride S (texel (u, v) of level l at ``offsets[m, l] + v * S + u``), and offsets [M * L] int32."""
    atlas, offsets = texture_atlas()
    materials = offsets.shape[0]
    padded = np.zeros((materials, _MIP_ROWS, TEXTURE_SIZE, 4), np.uint8)
    packed_offsets = np.zeros((materials, NUM_MIP_LEVELS), np.int32)
    for m in range(materials):
        row = 0
        for level in range(NUM_MIP_LEVELS):
            size = TEXTURE_SIZE >> level
            start = offsets[m, level]
            padded[m, row : row + size, :size, :3] = atlas[start : start + size * size].reshape(size, size, 3)
            packed_offsets[m, level] = (m * _MIP_ROWS + row) * TEXTURE_SIZE
            row += size
    return padded.view(np.int32).reshape(-1), packed_offsets.reshape(-1)


def _first_crossings(
    px: torch.Tensor, py: torch.Tensor, dir_x: torch.Tensor, dir_y: torch.Tensor, cell_m: float
) -> tuple[tuple[torch.Tensor, ...], tuple[torch.Tensor, ...]]:
    """Per ray from (px, py) along (dir_x, dir_y) per metre of z-depth, for the vertical (x) and horizontal (y)
    grid lines: (z-depth of the first crossing, z-depth between crossings, start cell, step sign)."""
    abs_x = dir_x.abs().clamp_min(1e-6)
    abs_y = dir_y.abs().clamp_min(1e-6)
    step_x, step_y = cell_m / abs_x, cell_m / abs_y
    cell_x, cell_y = torch.floor(px / cell_m), torch.floor(py / cell_m)
    first_x = torch.where(dir_x > 0, (cell_x + 1) * cell_m - px, px - cell_x * cell_m) / abs_x
    first_y = torch.where(dir_y > 0, (cell_y + 1) * cell_m - py, py - cell_y * cell_m) / abs_y
    sign_x, sign_y = torch.where(dir_x > 0, 1.0, -1.0), torch.where(dir_y > 0, 1.0, -1.0)
    return (first_x, step_x, cell_x, sign_x), (first_y, step_y, cell_y, sign_y)


def _crossings_until(family: torch.Tensor, begin: torch.Tensor, end: float) -> tuple[torch.Tensor, torch.Tensor | None]:
    """For rays whose crossings of one family start at counter ``begin``: the counter ``stop`` past the last
    crossing before z-depth ``end`` (columns 0, 1 of ``family``: first crossing, spacing), and the offsets
    0 .. max(stop - begin) - 1 to visit (None when no ray has a crossing there)."""
    stop = torch.ceil((end - family[:, 0]) / family[:, 1]).clamp_min(0.0)
    count = int((stop - begin).max().item())
    offsets = torch.arange(count, device=family.device, dtype=torch.float32) if count > 0 else None
    return stop, offsets


_CELL_CODE_SHIFTS = {"is_ceiling": 40, "fine": 32, "inset_material": 16, "inset_class": 8, "material": 0}
"""Bit offset of each uint8 per-cell field in a cell's appearance code (packed and unpacked with this one table)."""


def _combinations(parts: tuple[tuple[np.ndarray, int], ...], chunk: int = 1 << 22) -> tuple[np.ndarray, np.ndarray]:
    """``np.unique(code, return_inverse=True)`` of ``code = OR of part << shift`` over equal-length uint8
    ``parts``, with an int32 inverse, computed in chunks: whole int64 codes of a large pool take gigabytes."""
    size = len(parts[0][0])

    def code_of(lo: int) -> np.ndarray:
        code = np.zeros(min(chunk, size - lo), np.int64)
        for part, shift in parts:
            code |= part[lo : lo + chunk].astype(np.int64) << shift
        return code

    starts = range(0, size, chunk)
    combos = np.unique(np.concatenate([np.unique(code_of(lo)) for lo in starts]))
    inverse = np.empty(size, np.int32)
    for lo in starts:
        inverse[lo : lo + chunk] = np.searchsorted(combos, code_of(lo))
    return combos, inverse


class Renderer:
    """Renders RGB, fine labels and depth of robots in any of ``buildings``, batched."""

    def __init__(
        self,
        buildings: list[Building],
        camera: CameraConfig,
        device: str | torch.device = "cpu",
        compile_kernels: bool = False,
        backend: str = "auto",
        appearance_maps: bool = False,
    ) -> None:
        """``backend`` is one of BACKENDS: both render the same images bit for bit. ``compile_kernels``
        fuses the torch path's per-cell and per-pixel stages with ``torch.compile`` (about half a minute of
        compilation on first use). ``appearance_maps`` also returns each pixel's material and surface
        orientation (diagnostics the robot never sees; off, they cost no memory and no writes)."""
        if backend not in BACKENDS:
            raise ValueError(f"unknown renderer backend {backend!r}; choose one of {', '.join(BACKENDS)}")
        if not buildings:
            raise ValueError("the renderer needs at least one building")
        if camera.max_depth_m / _KEY_DEPTH_UNIT_M >= _KEY_SENTINEL:
            raise ValueError("max depth too large for the renderer's hit keys")
        self.camera = camera
        self.device = torch.device(device)
        self.appearance_maps = appearance_maps
        self.cell_m = buildings[0].cell_m
        if any(b.cell_m != self.cell_m for b in buildings):
            raise ValueError("all buildings of one renderer must share the cell size")
        self.rows = max(b.shape[0] for b in buildings)
        self.cols = max(b.shape[1] for b in buildings)
        if (len(buildings) * (self.rows * self.cols + 2)) << 1 >= 1 << 31:
            raise ValueError("too many or too large buildings for one renderer")
        f = camera.fx
        u = torch.arange(camera.width, dtype=torch.float32, device=self.device)
        self.column_slope = (u - camera.cx) / f
        v = torch.arange(camera.height, dtype=torch.float32, device=self.device)
        row_slope = (v - camera.cy) / f
        # Per metre of z-depth the ray of row v advances ``row_forward`` along the heading and descends
        # ``row_slope``; for a pitched camera both follow from rotating ((u - cx)/fx, (v - cy)/fy, 1) down by
        # the pitch, and every per-row table below holds with the generalised slope.
        self.row_forward = torch.ones_like(row_slope)
        if camera.pitch_deg != 0.0:
            pitch = math.radians(camera.pitch_deg)
            optical = row_slope.double()
            self.row_forward = (math.cos(pitch) - optical * math.sin(pitch)).float()
            row_slope = (optical * math.cos(pitch) + math.sin(pitch)).float()
        self.row_slope = row_slope
        # Rows at or below the horizon that see no cell look at the floor; the horizon row's slope is
        # nudged positive so its depth comes out as max depth.
        inv_row_slope = 1.0 / torch.where(row_slope.abs() < 1e-9, 1e-9, row_slope)
        self.inv_row_slope = inv_row_slope[:, None]
        self.neg_row_slope = -row_slope[:, None]
        self.mount_height = torch.full((camera.height, 1), camera.mount_height_m, device=self.device)
        # Mip level selection: footprint of a texel is depth / (fx * TEXEL_M) on faces, times the grazing
        # factor depth / |height difference| = 1 / |slope| on horizontal surfaces.
        self.face_footprint = 1.0 / (f * TEXEL_M)
        self.top_footprint = inv_row_slope.abs()[:, None] * self.face_footprint
        self._pack(buildings, row_slope)
        # What the render loops call (with self): the methods, or torch.compile'd versions of them. Unbound, so
        # that a renderer holds no reference to itself: its gigabytes go when the last user drops it, not
        # whenever the cyclic garbage collector next runs (a pool of 256 buildings packs into 4 GB).
        self._run_events, self._run_shade = Renderer._events, Renderer._shade
        self._run_pixel_events = Renderer._pixel_events
        if compile_kernels:
            self._run_events = torch.compile(Renderer._events, dynamic=True)
            self._run_shade = torch.compile(Renderer._shade, dynamic=True)
            self._run_pixel_events = torch.compile(Renderer._pixel_events, dynamic=True)
        atlas, offsets = _padded_atlas()
        self.atlas = torch.from_numpy(atlas).to(self.device)
        self.mip_offsets = torch.from_numpy(offsets).to(self.device)
        frame = camera.width * camera.height * 3
        noise_rng = np.random.default_rng(7)
        bank = noise_rng.normal(0.0, camera.pixel_noise_std, frame + (_NOISE_WINDOWS - 1) * _NOISE_STRIDE)
        self.noise_bank = torch.from_numpy(np.clip(np.round(bank), -127, 127).astype(np.float32)).to(self.device)
        self._kernel, self._scene = self._native_kernel(backend)

    def _native_kernel(self, backend: str) -> tuple[CFuncPtr | None, Scene | None]:
        """The fused kernel and its scene description, or (None, None) where the torch path renders."""
        if backend == "torch":
            return None, None
        usable = self.device.type == "cpu" and self.camera.pitch_deg == 0.0
        if not usable:
            if backend == "native":
                raise ValueError("the native render kernel draws level cameras on the CPU only")
            return None, None
        kernel = native.range_function("render_tiles", RenderCall)
        if kernel is None:
            if backend == "native":
                raise RuntimeError("the native render kernel could not be built (see the logged warning)")
            return None, None
        library = native.load()
        assert library is not None  # the kernel came from it
        self._tile_columns = int(library.render_tile_columns())
        cam = self.camera
        tables = {
            "cell_height": (self.height, ctypes.c_float),
            "cell_plane": (self.plane, ctypes.c_float),
            "cell_light": (self.light, ctypes.c_float),
            "hid_state": (self.hid_state, ctypes.c_int32),
            "band_lo": (self.band_lo, ctypes.c_float),
            "band_hi": (self.band_hi, ctypes.c_float),
            "state_brightness": (self.state_brightness, ctypes.c_float),
            "state_label": (self.state_label, ctypes.c_uint8),
            "state_material": (self.state_material, ctypes.c_uint8),
            "state_surface": (self.state_surface, ctypes.c_uint8),
            "state_mip": (self.state_mip, ctypes.c_int32),
            "mip_offsets": (self.mip_offsets, ctypes.c_int32),
            "atlas": (self.atlas, ctypes.c_int32),
            "inv_row_slope": (self.inv_row_slope, ctypes.c_float),
            "neg_row_slope": (self.neg_row_slope, ctypes.c_float),
            "top_footprint": (self.top_footprint, ctypes.c_float),
            "sentinel_row": (self.sentinel_row, ctypes.c_int64),
        }
        f32 = np.float32
        scene = Scene(
            width=cam.width,
            height=cam.height,
            rows=self.rows,
            cols=self.cols,
            texture_bits=TEXTURE_SIZE.bit_length() - 1,
            mip_levels=NUM_MIP_LEVELS,
            # The float32 values torch's ops convert these Python scalars to.
            fx=f32(cam.fx),
            cy=f32(cam.cy),
            mount_height=f32(cam.mount_height_m),
            max_depth=f32(cam.max_depth_m),
            inv_cell=f32(1.0 / self.cell_m),
            key_scale=f32(1.0 / _KEY_DEPTH_UNIT_M),
            key_unit=f32(_KEY_DEPTH_UNIT_M),
            texel_scale=f32(1.0 / TEXEL_M),
            face_footprint=f32(self.face_footprint),
            depth_falloff=f32(_DEPTH_FALLOFF_PER_M),
            window=_WINDOW_M,
            max_depth_loop=cam.max_depth_m,
            key_depth_mask=_KEY_DEPTH_MASK,
            key_depth_shift=_KEY_DEPTH_SHIFT,
            **{name: native.pointer(tensor, ctype) for name, (tensor, ctype) in tables.items()},
        )
        return kernel, scene

    def _pack(self, buildings: list[Building], row_slope: torch.Tensor) -> None:
        """All buildings in one padded stack, flattened so one index reaches any cell of any building,
        followed by two virtual cells per building (ceiling, far floor), and the per-pixel lookup tables."""
        count = len(buildings)
        hc = self.camera.mount_height_m
        # Per-cell codes stay uint8 until they are combined: with int64 stacks a pool of 64 buildings took 4.8 GB.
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
        # Mild lighting variation: per building a gain and a slow brightness wave over the floor plan,
        # stored per cell so shading a pixel costs one gather.
        light = np.ones((count, self.rows, self.cols), np.float32)
        y, x = (np.mgrid[0 : self.rows, 0 : self.cols] + 0.5) * self.cell_m
        gains = np.zeros(count, np.float32)
        for i, b in enumerate(buildings):
            gain, phase_x, phase_y = np.random.default_rng(b.seed).uniform([0.85, 0, 0], [1.1, 2 * np.pi, 2 * np.pi])
            gains[i] = gain
            light[i] = gain * (1.0 + 0.08 * np.sin(0.45 * x + phase_x) * np.sin(0.37 * y + phase_y))
        # Virtual cells: the ceiling and, for rows below the horizon that see nothing within max depth,
        # the floor (in the building's most common floor material).
        ceiling = np.array([b.ceiling_m for b in buildings], np.float32)
        floor_material = np.array(
            [np.bincount(b.material[b.fine_class == FineClass.FLOOR], minlength=1).argmax() for b in buildings]
        )
        ceiling_material = np.array([b.ceiling_material for b in buildings])

        def with_virtual(real: np.ndarray, ceiling_value: ArrayLike, floor_value: ArrayLike) -> np.ndarray:
            """``real`` flattened, followed per building by its ceiling and far-floor value."""
            virtual = np.stack(np.broadcast_arrays(ceiling_value, floor_value, np.zeros(count))[:2], 1)
            return np.concatenate([real.reshape(-1), virtual.reshape(-1).astype(real.dtype)])

        fine = with_virtual(fine, FineClass.CEILING, FineClass.FLOOR)
        material = with_virtual(material, ceiling_material, floor_material)
        inset_class = with_virtual(inset_class, 0, 0)
        inset_material = with_virtual(inset_material, 0, 0)
        is_ceiling = with_virtual(np.zeros(count * self.rows * self.cols, np.uint8), 1, 0)
        top = height.reshape(-1)
        plane = np.where(top < hc, hc - top, 0.0).astype(np.float32)
        plane = with_virtual(plane, hc - ceiling, hc)
        light = with_virtual(light, gains, gains)
        # Appearance combinations of cells; a pixel's state is (combination, x-face, face, in inset band).
        fields = {"is_ceiling": is_ceiling, "fine": fine, "inset_material": inset_material,
                  "inset_class": inset_class, "material": material}  # fmt: skip
        combos, combo = _combinations(tuple((fields[name], shift) for name, shift in _CELL_CODE_SHIFTS.items()))
        hid_combo = combo.reshape(-1, 1) * 2 + np.arange(2, dtype=np.int32)
        del combo
        unpacked = {name: (combos >> shift) & 0xFF for name, shift in _CELL_CODE_SHIFTS.items()}
        c_material, c_inset_class = unpacked["material"], unpacked["inset_class"]
        c_inset_material, c_fine, c_ceiling = unpacked["inset_material"], unpacked["fine"], unpacked["is_ceiling"]
        state = np.arange(len(combos) * 8)
        s_combo, s_x, s_face, s_band = state >> 3, (state >> 2) & 1, (state >> 1) & 1, state & 1
        band = s_band.astype(bool)
        surface = np.where(s_face == 1, np.where(s_x == 1, SURFACE_X_FACE, SURFACE_Y_FACE), SURFACE_TOP)
        surface = np.where(c_ceiling[s_combo] == 1, SURFACE_CEILING, surface)
        s_material = np.where(band, c_inset_material[s_combo], c_material[s_combo])
        band_lo = np.zeros(NUM_FINE_CLASSES, np.float32)
        band_hi = np.zeros(NUM_FINE_CLASSES, np.float32)
        for inset, (lo, hi) in INSET_BANDS_M.items():
            band_lo[inset], band_hi[inset] = lo, hi
        dev = self.device
        self.height = torch.from_numpy(height.reshape(-1)).to(dev)
        self.ceiling = torch.from_numpy(ceiling).to(dev)
        self.plane = torch.from_numpy(plane).to(dev)
        self.light = torch.from_numpy(light.astype(np.float32)).to(dev)
        self.hid_state = torch.from_numpy(hid_combo.reshape(-1) * 4).to(dev)
        self.band_lo = torch.from_numpy(band_lo[c_inset_class[s_combo]]).to(dev)
        self.band_hi = torch.from_numpy(band_hi[c_inset_class[s_combo]]).to(dev)
        self.state_label = torch.from_numpy(np.where(band, c_inset_class[s_combo], c_fine[s_combo]).astype(np.uint8))
        self.state_label = self.state_label.to(dev)
        self.state_material = torch.from_numpy(s_material.astype(np.uint8)).to(dev)
        self.state_mip = torch.from_numpy((s_material * NUM_MIP_LEVELS).astype(np.int32)).to(dev)
        self.state_surface = torch.from_numpy(surface.astype(np.uint8)).to(dev)
        self.state_brightness = torch.from_numpy(np.asarray(_SURFACE_BRIGHTNESS, np.float32)[surface]).to(dev)
        # Sentinel keys per building (ceiling cell) and per image row (+2: the far-floor cell instead).
        real = count * self.rows * self.cols
        self.sentinel_key = torch.tensor(
            [(_KEY_SENTINEL << _KEY_DEPTH_SHIFT) | ((real + 2 * i) << 1) for i in range(count)], device=dev
        )
        below = torch.cat([(row_slope >= 0).long(), torch.ones(1, dtype=torch.int64, device=dev)]) * 2
        self.sentinel_row = below[:, None]

    @torch.no_grad()
    def render(
        self, building_index: torch.Tensor, poses: torch.Tensor, generator: torch.Generator | None = None
    ) -> RenderOutput:
        """Views of robots at ``poses`` [B, 3] (world x, y, yaw) in buildings ``building_index`` [B].

        ``generator`` draws the sensor noise and exposure jitter; None renders noise-free images. A pitched
        camera is rendered by ``render_per_pixel``.
        """
        if self.camera.pitch_deg != 0.0:
            return self.render_per_pixel(building_index, poses, generator)
        cam = self.camera
        dev = self.device
        bidx = building_index.to(dev, torch.int64)
        poses = poses.to(dev, torch.float32)
        batch, width = poses.shape[0], cam.width
        yaw = poses[:, 2:3]
        cos_yaw, sin_yaw = torch.cos(yaw), torch.sin(yaw)
        slope = self.column_slope[None, :]
        # Ray of column u at z-depth s: pose + s * (forward + slope_u * right), right = (sin, -cos).
        dir_x = (cos_yaw + slope * sin_yaw).reshape(-1)
        dir_y = (sin_yaw - slope * cos_yaw).reshape(-1)
        ray_building = bidx.repeat_interleave(width)
        px = poses[:, 0].repeat_interleave(width)
        py = poses[:, 1].repeat_interleave(width)
        families = self._column_families(ray_building, px, py, dir_x, dir_y)
        if self._kernel is not None:
            return self._render_native(families, ray_building, (px, py, dir_x, dir_y), generator)
        key = self._march(bidx, ray_building, families)
        # Per-ray constants as [B, 1, W] so they broadcast over the image rows.
        rays = torch.stack([px, py, dir_x, dir_y]).view(4, batch, 1, width)
        return self._output(key, rays, generator)

    def _render_native(
        self,
        families: tuple[torch.Tensor, torch.Tensor],
        ray_building: torch.Tensor,
        rays: tuple[torch.Tensor, ...],
        generator: torch.Generator | None,
    ) -> RenderOutput:
        """The fused kernel's images of columns ``rays`` (x, y, direction x, direction y per column)."""
        cam = self.camera
        batch = ray_building.shape[0] // cam.width
        exposure, window = self._frame_jitter(batch, generator)
        out = self._empty_output(batch)
        ray_base = (ray_building * (self.rows * self.cols)).contiguous()
        ray_sentinel = self.sentinel_key[ray_building].contiguous()
        noise_start = None if window is None else (window * _NOISE_STRIDE).contiguous()
        f32, i64, u8 = ctypes.c_float, ctypes.c_int64, ctypes.c_uint8
        px, py, dir_x, dir_y = (r.contiguous() for r in rays)
        family_x, family_y = (f.contiguous() for f in families)
        exposure = exposure.contiguous()
        call = Batch(
            rays=ray_building.shape[0],
            family_x=native.pointer(family_x, f32),
            family_y=native.pointer(family_y, f32),
            ray_base=native.pointer(ray_base, i64),
            ray_sentinel=native.pointer(ray_sentinel, i64),
            px=native.pointer(px, f32),
            py=native.pointer(py, f32),
            dir_x=native.pointer(dir_x, f32),
            dir_y=native.pointer(dir_y, f32),
            exposure=native.pointer(exposure, f32),
            noise=None if noise_start is None else native.pointer(self.noise_bank, f32),
            noise_start=None if noise_start is None else native.pointer(noise_start, i64),
            rgb=native.pointer(out.rgb, u8),
            labels=native.pointer(out.labels, u8),
            material=None if out.material is None else native.pointer(out.material, u8),
            surface=None if out.surface is None else native.pointer(out.surface, u8),
            depth=native.pointer(out.depth, f32),
        )
        # Threads take one tile at a time, however unequal the columns' depths; a small batch stays on fewer.
        tiles = batch * -(-cam.width // self._tile_columns)
        assert self._kernel is not None and self._scene is not None  # the native path runs only with both
        render_call = RenderCall(ctypes.pointer(self._scene), ctypes.pointer(call))
        native.run_ranges(self._kernel, render_call, tiles, tiles, threads=call.rays * cam.height // _MIN_CHUNK_PIXELS)
        return out

    @torch.no_grad()
    def render_per_pixel(
        self, building_index: torch.Tensor, poses: torch.Tensor, generator: torch.Generator | None = None
    ) -> RenderOutput:
        """Like ``render``, every pixel's ray marched on its own: the path of pitched cameras (at pitch 0 it
        renders what the level path does, only slower)."""
        cam = self.camera
        dev = self.device
        bidx = building_index.to(dev, torch.int64)
        poses = poses.to(dev, torch.float32)
        batch, width, height = poses.shape[0], cam.width, cam.height
        yaw = poses[:, 2].view(-1, 1, 1)
        cos_yaw, sin_yaw = torch.cos(yaw), torch.sin(yaw)
        forward, slope = self.row_forward.view(1, -1, 1), self.column_slope.view(1, 1, -1)
        # Ray of pixel (u, v) at z-depth s: pose + s * (forward_v * heading + slope_u * right), right = (sin, -cos).
        dir_x = forward * cos_yaw + slope * sin_yaw
        dir_y = forward * sin_yaw - slope * cos_yaw
        shape = (batch, height, width)
        rays = torch.stack([poses[:, 0:1, None].expand(shape), poses[:, 1:2, None].expand(shape), dir_x, dir_y])
        key = torch.empty(shape, dtype=torch.int64, device=dev)
        step = max(1, _PIXEL_CHUNK // (height * width))
        for lo in range(0, batch, step):
            sl = slice(lo, min(lo + step, batch))
            key[sl] = self._march_pixels(bidx[sl], rays[:, sl])
        return self._output(key, rays, generator)

    def _output(self, key: torch.Tensor, rays: torch.Tensor, generator: torch.Generator | None) -> RenderOutput:
        """The images of hit keys ``key`` [B, H, W] seen along ``rays`` [4, B, 1 or H, W] (see ``_shade``)."""
        batch, height, width = key.shape
        exposure, window = self._frame_jitter(batch, generator)
        out = self._empty_output(batch)
        rgb, labels, depth, material, surface = out.rgb, out.labels, out.depth, out.material, out.surface
        noise = None
        if window is not None:
            noise = self.noise_bank.unfold(0, width * height * 3, _NOISE_STRIDE)[window].view(batch, height, width, 3)
        # Shade a few frames at a time: bounded temporaries, same result.
        step = max(1, (1 << 18) // (height * width))
        for lo in range(0, batch, step):
            sl = slice(lo, min(lo + step, batch))
            colour, labels[sl], depth[sl], *appearance = self._run_shade(self, key[sl], rays[:, sl], exposure[sl])
            if material is not None and surface is not None:
                material[sl], surface[sl] = appearance
            if noise is not None:
                colour += noise[sl]
            rgb[sl] = colour.clamp_(0.0, 255.0)
        return out

    def _frame_jitter(self, batch: int, generator: torch.Generator | None) -> tuple[torch.Tensor, torch.Tensor | None]:
        """Per frame the exposure gain [B, 1, 1] and the window of the sensor-noise bank [B] (None: no
        noise). A window of one fixed bank of Gaussian noise per frame is far cheaper than fresh normals
        per pixel and still deterministic by seed."""
        dev = self.device
        if generator is None:
            return torch.ones((batch, 1, 1), device=dev), None
        exposure = torch.empty((batch, 1, 1), device=dev).uniform_(0.9, 1.1, generator=generator)
        window = torch.randint(0, _NOISE_WINDOWS, (batch,), device=dev, generator=generator)
        return exposure, window

    def _empty_output(self, batch: int) -> RenderOutput:
        shape = (batch, self.camera.height, self.camera.width)
        labels = torch.empty(shape, dtype=torch.uint8, device=self.device)
        return RenderOutput(
            rgb=torch.empty((*shape, 3), dtype=torch.uint8, device=self.device),
            labels=labels,
            depth=torch.empty(shape, dtype=torch.float32, device=self.device),
            material=torch.empty_like(labels) if self.appearance_maps else None,
            surface=torch.empty_like(labels) if self.appearance_maps else None,
        )

    def _column_families(
        self, ray_building: torch.Tensor, px: torch.Tensor, py: torch.Tensor, dir_x: torch.Tensor, dir_y: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Per column ray the marching constants [R, 9] of its vertical (x) and horizontal (y) grid-line
        crossings; columns 4-7 describe the other family, column 8 is the building's ceiling."""
        (first_x, step_x, cell_x, sign_x), (first_y, step_y, cell_y, sign_y) = _first_crossings(
            px, py, dir_x, dir_y, self.cell_m
        )
        ceiling = self.ceiling[ray_building]
        return (
            torch.stack([first_x, step_x, cell_x, sign_x, py, dir_y, first_y, step_y, ceiling], 1),
            torch.stack([first_y, step_y, cell_y, sign_y, px, dir_x, first_x, step_x, ceiling], 1),
        )

    def _march(
        self, building_index: torch.Tensor, ray_building: torch.Tensor, families: tuple[torch.Tensor, torch.Tensor]
    ) -> torch.Tensor:
        """The hit key of every pixel [B, H, W] (a view of a [B, H + 1, W] buffer) of the column rays
        described by ``families`` (see ``_column_families``)."""
        cam = self.camera
        rows_plus = cam.height + 1
        num_rays = ray_building.shape[0]
        dev = self.device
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
        best = self.sentinel_key[building_index][:, None, None] + self.sentinel_row
        best = best.expand(-1, -1, width).contiguous().view(-1)
        top_row_min = torch.full((num_rays,), math.inf, device=dev)
        active = torch.arange(num_rays, device=dev)
        params: tuple[torch.Tensor, ...] = (*families, offsets_long)
        start = 0.0
        while active.numel() > 0 and start < cam.max_depth_m:
            end = min(start + _WINDOW_M, cam.max_depth_m)
            done = torch.zeros(active.numel(), dtype=torch.bool, device=dev)
            for axis in (0, 1):
                family = params[axis]
                begin = counters[axis]
                stop, offsets = _crossings_until(family, begin, end)
                if offsets is not None:
                    slot, key, full, top_min = self._run_events(self, family, params[2], begin, stop, offsets, axis)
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
        if key.shape[0] * width <= _CUMMIN_MAX_COLUMNS:
            return torch.cummin(key, dim=1).values
        # Row by row over contiguous [B, W] planes: for many columns much faster than a strided cummin.
        for row in range(1, cam.height):
            torch.minimum(key[:, row], key[:, row - 1], out=key[:, row])
        return key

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
        key = ((entry * (1.0 / _KEY_DEPTH_UNIT_M)).round().long() << _KEY_DEPTH_SHIFT) | (cell << 1 | (1 - axis))
        full = ((top >= ceiling) & valid).any(dim=1)
        return slot, key, full, top_row.min(dim=1).values

    def _shade(
        self, key: torch.Tensor, rays: torch.Tensor, exposure: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """Noise-free colour (float [B, H, W, 3]), labels, depth, material and surface per pixel.

        ``key`` [B, H, W] holds each pixel's hit key, ``rays`` [4, B, 1, W] (x, y, direction x,
        direction y) per column ([4, B, H, W] per pixel) and ``exposure`` [B, 1, 1] the gain per frame.
        """
        cam = self.camera
        shape = key.shape
        px, py, dir_x, dir_y = rays
        words = key.view(torch.int32).view(*shape, 2)
        hid = words[..., 0].reshape(-1)
        entry = (words[..., 1] & _KEY_DEPTH_MASK) * _KEY_DEPTH_UNIT_M
        cell = hid >> 1
        # Height below the camera of the horizontal surface a pixel may see (0 for cells as tall as the
        # camera): a pixel sees the cell's face where the ray reaches that plane before the entry depth.
        plane_depth = self.plane.index_select(0, cell).view(shape) * self.inv_row_slope
        face = entry >= plane_depth
        depth = torch.maximum(entry, plane_depth).clamp_max_(cam.max_depth_m)
        hit_x = torch.addcmul(px, depth, dir_x)
        hit_y = torch.addcmul(py, depth, dir_y)
        hit_z = torch.addcmul(self.mount_height, depth, self.neg_row_slope)
        state = self.hid_state.index_select(0, hid).view(shape)
        band_lo = self.band_lo.index_select(0, state.view(-1)).view(shape)
        band_hi = self.band_hi.index_select(0, state.view(-1)).view(shape)
        in_band = face & (hit_z >= band_lo) & (hit_z < band_hi)
        state += face.to(torch.int32) << 1
        state += in_band
        state = state.view(-1)
        labels = self.state_label.index_select(0, state).view(shape)
        material = self.state_material.index_select(0, state).view(shape)
        surface = self.state_surface.index_select(0, state).view(shape)
        # Texture coordinates: (x, y) on horizontal surfaces; (x + y, height) on vertical faces, where
        # x + y runs along the face (the other coordinate is constant on it).
        tex_u = torch.addcmul(hit_x, hit_y, face.to(torch.float32))
        tex_v = torch.where(face, hit_z, hit_y)
        texel_u = (tex_u * (1.0 / TEXEL_M)).int() & _TEXTURE_MASK
        texel_v = (tex_v * (1.0 / TEXEL_M)).int() & _TEXTURE_MASK
        # Mip level floor(log2(footprint)) straight from the float exponent bits.
        footprint = depth * torch.where(face, self.face_footprint, self.top_footprint)
        level = footprint.view(torch.int32) >> _FLOAT_EXPONENT_SHIFT
        level = level.clamp_(_FLOAT_EXPONENT_BIAS, _FLOAT_EXPONENT_BIAS + NUM_MIP_LEVELS - 1) - _FLOAT_EXPONENT_BIAS
        mip = self.state_mip.index_select(0, state).view(shape) + level
        texel = self.mip_offsets.index_select(0, mip.view(-1)).view(shape)
        texel += ((texel_v >> level) << TEXTURE_SIZE.bit_length() - 1) + (texel_u >> level)
        albedo = self.atlas.index_select(0, texel.view(-1)).view(torch.uint8).view(*shape, 4)[..., :3].float()
        light = self.light.index_select(0, cell).view(shape) * self.state_brightness.index_select(0, state).view(shape)
        brightness = light.mul_(exposure).div_(depth * _DEPTH_FALLOFF_PER_M + 1.0)
        colour = albedo.mul_(brightness[..., None])
        return colour, labels, depth, material, surface

    def _march_pixels(self, building_index: torch.Tensor, rays: torch.Tensor) -> torch.Tensor:
        """The hit key [B, H, W] of every pixel's ray ``rays`` [4, B, H, W] (x, y, direction x, direction y
        per metre of z-depth), marched through the cells in order until its first hit."""
        c = self.cell_m
        cam = self.camera
        dev = self.device
        frames, height, width = rays.shape[1:]
        px, py, dir_x, dir_y = (r.reshape(-1) for r in rays)
        num_rays = px.numel()
        ray_building = building_index.repeat_interleave(height * width)
        descent = self.row_slope.view(1, -1, 1).expand(frames, -1, width).reshape(-1)
        (first_x, step_x, cell_x, sign_x), (first_y, step_y, cell_y, sign_y) = _first_crossings(px, py, dir_x, dir_y, c)
        # A rising ray ends at the ceiling plane (cells reaching the ceiling are hit before it), every ray at
        # max depth; a falling one always meets a floor cell's top first (the grid is padded by solid cells).
        ceiling = self.ceiling[ray_building]
        rising = torch.where(descent < 0, (ceiling - cam.mount_height_m) / -descent, math.inf)
        limit = rising.clamp_max(cam.max_depth_m)
        families = (
            torch.stack([first_x, step_x, cell_x, sign_x, py, dir_y, first_y, step_y, descent, limit], 1),
            torch.stack([first_y, step_y, cell_y, sign_y, px, dir_x, first_x, step_x, descent, limit], 1),
        )
        ray_base = ray_building * (self.rows * self.cols)
        # Rays that hit no cell see the ceiling (rising) or, beyond max depth, the far floor: the sentinels.
        best = self.sentinel_key[ray_building] + (descent >= 0).long() * 2
        counters = [torch.full((num_rays,), -1.0, device=dev), torch.zeros(num_rays, device=dev)]
        active = torch.arange(num_rays, device=dev)
        params: tuple[torch.Tensor, ...] = (*families, ray_base)
        start = 0.0
        while active.numel() > 0 and start < cam.max_depth_m:
            end = min(start + _PIXEL_WINDOW_M, cam.max_depth_m)
            found = torch.full((active.numel(),), _NO_HIT, dtype=torch.int64, device=dev)
            for axis in (0, 1):
                family = params[axis]
                begin = counters[axis]
                stop, offsets = _crossings_until(family, begin, end)
                if offsets is not None:
                    hit = self._run_pixel_events(self, family, params[2], begin, stop, offsets, axis)
                    found = torch.minimum(found, hit)
                counters[axis] = torch.maximum(stop, begin)
            # Every cell entered before ``end`` has been tested, so a hit in this window is the first one.
            hit = found != _NO_HIT
            best[active[hit]] = found[hit]
            done = hit | (params[0][:, 9] <= end)
            if bool(done.any()):
                keep = ~done
                active = active[keep]
                counters = [counter[keep] for counter in counters]
                params = tuple(p[keep] for p in params)
            start = end
        return best.view(frames, height, width)

    def _pixel_events(
        self,
        family: torch.Tensor,
        ray_base: torch.Tensor,
        begin: torch.Tensor,
        stop: torch.Tensor,
        offsets: torch.Tensor,
        axis: int,
    ) -> torch.Tensor:
        """The smallest hit key [R] among the cells entered by crossings ``begin + offsets`` of one grid-line
        family (``_NO_HIT`` where the ray passes over all of them)."""
        c = self.cell_m
        first, step, own_cell, own_sign, across_pos, across_dir, across_first, across_step, descent, limit = (
            family[:, i : i + 1] for i in range(10)
        )
        index = begin[:, None] + offsets[None, :]
        raw = first + index * step
        entry = raw.clamp_min(0.0)
        valid = (index < stop[:, None]) & (entry < limit)
        across_next = across_first + (torch.floor((entry - across_first) / across_step) + 1.0) * across_step
        exit_ = torch.minimum(raw + step, across_next)
        across_cell = torch.floor((across_pos + 0.5 * (entry + exit_) * across_dir) * (1.0 / c))
        own = own_cell + own_sign * (index + 1.0)
        row, col = (across_cell, own) if axis == 0 else (own, across_cell)
        cell = ray_base[:, None] + (row.clamp(0, self.rows - 1) * self.cols + col.clamp(0, self.cols - 1)).long()
        top = self.height.index_select(0, cell.view(-1)).view(cell.shape)
        # The ray is lowest in the cell where it leaves it when falling, where it enters when rising; at or
        # below the top there, it hits the cell (the face at entry or the top further in: ``_shade`` decides).
        # The slack settles float rounding where the ray reaches a top right on a grid line: the top is seen.
        lowest = self.camera.mount_height_m - descent * torch.where(descent > 0, exit_, entry)
        hit = valid & (lowest <= top + _TOP_SLACK_M)
        key = ((entry * (1.0 / _KEY_DEPTH_UNIT_M)).round().long() << _KEY_DEPTH_SHIFT) | (cell << 1 | (1 - axis))
        return torch.where(hit, key, _NO_HIT).min(dim=1).values
