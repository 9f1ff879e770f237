"""A lock-step answer published before its writer has matched a reader is held and sent once one matches."""

from __future__ import annotations

import pytest
from rclpy.node import Node
from ros_harness import Harness
from std_msgs.msg import String

from semantic_exploration.ros import lockstep, qos
from semantic_exploration.ros.lockstep import COUNT_MAX_AGE_S, MatchedPublisher, subscriber_count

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


def test_subscriber_count_is_read_again_once_it_is_older_than_its_age_or_when_asked_fresh(
    ros: Harness, monkeypatch: pytest.MonkeyPatch
) -> None:
    node = ros.add(Node("count_talker"))
    publisher = node.create_publisher(String, "/lockstep/counted", qos.LOCKSTEP)
    now = [1000.0]
    monkeypatch.setattr(lockstep, "monotonic", lambda: now[0])
    assert subscriber_count(publisher) == 0
    listener = ros.probe.create_subscription(String, "/lockstep/counted", lambda _: None, qos.LOCKSTEP)
    ros.wait_for_subscribers(publisher)
    assert subscriber_count(publisher) == 0  # the cached count, still young
    now[0] += COUNT_MAX_AGE_S / 2
    assert subscriber_count(publisher) == 0
    assert subscriber_count(publisher, fresh=True) == 1
    ros.probe.destroy_subscription(listener)
    assert ros.spin_until(lambda: publisher.get_subscription_count() == 0)
    assert subscriber_count(publisher) == 1  # read at the fresh call, not older than its age
    now[0] += 1.01 * COUNT_MAX_AGE_S
    assert subscriber_count(publisher) == 0
