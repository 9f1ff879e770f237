"""The fused C render kernel: bit-identical to the torch path, and a clean fallback without it."""

import logging
import math

import numpy as np
import pytest
import torch

from semantic_exploration import native
from semantic_exploration.config import CameraConfig
from semantic_exploration.sim.building import generate_building, rectangular_room, split_seed
from semantic_exploration.sim.render import Renderer

needs_kernel = pytest.mark.skipif(native.load() is None, reason="no C compiler: the native kernel cannot be built")
FIELDS = ("rgb", "labels", "depth", "material", "surface")


@pytest.fixture(scope="module")
def buildings():
    return [generate_building(split_seed("test", i)) for i in range(2)]


def _poses(buildings, count, seed):
    """Random start poses plus yaws along the grid axes (rays parallel to grid lines)."""
    rng = np.random.default_rng(seed)
    index, poses = [], []
    for i in range(count):
        b = i % len(buildings)
        cells = buildings[b].start_cells("any", 0.18)
        x, y = buildings[b].cell_centre(cells[rng.integers(len(cells))])
        yaw = (i % 4) * math.pi / 2 if i % 3 == 0 else rng.uniform(-math.pi, math.pi)
        index.append(b)
        poses.append([x, y, yaw])
    return torch.tensor(index), torch.tensor(poses, dtype=torch.float32)


@needs_kernel
@pytest.mark.parametrize("size", [(64, 64), (128, 128), (257, 257), (97, 41)])
@pytest.mark.parametrize("batch", [1, 19])
@pytest.mark.parametrize("noisy", [False, True])
def test_native_kernel_renders_what_the_torch_path_renders(buildings, size, batch, noisy):
    camera = CameraConfig(width=size[0], height=size[1])
    index, poses = _poses(buildings, batch, seed=batch + size[0])
    images = {}
    for backend in ("torch", "native"):
        generator = torch.Generator().manual_seed(5) if noisy else None
        renderer = Renderer(buildings, camera, backend=backend, appearance_maps=True)
        images[backend] = renderer.render(index, poses, generator)
    for field in FIELDS:
        torch_image, native_image = getattr(images["torch"], field), getattr(images["native"], field)
        mismatch = (torch_image != native_image).sum().item()
        assert mismatch == 0, f"{field}: {mismatch} of {torch_image.numel()} values differ"


@needs_kernel
@pytest.mark.parametrize("threads", [1, 2, 3])
def test_native_kernel_is_the_same_on_any_number_of_threads(buildings, threads):
    camera = CameraConfig(width=80, height=60)
    index, poses = _poses(buildings, 9, seed=3)
    renderer = Renderer(buildings, camera, backend="native", appearance_maps=True)
    reference = renderer.render(index, poses, torch.Generator().manual_seed(1))
    before = torch.get_num_threads()
    torch.set_num_threads(threads)
    try:
        out = renderer.render(index, poses, torch.Generator().manual_seed(1))
    finally:
        torch.set_num_threads(before)
    for field in FIELDS:
        assert torch.equal(getattr(out, field), getattr(reference, field)), field


@needs_kernel
def test_native_kernel_handles_a_camera_right_against_a_wall():
    room = rectangular_room(3.0, 3.0)
    camera = CameraConfig(width=33, height=33)
    poses = torch.tensor([[0.16, 1.5, math.pi], [2.84, 1.5, 0.0], [1.5, 0.16, -math.pi / 2], [1.5, 1.5, 0.3]])
    index = torch.zeros(4, dtype=torch.int64)
    a = Renderer([room], camera, backend="torch", appearance_maps=True).render(index, poses)
    b = Renderer([room], camera, backend="native", appearance_maps=True).render(index, poses)
    for field in FIELDS:
        assert torch.equal(getattr(a, field), getattr(b, field)), field


def test_backend_choice_is_checked():
    room = rectangular_room(3.0, 3.0)
    with pytest.raises(ValueError, match="unknown renderer backend"):
        Renderer([room], CameraConfig(width=8, height=8), backend="vulkan")
    with pytest.raises(ValueError, match="level cameras"):
        Renderer([room], CameraConfig(width=8, height=8, pitch_deg=10.0), backend="native")


def test_without_a_compiler_the_renderer_falls_back_to_torch(tmp_path, monkeypatch, caplog):
    monkeypatch.setenv(native.CACHE_ENV, str(tmp_path))
    monkeypatch.setenv("PATH", str(tmp_path))  # no cc, gcc or clang
    monkeypatch.delenv("CC", raising=False)
    monkeypatch.setattr(native, "_loaded", {})
    with caplog.at_level(logging.WARNING, logger=native.__name__):
        assert native.load() is None
    assert "no C compiler" in caplog.text
    room = rectangular_room(3.0, 3.0)
    camera = CameraConfig(width=16, height=16)
    renderer = Renderer([room], camera)
    assert renderer._kernel is None
    out = renderer.render(torch.zeros(1, dtype=torch.int64), torch.tensor([[1.5, 1.5, 0.0]]))
    assert out.rgb.shape == (1, 16, 16, 3)
    with pytest.raises(RuntimeError, match="could not be built"):
        Renderer([room], camera, backend="native")


@needs_kernel
@pytest.mark.parametrize("backend", ["native", "torch"])
def test_images_without_appearance_maps_are_the_same(buildings, backend):
    camera = CameraConfig(width=37, height=30)  # two full tiles of columns and a partial one
    index, poses = _poses(buildings, 5, seed=8)
    with_maps = Renderer(buildings, camera, backend=backend, appearance_maps=True)
    without = Renderer(buildings, camera, backend=backend)
    a = with_maps.render(index, poses, torch.Generator().manual_seed(2))
    b = without.render(index, poses, torch.Generator().manual_seed(2))
    assert b.material is None and b.surface is None and a.material is not None
    for field in ("rgb", "labels", "depth"):
        assert torch.equal(getattr(a, field), getattr(b, field)), field
