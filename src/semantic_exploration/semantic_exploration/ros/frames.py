"""The robot's tf tree (REP-105): odom -> base_link from the reported odometry each frame, and the camera's
mount, static: base_link -> camera_link (at the optical centre, pitched down like the camera) ->
camera_optical_frame (REP-103's optical convention: z forward, x right, y down; the frame of the images).
"""

from __future__ import annotations

import math

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Quaternion, TransformStamped
from tf2_msgs.msg import TFMessage

from semantic_exploration.config import CameraConfig
from semantic_exploration.ros import convert, topics

OPTICAL_FROM_BODY = Quaternion(x=-0.5, y=0.5, z=-0.5, w=0.5)
"""Rotation of camera_optical_frame in camera_link: optical z is body x, optical x is body -y, optical y is body -z."""


def transform(
    parent: str, child: str, stamp: Time, xyz: tuple[float, float, float], rotation: Quaternion
) -> TransformStamped:
    """The pose of ``child`` in ``parent`` at ``stamp``."""
    msg = TransformStamped(header=convert.header(stamp, parent), child_frame_id=child)
    msg.transform.translation.x, msg.transform.translation.y, msg.transform.translation.z = (float(v) for v in xyz)
    msg.transform.rotation = rotation
    return msg


def odom_to_base(pose_xyyaw: np.ndarray, stamp: Time) -> TFMessage:
    """odom -> base_link of a planar pose (x, y, yaw), as /tf carries it."""
    x, y, yaw = (float(v) for v in pose_xyyaw[:3])
    return TFMessage(
        transforms=[transform(topics.ODOM_FRAME, topics.BASE_FRAME, stamp, (x, y, 0.0), convert.quaternion_of_yaw(yaw))]
    )


def camera_mount(camera: CameraConfig, stamp: Time) -> TFMessage:
    """base_link -> camera_link -> camera_optical_frame, as /tf_static carries them (one message, latched)."""
    half_pitch = math.radians(camera.pitch_deg) / 2.0  # pitched down = a positive rotation about base_link's y
    pitch = Quaternion(x=0.0, y=math.sin(half_pitch), z=0.0, w=math.cos(half_pitch))
    return TFMessage(
        transforms=[
            transform(topics.BASE_FRAME, topics.CAMERA_LINK_FRAME, stamp, (0.0, 0.0, camera.mount_height_m), pitch),
            transform(topics.CAMERA_LINK_FRAME, topics.CAMERA_FRAME, stamp, (0.0, 0.0, 0.0), OPTICAL_FROM_BODY),
        ]
    )
