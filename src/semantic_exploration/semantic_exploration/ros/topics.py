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
