"""mapper_node: floor confidence + odometry + the base's move feedback -> AEM/BEM maps, the policy's
egocentric crops, and the trajectory. Uses only what a real robot has (no ground truth)."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from builtin_interfaces.msg import Time
from exploration_msgs.msg import MoveFeedback
from nav_msgs.msg import OccupancyGrid, Odometry, Path
from rclpy.node import Node
from rclpy.publisher import Publisher
from sensor_msgs.msg import CameraInfo, Image
from std_msgs.msg import Header

from semantic_exploration.mapping.mapper import NO_ACTION, FramePlan, Mapper, MoveReport
from semantic_exploration.mapping.occupancy import (
    KnownMapCodes,
    crop_grid_geometry,
    crop_to_grid_rows,
    encode_aem,
    map_origin_xy,
    policy_input_codes,
)
from semantic_exploration.ros import convert, qos, topics
from semantic_exploration.ros.lockstep import MatchedPublisher, create_lockstep_publisher, subscriber_count
from semantic_exploration.ros.node_main import run_node
from semantic_exploration.ros.parameters import declare_device, declare_preset
from semantic_exploration.ros.sync import ExactStampSync


class MapperNode(Node):
    """Keeps one robot's AEM and BEM, exactly as the in-process agent does."""

    def __init__(self, **node_options: Any) -> None:
        super().__init__("mapper_node", **node_options)
        self.preset = declare_preset(self, ("camera", "robot", "map", "network"))
        self.device = declare_device(self)
        self.mapper = Mapper(self.preset)  # the mapping stage only: no network lives in this node
        self.maps = self.mapper.init_maps(1, self.device)
        self.known_map = KnownMapCodes(self.preset.map.size_cells)  # /map's content, kept up to date
        self.trajectory = Path(header=convert.header(convert.stamp_of_ns(0), topics.ODOM_FRAME))
        self.poses_to_add: list[tuple[Time, np.ndarray]] = []  # (stamp, x y yaw) not yet in the trajectory
        self.last_outputs: list[tuple[Publisher | MatchedPublisher, OccupancyGrid]] = []
        self.sync = ExactStampSync((topics.FLOOR_CONFIDENCE, topics.ODOM, topics.MOVE_FEEDBACK))
        self.planned: tuple[int, FramePlan] | None = None  # (stamp, plan) of the frame whose image is awaited
        self.camera_checked = False

        self.map_pub = self.create_publisher(OccupancyGrid, topics.MAP, qos.MAP)
        self.aem_pub = self.create_publisher(OccupancyGrid, topics.AEM, qos.LATCHED_MAP)
        # Held until matched: the first frame's crops must reach the policy.
        self.crop_pubs = {
            scale: create_lockstep_publisher(self, OccupancyGrid, topics.crop_topic(scale))
            for scale in self.preset.map.crop_scales
        }
        self.path_pub = self.create_publisher(Path, topics.TRAJECTORY, qos.LATCHED_MAP)
        self.create_subscription(Image, topics.FLOOR_CONFIDENCE, self.on_confidence, qos.LOCKSTEP)
        self.create_subscription(Odometry, topics.ODOM, self.on_odom, qos.LOCKSTEP)
        self.create_subscription(MoveFeedback, topics.MOVE_FEEDBACK, self.on_feedback, qos.LOCKSTEP)
        self.camera_info_sub = self.create_subscription(
            CameraInfo, topics.CAMERA_INFO, self.on_camera_info, qos.LOCKSTEP
        )

    # -- inputs: convert and validate, then hand to the synchroniser -------------------------------
    def on_confidence(self, msg: Image) -> None:
        size = (self.preset.camera.height, self.preset.camera.width)
        try:
            confidence = convert.array_from_image(msg, "32FC1", size)
        except convert.BadMessage as error:
            self.get_logger().warning(f"{topics.FLOOR_CONFIDENCE}: {error}; dropped")
            return
        if not np.all(np.isfinite(confidence)):
            self.get_logger().warning(f"{topics.FLOOR_CONFIDENCE}: NaN or inf confidence; dropped")
            return
        self.add(topics.FLOOR_CONFIDENCE, msg.header, confidence.copy())

    def on_odom(self, msg: Odometry) -> None:
        try:
            pose = convert.pose_from_odometry(msg)
        except convert.BadMessage as error:
            self.get_logger().warning(f"{topics.ODOM}: {error}; dropped")
            return
        self.add(topics.ODOM, msg.header, pose)

    def on_feedback(self, msg: MoveFeedback) -> None:
        if msg.action != MoveFeedback.NO_ACTION and msg.action > 5:
            self.get_logger().warning(f"{topics.MOVE_FEEDBACK}: unknown action {msg.action}; dropped")
            return
        self.add(topics.MOVE_FEEDBACK, msg.header, msg)

    def on_camera_info(self, msg: CameraInfo) -> None:
        if self.camera_checked:
            return
        self.camera_checked = True
        # Checked once: a driver publishes it with every frame, and taking it each time costs the lock-step loop.
        # (camera_checked stays: in a composed graph the in-process delivery still calls this callback.)
        self.destroy_subscription(self.camera_info_sub)
        expected = self.preset.camera.intrinsics().flatten()
        if (msg.width, msg.height) != (self.preset.camera.width, self.preset.camera.height) or not np.allclose(
            np.asarray(msg.k), expected, rtol=1e-4
        ):
            self.get_logger().error(
                f"camera_info ({msg.width}x{msg.height}, K={list(msg.k)}) differs from the configured camera "
                f"({self.preset.camera.width}x{self.preset.camera.height}, K={expected.tolist()}): "
                "the projection uses the configured one; set the camera.* parameters to match"
            )

    def add(self, topic: str, header: Header, value: object) -> None:
        stamp = convert.stamp_ns(header.stamp)
        if self.sync.is_repeat(stamp):
            # A re-sent frame: the policy may not have had our answer, so say it again (once), unchanged.
            if topic == topics.FLOOR_CONFIDENCE:
                for publisher, msg in self.last_outputs:
                    publisher.publish(msg)
            return
        frame, warning = self.sync.add(topic, stamp, value)
        if warning:
            self.get_logger().warning(warning)
        if frame is not None:
            self.on_frame(stamp, header, frame)
        elif topic != topics.FLOOR_CONFIDENCE:
            self.plan_ahead(stamp)

    def plan_ahead(self, stamp: int) -> None:
        """Once a frame's odometry and move feedback are in, do the part of its mapping that needs no image: the
        sim publishes the image first, so sem_seg is still segmenting it (on another core) while this runs."""
        received = self.sync.received(stamp)
        if topics.ODOM in received and topics.MOVE_FEEDBACK in received:
            self.planned = (stamp, self.plan(received[topics.ODOM], received[topics.MOVE_FEEDBACK]))

    def plan(self, pose: np.ndarray, feedback: MoveFeedback) -> FramePlan:
        action = NO_ACTION if feedback.action == MoveFeedback.NO_ACTION else int(feedback.action)
        move = MoveReport(
            last_action=torch.tensor([action], device=self.device),
            collided=torch.tensor([bool(feedback.collided)], device=self.device),
            episode_start=torch.tensor([bool(feedback.episode_start)], device=self.device),
        )
        with torch.no_grad():
            return self.mapper.plan(torch.from_numpy(pose).unsqueeze(0).to(self.device), move)

    # -- one synchronised frame -------------------------------------------------------------------
    def on_frame(self, stamp: int, header: Header, frame: dict[str, object]) -> None:
        feedback: MoveFeedback = frame[topics.MOVE_FEEDBACK]
        pose = np.asarray(frame[topics.ODOM], dtype=np.float64)
        confidence = torch.from_numpy(frame[topics.FLOOR_CONFIDENCE]).unsqueeze(0).to(self.device)
        planned, self.planned = self.planned, None
        plan = planned[1] if planned is not None and planned[0] == stamp else self.plan(pose, feedback)
        with torch.no_grad():
            self.maps, _, crops = self.mapper.step_planned(self.maps, confidence, plan)
        self.publish(header, pose, crops[0].cpu(), plan.changed_cells(), final=bool(feedback.episode_end))
        if feedback.episode_start:
            self.trajectory.poses, self.poses_to_add = [], []
        self.poses_to_add.append((header.stamp, pose))
        if subscriber_count(self.path_pub):  # the whole path each frame: 0.7 ms at 200 poses
            # Grows by the poses since the last publish, not rebuilt; made into messages only for a listener.
            self.trajectory.poses.extend(
                convert.pose_stamped(xy_yaw, convert.header(stamp, topics.ODOM_FRAME))
                for stamp, xy_yaw in self.poses_to_add
            )
            self.poses_to_add = []
            self.trajectory.header = convert.header(header.stamp, topics.ODOM_FRAME)
            self.path_pub.publish(self.trajectory)

    def publish(
        self, header: Header, pose: np.ndarray, crops: torch.Tensor, changed: tuple[slice, slice] | None, final: bool
    ) -> None:
        map_cfg = self.preset.map
        odom_header = convert.header(header.stamp, topics.ODOM_FRAME)
        origin = (*map_origin_xy(map_cfg), 0.0)
        sent: list[tuple[Publisher | MatchedPublisher, OccupancyGrid]] = []
        if not final:
            # The crops first: the policy's step is next in the lock-step loop (the last frame of an episode is
            # only mapped and scored: no action follows it).
            grid_rows = crop_to_grid_rows(policy_input_codes(crops).numpy())  # all scales in one go
            for index, scale in enumerate(map_cfg.crop_scales):
                geometry = crop_grid_geometry(pose, map_cfg.crop_cells, scale, map_cfg.cell_m)
                grid = convert.occupancy_grid_msg(grid_rows[index], map_cfg.cell_m * scale, geometry, odom_header)
                self.crop_pubs[scale].publish(grid)
                sent.append((self.crop_pubs[scale], grid))
        # Then /map, which the sim scores while the policy runs (qos.MAP says why it keeps two). Only the known
        # part of the map: a few percent of the whole grid's cells to encode, send and score, and only the frame's
        # changed cells encoded anew.
        rows, cols = self.known_map.update(self.maps.bem[0].cpu().numpy(), self.maps.bumped[0].cpu().numpy(), changed)
        known = self.known_map.codes[rows, cols]
        sent.append((self.map_pub, convert.map_window_msg(known, rows.start, cols.start, map_cfg, odom_header)))
        self.map_pub.publish(sent[-1][1])
        if subscriber_count(self.aem_pub):  # encoding the AEM costs as much as the BEM: only for listeners
            aem = encode_aem(self.maps.aem[0].detach().cpu().numpy(), map_cfg.aem_saturation)
            sent.append((self.aem_pub, convert.occupancy_grid_msg(aem, map_cfg.cell_m, origin, odom_header)))
            self.aem_pub.publish(sent[-1][1])
        self.last_outputs = sent


def main(args: list[str] | None = None) -> None:
    run_node(MapperNode, args)
