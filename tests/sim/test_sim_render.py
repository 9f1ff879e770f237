"""Renderer: exact geometry of a level camera, labels, determinism, batching across buildings."""

import math

import numpy as np
import pytest
import torch

from semantic_exploration.config import CameraConfig
from semantic_exploration.sim.building import generate_building, rectangular_room, split_seed
from semantic_exploration.sim.classes import FineClass
from semantic_exploration.sim.render import Renderer, _combinations

CAMERA = CameraConfig(width=65, height=65, pixel_noise_std=0.0)


def _render(building, pose, camera=CAMERA, generator=None):
    out = Renderer([building], camera).render(torch.zeros(1, dtype=torch.int64), torch.tensor([pose]), generator)
    return out.rgb[0].numpy(), out.labels[0].numpy(), out.depth[0].numpy()


def test_floor_ceiling_and_wall_depth_are_exact():
    room = rectangular_room(10.0, 10.0, ceiling_m=2.8)
    _, labels, depth = _render(room, [5.05, 5.05, 0.0])
    f, cy, hc = CAMERA.fx, CAMERA.cy, CAMERA.mount_height_m
    v = np.arange(CAMERA.height, dtype=np.float64)[:, None] * np.ones((1, CAMERA.width))
    floor = labels == FineClass.FLOOR
    assert floor[-1].all() and floor.sum() > 500
    assert np.allclose(depth[floor], f * hc / (v[floor] - cy), rtol=1e-4)
    ceiling = labels == FineClass.CEILING
    assert ceiling[0].all()
    assert np.allclose(depth[ceiling], f * (2.8 - hc) / (cy - v[ceiling]), rtol=1e-4)
    # The east wall face at x = 10.05 is perpendicular to the optical axis: z-depth 5 m everywhere.
    central = np.zeros_like(floor)
    central[:, 20:45] = True
    wall = (labels == FineClass.WALL) & central
    assert wall[int(cy), 20:45].all()
    assert np.allclose(depth[wall], 5.0, rtol=1e-4)
    # Rows of the wall's base and top follow the projection of a 5 m distant wall.
    column = labels[:, 32]
    assert column[math.ceil(cy + f * hc / 5.0) + 1] == FineClass.FLOOR
    assert column[math.floor(cy + f * hc / 5.0) - 1] == FineClass.WALL
    assert column[math.floor(cy - f * (2.8 - hc) / 5.0) - 1] == FineClass.CEILING
    assert column[math.ceil(cy - f * (2.8 - hc) / 5.0) + 1] == FineClass.WALL


@pytest.mark.parametrize("box_height", [0.3, 1.2])
def test_box_projection(box_height):
    box = (3.05, 4.05, 3.55, 6.05, box_height, FineClass.TABLE)
    room = rectangular_room(10.0, 10.0, boxes=(box,))
    _, labels, depth = _render(room, [1.05, 5.05, 0.0])
    f, cy, hc = CAMERA.fx, CAMERA.cy, CAMERA.mount_height_m
    near, far = 2.0, 2.5
    top_row = cy + f * (hc - box_height) / (far if box_height < hc else near)
    base_row = cy + f * hc / near
    column = labels[:, 32]
    v = np.arange(CAMERA.height)
    on_box = (v > top_row) & (v < base_row)
    assert (column[on_box] == FineClass.TABLE).all()
    assert (column[v < top_row - 0.5] != FineClass.TABLE).all()
    assert (column[v > base_row + 0.5] == FineClass.FLOOR).all()
    face = on_box & (v >= cy + f * (hc - box_height) / near)
    assert np.allclose(depth[face, 32], near, rtol=1e-4)
    top = on_box & ~face
    if box_height < hc:
        assert top.any()
        assert np.allclose(depth[top, 32], f * (hc - box_height) / (v[top] - cy), rtol=1e-4)


def test_deterministic_and_noisy():
    b = generate_building(split_seed("test", 0))
    x, y = b.cell_centre(b.start_cells("any", 0.18)[100])
    camera = CameraConfig(width=64, height=48)
    renderer = Renderer([b], camera, appearance_maps=True)
    index, poses = torch.zeros(2, dtype=torch.int64), torch.tensor([[x, y, 0.0], [x, y, 1.0]])
    first = renderer.render(index, poses, torch.Generator().manual_seed(3))
    again = renderer.render(index, poses, torch.Generator().manual_seed(3))
    other = renderer.render(index, poses, torch.Generator().manual_seed(4))
    clean = renderer.render(index, poses, None)
    assert torch.equal(first.rgb, again.rgb) and torch.equal(first.depth, again.depth)
    assert not torch.equal(first.rgb, other.rgb)
    assert torch.equal(first.labels, clean.labels)
    assert first.rgb.shape == (2, 48, 64, 3) and first.rgb.dtype == torch.uint8
    assert first.labels.dtype == torch.uint8 and first.depth.dtype == torch.float32
    assert first.material.shape == (2, 48, 64) and first.surface.shape == (2, 48, 64)
    plain = Renderer([b], camera).render(index, poses, torch.Generator().manual_seed(3))
    assert plain.material is None and plain.surface is None and torch.equal(plain.rgb, first.rgb)
    assert float(first.depth.min()) > 0 and float(first.depth.max()) <= camera.max_depth_m
    noise = first.rgb.float() - clean.rgb.float()
    assert 2.0 < float(noise.std()) < 10.0


def test_batch_mixes_buildings():
    buildings = [generate_building(split_seed("test", i)) for i in range(2)]
    poses = []
    for b in buildings:
        x, y = b.cell_centre(b.start_cells("room", 0.18)[50])
        poses.append([x, y, 0.5])
    camera = CameraConfig(width=32, height=32)
    together = Renderer(buildings, camera).render(torch.tensor([1, 0, 1]), torch.tensor([poses[1], poses[0], poses[1]]))
    for i, b in enumerate(buildings):
        alone = Renderer([b], camera).render(torch.zeros(1, dtype=torch.int64), torch.tensor([poses[i]]))
        j = 1 if i == 0 else 0
        assert torch.equal(together.labels[j], alone.labels[0])
        assert torch.allclose(together.depth[j], alone.depth[0])


def test_large_and_single_batches_render_identically():
    """Few columns take the renderer's cummin path, many its row-by-row path: both give the same images."""
    building = generate_building(split_seed("test", 0))
    cells = building.start_cells("any", 0.18)
    rng = np.random.default_rng(3)
    poses = [[*building.cell_centre(cells[i]), rng.uniform(-math.pi, math.pi)] for i in rng.choice(len(cells), 24)]
    camera = CameraConfig(width=32, height=32, pixel_noise_std=0.0)
    renderer = Renderer([building], camera)
    together = renderer.render(torch.zeros(24, dtype=torch.int64), torch.tensor(poses))
    for i, pose in enumerate(poses):
        alone = renderer.render(torch.zeros(1, dtype=torch.int64), torch.tensor([pose]))
        assert torch.equal(together.rgb[i], alone.rgb[0])
        assert torch.equal(together.labels[i], alone.labels[0])
        assert torch.equal(together.depth[i], alone.depth[0])


def test_pitched_camera_renders_per_pixel():
    # (geometry of pitched cameras: test_render_pitched.py)
    renderer = Renderer([rectangular_room(2.0, 2.0)], CameraConfig(width=16, height=16, pitch_deg=10.0))
    index, poses = torch.zeros(1, dtype=torch.int64), torch.tensor([[1.0, 1.0, 0.3]])
    out, per_pixel = renderer.render(index, poses), renderer.render_per_pixel(index, poses)
    assert torch.equal(out.labels, per_pixel.labels) and torch.equal(out.depth, per_pixel.depth)
    assert (out.labels[0, -1] == FineClass.FLOOR).all()


@pytest.mark.parametrize("chunk", [1, 7, 1 << 22])
def test_chunked_combinations_equal_numpy_unique(chunk):
    rng = np.random.default_rng(3)
    parts = tuple((rng.integers(0, 4, 1000).astype(np.uint8), shift) for shift in (40, 32, 16, 8, 0))
    code = np.zeros(1000, np.int64)
    for part, shift in parts:
        code |= part.astype(np.int64) << shift
    expected_combos, expected_inverse = np.unique(code, return_inverse=True)
    combos, inverse = _combinations(parts, chunk=chunk)
    assert inverse.dtype == np.int32
    np.testing.assert_array_equal(combos, expected_combos)
    np.testing.assert_array_equal(inverse, expected_inverse)
