"""Intra-process delivery between the nodes of one process: local subscribers get each message once, in order,
without the middleware; subscribers elsewhere and late subscribers of latched topics still get everything."""

from __future__ import annotations

import pytest
from rclpy.node import Node
from ros_harness import Harness
from std_msgs.msg import String

from semantic_exploration.ros import qos
from semantic_exploration.ros.local_delivery import LocalDelivery

pytestmark = pytest.mark.ros


class Talker(Node):
    def __init__(self) -> None:
        super().__init__("local_talker")
        self.volatile = self.create_publisher(String, "/local/volatile", qos.LOCKSTEP)
        self.latched = self.create_publisher(String, "/local/latched", qos.LATCHED_MAP)


class Listener(Node):
    def __init__(self) -> None:
        super().__init__("local_listener")
        self.heard: dict[str, list[str]] = {"volatile": [], "latched": []}
        for name, profile in (("volatile", qos.LOCKSTEP), ("latched", qos.EVERY_MAP)):
            self.create_subscription(String, f"/local/{name}", lambda m, n=name: self.heard[n].append(m.data), profile)


def spin_with(ros: Harness, delivery: LocalDelivery, seconds: float) -> None:
    ros.spin_until(lambda: delivery.deliver() and False, seconds)


def test_local_subscribers_get_each_message_once_and_outsiders_get_them_through_the_middleware(ros: Harness) -> None:
    talker, listener = ros.add(Talker()), ros.add(Listener())
    # The process's own pair matched in the middleware, as the composed graph's nodes are.
    assert ros.spin_until(lambda: talker.volatile.get_subscription_count() == 1)
    delivery = LocalDelivery([talker, listener])
    assert sorted(delivery.local_topics) == ["/local/latched", "/local/volatile"]

    for i in range(5):
        talker.volatile.publish(String(data=f"v{i}"))
        talker.latched.publish(String(data=f"l{i}"))
    assert delivery.deliver() is False  # everything queued was delivered, in publish order
    assert listener.heard == {"volatile": [f"v{i}" for i in range(5)], "latched": [f"l{i}" for i in range(5)]}
    spin_with(ros, delivery, 0.5)  # the latched topic's middleware copies arrive too and are dropped
    assert listener.heard["latched"] == [f"l{i}" for i in range(5)]

    # A subscriber of another node outside the group, and a late one of the latched topic.
    outside = ros.collect(String, "/local/volatile", qos.LOCKSTEP)
    assert ros.spin_until(lambda: talker.volatile.get_subscription_count() == 2)
    talker.volatile.publish(String(data="v5"))
    assert ros.spin_until(lambda: delivery.deliver() or [m.data for m in outside] == ["v5"])
    # Nobody outside listened to the latched topic, so its latest message was held back: the spin loop's
    # delivery hands it to the middleware once the late subscriber has matched.
    assert list(delivery.held) == [talker.latched]
    late = ros.collect(String, "/local/latched", qos.LATCHED_MAP)
    assert ros.spin_until(lambda: delivery.deliver() or [m.data for m in late] == ["l4"])
    assert not delivery.held
    talker.latched.publish(String(data="l5"))  # now someone outside listens: straight through
    assert not delivery.held
    assert ros.spin_until(lambda: delivery.deliver() or [m.data for m in late] == ["l4", "l5"])
    spin_with(ros, delivery, 0.3)
    assert listener.heard["volatile"] == [f"v{i}" for i in range(6)]
    assert listener.heard["latched"] == [f"l{i}" for i in range(6)]  # the middleware's copies were dropped


def test_a_publisher_in_another_node_still_reaches_a_local_subscriber(ros: Harness) -> None:
    talker, listener = ros.add(Talker()), ros.add(Listener())
    delivery = LocalDelivery([talker, listener])
    remote = ros.probe.create_publisher(String, "/local/volatile", qos.LOCKSTEP)
    ros.wait_for_subscribers(remote)
    remote.publish(String(data="from elsewhere"))
    talker.volatile.publish(String(data="local"))
    assert ros.spin_until(lambda: delivery.deliver() or len(listener.heard["volatile"]) == 2)
    assert sorted(listener.heard["volatile"]) == ["from elsewhere", "local"]
