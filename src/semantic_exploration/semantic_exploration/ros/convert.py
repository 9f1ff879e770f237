"""Conversions between ROS messages and numpy arrays, with the validation every node needs.

Each ``*_from_msg`` raises :class:`BadMessage` with a sentence saying what is wrong; nodes log it and
drop the message, they never crash on bad input.
"""

from __future__ import annotations

import math
import os
from typing import Any, TypeVar

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import (
    Point,
    Pose,
    PoseStamped,
    PoseWithCovariance,
    Quaternion,
    Twist,
    TwistWithCovariance,
    Vector3,
)
from nav_msgs.msg import MapMetaData, OccupancyGrid, Odometry
from sensor_msgs.msg import CameraInfo, Image
from std_msgs.msg import Header

from semantic_exploration.config import CameraConfig, MapConfig
from semantic_exploration.mapping.occupancy import (
    encode_bem,
    known_window,
    map_origin_xy,
    paste_window,
    window_origin_xy,
)


class BadMessage(ValueError):
    """A message that cannot be used; the text says why."""


# encoding -> (channels, numpy dtype)
_ENCODINGS: dict[str, tuple[int, np.dtype]] = {
    "rgb8": (3, np.dtype(np.uint8)),
    "mono8": (1, np.dtype(np.uint8)),
    "32FC1": (1, np.dtype(np.float32)),
}


Message = TypeVar("Message")

_CHECK_FIELDS = os.environ.get("ROS_PYTHON_CHECK_FIELDS", "") == "1"
"""Whether generated messages type-check their fields, as rosidl_generator_py decides it (off unless set)."""


def build(msg_type: type[Message], **fields: Any) -> Message:
    """``msg_type(**fields)`` with every field given, without the generated ``__init__``'s waste: it builds a
    default for each field even when one is passed (``kwargs.get('header', Header())``), so an OccupancyGrid first
    built a Header, MapMetaData and Pose to throw away (measured: a crop grid in about half the time with this;
    building messages was about a tenth of the composed graph's per-step overhead). Each field still goes through
    the message's own setter (its conversions; its checks under ROS_PYTHON_CHECK_FIELDS=1); only the defaults are
    skipped, so every field must be given."""
    if fields.keys() != _field_names(msg_type):
        raise TypeError(f"build({msg_type.__name__}) needs every field: {sorted(_field_names(msg_type))}")
    msg = msg_type.__new__(msg_type)
    msg._check_fields = _CHECK_FIELDS  # type: ignore[attr-defined]
    for name, value in fields.items():
        setattr(msg, name, value)
    return msg


_FIELD_NAMES: dict[type, frozenset[str]] = {}
"""Field names by message class: a plain dict, as functools.cache's typing refuses a message class as a key."""


def _field_names(msg_type: type) -> frozenset[str]:
    names = _FIELD_NAMES.get(msg_type)
    if names is None:
        names = _FIELD_NAMES[msg_type] = frozenset(msg_type.get_fields_and_field_types())  # type: ignore[attr-defined]
    return names


def header(stamp: Time, frame_id: str) -> Header:
    """A Header with the given stamp and frame."""
    return build(Header, stamp=stamp, frame_id=frame_id)


def stamp_ns(stamp: Time) -> int:
    """A builtin_interfaces/Time in integer nanoseconds."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def stamp_of_ns(ns: int) -> Time:
    """Integer nanoseconds as builtin_interfaces/Time."""
    return build(Time, sec=int(ns // 1_000_000_000), nanosec=int(ns % 1_000_000_000))


def image_msg(array: np.ndarray, encoding: str, msg_header: Header) -> Image:
    """An Image holding ``array`` ([H, W, 3] uint8 for rgb8, [H, W] for mono8 / 32FC1)."""
    channels, dtype = _ENCODINGS[encoding]
    data = np.ascontiguousarray(array, dtype=dtype)
    height, width = data.shape[:2]
    return build(
        Image,
        header=msg_header,
        height=height,
        width=width,
        encoding=encoding,
        is_bigendian=0,
        step=width * channels * dtype.itemsize,
        data=data.tobytes(),
    )


def array_from_image(msg: Image, encoding: str, size: tuple[int, int] | None = None) -> np.ndarray:
    """The pixels of ``msg`` as an array, checking its encoding, size and layout."""
    if msg.encoding != encoding:
        raise BadMessage(f"image encoding is {msg.encoding!r}, expected {encoding!r}")
    if size is not None and (msg.height, msg.width) != tuple(size):
        raise BadMessage(f"image is {msg.width}x{msg.height}, expected {size[1]}x{size[0]}")
    channels, dtype = _ENCODINGS[encoding]
    row_bytes = msg.width * channels * dtype.itemsize
    if msg.step != row_bytes:
        raise BadMessage(f"image step is {msg.step}, expected {row_bytes} for {msg.width} px of {encoding}")
    if len(msg.data) != row_bytes * msg.height:
        raise BadMessage(f"image data has {len(msg.data)} bytes, expected {row_bytes * msg.height}")
    if msg.is_bigendian and dtype.itemsize > 1:
        raise BadMessage("big-endian images are not supported")
    array = np.frombuffer(bytes(msg.data), dtype=dtype)
    shape = (msg.height, msg.width, channels) if channels > 1 else (msg.height, msg.width)
    return array.reshape(shape)


def camera_info_msg(camera: CameraConfig, msg_header: Header) -> CameraInfo:
    """CameraInfo matching the simulator's pinhole camera (no distortion)."""
    k = camera.intrinsics()
    msg = CameraInfo(header=msg_header, width=camera.width, height=camera.height, distortion_model="plumb_bob")
    msg.d = [0.0] * 5
    msg.k = k.flatten().tolist()
    msg.r = np.eye(3).flatten().tolist()
    msg.p = np.hstack([k, np.zeros((3, 1))]).flatten().tolist()
    return msg


def quaternion_of_yaw(yaw: float) -> Quaternion:
    """A rotation about z."""
    return build(Quaternion, x=0.0, y=0.0, z=math.sin(yaw / 2.0), w=math.cos(yaw / 2.0))


def yaw_of_quaternion(q: Quaternion) -> float:
    """The heading of a quaternion (rotation about z of its x axis)."""
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def planar_pose(x: float, y: float, yaw: float) -> Pose:
    """A Pose on the floor plane."""
    return build(Pose, position=build(Point, x=float(x), y=float(y), z=0.0), orientation=quaternion_of_yaw(float(yaw)))


def _zero_twist() -> TwistWithCovariance:
    zero = {"x": 0.0, "y": 0.0, "z": 0.0}
    twist = build(Twist, linear=build(Vector3, **zero), angular=build(Vector3, **zero))
    return build(TwistWithCovariance, twist=twist, covariance=np.zeros(36))


def odometry_msg(pose_xyyaw: np.ndarray, msg_header: Header, child_frame_id: str = "base_link") -> Odometry:
    """Odometry reporting a planar pose (x, y, yaw) in ``msg_header.frame_id``."""
    return build(
        Odometry,
        header=msg_header,
        child_frame_id=child_frame_id,
        pose=build(PoseWithCovariance, pose=planar_pose(*pose_xyyaw[:3]), covariance=np.zeros(36)),
        twist=_zero_twist(),
    )


def pose_from_odometry(msg: Odometry) -> np.ndarray:
    """(x, y, yaw) float64 of an Odometry message; rejects NaN/inf and non-unit quaternions."""
    p, q = msg.pose.pose.position, msg.pose.pose.orientation
    if not all(map(math.isfinite, (p.x, p.y, p.z, q.x, q.y, q.z, q.w))):  # plain floats: numpy costs more on 7
        raise BadMessage("odometry pose contains NaN or inf")
    norm = math.sqrt(q.x**2 + q.y**2 + q.z**2 + q.w**2)
    if abs(norm - 1.0) > 1e-3:
        raise BadMessage(f"odometry orientation is not a unit quaternion (norm {norm:.4f})")
    return np.array([p.x, p.y, yaw_of_quaternion(q)], dtype=np.float64)


def occupancy_grid_msg(
    data_int8: np.ndarray, resolution: float, origin_xyyaw: tuple[float, float, float], msg_header: Header
) -> OccupancyGrid:
    """An OccupancyGrid of int8 ``data_int8`` [rows, cols], already in OccupancyGrid row order."""
    rows, cols = data_int8.shape
    info = build(
        MapMetaData,
        map_load_time=msg_header.stamp,
        resolution=float(resolution),
        width=cols,
        height=rows,
        origin=planar_pose(*origin_xyyaw),
    )
    return build(
        OccupancyGrid, header=msg_header, info=info, data=np.ascontiguousarray(data_int8, dtype=np.int8).tobytes()
    )


def array_from_occupancy_grid(msg: OccupancyGrid, shape: tuple[int, int] | None = None) -> np.ndarray:
    """The int8 cells of an OccupancyGrid as [rows, cols], checking its size."""
    rows, cols = msg.info.height, msg.info.width
    if shape is not None and (rows, cols) != tuple(shape):
        raise BadMessage(f"grid is {cols}x{rows}, expected {shape[1]}x{shape[0]}")
    if len(msg.data) != rows * cols:
        raise BadMessage(f"grid data has {len(msg.data)} cells, expected {rows * cols}")
    raw = msg.data
    buffer = raw.tobytes() if hasattr(raw, "tobytes") else bytes(np.asarray(raw, dtype=np.int8))
    return np.frombuffer(buffer, dtype=np.int8).reshape(rows, cols)


def known_map_msg(bem: np.ndarray, bumped: np.ndarray, map_cfg: MapConfig, msg_header: Header) -> OccupancyGrid:
    """The OccupancyGrid that /map carries: only the window of known cells of the [S, S] BEM and bumped
    masks (a grid that grows as the robot explores, as SLAM nodes publish), placed in the map's frame.
    :func:`map_window_from_grid` reads it back."""
    rows, cols = known_window(bem, bumped)
    return map_window_msg(encode_bem(bem[rows, cols], bumped[rows, cols]), rows.start, cols.start, map_cfg, msg_header)


def map_window_msg(codes: np.ndarray, row0: int, col0: int, map_cfg: MapConfig, msg_header: Header) -> OccupancyGrid:
    """The OccupancyGrid of the window ``codes`` (int8 [rows, cols]) of the allocentric map whose first cell is
    [row0, col0], placed in the map's frame (as :func:`known_map_msg` builds it from the maps)."""
    return occupancy_grid_msg(codes, map_cfg.cell_m, (*window_origin_xy(map_cfg, row0, col0), 0.0), msg_header)


def map_window_from_grid(msg: OccupancyGrid, map_cfg: MapConfig) -> tuple[np.ndarray, int, int]:
    """(int8 codes [rows, cols], row0, col0) of an OccupancyGrid that shows a window of the allocentric map
    (as /map does): the grid must be axis-aligned, of the map's resolution, on its cell boundaries and inside
    it (the whole map is the window at [0, 0])."""
    size, cell_m, map_origin = map_cfg.size_cells, map_cfg.cell_m, map_origin_xy(map_cfg)
    info = msg.info
    if not math.isclose(info.resolution, cell_m, rel_tol=1e-6):
        raise BadMessage(f"grid resolution is {info.resolution} m, expected {cell_m} m")
    yaw = yaw_of_quaternion(info.origin.orientation)
    if abs(yaw) > 1e-6:
        raise BadMessage(f"grid is rotated by {yaw:.4f} rad; the map's grids are axis-aligned")
    col = (info.origin.position.x - map_origin[0]) / cell_m
    row = (info.origin.position.y - map_origin[1]) / cell_m
    col0, row0 = round(col), round(row)
    if abs(col - col0) > 1e-3 or abs(row - row0) > 1e-3:
        origin = (info.origin.position.x, info.origin.position.y)
        raise BadMessage(f"grid origin {origin} is not on a corner of the map's cells")
    if row0 < 0 or col0 < 0 or row0 + info.height > size or col0 + info.width > size:
        raise BadMessage(
            f"grid of {info.width}x{info.height} cells at cell ({row0}, {col0}) reaches outside the {size}x{size} map"
        )
    return array_from_occupancy_grid(msg), row0, col0


def full_map_from_grid(msg: OccupancyGrid, map_cfg: MapConfig) -> np.ndarray:
    """int8 codes [S, S] of the whole map, from an OccupancyGrid of a window of it (unknown elsewhere)."""
    codes, row0, col0 = map_window_from_grid(msg, map_cfg)
    return paste_window(codes, row0, col0, map_cfg.size_cells)


def pose_stamped(pose_xyyaw: np.ndarray, msg_header: Header) -> PoseStamped:
    """A PoseStamped of a planar pose."""
    return build(PoseStamped, header=msg_header, pose=planar_pose(*pose_xyyaw[:3]))
