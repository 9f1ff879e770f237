"""Egocentric crops: orientation, exactness on the 40 cm / 90 deg lattice, block means, borders, gradients."""

from __future__ import annotations

import dataclasses
import math

import pytest
import torch
from torch.nn.functional import avg_pool2d, pad

from semantic_exploration import native
from semantic_exploration.config import LITE
from semantic_exploration.mapping import crops as crops_module
from semantic_exploration.mapping.crops import crops_with_window_gradient, egocentric_crops, window_crop_gradient

MAP = dataclasses.replace(LITE.map, cell_m=0.05, size_cells=161, crop_cells=33, crop_scales=(1, 3, 5))
CENTRE = (MAP.size_cells - 1) // 2
MID = (MAP.crop_cells - 1) // 2


def random_map(seed: int = 0) -> torch.Tensor:
    return torch.randn((1, MAP.size_cells, MAP.size_cells), generator=torch.Generator().manual_seed(seed))


def cell_of(x: float, y: float) -> tuple[int, int]:
    return round(y / MAP.cell_m) + CENTRE, round(x / MAP.cell_m) + CENTRE


def blob_map(x: float, y: float) -> torch.Tensor:
    """A map with a 3 x 3 obstacle (negative AEM) around odom point (x, y)."""
    aem = torch.zeros((1, MAP.size_cells, MAP.size_cells))
    row, col = cell_of(x, y)
    aem[0, row - 1 : row + 2, col - 1 : col + 2] = -20.0
    return aem


@pytest.mark.parametrize("yaw_deg", [0, 90, 180, 270])
def test_obstacles_ahead_and_left_appear_at_top_and_left(yaw_deg: int) -> None:
    x, y, yaw = 0.4, -0.8, math.radians(yaw_deg)
    pose = torch.tensor([[x, y, yaw]])
    ahead = egocentric_crops(blob_map(x + 0.6 * math.cos(yaw), y + 0.6 * math.sin(yaw)), pose, MAP)[0]
    left = egocentric_crops(blob_map(x - 0.6 * math.sin(yaw), y + 0.6 * math.cos(yaw)), pose, MAP)[0]
    for crop in ahead:
        rows, cols = torch.nonzero(crop < 0.5 * crop.min(), as_tuple=True)
        assert len(rows) > 0 and (rows < MID).all() and (cols - MID).abs().max() <= 1
    for crop in left:
        rows, cols = torch.nonzero(crop < 0.5 * crop.min(), as_tuple=True)
        assert len(rows) > 0 and (cols < MID).all() and (rows - MID).abs().max() <= 1


def lattice_pose(steps_x: int, steps_y: int, quarter_turns: int) -> torch.Tensor:
    """A pose reached with perfect odometry: float32 sums of 40 cm steps and 90 deg turns."""
    pose = torch.zeros(3)
    for _ in range(abs(steps_x)):
        pose = pose + torch.tensor([0.4 * math.copysign(1, steps_x), 0.0, 0.0])
    for _ in range(abs(steps_y)):
        pose = pose + torch.tensor([0.0, 0.4 * math.copysign(1, steps_y), 0.0])
    for _ in range(quarter_turns):
        pose = pose + torch.tensor([0.0, 0.0, math.pi / 2])
    return pose[None]


@pytest.mark.parametrize("quarter_turns", [0, 1, 2, 3])
def test_turning_left_rotates_the_crops_exactly(quarter_turns: int) -> None:
    aem = random_map()
    before = egocentric_crops(aem, lattice_pose(2, -3, quarter_turns), MAP)
    after = egocentric_crops(aem, lattice_pose(2, -3, quarter_turns + 1), MAP)
    # A left turn swings the world clockwise in the robot's view.
    assert torch.equal(after, torch.rot90(before, k=-1, dims=(-2, -1)))


@pytest.mark.parametrize("quarter_turns", [0, 1, 2, 3])
def test_moving_the_robot_equals_moving_the_world_exactly(quarter_turns: int) -> None:
    aem = torch.zeros((1, MAP.size_cells, MAP.size_cells))
    aem[:, 40:120, 40:120] = random_map()[:, 40:120, 40:120]
    start = lattice_pose(0, 0, quarter_turns)
    yaw = float(start[0, 2])
    step = torch.tensor([[0.4 * math.cos(yaw), 0.4 * math.sin(yaw), 0.0]])
    moved = egocentric_crops(aem, start + step, MAP)
    shift = (-round(math.sin(yaw)) * 8, -round(math.cos(yaw)) * 8)  # (rows, cols) the world moves instead
    world_moved = egocentric_crops(torch.roll(aem, shifts=shift, dims=(1, 2)), start, MAP)
    assert torch.equal(moved, world_moved)
    # At scale 1 a 40 cm step is 8 crop rows: the old crop slides down.
    before = egocentric_crops(aem, start, MAP)
    assert torch.equal(moved[0, 0, 8:], before[0, 0, :-8])


def test_lattice_crops_are_block_means() -> None:
    aem = random_map(1)
    pose = lattice_pose(-1, 2, 0)
    crops = egocentric_crops(aem, pose, MAP)[0]
    row, col = cell_of(float(pose[0, 0]), float(pose[0, 1]))
    steps = MID - torch.arange(MAP.crop_cells)
    for crop, scale in zip(crops, MAP.crop_scales, strict=True):
        outside_is_zero = pad(aem, (MAP.size_cells,) * 4)
        padded = avg_pool2d(outside_is_zero[:, None], scale, stride=1, padding=scale // 2)[0, 0]
        # At yaw 0, crop rows go from ahead (+x, columns) and crop columns from the left (+y, rows).
        expected = padded[MAP.size_cells + row + scale * steps[None, :], MAP.size_cells + col + scale * steps[:, None]]
        torch.testing.assert_close(crop, expected, rtol=0, atol=1e-5)


def test_off_lattice_poses_interpolate_bilinearly() -> None:
    aem = random_map(2).expand(3, -1, -1)
    crops = egocentric_crops(aem, torch.tensor([[0.0, 0.0, 0.0], [0.025, 0.0, 0.0], [0.05, 0.0, 0.0]]), MAP)
    torch.testing.assert_close(crops[1], (crops[0] + crops[2]) / 2, rtol=0, atol=1e-5)
    turned = egocentric_crops(aem[:1], torch.tensor([[0.0, 0.0, 0.3]]), MAP)
    assert not torch.equal(turned[0], crops[0])
    assert turned[0, :, MID, MID].allclose(crops[0, :, MID, MID])  # the robot's own cell does not move


def test_outside_the_map_reads_unknown() -> None:
    aem = torch.ones((2, MAP.size_cells, MAP.size_cells))
    edge = (MAP.size_cells // 2) * MAP.cell_m
    crops = egocentric_crops(aem, torch.tensor([[edge, 0.0, 0.0], [3 * edge, 0.0, 0.0]]), MAP)
    at_edge = crops[0, 0]
    assert float(at_edge[: MID - 1].abs().max()) == 0.0  # ahead is beyond the east edge
    assert bool((at_edge[MID + 1 :] == 1.0).all())
    assert float(crops[1].abs().max()) == 0.0


def test_crops_are_differentiable_and_accept_the_bem() -> None:
    aem = random_map(3).requires_grad_(True)
    pose = torch.tensor([[0.1, -0.2, 1.0]])
    egocentric_crops(aem, pose, MAP).sum().backward()
    assert aem.grad is not None and float(aem.grad.abs().sum()) > 0
    bem = random_map(4) > 0
    fractions = egocentric_crops(bem, lattice_pose(1, 1, 1), MAP)
    assert fractions.dtype == torch.float32 and float(fractions.min()) >= 0 and float(fractions.max()) <= 1
    assert torch.equal(fractions, egocentric_crops(bem.float(), lattice_pose(1, 1, 1), MAP))


@pytest.mark.parametrize("quarter_turns", [0, 1, 2, 3, -1])
def test_lattice_poses_take_the_sliced_path_and_agree_with_sampling(quarter_turns: int) -> None:
    from unittest import mock

    from semantic_exploration.mapping import crops as crops_module

    aem = torch.cat([random_map(7), random_map(8)])
    # on the lattice, and one robot whose crop reaches past the map's edge
    edge = (MAP.size_cells // 2 - 3) * MAP.cell_m
    pose = torch.tensor([[0.4, -0.8, quarter_turns * math.pi / 2], [edge, 0.4, quarter_turns * math.pi / 2]])
    assert crops_module._grid_aligned(pose, MAP, None) is not None
    sliced = egocentric_crops(aem, pose, MAP)
    with mock.patch.object(crops_module, "_grid_aligned", lambda *args: None):
        sampled = egocentric_crops(aem, pose, MAP)
    torch.testing.assert_close(sliced, sampled, rtol=0, atol=1e-5)


@pytest.mark.parametrize("scale", [1, 3, 5])
def test_crops_of_a_window_equal_crops_of_the_map_it_is_pasted_into(scale: int) -> None:
    map_cfg = dataclasses.replace(MAP, crop_scales=(scale,))
    window = 47
    generator = torch.Generator().manual_seed(scale)
    evidence = torch.rand((4, window, window), generator=generator)
    # Windows ahead of, around and beside the robots, one reaching past the map's edge.
    row0 = torch.tensor([CENTRE - 5, CENTRE - 23, 150, -20])
    col0 = torch.tensor([CENTRE + 1, CENTRE - 23, CENTRE - 60, 3])
    cells = [(CENTRE, CENTRE), (CENTRE + 2, CENTRE - 7), (CENTRE + 30, CENTRE - 40), (5, 8)]
    pose = torch.tensor(
        [[(c - CENTRE) * MAP.cell_m, (r - CENTRE) * MAP.cell_m, k * math.pi / 2] for k, (r, c) in enumerate(cells)]
    )
    full = torch.zeros((4, MAP.size_cells, MAP.size_cells))
    for b in range(4):
        for i in range(window):
            for j in range(window):
                r, c = int(row0[b]) + i, int(col0[b]) + j
                if 0 <= r < MAP.size_cells and 0 <= c < MAP.size_cells:
                    full[b, r, c] = evidence[b, i, j]
                else:  # as ProjectedFrame.evidence: nothing outside the map
                    evidence[b, i, j] = 0.0
    of_window = egocentric_crops(evidence, pose, map_cfg, origin=(row0, col0))
    assert torch.equal(of_window, egocentric_crops(full, pose, map_cfg))
    assert of_window.abs().sum() > 0


@pytest.mark.parametrize("lattice", [True, False])
def test_window_crop_gradient_is_zero_with_the_crops_gradient(lattice: bool) -> None:
    window = 47
    generator = torch.Generator().manual_seed(9)
    evidence = torch.rand((5, window, window), generator=generator, requires_grad=True)
    row0 = torch.tensor([CENTRE - 5, CENTRE - 23, CENTRE - 46, 150, CENTRE + 2])
    col0 = torch.tensor([CENTRE + 1, CENTRE - 23, CENTRE - 3, 3, CENTRE - 60])
    cells = [(CENTRE, CENTRE), (CENTRE + 2, CENTRE - 7), (CENTRE - 4, CENTRE + 9), (158, 8), (CENTRE, CENTRE - 50)]
    yaw = [k * math.pi / 2 for k in range(5)] if lattice else [0.3, 1.0, 2.0, -1.2, 2.9]
    pose = torch.tensor(
        [[(c - CENTRE) * MAP.cell_m, (r - CENTRE) * MAP.cell_m, y] for (r, c), y in zip(cells, yaw, strict=True)]
    )
    origin = (row0, col0)
    path = window_crop_gradient(evidence, pose, MAP, origin)
    crops = egocentric_crops(evidence, pose, MAP, origin)
    assert path.shape == crops.shape and not path.detach().any()
    upstream = torch.randn(crops.shape, generator=generator)
    (ours,) = torch.autograd.grad(path, evidence, upstream)
    (reference,) = torch.autograd.grad(crops, evidence, upstream)
    assert reference.abs().sum() > 0
    torch.testing.assert_close(ours, reference, rtol=1e-5, atol=1e-6)  # summed in another order


@pytest.mark.parametrize("gradient_scale", [0.1, 1.5])
def test_policy_crops_take_the_maps_values_and_the_windows_scaled_gradient(gradient_scale: float) -> None:
    window = 21
    generator = torch.Generator().manual_seed(4)
    maps = random_map(5).repeat(2, 1, 1)
    evidence = torch.rand((2, window, window), generator=generator, requires_grad=True)
    origin = (torch.tensor([CENTRE - 10, CENTRE - 3]), torch.tensor([CENTRE - 10, CENTRE - 17]))
    pose = torch.tensor([[0.0, 0.0, 0.0], [0.4, -0.2, math.pi / 2]])
    crops = crops_with_window_gradient(maps, evidence, pose, MAP, origin, gradient_scale)
    torch.testing.assert_close(crops.detach(), egocentric_crops(maps, pose, MAP), rtol=0, atol=0)
    upstream = torch.randn(crops.shape, generator=generator)
    (ours,) = torch.autograd.grad(crops, evidence, upstream)
    (reference,) = torch.autograd.grad(egocentric_crops(evidence, pose, MAP, origin), evidence, upstream)
    assert reference.abs().sum() > 0
    torch.testing.assert_close(ours, gradient_scale * reference, rtol=1e-5, atol=1e-6)
    untracked = crops_with_window_gradient(maps, evidence.detach(), pose, MAP, origin, gradient_scale)
    assert not untracked.requires_grad
    assert not crops_with_window_gradient(maps, None, pose, MAP, origin, gradient_scale).requires_grad


@pytest.mark.skipif(native.load() is None, reason="no C compiler: the kernels cannot be built")
@pytest.mark.parametrize("quarter_turns", [0, 1, 2, 3, -1])
@pytest.mark.parametrize("scales", [(1, 3, 5), (2,), (4, 1)])
def test_kernel_crops_equal_the_torch_path(quarter_turns: int, scales: tuple[int, ...], monkeypatch) -> None:
    calls = []
    kernel_path = crops_module._aligned_crops_native
    monkeypatch.setattr(crops_module, "_aligned_crops_native", lambda *a: calls.append(1) or kernel_path(*a))
    map_cfg = dataclasses.replace(MAP, crop_scales=scales)
    aem = torch.cat([random_map(s) for s in range(5)])
    # inside, at each edge and corner, and one robot far off the map
    cells = [(CENTRE, CENTRE), (3, CENTRE + 10), (CENTRE - 20, MAP.size_cells - 2), (0, 0), (-90, 400)]
    pose = torch.tensor(
        [[(c - CENTRE) * MAP.cell_m, (r - CENTRE) * MAP.cell_m, (quarter_turns + k) * math.pi / 2]
         for k, (r, c) in enumerate(cells)]
    )  # fmt: skip
    with_kernel = egocentric_crops(aem, pose, map_cfg)
    torch_ops = egocentric_crops(aem, pose, map_cfg, use_kernel=False)
    assert calls == [1] and torch.equal(with_kernel, torch_ops)
    assert with_kernel[:4].abs().sum() > 0 and not with_kernel[4].any()


def test_tracked_maps_take_the_torch_path() -> None:
    aem = random_map(3).requires_grad_()
    crops = egocentric_crops(aem, torch.tensor([[0.4, 0.0, math.pi / 2]]), MAP)
    crops.sum().backward()
    assert aem.grad is not None and aem.grad.abs().sum() > 0


@pytest.mark.skipif(native.load() is None, reason="no C compiler: the kernels cannot be built")
def test_kernel_window_crop_gradient_equals_the_torch_path() -> None:
    window = 47
    evidence = torch.rand((5, window, window), generator=torch.Generator().manual_seed(11))
    row0 = torch.tensor([CENTRE - 5, CENTRE - 23, CENTRE - 46, 150, CENTRE + 2])
    col0 = torch.tensor([CENTRE + 1, CENTRE - 23, CENTRE - 3, 3, CENTRE - 60])
    cells = [(CENTRE, CENTRE), (CENTRE + 2, CENTRE - 7), (CENTRE - 4, CENTRE + 9), (158, 8), (CENTRE, CENTRE - 50)]
    pose = torch.tensor([[(c - CENTRE) * MAP.cell_m, (r - CENTRE) * MAP.cell_m, k * math.pi / 2]
                         for k, (r, c) in enumerate(cells)])  # fmt: skip
    upstream = torch.randn((5, len(MAP.crop_scales), MAP.crop_cells, MAP.crop_cells))
    grads = []
    for use_kernel in (True, False):
        leaf = evidence.clone().requires_grad_()
        path = window_crop_gradient(leaf, pose, MAP, (row0, col0), use_kernel=use_kernel)
        assert not path.detach().any()
        (grad,) = torch.autograd.grad(path, leaf, upstream)
        grads.append(grad)
    assert grads[1].abs().sum() > 0 and torch.equal(grads[0], grads[1])
