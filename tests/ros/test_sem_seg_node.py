"""sem_seg_node's callback: RGB in, the shared segmenter's floor confidence out."""

import numpy as np
import torch
from ros_harness import TINY, Harness
from sensor_msgs.msg import Image

from sem_seg_node.node import SemSegNode
from semantic_exploration.agent import build_agent
from semantic_exploration.config import LITE, with_overrides
from semantic_exploration.ros import convert, qos


def test_confidence_matches_the_library_and_bad_images_are_dropped(ros: Harness) -> None:
    node = ros.add(SemSegNode(cli_args=["--ros-args", *TINY, "-p", "seed:=3", "-r", "/floor_confidence:=/fc"]))
    assert node.preset.camera.width == 32  # parameters took effect
    received = ros.collect(Image, "/fc", qos.LOCKSTEP)
    image_pub = ros.probe.create_publisher(Image, "/camera/image_raw", qos.LOCKSTEP)
    ros.wait_for_subscribers(image_pub)
    rgb = np.random.default_rng(0).integers(0, 256, (32, 32, 3), dtype=np.uint8)
    header = convert.header(convert.stamp_of_ns(5_000_000_123), "camera_optical_frame")

    image_pub.publish(convert.image_msg(rgb[:16], "rgb8", header))  # wrong size
    image_pub.publish(convert.image_msg(rgb[..., 0], "mono8", header))  # wrong encoding
    ros.spin_for(0.3)
    assert received == []

    image_pub.publish(convert.image_msg(rgb, "rgb8", header))
    assert ros.spin_until(lambda: len(received) == 1)
    msg = received[0]
    assert msg.encoding == "32FC1" and convert.stamp_ns(msg.header.stamp) == 5_000_000_123
    preset = with_overrides(LITE, {"camera.width": 32, "camera.height": 32})
    with torch.no_grad():
        _, expected = build_agent(preset, seed=3).perceive(torch.from_numpy(rgb).unsqueeze(0))
    np.testing.assert_array_equal(convert.array_from_image(msg, "32FC1", (32, 32)), expected[0].numpy())
