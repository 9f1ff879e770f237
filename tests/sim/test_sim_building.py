"""Procedural buildings: determinism, splits, sizes, connectivity, speed."""

import time

import numpy as np
import pytest

from semantic_exploration.sim.building import (
    REGION_CORRIDOR,
    REGION_ROOM,
    SPLIT_SEEDS,
    generate_building,
    rectangular_room,
    robot_centres,
    split_seed,
)
from semantic_exploration.sim.classes import FINE_TO_SUPER, NUM_SUPER_CLASSES, FineClass, SuperClass


def test_class_tables():
    assert NUM_SUPER_CLASSES == 4
    assert FINE_TO_SUPER[FineClass.FLOOR] == SuperClass.FLOOR
    assert FINE_TO_SUPER[FineClass.DOOR] == SuperClass.STRUCTURE
    assert FINE_TO_SUPER[FineClass.BOOKCASE] == SuperClass.FURNITURE
    assert FINE_TO_SUPER[FineClass.BOARD] == SuperClass.CLUTTER
    assert FINE_TO_SUPER.dtype == np.uint8


def test_same_seed_same_building():
    a, b = generate_building(123), generate_building(123)
    for name in ("height_m", "fine_class", "material", "region_kind", "region_id", "inset_class"):
        assert np.array_equal(getattr(a, name), getattr(b, name))
    assert a.ceiling_m == b.ceiling_m
    assert not np.array_equal(generate_building(124).fine_class.shape, a.fine_class.shape) or not np.array_equal(
        generate_building(124).fine_class, a.fine_class
    )


def test_splits_are_disjoint():
    ranges = [set(r) for r in SPLIT_SEEDS.values()]
    assert all(not (x & y) for i, x in enumerate(ranges) for y in ranges[i + 1 :])
    assert split_seed("test", 3) == SPLIT_SEEDS["test"][3]
    with pytest.raises(IndexError):
        split_seed("val", len(SPLIT_SEEDS["val"]))


@pytest.mark.parametrize("index", [0, 1, 2, 3])
def test_building_layout(index):
    start = time.perf_counter()
    b = generate_building(split_seed("train", index))
    assert time.perf_counter() - start < 1.0
    assert b.height_m.dtype == np.float32 and b.fine_class.dtype == np.uint8 and b.region_id.dtype == np.int16
    inside = b.region_kind != 0
    assert np.array_equal(inside, b.free)
    floor_area = (b.free | ((b.height_m > 0) & (b.height_m < b.ceiling_m))).sum() * b.cell_m**2
    assert 150 <= floor_area <= 1500
    assert 2.6 <= b.ceiling_m <= 3.0
    assert (b.height_m[b.fine_class == FineClass.WALL] == b.ceiling_m).all()
    assert (b.height_m[b.free] == 0).all() and (b.height_m[~b.free] > 0).all()
    # The grid's border is solid, so nothing leads outside.
    assert not b.free[[0, -1], :].any() and not b.free[:, [0, -1]].any()
    for cls in (FineClass.TABLE, FineClass.CHAIR, FineClass.DOOR, FineClass.CLUTTER):
        assert (b.fine_class == cls).any()


@pytest.mark.parametrize("index", [0, 5])
def test_reachable_space_is_one_piece(index):
    b = generate_building(split_seed("val", index))
    centres = robot_centres(b.free, 0.18, b.cell_m)
    reachable = b.reachable_centres(0.18)
    # Everything but stray single cells of the robot-centre space is mutually reachable.
    assert reachable.sum() >= 0.995 * centres.sum()
    rooms, corridors = b.start_cells("room", 0.18), b.start_cells("corridor", 0.18)
    assert len(rooms) > 0 and len(corridors) > 0
    assert (b.region_kind[rooms[:, 0], rooms[:, 1]] == REGION_ROOM).all()
    assert (b.region_kind[corridors[:, 0], corridors[:, 1]] == REGION_CORRIDOR).all()
    # Every room has reachable cells (its door opens onto the connected space).
    room_ids = np.unique(b.region_id[b.region_kind == REGION_ROOM])
    reached_ids = np.unique(b.region_id[reachable & (b.region_kind == REGION_ROOM)])
    assert set(room_ids) == set(reached_ids)


def test_world_to_cell_and_rectangular_room():
    b = rectangular_room(4.0, 3.0, boxes=((1.0, 1.0, 1.5, 1.5, 0.7, FineClass.TABLE),))
    assert b.shape == (62, 82)
    assert np.array_equal(b.world_to_cell(np.array([[0.051, 0.0], [1.24, 1.01]])), [[0, 1], [20, 24]])
    assert b.fine_class[25, 25] == FineClass.TABLE and b.height_m[25, 25] == np.float32(0.7)
    assert np.allclose(b.cell_centre(np.array([0, 1])), [0.075, 0.025])
