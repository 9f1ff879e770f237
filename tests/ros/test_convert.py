"""Message <-> array conversions and their validation."""

import dataclasses
import math

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Pose, PoseStamped, PoseWithCovariance, Quaternion
from nav_msgs.msg import MapMetaData, OccupancyGrid, Odometry
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import Image
from std_msgs.msg import Header

from semantic_exploration.config import LITE
from semantic_exploration.mapping.occupancy import window_origin_xy
from semantic_exploration.ros import convert

HEADER = convert.header(Time(sec=3, nanosec=7), "camera_optical_frame")
MAP = dataclasses.replace(LITE.map, cell_m=0.05, size_cells=641)
"""The paper's 5 cm grid, which the window tests' numbers are written for."""


@pytest.mark.parametrize(
    ("encoding", "array"),
    [
        ("rgb8", np.random.default_rng(0).integers(0, 255, (5, 7, 3), dtype=np.uint8)),
        ("mono8", np.random.default_rng(1).integers(0, 4, (5, 7), dtype=np.uint8)),
        ("32FC1", np.random.default_rng(2).random((5, 7), dtype=np.float32)),
    ],
)
def test_image_round_trip(encoding: str, array: np.ndarray) -> None:
    msg = convert.image_msg(array, encoding, HEADER)
    assert msg.header.stamp.sec == 3 and msg.encoding == encoding
    np.testing.assert_array_equal(convert.array_from_image(msg, encoding, (5, 7)), array)


def test_bad_images_are_explained() -> None:
    msg = convert.image_msg(np.zeros((4, 4, 3), np.uint8), "rgb8", HEADER)
    with pytest.raises(convert.BadMessage, match="encoding"):
        convert.array_from_image(msg, "32FC1")
    with pytest.raises(convert.BadMessage, match="expected 8x8"):
        convert.array_from_image(msg, "rgb8", (8, 8))
    msg.data = bytes(10)
    with pytest.raises(convert.BadMessage, match="bytes"):
        convert.array_from_image(msg, "rgb8")


@pytest.mark.parametrize("yaw", [0.0, math.pi / 2, -math.pi / 2, 3.0, -3.0])
def test_odometry_round_trip(yaw: float) -> None:
    pose = np.array([1.25, -0.4, yaw])
    decoded = convert.pose_from_odometry(convert.odometry_msg(pose, HEADER))
    np.testing.assert_allclose(decoded, pose, atol=1e-12)


def test_nan_pose_is_rejected() -> None:
    msg = convert.odometry_msg(np.array([0.0, 0.0, 0.0]), HEADER)
    msg.pose.pose.position.x = float("nan")
    with pytest.raises(convert.BadMessage, match="NaN"):
        convert.pose_from_odometry(msg)
    msg.pose.pose.position.x = 0.0
    msg.pose.pose.orientation.w = 3.0
    with pytest.raises(convert.BadMessage, match="unit quaternion"):
        convert.pose_from_odometry(msg)


def test_occupancy_grid_round_trip() -> None:
    data = np.random.default_rng(3).integers(-1, 101, (6, 9)).astype(np.int8)
    msg = convert.occupancy_grid_msg(data, 0.05, (-1.0, 2.0, 0.5), HEADER)
    assert (msg.info.width, msg.info.height) == (9, 6)
    np.testing.assert_array_equal(convert.array_from_occupancy_grid(msg, (6, 9)), data)
    with pytest.raises(convert.BadMessage, match="expected"):
        convert.array_from_occupancy_grid(msg, (9, 6))


@pytest.mark.parametrize(
    "window", [(slice(0, 641), slice(0, 641)), (slice(300, 341), slice(310, 388)), (slice(5, 6), slice(7, 8))]
)
def test_map_window_round_trip(window: tuple[slice, slice]) -> None:
    map_cfg = MAP
    codes = np.random.default_rng(4).choice(np.array([-1, 0, 100], np.int8), (map_cfg.size_cells,) * 2)
    rows, cols = window
    origin = (*window_origin_xy(map_cfg, rows.start, cols.start), 0.0)
    msg = convert.occupancy_grid_msg(codes[rows, cols], map_cfg.cell_m, origin, HEADER)
    part, row0, col0 = convert.map_window_from_grid(msg, map_cfg)
    assert (row0, col0) == (rows.start, cols.start)
    np.testing.assert_array_equal(part, codes[rows, cols])
    full = convert.full_map_from_grid(msg, map_cfg)
    np.testing.assert_array_equal(full[rows, cols], codes[rows, cols])
    outside = np.ones(full.shape, bool)
    outside[rows, cols] = False
    assert (full[outside] == -1).all()


@pytest.mark.parametrize(
    ("resolution", "origin", "shape", "error"),
    [
        (0.1, (0.0, 0.0, 0.0), (4, 4), "resolution"),
        (0.05, (0.0, 0.0, 0.3), (4, 4), "rotated"),
        (0.05, (0.012, 0.0, 0.0), (4, 4), "corner"),
        (0.05, (15.0, 0.0, 0.0), (4, 40), "outside"),
        (0.05, (-17.0, 0.0, 0.0), (4, 4), "outside"),
    ],
)
def test_map_window_rejects_grids_that_are_no_window_of_the_map(resolution, origin, shape, error) -> None:
    x, y = window_origin_xy(MAP, 320, 320)
    msg = convert.occupancy_grid_msg(np.zeros(shape, np.int8), resolution, (x + origin[0], y, origin[2]), HEADER)
    with pytest.raises(convert.BadMessage, match=error):
        convert.map_window_from_grid(msg, MAP)


def test_camera_info_matches_the_camera() -> None:
    msg = convert.camera_info_msg(LITE.camera, HEADER)
    assert (msg.width, msg.height) == (LITE.camera.width, LITE.camera.height)
    np.testing.assert_allclose(np.array(msg.k).reshape(3, 3), LITE.camera.intrinsics())


def _constructed(msg_type: type, **fields: object) -> object:
    """The message as its generated constructor builds it (defaults first, then the fields)."""
    msg = msg_type()
    for name, value in fields.items():
        setattr(msg, name, value)
    return msg


@pytest.mark.parametrize(
    ("built", "constructed"),
    [
        (
            lambda: convert.header(Time(sec=3, nanosec=7), "odom"),
            lambda: _constructed(Header, stamp=Time(sec=3, nanosec=7), frame_id="odom"),
        ),
        (lambda: convert.stamp_of_ns(3_000_000_007), lambda: Time(sec=3, nanosec=7)),
        (lambda: convert.planar_pose(1.5, -2.0, 0.3), lambda: _planar_pose_constructed(1.5, -2.0, 0.3)),
        (
            lambda: convert.odometry_msg(np.array([1.5, -2.0, 0.3]), HEADER),
            lambda: _constructed(
                Odometry,
                header=HEADER,
                child_frame_id="base_link",
                pose=_constructed(PoseWithCovariance, pose=_planar_pose_constructed(1.5, -2.0, 0.3)),
            ),
        ),
        (
            lambda: convert.occupancy_grid_msg(
                np.arange(-1, 11, dtype=np.int8).reshape(3, 4), 0.1, (1.5, -2.0, 0.3), HEADER
            ),
            lambda: _constructed(
                OccupancyGrid,
                header=HEADER,
                info=_constructed(
                    MapMetaData,
                    map_load_time=HEADER.stamp,
                    resolution=0.1,
                    width=4,
                    height=3,
                    origin=_planar_pose_constructed(1.5, -2.0, 0.3),
                ),
                data=bytes(np.arange(-1, 11, dtype=np.int8)),
            ),
        ),
        (
            lambda: convert.image_msg(np.arange(24, dtype=np.uint8).reshape(2, 4, 3), "rgb8", HEADER),
            lambda: _constructed(
                Image, header=HEADER, height=2, width=4, encoding="rgb8", step=12, data=bytes(range(24))
            ),
        ),
        (
            lambda: convert.pose_stamped(np.array([1.5, -2.0, 0.3]), HEADER),
            lambda: _constructed(PoseStamped, header=HEADER, pose=_planar_pose_constructed(1.5, -2.0, 0.3)),
        ),
    ],
    ids=["header", "stamp", "pose", "odometry", "occupancy_grid", "image", "pose_stamped"],
)
def test_built_messages_equal_and_serialise_as_constructed_ones(built, constructed) -> None:
    fast, slow = built(), constructed()
    assert type(fast) is type(slow)
    assert fast == slow
    # Through the C type support and back (bytes are not compared: CDR padding is left uninitialised).
    round_trip = [deserialize_message(serialize_message(msg), type(msg)) for msg in (fast, slow)]
    assert round_trip[0] == round_trip[1]
    assert repr(fast) == repr(slow)


def _planar_pose_constructed(x: float, y: float, yaw: float) -> Pose:
    pose = Pose()
    pose.position.x, pose.position.y = x, y
    pose.orientation = Quaternion(z=math.sin(yaw / 2.0), w=math.cos(yaw / 2.0))
    return pose


def test_build_still_converts_each_field_through_its_setter() -> None:
    msg = convert.build(OccupancyGrid, header=HEADER, info=MapMetaData(), data=b"\x01\xff")
    assert list(msg.data) == [1, -1]  # bytes became the int8 array the constructor would have made


def test_build_wants_every_field() -> None:
    with pytest.raises(TypeError, match="every field"):
        convert.build(OccupancyGrid, header=HEADER, data=b"")
