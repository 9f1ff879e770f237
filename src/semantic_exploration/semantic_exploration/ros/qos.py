"""QoS profiles of the node graph, in one place so every publisher and subscriber agrees."""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

# Lock-step topics: the next frame only comes after the previous action, so reliable keep-last
# with a little slack never drops a frame the pipeline is waiting for.
LOCKSTEP = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

# Maps: the latest one is what matters, and a late RViz must still get it.
LATCHED_MAP = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)


def deeper(profile: QoSProfile, depth: int) -> QoSProfile:
    """``profile`` keeping the last ``depth`` messages: a reader that must see every message (history does not
    affect matching, so it still pairs with the writers of ``profile``)."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=profile.reliability, durability=profile.durability
    )


# /map's writer: latched, keeping the last two maps. The mapper sends a frame's crops before its map (the policy is
# next in the lock-step loop), and the sim scores every map. A writer keeping one replaces map k by map k + 1 even
# if the sim's process has not taken map k in yet (starved for CPU), and a reliable writer cannot resend what it
# no longer has. Keeping two, map k goes only when map k + 2 is written, which needs the sim to have executed
# command k + 1: that comes from crops k + 1, which the mapper sends after map k, so the sim's middleware has
# taken in map k by then. A late subscriber gets the latest two maps (RViz shows the newer).
MAP = deeper(LATCHED_MAP, 2)

# Reading maps that must each be seen (the sim scores every one): with depth 1 a map that arrives while the
# reader is busy rendering the next frame would be replaced by the following one before it is taken.
EVERY_MAP = deeper(LATCHED_MAP, 10)

# Streams of a real robot's drivers (camera, odometry, bumper): drivers often publish them best effort (ROS's
# sensor-data profile); a best-effort reader matches reliable and best-effort writers alike.
SENSOR = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=5,
    reliability=ReliabilityPolicy.BEST_EFFORT,
    durability=DurabilityPolicy.VOLATILE,
)

# tf2_ros's profiles, so tf2 listeners (RViz, tf2_echo) match: /tf keeps the last 100, /tf_static the last one,
# latched (a static broadcaster sends all its transforms in one message).
TF = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=100,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
TF_STATIC = LATCHED_MAP
