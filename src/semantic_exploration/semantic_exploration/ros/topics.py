"""Default topic names of the node graph: relative, so ``__ns:=`` moves a whole robot, and each can be
remapped with ``-r``."""

IMAGE = "camera/image_raw"
CAMERA_INFO = "camera/camera_info"
DEPTH = "camera/depth"
SEMANTIC = "camera/semantic"
ODOM = "odom"
MOVE_FEEDBACK = "base/move_feedback"
CMD_VEL = "cmd_vel"
GROUND_TRUTH_MAP = "ground_truth/map"
STATUS = "exploration/status"
FLOOR_CONFIDENCE = "floor_confidence"
SEMANTIC_LABELS = "semantic/labels"
MAP = "map"
AEM = "aem"
TRAJECTORY = "trajectory"
CROP_PREFIX = "policy/crop_s"
"""Crop topics are CROP_PREFIX + scale, e.g. policy/crop_s1 and policy/crop_s3."""

ACTION = "exploration/action"
"""The policy's action for base_node, in the Twist encoding of ``actions`` (policy_node's cmd_vel, remapped),
so that cmd_vel carries the base's real velocities."""
FRAME_IMAGE = "frame/image_raw"
FRAME_ODOM = "frame/odom"
FRAME_FEEDBACK = "frame/move_feedback"
"""base_node's lock-step frames: the first camera image after a move, the odometry at its stamp and the move's
feedback with that stamp; sem_seg_node and mapper_node read them in place of camera/image_raw, odom and
base/move_feedback when the base moves continuously (a real robot, or sim_node with motion:=continuous)."""
BUMPER = "bumper"
"""std_msgs/Bool, true while the base's bumper (or hazard sensor) reports contact."""

TF = "/tf"
TF_STATIC = "/tf_static"
"""tf2's topics: absolute, as tf2 listeners read them whatever a node's namespace."""

ODOM_FRAME = "odom"
BASE_FRAME = "base_link"
CAMERA_LINK_FRAME = "camera_link"
"""The camera body (x forward, y left, z up), at the optical centre, pitched like the camera."""
CAMERA_FRAME = "camera_optical_frame"
"""The camera's optical frame (z forward, x right, y down): the frame of its images and camera_info."""


def crop_topic(scale: int) -> str:
    """The topic of the egocentric crop at ``scale``."""
    return f"{CROP_PREFIX}{scale}"
