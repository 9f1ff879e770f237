"""Test-session settings: DDS traffic stays on this machine, in a domain of its own."""

import os

# Keep every DDS packet on loopback and away from other test sessions on this machine; domain ids up to
# 101 stay clear of Linux's ephemeral ports.
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 100))
