"""A lock-step answer published before its writer has matched a reader is held and sent once one matches."""

from __future__ import annotations

import pytest
from rclpy.node import Node
from ros_harness import Harness
from std_msgs.msg import String

from semantic_exploration.ros import qos
from semantic_exploration.ros.lockstep import MatchedPublisher

pytestmark = pytest.mark.ros


def test_a_message_without_a_matched_subscriber_is_held_until_one_matches(ros: Harness) -> None:
    node = ros.add(Node("lockstep_talker"))
    publisher = node.create_publisher(String, "/lockstep/answer", qos.LOCKSTEP)
    out = MatchedPublisher(node, publisher)
    out.publish(String(data="first"))
    out.publish(String(data="second"))  # still nobody: the newer answer replaces the held one
    assert out.held is not None and out.held.data == "second"
    # A plain publish now would be lost to the subscriber that is about to come (volatile durability).
    heard = ros.collect(String, "/lockstep/answer", qos.LOCKSTEP)
    assert ros.spin_until(lambda: [m.data for m in heard] == ["second"])
    assert out.held is None
    out.publish(String(data="third"))  # matched: straight through
    assert ros.spin_until(lambda: [m.data for m in heard] == ["second", "third"])
    ros.spin_until(lambda: False, 0.1)
    assert [m.data for m in heard] == ["second", "third"]  # nothing sent twice
