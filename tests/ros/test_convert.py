"""Message <-> array conversions and their validation."""

import math

import numpy as np
import pytest
from builtin_interfaces.msg import Time

from semantic_exploration.config import LITE
from semantic_exploration.ros import convert

HEADER = convert.header(Time(sec=3, nanosec=7), "camera_optical_frame")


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


def test_camera_info_matches_the_camera() -> None:
    msg = convert.camera_info_msg(LITE.camera, HEADER)
    assert (msg.width, msg.height) == (LITE.camera.width, LITE.camera.height)
    np.testing.assert_allclose(np.array(msg.k).reshape(3, 3), LITE.camera.intrinsics())
