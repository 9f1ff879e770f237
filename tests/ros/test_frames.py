"""The tf tree: tf2_msgs with Jazzy's type hash, the camera mount's geometry, and sim_node's /tf and /tf_static."""

from __future__ import annotations

import dataclasses
import math
from importlib import resources

import numpy as np
import pytest
import yaml
from geometry_msgs.msg import Quaternion, Transform, Twist
from nav_msgs.msg import Odometry
from ros_harness import TINY, Harness
from sensor_msgs.msg import CameraInfo, Image
from tf2_msgs.msg import TFMessage

from bag_tools.schema import message_definition, type_description_hash
from semantic_exploration.actions import Action, twist_of_action
from semantic_exploration.config import LITE
from semantic_exploration.ros import convert, frames, qos, topics
from sim_node.node import SimNode

pytestmark = pytest.mark.ros

JAZZY_TF_MESSAGE_HASH = "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087"
"""tf2_msgs/msg/TFMessage's type hash in ROS 2 Jazzy (what a Jazzy /tf publisher advertises over DDS)."""
NS = "/tf_robot"


def rotation_matrix(q: Quaternion) -> np.ndarray:
    x, y, z, w = q.x, q.y, q.z, q.w
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])  # fmt: skip


def matrix(transform: Transform) -> np.ndarray:
    """The 4x4 homogeneous matrix of a transform (child coordinates -> parent coordinates)."""
    out = np.eye(4)
    out[:3, :3] = rotation_matrix(transform.rotation)
    out[:3, 3] = [transform.translation.x, transform.translation.y, transform.translation.z]
    return out


def twist_of(action: Action) -> Twist:
    twist = Twist()
    twist.linear.x, twist.linear.y, twist.angular.z = twist_of_action(action)
    return twist


def optical_in_base(message: TFMessage) -> np.ndarray:
    by_child = {t.child_frame_id: t for t in message.transforms}
    link, optical = by_child[topics.CAMERA_LINK_FRAME], by_child[topics.CAMERA_FRAME]
    assert link.header.frame_id == topics.BASE_FRAME and optical.header.frame_id == topics.CAMERA_LINK_FRAME
    return matrix(link.transform) @ matrix(optical.transform)


@pytest.mark.parametrize("pitch_deg", [0.0, 30.0])
def test_the_camera_mount_places_the_optical_frame_as_the_renderer_looks(pitch_deg: float) -> None:
    camera = dataclasses.replace(LITE.camera, pitch_deg=pitch_deg, mount_height_m=0.5)
    pose = optical_in_base(frames.camera_mount(camera, convert.stamp_of_ns(0)))
    pitch = math.radians(pitch_deg)
    ahead = pose @ np.array([0.0, 0.0, 2.0, 1.0])  # 2 m along the optical axis (z forward)
    np.testing.assert_allclose(ahead[:3], [2 * math.cos(pitch), 0.0, 0.5 - 2 * math.sin(pitch)], atol=1e-12)
    right = pose[:3, :3] @ np.array([1.0, 0.0, 0.0])  # optical x: image right = the robot's -y
    np.testing.assert_allclose(right, [0.0, -1.0, 0.0], atol=1e-12)
    down = pose[:3, :3] @ np.array([0.0, 1.0, 0.0])  # optical y: image down
    np.testing.assert_allclose(down, [-math.sin(pitch), 0.0, -math.cos(pitch)], atol=1e-12)


@pytest.mark.parametrize("pose", [(0.0, 0.0, 0.0), (1.5, -2.25, math.pi / 2), (-0.4, 0.8, -3.0)])
def test_odom_to_base_carries_the_planar_pose(pose: tuple[float, float, float]) -> None:
    message = frames.odom_to_base(np.array(pose), convert.stamp_of_ns(7))
    (transform,) = message.transforms
    assert (transform.header.frame_id, transform.child_frame_id) == (topics.ODOM_FRAME, topics.BASE_FRAME)
    got = matrix(transform.transform)
    np.testing.assert_allclose(got[:2, 3], pose[:2], atol=1e-12)
    assert math.atan2(got[1, 0], got[0, 0]) == pytest.approx(pose[2], abs=1e-12)


def test_sim_node_publishes_tf_each_frame_and_the_camera_mount_latched(ros: Harness) -> None:
    args = [*TINY, "-p", "train.episode_steps:=3", "-p", "startup_delay_s:=0.0", "-p", "wait_for_loop:=false",
            "-r", f"__ns:={NS}"]  # fmt: skip
    sim = ros.add(SimNode(cli_args=["--ros-args", *args]))
    tf = ros.collect(TFMessage, topics.TF, qos.TF)
    images = ros.collect(Image, f"{NS}/camera/image_raw", qos.LOCKSTEP)
    infos = ros.collect(CameraInfo, f"{NS}/camera/camera_info", qos.LOCKSTEP)
    odoms = ros.collect(Odometry, f"{NS}/odom", qos.LOCKSTEP)
    cmd_pub = ros.probe.create_publisher(Twist, f"{NS}/cmd_vel", qos.LOCKSTEP)
    assert ros.spin_until(lambda: len(images) == 1 and len(tf) == 1 and len(odoms) == 1), "no first frame"
    for frame, action in enumerate((Action.FORWARD, Action.TURN_LEFT), start=2):
        cmd_pub.publish(twist_of(action))
        assert ros.spin_until(lambda n=frame: len(images) == n and len(tf) == n and len(odoms) == n)
    for image, info, odom, message in zip(images, infos, odoms, tf, strict=True):
        (transform,) = message.transforms
        assert image.header.frame_id == info.header.frame_id == topics.CAMERA_FRAME
        assert convert.stamp_ns(transform.header.stamp) == convert.stamp_ns(image.header.stamp)
        pose = convert.pose_from_odometry(odom)
        assert (transform.transform.translation.x, transform.transform.translation.y) == (pose[0], pose[1])
        assert transform.transform.rotation == odom.pose.pose.orientation

    # /tf_static is latched: a listener that joins now still gets the mount, once.
    static = ros.collect(TFMessage, topics.TF_STATIC, qos.TF_STATIC)
    assert ros.spin_until(lambda: len(static) == 1)
    expected = frames.camera_mount(sim.preset.camera, convert.stamp_of_ns(0))
    np.testing.assert_allclose(optical_in_base(static[0]), optical_in_base(expected))
    ros.spin_for(0.2)
    assert len(static) == 1


def test_tf2_msgs_is_installed_with_jazzys_definition_and_hash() -> None:
    assert type_description_hash("tf2_msgs/msg/TFMessage") == JAZZY_TF_MESSAGE_HASH
    definition = message_definition("tf2_msgs/msg/TFMessage")  # what a bag's /tf schema holds
    assert definition.encoding == "ros2msg"
    assert definition.text.startswith("geometry_msgs/TransformStamped[] transforms\n")
    assert "MSG: geometry_msgs/TransformStamped\n" in definition.text


def test_tf_is_advertised_with_jazzys_type_name_and_hash(ros: Harness) -> None:
    ros.add(SimNode(cli_args=["--ros-args", *TINY, "-r", "__ns:=/tf_hash"]))
    assert ros.spin_until(lambda: len(ros.probe.get_publishers_info_by_topic(topics.TF_STATIC)) > 0)
    for topic in (topics.TF, topics.TF_STATIC):
        infos = [i for i in ros.probe.get_publishers_info_by_topic(topic) if i.node_name == "sim_node"]
        assert infos, f"no sim_node publisher on {topic}"
        assert {i.topic_type for i in infos} == {"tf2_msgs/msg/TFMessage"}
        assert {str(i.topic_type_hash) for i in infos} == {JAZZY_TF_MESSAGE_HASH}


def test_the_rviz_config_shows_the_robot_and_camera_frames() -> None:
    config = resources.files("semantic_exploration.ros") / "config" / "exploration.rviz"
    manager = yaml.safe_load(config.read_text())["Visualization Manager"]
    assert manager["Global Options"]["Fixed Frame"] == topics.ODOM_FRAME
    (tf_display,) = [d for d in manager["Displays"] if d["Class"] == "rviz_default_plugins/TF"]
    assert tf_display["Enabled"]
    published = {topics.ODOM_FRAME, topics.BASE_FRAME, topics.CAMERA_LINK_FRAME, topics.CAMERA_FRAME}
    assert published <= set(tf_display["Frames"])
