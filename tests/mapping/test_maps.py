"""AEM/BEM update: evidence, threshold, visit bonus, bump penalty, reset, borders, exact crops, gradients."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import torch

from semantic_exploration import native
from semantic_exploration.config import LITE, MapConfig
from semantic_exploration.mapping import maps as maps_module
from semantic_exploration.mapping.crops import egocentric_crops
from semantic_exploration.mapping.maps import MapState, init_maps, reset_maps, update_maps
from semantic_exploration.mapping.projection import FloorProjector, ProjectedFrame

# The paper's AEM (cells seen as not floor stay 0); the negative evidence lite maps with has its own test.
MAP = dataclasses.replace(LITE.map, size_cells=201, crop_cells=33, projection_range_m=2.0, non_floor_evidence=0.0)
ROBOT = LITE.robot
CAMERA = dataclasses.replace(LITE.camera, width=32, height=32, pitch_deg=10.0)
CENTRE = (MAP.size_cells - 1) // 2


def flags(*values: bool) -> torch.Tensor:
    return torch.tensor(values, dtype=torch.bool)


def step(
    state: MapState,
    frame: ProjectedFrame,
    pose: torch.Tensor,
    moved: torch.Tensor | None = None,
    collided: torch.Tensor | None = None,
    attempted: torch.Tensor | None = None,
    map_cfg: MapConfig = MAP,
) -> tuple[MapState, torch.Tensor]:
    batch = pose.shape[0]
    no = torch.zeros(batch, dtype=torch.bool)
    return update_maps(
        state,
        frame,
        pose,
        no if moved is None else moved,
        no if collided is None else collided,
        pose if attempted is None else attempted,
        ROBOT,
        map_cfg,
    )


def unobserved_frame(batch: int, window: int = 5) -> ProjectedFrame:
    zeros = torch.zeros((batch, window, window))
    return ProjectedFrame(
        zeros, zeros.bool(), torch.zeros(batch, dtype=torch.long), torch.zeros(batch, dtype=torch.long)
    )


def disk_mask(x: float, y: float, map_cfg: MapConfig = MAP) -> np.ndarray:
    """[S, S] cells whose centres lie within the robot radius of (x, y), computed over the whole map."""
    rows, cols = np.mgrid[0 : map_cfg.size_cells, 0 : map_cfg.size_cells]
    centre = (map_cfg.size_cells - 1) / 2
    dx, dy = (cols - centre) * map_cfg.cell_m - x, (rows - centre) * map_cfg.cell_m - y
    return dx**2 + dy**2 <= ROBOT.radius_m**2


def test_evidence_accumulates_and_bem_thresholds_strictly() -> None:
    generator = torch.Generator().manual_seed(0)
    projector = FloorProjector(CAMERA, MAP)
    pose = torch.tensor([[0.0, 0.0, 0.0], [0.3, -0.4, 2.0]])
    confidence = torch.rand((2, CAMERA.height, CAMERA.width), generator=generator)
    frame = projector.project(confidence, pose)
    state, newly_free = step(init_maps(2, MAP), frame, pose)

    window = frame.confidence.shape[-1]
    for b in range(2):
        r0, c0 = int(frame.row0[b]), int(frame.col0[b])
        expected = torch.zeros((MAP.size_cells, MAP.size_cells))
        expected[r0 : r0 + window, c0 : c0 + window] = frame.confidence[b]
        assert torch.equal(state.aem[b], expected)
        free = torch.zeros_like(state.bem[b])
        free[r0 : r0 + window, c0 : c0 + window] = frame.observed[b] & (frame.confidence[b] > MAP.free_threshold)
        assert torch.equal(state.bem[b], free)
        assert int(newly_free[b]) == int(free.sum()) > 0

    # Exactly the threshold never frees a cell; lower confidence never forgets a free cell.
    at_threshold = dataclasses.replace(frame, confidence=torch.full_like(frame.confidence, MAP.free_threshold))
    again, newly_free = step(state, at_threshold, pose)
    assert torch.equal(again.bem, state.bem) and int(newly_free.sum()) == 0
    nothing = dataclasses.replace(frame, confidence=torch.zeros_like(frame.confidence))
    assert torch.equal(step(again, nothing, pose)[0].bem, state.bem)
    sure = dataclasses.replace(frame, confidence=torch.ones_like(frame.confidence))
    final, newly_free = step(again, sure, pose)
    assert bool((final.bem >= state.bem).all()) and torch.equal(
        final.bem.sum(dim=(1, 2)), frame.observed.sum(dim=(1, 2))
    )
    assert torch.equal(newly_free, (final.bem & ~again.bem).sum(dim=(1, 2)))


def test_non_floor_evidence_sets_seen_non_floor_apart_from_unseen_cells() -> None:
    projector = FloorProjector(CAMERA, MAP)
    pose = torch.tensor([[0.0, 0.0, 0.0]])
    confidence = torch.zeros((1, CAMERA.height, CAMERA.width))
    confidence[:, :, : CAMERA.width // 2] = 1.0  # floor on the image's left half, a wall on its right
    frame = projector.project(confidence, pose)
    signed_map = dataclasses.replace(MAP, non_floor_evidence=0.5)
    paper, _ = step(init_maps(1, MAP), frame, pose)
    signed, _ = step(init_maps(1, signed_map), frame, pose, map_cfg=signed_map)
    window = frame.confidence.shape[-1]
    r0, c0 = int(frame.row0[0]), int(frame.col0[0])
    cells = signed.aem[0, r0 : r0 + window, c0 : c0 + window]
    seen_floor = frame.observed[0] & (frame.confidence[0] == 1.0)
    seen_wall = frame.observed[0] & (frame.confidence[0] == 0.0)
    assert seen_floor.any() and seen_wall.any()
    assert torch.equal(cells[seen_floor], torch.ones(int(seen_floor.sum())))
    assert torch.equal(cells[seen_wall], torch.full((int(seen_wall.sum()),), -0.5))
    assert float(signed.aem[0].abs().sum() - cells.abs().sum()) == 0.0  # unseen cells stay 0
    assert bool((paper.aem[0, r0 : r0 + window, c0 : c0 + window][seen_wall] == 0).all())
    assert torch.equal(signed.bem, paper.bem)  # the BEM thresholds the confidence either way


def test_visit_bonus_lands_under_the_footprint_when_moved() -> None:
    pose = torch.tensor([[0.4, 0.0, 0.0], [0.4, -0.8, 1.0], [0.11, 0.07, 0.0]])
    state, _ = step(init_maps(3, MAP), unobserved_frame(3), pose, moved=flags(True, False, True))
    for b, visited in enumerate((True, False, True)):
        x, y = float(pose[b, 0]), float(pose[b, 1])
        expected = disk_mask(x, y) * (MAP.visit_bonus if visited else 0.0)
        np.testing.assert_array_equal(state.aem[b].numpy(), expected.astype(np.float32))
    assert not state.bumped.any()


def test_bump_penalty_marks_the_unreached_part_of_the_target() -> None:
    pose = torch.tensor([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    attempted = torch.tensor([[0.4, 0.0, 0.0], [0.0, 0.1, 0.0], [0.4, 0.0, 0.0]])
    state, _ = step(
        init_maps(3, MAP), unobserved_frame(3), pose, collided=flags(True, True, False), attempted=attempted
    )
    for b, collided in enumerate((True, True, False)):
        target = disk_mask(float(attempted[b, 0]), float(attempted[b, 1])) & ~disk_mask(0.0, 0.0)
        hit = target if collided else np.zeros_like(target)
        assert hit.sum() > 0 or not collided
        np.testing.assert_array_equal(state.bumped[b].numpy(), hit)
        np.testing.assert_array_equal(state.aem[b].numpy(), (hit * -MAP.bump_penalty).astype(np.float32))


def test_reset_clears_only_the_masked_robots() -> None:
    pose = torch.tensor([[0.0, 0.0, 0.0], [0.2, 0.2, 1.0]])
    attempted = pose + torch.tensor([[0.4, 0.0, 0.0], [0.0, 0.4, 0.0]])
    frame = FloorProjector(CAMERA, MAP).project(torch.ones((2, CAMERA.height, CAMERA.width)), pose)
    state, _ = step(
        init_maps(2, MAP), frame, pose, moved=flags(True, True), collided=flags(True, True), attempted=attempted
    )
    assert all(bool(m[b].any()) for m in (state.aem, state.bem, state.bumped) for b in range(2))
    cleared = reset_maps(state, flags(True, False))
    for new, old in ((cleared.aem, state.aem), (cleared.bem, state.bem), (cleared.bumped, state.bumped)):
        assert not new[0].any()
        assert torch.equal(new[1], old[1])


def test_evidence_beyond_the_border_is_dropped() -> None:
    edge = CENTRE * MAP.cell_m
    pose = torch.tensor([[edge - 0.1, 0.0, math.pi / 2], [-edge, edge, 3 * math.pi / 4], [3 * edge, 0.0, 0.0]])
    confidence = torch.ones((3, CAMERA.height, CAMERA.width), requires_grad=True)
    frame = FloorProjector(CAMERA, MAP).project(confidence, pose)
    state, newly_free = step(init_maps(3, MAP), frame, pose)
    window = torch.arange(frame.confidence.shape[-1])
    for b in range(3):
        rows = (frame.row0[b] + window)[:, None].expand(-1, len(window))
        cols = (frame.col0[b] + window)[None, :].expand(len(window), -1)
        inside = (rows >= 0) & (rows < MAP.size_cells) & (cols >= 0) & (cols < MAP.size_cells)
        expected = torch.zeros((MAP.size_cells, MAP.size_cells))
        expected[rows[inside], cols[inside]] = frame.confidence[b].detach()[inside]
        assert torch.equal(state.aem[b], expected)
        assert float(frame.confidence[b].detach().sum()) > float(expected.sum())  # something fell outside
    assert int(newly_free[2]) == 0 and not state.aem[2].any()
    crops = egocentric_crops(state.aem, pose, MAP)
    assert crops.shape == (3, len(MAP.crop_scales), MAP.crop_cells, MAP.crop_cells)

    # Each in-map observed cell contributes its confidence once: its gradient is 1; the rest is 0.
    state.aem.sum().backward()
    assert confidence.grad is not None and float(confidence.grad[2].abs().sum()) == 0.0
    assert float(confidence.grad[0].sum()) > 0


def test_gradient_of_the_aem_is_the_observed_mask() -> None:
    pose = torch.tensor([[0.1, 0.2, 0.5]])
    frame = FloorProjector(CAMERA, MAP).project(torch.full((1, CAMERA.height, CAMERA.width), 0.5), pose)
    confidence = frame.confidence.clone().requires_grad_(True)
    window_frame = dataclasses.replace(frame, confidence=confidence)
    state, _ = step(init_maps(1, MAP), window_frame, pose, moved=flags(True))
    state.aem.sum().backward()
    assert confidence.grad is not None
    assert torch.equal(confidence.grad, frame.observed.float())
    assert state.detached().aem.grad_fn is None


def test_mapped_crops_follow_lattice_turns_exactly() -> None:
    projector = FloorProjector(CAMERA, MAP)
    generator = torch.Generator().manual_seed(1)
    state = init_maps(1, MAP)
    pose = torch.zeros((1, 3))
    for action in ("forward", "turn", "forward", "forward", "turn"):
        if action == "forward":
            yaw = float(pose[0, 2])
            pose = pose + torch.tensor([[0.4 * math.cos(yaw), 0.4 * math.sin(yaw), 0.0]])
        else:
            pose = pose + torch.tensor([[0.0, 0.0, math.pi / 2]])
        confidence = torch.rand((1, CAMERA.height, CAMERA.width), generator=generator)
        state, _ = step(state, projector.project(confidence, pose), pose, moved=flags(action == "forward"))
    before = egocentric_crops(state.aem, pose, MAP)
    after = egocentric_crops(state.aem, pose + torch.tensor([[0.0, 0.0, math.pi / 2]]), MAP)
    assert torch.equal(after, torch.rot90(before, k=-1, dims=(-2, -1)))
    assert float(before[0, 0, 16, 16]) >= MAP.visit_bonus  # the robot's own cell carries its visit bonus


@pytest.mark.parametrize("non_floor_evidence", [0.0, 0.3])  # 0.3: not exact in float32
@pytest.mark.parametrize("use_kernel", [True, False])
def test_in_place_update_gives_the_out_of_place_maps(use_kernel: bool, non_floor_evidence: float, monkeypatch) -> None:
    if use_kernel and native.load() is None:
        pytest.skip("no C compiler: the kernels cannot be built")
    calls = []
    kernel_path = maps_module._update_window_native
    monkeypatch.setattr(maps_module, "_update_window_native", lambda *a: calls.append(1) or kernel_path(*a))
    projector = FloorProjector(CAMERA, MAP)
    generator = torch.Generator().manual_seed(11)
    batch = 5
    map_cfg = dataclasses.replace(MAP, non_floor_evidence=non_floor_evidence)
    copy, shared = init_maps(batch, MAP), init_maps(batch, MAP)
    for t in range(6):
        # Robots wander, one towards the map's edge so its window reaches past it.
        pose = torch.rand((batch, 3), generator=generator) * torch.tensor([3.0, 3.0, 2 * math.pi]) - 1.5
        pose[0, :2] = torch.tensor([4.6, -4.7]) + 0.1 * t
        frame = projector.project(torch.rand((batch, CAMERA.height, CAMERA.width), generator=generator), pose)
        moved = torch.rand(batch, generator=generator) < 0.5
        collided = ~moved & (torch.rand(batch, generator=generator) < 0.7)
        attempted = pose + torch.tensor([0.4, 0.0, 0.0])
        args = (frame, pose, moved, collided, attempted, ROBOT, map_cfg)
        copy, newly_copy = update_maps(copy, *args)
        shared, newly_shared = update_maps(shared, *args, in_place=True, use_kernel=use_kernel)
        assert torch.equal(newly_copy, newly_shared)
        for name in ("aem", "bem", "bumped"):
            assert torch.equal(getattr(copy, name), getattr(shared, name)), name
    assert copy.bem.sum() > 100 and copy.bumped.any()
    assert len(calls) == (6 if use_kernel else 0)
