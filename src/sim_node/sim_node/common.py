"""What both sim_node modes share: the simulated world's parameters and the sensor publishers."""

from __future__ import annotations

from exploration_msgs.msg import ExplorationStatus
from nav_msgs.msg import OccupancyGrid
from rclpy.node import Node
from rclpy.publisher import Publisher
from sensor_msgs.msg import CameraInfo, Image
from tf2_msgs.msg import TFMessage

from semantic_exploration.config import Preset
from semantic_exploration.ros import convert, qos, topics
from semantic_exploration.ros.parameters import declare, declare_int, declare_preset, declare_seed
from semantic_exploration.sim.env import ExplorationVectorEnv


class SimWorldNode(Node):
    """A node of either sim_node mode: what ``declare_world`` and ``create_sensor_publishers`` set on it."""

    preset: Preset
    seed: int
    episode_budget: int
    publish_extras: bool
    image_pub: Publisher
    info_pub: Publisher
    depth_pub: Publisher
    semantic_pub: Publisher
    odom_pub: Publisher
    status_pub: Publisher
    gt_pub: Publisher
    tf_pub: Publisher
    tf_static_pub: Publisher


def declare_world(node: SimWorldNode) -> ExplorationVectorEnv:
    """Declare the world's parameters on ``node`` (preset, seed, split, building pool, start kind, episode budget,
    extras), set ``node.preset``, ``node.seed``, ``node.episode_budget`` and ``node.publish_extras``, and return
    the one-robot simulator they describe."""
    node.preset = declare_preset(node, ("camera", "robot", "map", "train"))
    node.seed = declare_seed(node)
    split = str(declare(node, "split", "test", "Building split: 'train', 'val' or 'test'."))
    pool = declare_int(node, "building_pool", 1, "Number of buildings of the split to draw episodes from.")
    start_kind = str(declare(node, "start_kind", "any", "Where episodes start: 'any', 'room' or 'corridor'."))
    node.episode_budget = declare_int(node, "episodes", 0, "Stop after this many episodes; 0 = never.")
    node.publish_extras = bool(declare(node, "publish_depth_and_semantic", True, "Publish depth and labels."))
    return ExplorationVectorEnv(node.preset, num_envs=1, split=split, start_kind=start_kind, building_pool=pool)


def create_sensor_publishers(node: SimWorldNode) -> None:
    """The camera, odometry, status, ground-truth and tf publishers both modes have, as ``node.<name>_pub``."""
    node.image_pub = node.create_publisher(Image, topics.IMAGE, qos.LOCKSTEP)
    node.info_pub = node.create_publisher(CameraInfo, topics.CAMERA_INFO, qos.LOCKSTEP)
    node.depth_pub = node.create_publisher(Image, topics.DEPTH, qos.LOCKSTEP)
    node.semantic_pub = node.create_publisher(Image, topics.SEMANTIC, qos.LOCKSTEP)
    node.odom_pub = node.create_publisher(convert.Odometry, topics.ODOM, qos.LOCKSTEP)
    node.status_pub = node.create_publisher(ExplorationStatus, topics.STATUS, qos.LOCKSTEP)
    node.gt_pub = node.create_publisher(OccupancyGrid, topics.GROUND_TRUTH_MAP, qos.LATCHED_MAP)
    node.tf_pub = node.create_publisher(TFMessage, topics.TF, qos.TF)
    node.tf_static_pub = node.create_publisher(TFMessage, topics.TF_STATIC, qos.TF_STATIC)
