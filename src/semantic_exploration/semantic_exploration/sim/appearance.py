"""Surface materials: a fixed table of procedural textures, looked up by world coordinates.

Every material is a tileable 2.56 m x 2.56 m texture at 1 cm per texel (wood planks, tiles with grout,
carpet, concrete, paint, plain furniture colours, glass, boards, ceiling tiles), generated once from a
fixed seed and stored with box-filtered mip levels, so far surfaces do not alias into noise. A surface
point's texture coordinates are world metres (floor and tops: (x, y); vertical faces: along-face
coordinate and height), so a surface looks the same from every view. Buildings pick material ids from
the category ranges below; furniture sometimes borrows a floor or wall material on purpose, so colour
alone does not tell floor from furniture.
"""

from __future__ import annotations

import functools

import cv2
import numpy as np

TEXTURE_SIZE = 256
"""Texels per edge of the finest mip level."""
TEXEL_M = 0.01
"""Edge of a finest-level texel in metres (textures repeat every TEXTURE_SIZE * TEXEL_M)."""
NUM_MIP_LEVELS = 5
"""Levels 256, 128, 64, 32, 16 texels."""

FLOOR_MATERIALS = range(0, 16)
WALL_MATERIALS = range(16, 28)
FURNITURE_MATERIALS = range(28, 48)
CEILING_MATERIALS = range(48, 50)
DOOR_MATERIALS = range(50, 53)
WINDOW_MATERIAL = 53
BOARD_MATERIALS = range(54, 56)
NUM_MATERIALS = 56

_ATLAS_SEED = 20190601


def _value_noise(rng: np.random.Generator, cells: int) -> np.ndarray:
    """Tileable smooth noise in [0, 1] of shape [TEXTURE_SIZE]^2 with ``cells`` lattice cells per edge."""
    lattice = rng.random((cells, cells)).astype(np.float32)
    # Resizing a 3x3 tiling and keeping the middle makes the interpolation wrap around the edges.
    tiled = np.tile(lattice, (3, 3))
    big = cv2.resize(tiled, (3 * TEXTURE_SIZE, 3 * TEXTURE_SIZE), interpolation=cv2.INTER_CUBIC)
    return np.clip(big[TEXTURE_SIZE : 2 * TEXTURE_SIZE, TEXTURE_SIZE : 2 * TEXTURE_SIZE], 0.0, 1.0)


def _fractal(rng: np.random.Generator, octaves: tuple[int, ...]) -> np.ndarray:
    """Sum of value-noise octaves, normalised to zero mean and unit range."""
    layers = [_value_noise(rng, c) / (i + 1) for i, c in enumerate(octaves)]
    total = sum(layers[1:], start=layers[0])
    return (total - total.mean()) / (np.ptp(total) + 1e-6)


def _colour(rgb: tuple[float, float, float]) -> np.ndarray:
    return np.asarray(rgb, dtype=np.float32)[None, None, :]


def _planks(rng: np.random.Generator, base: np.ndarray) -> np.ndarray:
    width = int(rng.choice([8, 16, 32]))
    length = int(rng.choice([64, 128, 256]))
    v, u = np.mgrid[0:TEXTURE_SIZE, 0:TEXTURE_SIZE]
    plank_row = v // width
    offsets = rng.integers(0, length, size=TEXTURE_SIZE // width + 1)
    along = (u + offsets[plank_row]) % TEXTURE_SIZE
    plank_id = plank_row * 64 + along // length
    plank_tone = rng.normal(0.0, 0.09, size=plank_id.max() + 1)[plank_id]
    grain = 0.05 * np.sin(along * 0.35 + 6.0 * _value_noise(rng, 8) + plank_row * 1.7)
    seam = ((v % width) == 0) | ((along % length) == 0)
    tone = 1.0 + plank_tone + grain - 0.35 * seam
    return base * tone[..., None].astype(np.float32)


def _tiles(rng: np.random.Generator, base: np.ndarray) -> np.ndarray:
    tile = int(rng.choice([16, 32, 64, 128]))
    v, u = np.mgrid[0:TEXTURE_SIZE, 0:TEXTURE_SIZE]
    tile_id = (v // tile) * 64 + u // tile
    tone = 1.0 + rng.normal(0.0, 0.04, size=tile_id.max() + 1)[tile_id]
    if rng.random() < 0.4:
        # Two-colour checkerboard tiles.
        tone = tone * np.where(((v // tile) + (u // tile)) % 2 == 0, 1.0, rng.uniform(0.55, 0.8))
    grout = ((v % tile) < 1) | ((u % tile) < 1)
    grout_tone = rng.choice([0.55, 1.3])
    tone = np.where(grout, grout_tone, tone + 0.03 * _fractal(rng, (16, 64)))
    return base * tone[..., None].astype(np.float32)


def _carpet(rng: np.random.Generator, base: np.ndarray) -> np.ndarray:
    speckle = rng.normal(0.0, 0.12, size=(TEXTURE_SIZE, TEXTURE_SIZE))
    tone = 1.0 + speckle + 0.15 * _fractal(rng, (4, 16))
    pattern = rng.random() < 0.4
    if pattern:
        # Patterned office carpet: a large motif of a second colour.
        motif = _value_noise(rng, 8) > 0.6
        second = base[0, 0, ::-1] * 0.8
        out = np.where(motif[..., None], second[None, None, :], base)
        return out * tone[..., None].astype(np.float32)
    return base * tone[..., None].astype(np.float32)


def _concrete(rng: np.random.Generator, base: np.ndarray) -> np.ndarray:
    tone = 1.0 + 0.25 * _fractal(rng, (2, 8, 32, 128)) + rng.normal(0.0, 0.03, size=(TEXTURE_SIZE, TEXTURE_SIZE))
    return base * tone[..., None].astype(np.float32)


def _paint(rng: np.random.Generator, base: np.ndarray) -> np.ndarray:
    tone = 1.0 + 0.05 * _fractal(rng, (2, 8)) + rng.normal(0.0, 0.01, size=(TEXTURE_SIZE, TEXTURE_SIZE))
    return base * tone[..., None].astype(np.float32)


def _plain(rng: np.random.Generator, base: np.ndarray) -> np.ndarray:
    tone = 1.0 + 0.06 * _fractal(rng, (4, 32)) + rng.normal(0.0, 0.02, size=(TEXTURE_SIZE, TEXTURE_SIZE))
    return base * tone[..., None].astype(np.float32)


def _window(rng: np.random.Generator) -> np.ndarray:
    v, u = np.mgrid[0:TEXTURE_SIZE, 0:TEXTURE_SIZE]
    # Texture v is height: a bright sky-like pane with a vertical gradient and mullions every 64 cm.
    sky = _colour((200.0, 220.0, 240.0)) * (1.0 - 0.25 * (v / TEXTURE_SIZE))[..., None]
    sky = sky * (1.0 + 0.08 * _fractal(rng, (2, 8)))[..., None]
    frame = ((u % 64) < 3) | ((v % 128) < 3)
    return np.where(frame[..., None], _colour((70.0, 70.0, 75.0)), sky).astype(np.float32)


def _board(rng: np.random.Generator, dark: bool) -> np.ndarray:
    base = _colour((40.0, 70.0, 50.0)) if dark else _colour((235.0, 235.0, 232.0))
    out = base * (1.0 + 0.03 * _fractal(rng, (4, 16)))[..., None]
    ink = np.zeros((TEXTURE_SIZE, TEXTURE_SIZE), np.uint8)
    for _ in range(12):
        p0 = tuple(int(x) for x in rng.integers(0, TEXTURE_SIZE, 2))
        p1 = tuple(int(x) for x in rng.integers(0, TEXTURE_SIZE, 2))
        cv2.line(ink, p0, p1, 1, 1)
    ink_colour = _colour((230.0, 230.0, 230.0)) if dark else _colour((40.0, 60.0, 160.0))
    return np.where(ink[..., None] > 0, ink_colour, out).astype(np.float32)


def _ceiling(rng: np.random.Generator, lit_panels: bool) -> np.ndarray:
    v, u = np.mgrid[0:TEXTURE_SIZE, 0:TEXTURE_SIZE]
    tone = 1.0 + 0.06 * _fractal(rng, (8, 64)) + rng.normal(0.0, 0.03, size=(TEXTURE_SIZE, TEXTURE_SIZE))
    tone = np.where(((v % 64) < 1) | ((u % 64) < 1), 0.7, tone)
    if lit_panels:
        panel = ((v // 64) % 2 == 0) & ((u // 64) % 4 == 1)
        tone = np.where(panel, 1.35, tone)
    return _colour((215.0, 215.0, 210.0)) * tone[..., None].astype(np.float32)


def _random_colour(rng: np.random.Generator, palette: list[tuple[float, float, float]]) -> np.ndarray:
    base = np.asarray(palette[int(rng.integers(len(palette)))], dtype=np.float32)
    return (base * rng.uniform(0.8, 1.15, size=3)).astype(np.float32)[None, None, :]


_WOODS = [(150.0, 105.0, 65.0), (190.0, 150.0, 100.0), (110.0, 70.0, 45.0), (200.0, 170.0, 130.0)]
_STONES = [(160.0, 160.0, 155.0), (200.0, 195.0, 185.0), (120.0, 120.0, 125.0), (180.0, 170.0, 150.0)]
_CARPETS = [(90.0, 95.0, 110.0), (120.0, 60.0, 55.0), (70.0, 90.0, 70.0), (140.0, 130.0, 120.0)]
_PAINTS = [(225.0, 222.0, 210.0), (200.0, 205.0, 210.0), (215.0, 200.0, 170.0), (180.0, 190.0, 175.0)]
_FURNITURE = [(60.0, 60.0, 65.0), (30.0, 30.0, 35.0), (170.0, 40.0, 40.0), (40.0, 70.0, 140.0), (200.0, 200.0, 200.0)]


def _material_texture(rng: np.random.Generator, material: int) -> np.ndarray:
    """The finest-level float texture [S, S, 3] of one material id."""
    if material in FLOOR_MATERIALS:
        kind = material % 4
        if kind == 0:
            return _planks(rng, _random_colour(rng, _WOODS))
        if kind == 1:
            return _tiles(rng, _random_colour(rng, _STONES + _PAINTS))
        if kind == 2:
            return _carpet(rng, _random_colour(rng, _CARPETS))
        return _concrete(rng, _random_colour(rng, _STONES))
    if material in WALL_MATERIALS:
        kind = material % 6
        if kind == 4:
            return _concrete(rng, _random_colour(rng, _STONES))
        if kind == 5:
            return _tiles(rng, _random_colour(rng, _PAINTS))
        return _paint(rng, _random_colour(rng, _PAINTS))
    if material in FURNITURE_MATERIALS:
        if material % 3 == 0:
            return _planks(rng, _random_colour(rng, _WOODS))
        return _plain(rng, _random_colour(rng, _FURNITURE + _CARPETS))
    if material in CEILING_MATERIALS:
        return _ceiling(rng, lit_panels=material == CEILING_MATERIALS[0])
    if material in DOOR_MATERIALS:
        return _plain(rng, _random_colour(rng, _WOODS + [(120.0, 120.0, 125.0)]))
    if material == WINDOW_MATERIAL:
        return _window(rng)
    return _board(rng, dark=material == BOARD_MATERIALS[-1])


@functools.cache
def texture_atlas() -> tuple[np.ndarray, np.ndarray]:
    """(texels uint8 [T, 3], level offsets int64 [NUM_MATERIALS, NUM_MIP_LEVELS]) of all materials.

    Level ``l`` of material ``m`` is a square of ``TEXTURE_SIZE >> l`` texels stored row-major (row =
    texture v) from ``offsets[m, l]``; texel ``(u, v)`` at level ``l`` covers ``TEXEL_M * 2**l`` metres.
    """
    rng = np.random.default_rng(_ATLAS_SEED)
    chunks: list[np.ndarray] = []
    offsets = np.zeros((NUM_MATERIALS, NUM_MIP_LEVELS), dtype=np.int64)
    position = 0
    for material in range(NUM_MATERIALS):
        level_image = _material_texture(rng, material)
        for level in range(NUM_MIP_LEVELS):
            if level > 0:
                size = TEXTURE_SIZE >> level
                level_image = cv2.resize(level_image, (size, size), interpolation=cv2.INTER_AREA)
            texels = np.clip(level_image, 0.0, 255.0).astype(np.uint8).reshape(-1, 3)
            offsets[material, level] = position
            chunks.append(texels)
            position += texels.shape[0]
    return np.concatenate(chunks, axis=0), offsets
