"""OccupancyGrid codecs (round trips, numpy = torch bits), the policy input's gradient, and grid geometry."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import torch

from semantic_exploration.config import LITE
from semantic_exploration.mapping.crops import egocentric_crops
from semantic_exploration.mapping.grid import cell_centre_xy
from semantic_exploration.mapping.occupancy import (
    AEM_CODE_MAX,
    OCCUPIED,
    UNKNOWN,
    KnownMapCodes,
    crop_grid_geometry,
    crop_to_grid_rows,
    decode_aem_code,
    decode_bem,
    encode_aem,
    encode_bem,
    known_window,
    map_origin_xy,
    paste_window,
    policy_input,
)

SATURATION = LITE.map.aem_saturation


def as_kind(values: np.ndarray, kind: str) -> np.ndarray | torch.Tensor:
    return torch.from_numpy(values) if kind == "torch" else values


def to_numpy(values: np.ndarray | torch.Tensor) -> np.ndarray:
    return values.numpy() if isinstance(values, torch.Tensor) else values


@pytest.mark.parametrize("kind", ["numpy", "torch"])
def test_bem_round_trip(kind: str) -> None:
    rng = np.random.default_rng(0)
    free, bumped = rng.random((17, 23)) < 0.5, rng.random((17, 23)) < 0.1
    codes = encode_bem(as_kind(free, kind), as_kind(bumped, kind))
    assert type(codes) is type(as_kind(free, kind)) and to_numpy(codes).dtype == np.int8
    assert set(np.unique(to_numpy(codes))) <= {UNKNOWN, 0, OCCUPIED}
    decoded_free, occupied = (to_numpy(mask) for mask in decode_bem(codes))
    np.testing.assert_array_equal(occupied, bumped)
    np.testing.assert_array_equal(decoded_free, free & ~bumped)  # a bumped cell is occupied, whatever it looked like
    np.testing.assert_array_equal(to_numpy(codes) == UNKNOWN, ~free & ~bumped)


@pytest.mark.parametrize("kind", ["numpy", "torch"])
@pytest.mark.parametrize("saturation", [SATURATION, 5.0])
def test_aem_code_round_trip(kind: str, saturation: float) -> None:
    aem = np.concatenate((np.linspace(-400, 400, 2001), [0.0, 1e9, -1e9])).astype(np.float32)
    codes = encode_aem(as_kind(aem, kind), saturation)
    codes_np = to_numpy(codes)
    assert codes_np.dtype == np.int8 and codes_np.min() == -AEM_CODE_MAX and codes_np.max() == AEM_CODE_MAX
    decoded = to_numpy(decode_aem_code(codes))
    assert decoded.dtype == np.float32
    np.testing.assert_allclose(decoded, np.tanh(aem.astype(np.float64) / saturation), atol=0.5 / AEM_CODE_MAX + 1e-6)
    # Every code decodes to a value that encodes back to itself.
    all_codes = np.arange(-AEM_CODE_MAX, AEM_CODE_MAX + 1, dtype=np.int8)
    values = saturation * np.arctanh(np.clip(to_numpy(decode_aem_code(as_kind(all_codes, kind))), -0.9999, 0.9999))
    np.testing.assert_array_equal(to_numpy(encode_aem(as_kind(values.astype(np.float32), kind), saturation)), all_codes)


def test_numpy_and_torch_codes_are_bit_identical() -> None:
    aem = np.random.default_rng(1).normal(0, 60, 10_000).astype(np.float32)
    np.testing.assert_array_equal(encode_aem(aem, SATURATION), encode_aem(torch.from_numpy(aem), SATURATION).numpy())


def test_policy_input_is_the_decoded_code_with_a_tanh_gradient() -> None:
    crops = torch.randn((2, 2, 9, 9), generator=torch.Generator().manual_seed(2)) * 50
    crops.requires_grad_(True)
    value = policy_input(crops, SATURATION)
    received = decode_aem_code(encode_aem(crops.detach().numpy(), SATURATION))  # what the ROS policy node sees
    assert torch.equal(value.detach(), torch.from_numpy(received))
    value.sum().backward()
    assert crops.grad is not None and float(crops.grad.abs().min()) > 0
    expected = (1 - torch.tanh(crops.detach() / SATURATION) ** 2) / SATURATION
    torch.testing.assert_close(crops.grad, expected)


@pytest.mark.parametrize("scale", [1.0, 50.0, 400.0])
def test_policy_input_is_bit_identical_to_the_torch_codec(scale: float) -> None:
    crops = torch.randn((4, 2, 65, 65), generator=torch.Generator().manual_seed(3)) * scale
    assert torch.equal(policy_input(crops, SATURATION), decode_aem_code(encode_aem(crops, SATURATION)))


def test_map_origin_is_the_corner_of_cell_zero() -> None:
    map_cfg = LITE.map
    x0, y0 = map_origin_xy(map_cfg)
    x, y = cell_centre_xy(torch.tensor(0.0), torch.tensor(0.0), map_cfg)
    assert math.isclose(x0 + map_cfg.cell_m / 2, float(x)) and math.isclose(y0 + map_cfg.cell_m / 2, float(y))
    assert math.isclose(-x0, map_cfg.size_cells * map_cfg.cell_m / 2)


def grid_cell_xy(origin: tuple[float, float, float], resolution: float, row: int, col: int) -> np.ndarray:
    """Odom position of the centre of OccupancyGrid cell [row, col] (REP: data[row * width + col])."""
    x0, y0, yaw = origin
    gx, gy = (col + 0.5) * resolution, (row + 0.5) * resolution
    return np.array([x0 + math.cos(yaw) * gx - math.sin(yaw) * gy, y0 + math.sin(yaw) * gx + math.cos(yaw) * gy])


@pytest.mark.parametrize("scale", [1, 3])
@pytest.mark.parametrize("pose", [(0.0, 0.0, 0.0), (1.2, -0.4, math.pi / 2), (-0.37, 2.1, 2.7)])
def test_crop_grid_geometry_puts_each_cell_in_place(scale: int, pose: tuple[float, float, float]) -> None:
    crop_cells, cell_m = 9, 0.05
    origin = crop_grid_geometry(pose, crop_cells, scale, cell_m)
    rows = crop_to_grid_rows(np.arange(crop_cells * crop_cells).reshape(crop_cells, crop_cells))
    mid = (crop_cells - 1) / 2
    x, y, yaw = pose
    for grid_row in range(crop_cells):
        for grid_col in range(crop_cells):
            crop_row, crop_col = divmod(int(rows[grid_row, grid_col]), crop_cells)
            forward, left = (mid - crop_row) * scale * cell_m, (mid - crop_col) * scale * cell_m
            from_pose = np.array(
                [x + math.cos(yaw) * forward - math.sin(yaw) * left, y + math.sin(yaw) * forward + math.cos(yaw) * left]
            )
            np.testing.assert_allclose(grid_cell_xy(origin, scale * cell_m, grid_row, grid_col), from_pose, atol=1e-9)


def test_published_crop_shows_the_map_in_place() -> None:
    map_cfg = dataclasses.replace(LITE.map, cell_m=0.05, size_cells=101, crop_cells=21, crop_scales=(1,))
    aem = torch.zeros((1, map_cfg.size_cells, map_cfg.size_cells))
    aem[0, 50 + 6, 50 + 3] = -100.0  # odom (0.15, 0.30)
    pose = (0.1, 0.05, 2.0)
    crop = egocentric_crops(aem, torch.tensor([pose]), map_cfg)[0, 0]
    data = encode_aem(crop_to_grid_rows(crop), map_cfg.aem_saturation).numpy()
    origin = crop_grid_geometry(pose, map_cfg.crop_cells, 1, map_cfg.cell_m)
    row, col = np.unravel_index(np.argmin(data), data.shape)
    xy = grid_cell_xy(origin, map_cfg.cell_m, int(row), int(col))
    assert np.abs(xy - np.array([0.15, 0.30])).max() <= map_cfg.cell_m
    assert torch.equal(crop_to_grid_rows(crop_to_grid_rows(crop)), crop)


@pytest.mark.parametrize("free_dtype", [np.bool_, np.float32])  # mapper_node passes the BEM as float 0 / 1
def test_known_window_is_the_bounding_box_of_known_cells(free_dtype: type) -> None:
    free, bumped = np.zeros((41, 41), free_dtype), np.zeros((41, 41), bool)
    assert known_window(free, bumped) == (slice(20, 21), slice(20, 21))  # nothing known: the start cell
    free[10:15, 22:30] = 1
    bumped[16, 5] = True
    rows, cols = known_window(free, bumped)
    assert (rows, cols) == (slice(10, 17), slice(5, 30))
    codes = encode_bem(free, bumped)
    np.testing.assert_array_equal(paste_window(codes[rows, cols], rows.start, cols.start, 41), codes)


def test_policy_input_codes_round_trip_to_the_same_policy_input() -> None:
    import torch

    from semantic_exploration.mapping.occupancy import decode_aem_code, policy_input, policy_input_codes

    crops = torch.linspace(-300.0, 300.0, 2 * 9 * 9).view(1, 2, 9, 9)
    value = policy_input(crops, 40.0)
    codes = policy_input_codes(value)
    assert codes.dtype == torch.int8 and int(codes.min()) == -127 and int(codes.max()) == 127
    assert torch.equal(decode_aem_code(codes), value.detach())


def _full(free: np.ndarray, bumped: np.ndarray) -> tuple[tuple[slice, slice], np.ndarray]:
    rows, cols = known_window(free, bumped)
    return (rows, cols), encode_bem(free[rows, cols], bumped[rows, cols])


def test_known_map_codes_match_a_full_encoding_as_the_maps_grow_window_by_window() -> None:
    rng = np.random.default_rng(0)
    size = 41
    free, bumped = np.zeros((size, size), bool), np.zeros((size, size), bool)
    known = KnownMapCodes(size)
    assert known.update(free, bumped, (slice(0, 9), slice(0, 9))) == known_window(free, bumped)  # nothing known
    for step in range(60):
        if step % 20 == 0:  # a new episode: the maps start empty again
            free[:], bumped[:] = False, False
        row0, col0 = (int(v) for v in rng.integers(-6, size - 3, 2))  # windows reach outside the map too
        rows, cols = slice(max(row0, 0), max(row0 + 9, 0)), slice(max(col0, 0), max(col0 + 9, 0))
        free[rows, cols] |= rng.random(free[rows, cols].shape) > 0.7  # known cells stay known
        bumped_now = step % 7 == 3
        if bumped_now:
            bumped[tuple(rng.integers(0, size, 2))] = True  # anywhere: the update is told nothing about where
        changed = None if bumped_now or step % 20 == 0 else (slice(row0, row0 + 9), slice(col0, col0 + 9))
        window = known.update(free, bumped, changed)
        expected_window, expected_codes = _full(free, bumped)
        assert window == expected_window, step
        np.testing.assert_array_equal(known.codes[window], expected_codes)
        np.testing.assert_array_equal(known.codes, encode_bem(free, bumped))  # unknown outside the window


def test_known_map_codes_in_the_mapper_match_the_whole_maps_over_an_episode_with_collisions() -> None:
    """FramePlan.changed_cells holds every cell the real mapper changes: the codes kept from it equal the whole
    maps' encoding after every frame of simulated episodes (random actions, so refused moves too)."""
    from semantic_exploration.mapping.mapper import Mapper, move_report
    from semantic_exploration.sim.env import ExplorationVectorEnv

    env = ExplorationVectorEnv(LITE, num_envs=1, split="val", building_pool=1)
    mapper, rng = Mapper(LITE), np.random.default_rng(1)
    maps, known = mapper.init_maps(1), KnownMapCodes(LITE.map.size_cells)
    obs, _ = env.reset(seed=5)
    last = torch.full((1,), -1, dtype=torch.long)
    collisions = starts = 0
    for _ in range(LITE.train.episode_steps + 30):
        move = move_report(obs, last)
        plan = mapper.plan(obs["odom"], move)
        confidence = (obs["labels"] == 0).float() * 0.9 + 0.05  # the floor, seen with confidence
        with torch.no_grad():
            maps, _, _ = mapper.step_planned(maps, confidence, plan)
        free, bumped = maps.bem[0].numpy(), maps.bumped[0].numpy()
        window = known.update(free, bumped, plan.changed_cells())
        expected_window, expected_codes = _full(free, bumped)
        assert window == expected_window
        np.testing.assert_array_equal(known.codes[window], expected_codes)
        collisions += int(move.collided[0])
        starts += int(move.episode_start[0])
        last = torch.from_numpy(rng.integers(0, 6, 1))
        obs = env.step(last.numpy())[0]  # after an episode's last frame: the next one's first
    assert collisions > 0 and starts >= 2
