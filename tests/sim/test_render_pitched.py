"""Renderer of a pitched camera (per-pixel rays): exact floor, wall and box geometry against an independent
float64 ray model, agreement with the level path at pitch 0, determinism and batching."""

import dataclasses
import math

import numpy as np
import pytest
import torch

from semantic_exploration.config import CameraConfig
from semantic_exploration.sim import render as render_module
from semantic_exploration.sim.building import generate_building, rectangular_room, split_seed
from semantic_exploration.sim.classes import FineClass
from semantic_exploration.sim.render import SURFACE_TOP, Renderer

torch.set_num_threads(1)

CAMERA = CameraConfig(width=64, height=64, pixel_noise_std=0.0)
CEILING_M = 2.8


def pitched(pitch_deg: float, camera: CameraConfig = CAMERA) -> CameraConfig:
    return dataclasses.replace(camera, pitch_deg=pitch_deg)


def world_rays(cam: CameraConfig, yaw: float) -> np.ndarray:
    """float64 [H, W, 3]: each pixel's ray per metre of z-depth in the world frame (x east, y north, z up),
    from the optical frame (x right, y down, z forward) by the camera's axes in the body frame."""
    p = math.radians(cam.pitch_deg)
    # Rows: the camera's x (right), y (down) and z (optical axis) directions in the body frame (x fwd, y left, z up).
    axes = np.array([[0.0, -1.0, 0.0], [-math.sin(p), 0.0, -math.cos(p)], [math.cos(p), 0.0, -math.sin(p)]])
    c, s = math.cos(yaw), math.sin(yaw)
    body_to_world = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    v, u = np.mgrid[0 : cam.height, 0 : cam.width].astype(np.float64)
    ray_cam = np.stack(((u - cam.cx) / cam.fx, (v - cam.cy) / cam.fy, np.ones_like(u)), axis=-1)
    return ray_cam @ axes @ body_to_world.T


def render(building, pose, cam, generator=None):
    renderer = Renderer([building], cam, appearance_maps=True)
    out = renderer.render(torch.zeros(1, dtype=torch.int64), torch.tensor([pose]), generator)
    return out.labels[0].numpy(), out.depth[0].numpy(), out.surface[0].numpy()


@pytest.mark.parametrize("pitch_deg", [20.0, 35.0])
def test_floor_and_ceiling_depth_are_the_ray_plane_distances(pitch_deg):
    cam = pitched(pitch_deg)
    pose = (5.03, 4.96, 0.4)
    labels, depth, surface = render(rectangular_room(10.0, 10.0, ceiling_m=CEILING_M), pose, cam)
    rays = world_rays(cam, pose[2])
    h = cam.mount_height_m
    floor = labels == FineClass.FLOOR
    assert floor[-1].all() and floor.sum() > cam.width * cam.height // 3
    # Independent model: the world ray from height h meets z = 0 at z-depth h / -ray_z ...
    assert (rays[..., 2][floor] < 0).all()
    np.testing.assert_allclose(depth[floor], h / -rays[..., 2][floor], rtol=1e-4)
    # ... which is the closed form h / (sin(p) + (v - cy)/fy cos(p)) from ground_to_camera's geometry.
    p = math.radians(pitch_deg)
    v = np.broadcast_to(np.arange(cam.height, dtype=np.float64)[:, None], floor.shape)
    np.testing.assert_allclose(depth[floor], h / (math.sin(p) + (v[floor] - cam.cy) / cam.fy * math.cos(p)), rtol=1e-4)
    # Every pixel whose ray meets the floor within the room sees the floor there, from above.
    reach = np.where(rays[..., 2] < 0, h / -np.minimum(rays[..., 2], -1e-12), np.inf)
    landing = np.array(pose[:2]) + reach[..., None] * rays[..., :2]
    inside = (reach < np.inf) & (np.abs(landing - 5.05).max(axis=-1) < 4.9)
    assert inside.sum() > 1000 and floor[inside].all() and (surface[inside] == SURFACE_TOP).all()
    ceiling = labels == FineClass.CEILING
    if ceiling.any():
        np.testing.assert_allclose(depth[ceiling], (CEILING_M - h) / rays[..., 2][ceiling], rtol=1e-4)
    assert not (labels[0] == FineClass.FLOOR).any()


@pytest.mark.parametrize("pitch_deg", [20.0, 35.0])
def test_wall_depth_and_rows(pitch_deg):
    cam = pitched(pitch_deg)
    labels, depth, _ = render(rectangular_room(10.0, 10.0, ceiling_m=CEILING_M), (5.05, 5.05, 0.0), cam)
    rays = world_rays(cam, 0.0)
    h = cam.mount_height_m
    # The east wall face at x = 10.05, 5 m ahead: a pixel sees it at z-depth 5 / forward_v where its ray
    # is between floor and ceiling there.
    t = 5.0 / rays[..., 0]
    z = h + t * rays[..., 2]
    central = np.zeros(labels.shape, bool)
    central[:, 16:48] = True
    expected = central & (z > 0.01) & (z < CEILING_M - 0.01)
    assert expected.sum() > 100
    assert (labels[expected] == FineClass.WALL).all()
    np.testing.assert_allclose(depth[expected], t[expected], rtol=1e-4)
    # Horizon-level row (ray closest to horizontal): the wall at 5 m, z-depth 5 / cos(pitch) there.
    horizon_v = cam.cy - cam.fy * math.tan(math.radians(pitch_deg))
    row = round(horizon_v)
    assert (labels[row, 16:48] == FineClass.WALL).all()
    forward = math.cos(math.radians(pitch_deg)) - (row - cam.cy) / cam.fy * math.sin(math.radians(pitch_deg))
    np.testing.assert_allclose(depth[row, 16:48], 5.0 / forward, rtol=1e-4)
    # Below the wall's base the floor, above its top the ceiling.
    assert (labels[central & (z < -0.01)] == FineClass.FLOOR).all()
    assert (labels[central & (z > CEILING_M + 0.01)] == FineClass.CEILING).all()


def ray_box(origin: np.ndarray, rays: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """z-depth [H, W] where each ray enters the box [lo, hi] (slab method, float64), inf where it misses."""
    with np.errstate(divide="ignore", invalid="ignore"):
        t0 = (lo - origin) / rays
        t1 = (hi - origin) / rays
    near = np.nanmax(np.minimum(t0, t1), axis=-1)
    far = np.nanmin(np.maximum(t0, t1), axis=-1)
    return np.where((near <= far) & (far > 0), np.maximum(near, 0.0), np.inf)


@pytest.mark.parametrize("pitch_deg", [20.0, 35.0])
@pytest.mark.parametrize("box_height", [0.3, 1.2])
def test_box_occupies_its_pixels(pitch_deg, box_height):
    cam = pitched(pitch_deg)
    x0, y0, x1, y1 = 2.05, 4.55, 2.55, 5.75
    room = rectangular_room(10.0, 10.0, ceiling_m=CEILING_M, boxes=((x0, y0, x1, y1, box_height, FineClass.TABLE),))
    pose = (1.02, 5.07, 0.15)
    labels, depth, surface = render(room, pose, cam)
    rays = world_rays(cam, pose[2])
    origin = np.array([pose[0], pose[1], cam.mount_height_m])
    enter = ray_box(origin, rays, np.array([x0, y0, 0.0]), np.array([x1, y1, box_height]))
    box = labels == FineClass.TABLE
    expected = enter < np.inf
    assert expected.sum() > 100
    assert (box == expected).all()
    np.testing.assert_allclose(depth[box], enter[box], rtol=1e-4)
    # The top of a box lower than the camera is seen from above, a tall box's only by its faces.
    top = box & (surface == SURFACE_TOP)
    hit_z = cam.mount_height_m + depth * rays[..., 2]
    if box_height < cam.mount_height_m:
        assert top.sum() > 20
        np.testing.assert_allclose(hit_z[top], box_height, atol=1e-4)
    else:
        assert not top.any()


def test_level_camera_per_pixel_path_matches_the_level_path():
    b = generate_building(split_seed("test", 0))
    cells = b.start_cells("any", 0.18)
    poses = torch.tensor(
        [[*b.cell_centre(cells[i]), yaw] for i, yaw in [(100, 0.0), (500, 1.3), (900, -2.2), (1500, 0.7)]],
        dtype=torch.float32,
    )
    index = torch.zeros(len(poses), dtype=torch.int64)
    for cam in (CameraConfig(width=48, height=33), CameraConfig(width=40, height=40, hfov_deg=70.0)):
        renderer = Renderer([b], cam, appearance_maps=True)
        level = renderer.render(index, poses, torch.Generator().manual_seed(5))
        per_pixel = renderer.render_per_pixel(index, poses, torch.Generator().manual_seed(5))
        for name in ("rgb", "labels", "depth", "material", "surface"):
            assert torch.equal(getattr(level, name), getattr(per_pixel, name)), name


def test_pitched_is_deterministic_and_batches(monkeypatch):
    buildings = [generate_building(split_seed("test", i)) for i in range(2)]
    poses = []
    for b in buildings:
        x, y = b.cell_centre(b.start_cells("room", 0.18)[50])
        poses.append([x, y, 0.5])
    cam = pitched(25.0, CameraConfig(width=32, height=24))
    renderer = Renderer(buildings, cam)
    index, batch = torch.tensor([1, 0, 1]), torch.tensor([poses[1], poses[0], [poses[1][0], poses[1][1], -1.0]])
    first = renderer.render(index, batch, torch.Generator().manual_seed(3))
    again = renderer.render(index, batch, torch.Generator().manual_seed(3))
    other = renderer.render(index, batch, torch.Generator().manual_seed(4))
    clean = renderer.render(index, batch)
    assert torch.equal(first.rgb, again.rgb) and torch.equal(first.depth, again.depth)
    assert not torch.equal(first.rgb, other.rgb)
    assert torch.equal(first.labels, clean.labels) and torch.equal(first.depth, clean.depth)
    assert first.rgb.shape == (3, 24, 32, 3) and first.depth.dtype == torch.float32
    assert float(first.depth.min()) > 0 and float(first.depth.max()) <= cam.max_depth_m
    # Frame by frame (one frame per marching chunk) and building by building: the same images.
    monkeypatch.setattr(render_module, "_PIXEL_CHUNK", 1)
    for j in range(3):
        b = int(index[j])
        alone = Renderer([buildings[b]], cam).render(torch.zeros(1, dtype=torch.int64), batch[j : j + 1])
        assert torch.equal(clean.labels[j], alone.labels[0]) and torch.equal(clean.rgb[j], alone.rgb[0])
        assert torch.equal(clean.depth[j], alone.depth[0])
