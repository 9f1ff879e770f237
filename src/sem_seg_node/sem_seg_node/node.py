"""sem_seg_node: RGB image -> floor confidence (32FC1, same header) and optionally class labels."""

from __future__ import annotations

from typing import Any

import torch
from rclpy.node import Node
from sensor_msgs.msg import Image

from semantic_exploration.perception import predicted_classes
from semantic_exploration.ros import convert, qos, topics
from semantic_exploration.ros.lockstep import create_lockstep_publisher
from semantic_exploration.ros.node_main import run_node
from semantic_exploration.ros.parameters import declare, declare_agent


class SemSegNode(Node):
    """Runs the shared segmentation network on every camera frame."""

    def __init__(self, **node_options: Any) -> None:
        super().__init__("sem_seg_node", **node_options)
        built = declare_agent(self, ("camera", "map", "network"), "segmentation network")
        self.preset, self.device, self.agent = built.preset, built.device, built.agent
        self.publish_labels = bool(declare(self, "publish_labels", False, "Also publish argmax class ids (mono8)."))
        # Held until matched: the first frame's confidence must reach the mapper.
        self.confidence_pub = create_lockstep_publisher(self, Image, topics.FLOOR_CONFIDENCE)
        self.labels_pub = self.create_publisher(Image, topics.SEMANTIC_LABELS, qos.LOCKSTEP)
        self.create_subscription(Image, topics.IMAGE, self.on_image, qos.LOCKSTEP)

    def on_image(self, msg: Image) -> None:
        size = (self.preset.camera.height, self.preset.camera.width)
        try:
            rgb = convert.array_from_image(msg, "rgb8", size)
        except convert.BadMessage as error:
            self.get_logger().warning(f"{topics.IMAGE}: {error}; dropped")
            return
        with torch.no_grad():
            logits, confidence = self.agent.perceive(torch.from_numpy(rgb.copy()).unsqueeze(0).to(self.device))
        self.confidence_pub.publish(convert.image_msg(confidence[0].cpu().numpy(), "32FC1", msg.header))
        if self.publish_labels:
            labels = predicted_classes(logits)[0].to(torch.uint8).cpu().numpy()
            self.labels_pub.publish(convert.image_msg(labels, "mono8", msg.header))


def main(args: list[str] | None = None) -> None:
    run_node(SemSegNode, args)
