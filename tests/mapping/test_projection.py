"""Projection P(F_t) against an independent pinhole / ray-plane model and OpenCV's homography warp."""

from __future__ import annotations

import dataclasses
import math

import cv2
import numpy as np
import pytest
import torch
from torch.nn.functional import max_pool2d

from semantic_exploration import native
from semantic_exploration.config import LITE, CameraConfig, MapConfig
from semantic_exploration.mapping.projection import FloorProjector, ground_to_camera_matrix

MAP = dataclasses.replace(LITE.map, cell_m=0.05, size_cells=641)
"""The paper's 5 cm grid, which this module's geometry is written for."""
POSE = (0.37, -0.21, 0.3)


def camera(pitch_deg: float) -> CameraConfig:
    return dataclasses.replace(LITE.camera, width=64, height=64, pitch_deg=pitch_deg)


def camera_axes_in_body(cam: CameraConfig) -> np.ndarray:
    """Rows: the camera's x (right), y (down), z (optical axis) directions in the body frame (x fwd, y left, z up)."""
    p = math.radians(cam.pitch_deg)
    return np.array([[0.0, -1.0, 0.0], [-math.sin(p), 0.0, -math.cos(p)], [math.cos(p), 0.0, -math.sin(p)]])


def pixel_ground_points(cam: CameraConfig) -> tuple[np.ndarray, np.ndarray]:
    """Body-frame (forward, left) [H, W, 2] of each pixel centre's ray hitting z = 0, and whether it does."""
    v, u = np.mgrid[0 : cam.height, 0 : cam.width].astype(np.float64)
    ray_cam = np.stack(((u - cam.cx) / cam.fx, (v - cam.cy) / cam.fy, np.ones_like(u)), axis=-1)
    ray_body = ray_cam @ camera_axes_in_body(cam)
    hits = ray_body[..., 2] < -1e-9
    t = np.where(hits, cam.mount_height_m / np.where(hits, -ray_body[..., 2], 1.0), 0.0)
    return ray_body[..., :2] * t[..., None], hits


def body_to_world(points: np.ndarray, pose: tuple[float, float, float]) -> np.ndarray:
    x, y, yaw = pose
    c, s = math.cos(yaw), math.sin(yaw)
    fwd, left = points[..., 0], points[..., 1]
    return np.stack((x + c * fwd - s * left, y + s * fwd + c * left), axis=-1)


def world_to_pixel(xy: np.ndarray, pose: tuple[float, float, float], cam: CameraConfig) -> tuple[np.ndarray, ...]:
    """(u, v, z_cam) of floor points given in the odom frame."""
    x, y, yaw = pose
    dx, dy = xy[..., 0] - x, xy[..., 1] - y
    body = np.stack(
        (
            math.cos(yaw) * dx + math.sin(yaw) * dy,
            -math.sin(yaw) * dx + math.cos(yaw) * dy,
            np.full_like(dx, -cam.mount_height_m),
        ),
        axis=-1,
    )
    p_cam = body @ camera_axes_in_body(cam).T
    z = p_cam[..., 2]
    return cam.fx * p_cam[..., 0] / z + cam.cx, cam.fy * p_cam[..., 1] / z + cam.cy, z


def window_cell_centres(frame_row0: int, frame_col0: int, size: int, map_cfg: MapConfig) -> np.ndarray:
    rows, cols = np.mgrid[0:size, 0:size]
    centre = (map_cfg.size_cells - 1) / 2
    return np.stack(((cols + frame_col0 - centre) * map_cfg.cell_m, (rows + frame_row0 - centre) * map_cfg.cell_m), -1)


def project(cam: CameraConfig, confidence: np.ndarray, pose=POSE, map_cfg: MapConfig = MAP):
    projector = FloorProjector(cam, map_cfg)
    frame = projector.project(torch.as_tensor(confidence, dtype=torch.float32)[None], torch.tensor([pose]))
    return frame, projector


@pytest.mark.parametrize("pitch_deg", [0.0, 20.0])
def test_floor_pixels_land_in_observed_cells_and_back(pitch_deg: float) -> None:
    cam = camera(pitch_deg)
    frame, projector = project(cam, np.ones((cam.height, cam.width)))
    observed = frame.observed[0].numpy()
    row0, col0 = int(frame.row0[0]), int(frame.col0[0])

    ground, hits = pixel_ground_points(cam)
    in_range = hits & (np.linalg.norm(ground, axis=-1) < MAP.projection_range_m - MAP.cell_m)
    world = body_to_world(ground[in_range], POSE)
    centre = (MAP.size_cells - 1) / 2
    rows = np.floor(world[:, 1] / MAP.cell_m + centre + 0.5).astype(int)
    cols = np.floor(world[:, 0] / MAP.cell_m + centre + 0.5).astype(int)
    # Observation is decided at the cell centre, so along the image rim a pixel's ground point can sit in a
    # cell whose centre is just out of view: check the pixels whose whole cell is in view.
    cell_xy = np.stack(((cols - centre) * MAP.cell_m, (rows - centre) * MAP.cell_m), axis=-1)
    corners = cell_xy[:, None, :] + np.array([[-1, -1], [-1, 1], [1, -1], [1, 1]]) * MAP.cell_m / 2
    u, v, z = world_to_pixel(corners, POSE, cam)
    whole_cell_in_view = ((z > 0) & (u > -0.5) & (u < cam.width - 0.5) & (v > -0.5) & (v < cam.height - 0.5)).all(1)
    assert whole_cell_in_view.mean() > 0.8 and whole_cell_in_view.sum() > cam.width * cam.height // 4
    assert observed[rows[whole_cell_in_view] - row0, cols[whole_cell_in_view] - col0].all()

    centres = window_cell_centres(row0, col0, projector.window_cells, MAP)[observed]
    u, v, z = world_to_pixel(centres, POSE, cam)
    assert (z > 0).all()
    assert (u >= -0.5 - 1e-4).all() and (u <= cam.width - 0.5 + 1e-4).all()
    assert (v >= -0.5 - 1e-4).all() and (v <= cam.height - 0.5 + 1e-4).all()
    assert (np.linalg.norm(centres - np.array(POSE[:2]), axis=-1) <= MAP.projection_range_m + 1e-5).all()


@pytest.mark.parametrize("pitch_deg", [0.0, 20.0])
def test_single_bright_pixel_lights_cells_at_its_ground_point(pitch_deg: float) -> None:
    cam = camera(pitch_deg)
    ground, hits = pixel_ground_points(cam)
    # A pixel whose floor footprint is about one cell, so "near its ground point" means within one cell.
    gap = np.where(hits, np.linalg.norm(ground - np.array([0.9, 0.1]), axis=-1), np.inf)
    v0, u0 = np.unravel_index(np.argmin(gap), gap.shape)
    image = np.zeros((cam.height, cam.width))
    image[v0, u0] = 1.0
    frame, projector = project(cam, image)
    lit = frame.confidence[0].numpy()
    row0, col0 = int(frame.row0[0]), int(frame.col0[0])
    assert (lit > 0).any()

    world = body_to_world(ground[v0, u0], POSE)
    centre = (MAP.size_cells - 1) / 2
    true_cell = np.floor(world[::-1] / MAP.cell_m + centre + 0.5) - np.array([row0, col0])
    brightest = np.array(np.unravel_index(np.argmax(lit), lit.shape))
    assert np.abs(brightest - true_cell).max() <= 1

    centres = window_cell_centres(row0, col0, projector.window_cells, MAP)
    u, v, _ = world_to_pixel(centres, POSE, cam)
    tent = np.clip(1 - np.abs(u - u0), 0, None) * np.clip(1 - np.abs(v - v0), 0, None)
    np.testing.assert_allclose(lit, tent * frame.observed[0].numpy(), atol=2e-4)


def ground_homography(cam: CameraConfig, first_row: int, first_col: int, cell_m: float) -> np.ndarray:
    """Window cell (col, row) -> pixel (u, v) for a robot at the origin with yaw 0 (col = forward, row = left),
    the window's first cell ``first_row``, ``first_col`` cells from the robot's."""
    p = math.radians(cam.pitch_deg)
    h = cam.mount_height_m
    ground_to_camera = np.array(
        [[0.0, -1.0, 0.0], [-math.sin(p), 0.0, h * math.cos(p)], [math.cos(p), 0.0, h * math.sin(p)]]
    )
    cell_to_ground = np.array([[cell_m, 0.0, first_col * cell_m], [0.0, cell_m, first_row * cell_m], [0, 0, 1.0]])
    return cam.intrinsics() @ ground_to_camera @ cell_to_ground


@pytest.mark.parametrize("pitch_deg", [0.0, 20.0])
def test_free_area_matches_opencv_homography_warp(pitch_deg: float) -> None:
    cam = camera(pitch_deg)
    image = np.zeros((cam.height, cam.width), dtype=np.float32)
    image[int(cam.height * 0.6) :, :] = 1.0
    frame, projector = project(cam, image, pose=(0.0, 0.0, 0.0))
    ours = (frame.confidence[0].numpy() > MAP.free_threshold).sum() * MAP.cell_m**2

    k = projector.window_cells
    robot_cell = (MAP.size_cells - 1) // 2  # the robot stands at the odom origin
    homography = ground_homography(cam, int(frame.row0[0]) - robot_cell, int(frame.col0[0]) - robot_cell, MAP.cell_m)
    # Replicated border and the half-pixel rim: a pixel covers [centre - 0.5, centre + 0.5].
    warped = cv2.warpPerspective(
        image, homography, (k, k), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP, borderMode=cv2.BORDER_REPLICATE
    )
    centres = window_cell_centres(int(frame.row0[0]), int(frame.col0[0]), k, MAP)
    with np.errstate(divide="ignore", invalid="ignore"):
        u, v, z = world_to_pixel(centres, (0.0, 0.0, 0.0), cam)
    # (the lite camera has cell centres exactly on its 45 deg rim, hence the tolerance)
    in_view = (z > 0) & (np.abs(u - cam.cx) <= cam.width / 2 + 1e-6) & (np.abs(v - cam.cy) <= cam.height / 2 + 1e-6)
    in_range = np.linalg.norm(centres, axis=-1) <= MAP.projection_range_m
    reference = ((warped > MAP.free_threshold) & in_view & in_range).sum() * MAP.cell_m**2
    assert reference > 0.5
    assert abs(ours - reference) / reference < 0.03


@pytest.mark.parametrize("pitch_deg", [0.0, 20.0])
def test_nothing_above_the_horizon_is_projected(pitch_deg: float) -> None:
    cam = camera(pitch_deg)
    horizon_v = cam.cy - cam.fy * math.tan(math.radians(pitch_deg))
    image = np.zeros((cam.height, cam.width))
    image[np.arange(cam.height) < horizon_v] = 1.0
    frame, _ = project(cam, image)
    assert frame.observed.any()
    assert float(frame.confidence.abs().max()) == 0.0


def test_gradient_reaches_floor_pixels_only() -> None:
    cam = camera(20.0)
    confidence = torch.full((2, cam.height, cam.width), 0.5, requires_grad=True)
    projector = FloorProjector(cam, MAP)
    frame = projector.project(confidence, torch.tensor([POSE, (1.0, 2.0, -2.0)]))
    frame.confidence.sum().backward()
    grad = confidence.grad
    assert grad is not None
    horizon_v = cam.cy - cam.fy * math.tan(math.radians(cam.pitch_deg))
    assert (grad[:, math.floor(horizon_v) :].sum(dim=(1, 2)) > 0).all()
    assert float(grad[:, : math.floor(horizon_v)].abs().sum()) == 0.0


def test_batched_equals_one_by_one() -> None:
    cam = camera(10.0)
    generator = torch.Generator().manual_seed(0)
    confidence = torch.rand((3, cam.height, cam.width), generator=generator)
    poses = torch.tensor([POSE, (-3.2, 4.05, 2.5), (0.0, 0.0, -math.pi / 2)])
    projector = FloorProjector(cam, MAP)
    batched = projector.project(confidence, poses)
    for b in range(3):
        single = projector.project(confidence[b : b + 1], poses[b : b + 1])
        torch.testing.assert_close(batched.confidence[b : b + 1], single.confidence)
        assert torch.equal(batched.observed[b : b + 1], single.observed)
        assert int(batched.row0[b]) == int(single.row0[0]) and int(batched.col0[b]) == int(single.col0[0])


@pytest.mark.parametrize("pitch_deg", [0.0, 20.0])
def test_simulated_floor_lands_where_the_depth_puts_it(pitch_deg: float) -> None:
    from semantic_exploration.sim.env import ExplorationVectorEnv

    cam = camera(pitch_deg)
    env = ExplorationVectorEnv(dataclasses.replace(LITE, camera=cam), num_envs=2, split="test", building_pool=1)
    obs, _ = env.reset(seed=3)
    assert float(obs["odom"].abs().max()) == 0.0  # the odom frame is the start pose
    floor = obs["labels"] == 0
    frame = FloorProjector(cam, MAP).project(floor.float(), obs["odom"])

    # Each floor pixel's ground point by the projection's camera model (ray / floor-plane intersection) ...
    intrinsics = torch.from_numpy(cam.intrinsics())
    v, u = torch.meshgrid(torch.arange(cam.height), torch.arange(cam.width), indexing="ij")
    pixels = torch.stack((u, v, torch.ones_like(u)), dim=-1).double()
    ground = pixels @ torch.linalg.inv(intrinsics @ ground_to_camera_matrix(cam)).T
    modelled = (ground[..., :2] / ground[..., 2:]).expand(len(floor), -1, -1, -1)
    # ... and by the simulator's z-depth (camera point -> body frame = odom frame at the start pose).
    rays = pixels @ torch.linalg.inv(intrinsics).T
    body = (obs["depth"].double()[..., None] * rays) @ torch.from_numpy(camera_axes_in_body(cam))
    true = body[..., :2]
    near = floor & (true.norm(dim=-1) < MAP.projection_range_m - MAP.cell_m)
    assert near.sum() > 20
    assert float(body[..., 2][near].add(cam.mount_height_m).abs().max()) < 1e-3  # the floor is at z = 0

    def cell(points: torch.Tensor) -> torch.Tensor:
        return torch.floor(points / MAP.cell_m + 0.5).long()

    assert int((cell(modelled[near]) - cell(true[near])).abs().max()) <= 1
    # The projected map lights (within one cell) the true ground point of almost every floor pixel.
    lit = max_pool2d(frame.confidence[:, None], 3, stride=1, padding=1)[:, 0] > 0.5
    robot, pixel_v, pixel_u = torch.nonzero(near, as_tuple=True)
    true_cells = cell(true)[robot, pixel_v, pixel_u] + (MAP.size_cells - 1) // 2  # (col, row) = (x, y)
    lit_near = lit[robot, true_cells[:, 1] - frame.row0[robot], true_cells[:, 0] - frame.col0[robot]]
    assert float(lit_near.float().mean()) > 0.99


def _on_full_map(frame, size: int) -> tuple[np.ndarray, np.ndarray]:
    """The frame's evidence and observed cells pasted into [B, S, S] maps."""
    batch, k = frame.confidence.shape[0], frame.confidence.shape[-1]
    evidence, observed = np.zeros((batch, size, size), np.float32), np.zeros((batch, size, size), bool)
    for b in range(batch):
        rows = np.arange(k) + int(frame.row0[b])
        cols = np.arange(k) + int(frame.col0[b])
        r_in, c_in = (rows >= 0) & (rows < size), (cols >= 0) & (cols < size)
        window = frame.evidence(size)[b].detach().numpy()[np.ix_(r_in, c_in)]
        evidence[b][np.ix_(rows[r_in], cols[c_in])] = window
        observed[b][np.ix_(rows[r_in], cols[c_in])] = frame.observed[b].numpy()[np.ix_(r_in, c_in)]
    return evidence, observed


@pytest.mark.parametrize("width", [64, 33, 80])
def test_view_fitted_window_projects_exactly_what_the_centred_window_does(width: int) -> None:
    cam = dataclasses.replace(LITE.camera, width=width, height=48)
    map_cfg = dataclasses.replace(MAP, size_cells=301)
    fitted, centred = FloorProjector(cam, map_cfg), FloorProjector(cam, map_cfg, fit_to_view=False)
    assert fitted.window_cells < 0.8 * centred.window_cells
    rng = np.random.default_rng(width)
    yaws = np.concatenate([np.arange(8) * math.pi / 4, rng.uniform(-math.pi, math.pi, 24)])
    xy = rng.uniform(-6.0, 6.0, (len(yaws), 2))  # some windows reach past the map's border
    xy[:4] = np.round(xy[:4] / map_cfg.cell_m) * map_cfg.cell_m  # on cell centres
    poses = torch.tensor(np.column_stack([xy, yaws]), dtype=torch.float32)
    confidence = torch.rand((len(yaws), cam.height, cam.width), generator=torch.Generator().manual_seed(width))
    a_evidence, a_observed = _on_full_map(fitted.project(confidence, poses), map_cfg.size_cells)
    b_evidence, b_observed = _on_full_map(centred.project(confidence, poses), map_cfg.size_cells)
    assert b_observed.sum() > 1000 * len(yaws)
    np.testing.assert_array_equal(a_observed, b_observed)
    np.testing.assert_array_equal(a_evidence, b_evidence)


def test_pitched_camera_keeps_the_centred_window() -> None:
    projector = FloorProjector(camera(20.0), MAP)
    assert projector.window_cells == 2 * projector.half_window + 1


@pytest.mark.skipif(native.load() is None, reason="no C compiler: the projection kernel cannot be built")
@pytest.mark.parametrize(("pitch_deg", "fit_to_view"), [(0.0, True), (0.0, False), (20.0, True)])
def test_projection_kernel_gives_the_torch_geometry(pitch_deg: float, fit_to_view: bool) -> None:
    cam = camera(pitch_deg)
    rng = np.random.default_rng(5)
    yaws = np.concatenate([np.arange(4) * math.pi / 2, rng.uniform(-math.pi, math.pi, 12)])
    xy = rng.uniform(-15.0, 15.0, (len(yaws), 2))  # some windows past the map's border
    xy[:4] = np.round(xy[:4] / 0.4) * 0.4  # lattice poses
    poses = torch.tensor(np.column_stack([xy, yaws]), dtype=torch.float32)
    confidence = torch.rand((len(yaws), cam.height, cam.width), generator=torch.Generator().manual_seed(2))
    fast = FloorProjector(cam, MAP, fit_to_view=fit_to_view)
    assert fast._kernel is not None
    reference = FloorProjector(cam, MAP, fit_to_view=fit_to_view, use_kernel=False)
    a, b = fast.project(confidence, poses), reference.project(confidence, poses)
    assert b.observed.sum() > 1000
    assert torch.equal(a.observed, b.observed)
    assert torch.equal(a.confidence, b.confidence)
    assert torch.equal(a.row0, b.row0) and torch.equal(a.col0, b.col0)


@pytest.mark.skipif(native.load() is None, reason="no C compiler: the projection kernel cannot be built")
@pytest.mark.parametrize("width", [64, 33])
def test_kernel_backward_equals_grid_sample_backward(width: int) -> None:
    cam = dataclasses.replace(camera(0.0), width=width, height=width)
    rng = np.random.default_rng(width)
    yaws = np.concatenate([np.arange(4) * math.pi / 2, rng.uniform(-math.pi, math.pi, 8)])
    poses = torch.tensor(np.column_stack([rng.uniform(-15.0, 15.0, (len(yaws), 2)), yaws]), dtype=torch.float32)
    image = torch.rand((len(yaws), width, width), generator=torch.Generator().manual_seed(3))
    upstream = None
    grads = []
    for use_kernel in (True, False):
        confidence = image.clone().requires_grad_()
        frame = FloorProjector(cam, MAP, use_kernel=use_kernel).project(confidence, poses)
        upstream = torch.randn(frame.confidence.shape, generator=torch.Generator().manual_seed(4))
        frame.confidence.backward(upstream)
        grads.append((frame.confidence.detach(), confidence.grad))
    (fast_values, fast_grad), (values, grad) = grads
    assert torch.equal(fast_values, values)
    assert grad.abs().sum() > 0 and (grad[:, : width // 3] == 0).all()  # nothing above the horizon
    torch.testing.assert_close(fast_grad, grad, rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("use_kernel", [True, False])
def test_channels_project_as_one_image_each(use_kernel: bool) -> None:
    cam = camera(0.0)
    poses = torch.tensor([POSE, (-3.2, 4.05, 2.5), (0.0, 0.0, -math.pi / 2)])
    image = torch.rand((3, 4, cam.height, cam.width), generator=torch.Generator().manual_seed(5))
    weight = torch.randn((3, 4, 1, 1), generator=torch.Generator().manual_seed(6))  # per robot and channel
    projector = FloorProjector(cam, MAP, use_kernel=use_kernel)
    channels = image.clone().requires_grad_()
    frame = projector.project(channels, poses)
    assert frame.confidence.shape[:2] == (3, 4)
    picked = frame.select([1, 3])  # robot-major: robot 0's channels 1 and 3, then robot 1's, ...
    assert picked.confidence.shape[0] == 6 and torch.equal(picked.row0, frame.row0.repeat_interleave(2))
    floor_loss = (frame.select(0).confidence * weight[:, 0]).sum()
    (floor_loss + (picked.confidence * weight[:, [1, 3]].flatten(0, 1)).sum()).backward()
    assert channels.grad is not None and float(channels.grad[:, 2].abs().sum()) == 0.0  # channel 2 unused
    for k in (0, 1, 3):
        single = image[:, k].clone().requires_grad_()
        alone = projector.project(single, poses)
        assert torch.equal(alone.confidence, frame.select(k).confidence.detach())
        assert torch.equal(alone.observed, frame.observed)
        (alone.confidence * weight[:, k]).sum().backward()
        assert single.grad is not None and single.grad.abs().sum() > 0
        torch.testing.assert_close(channels.grad[:, k], single.grad)


def test_confidence_of_the_wrong_rank_is_refused() -> None:
    cam = camera(0.0)
    with pytest.raises(ValueError, match=r"\[B, H, W\] or \[B, C, H, W\]"):
        FloorProjector(cam, MAP).project(torch.rand((cam.height, cam.width)), torch.tensor([POSE]))
