"""sim_node with ``motion:=continuous``: the simulated robot as a real base behaves. cmd_vel is a velocity,
held (until ``cmd_timeout_s`` without a new one) and integrated every 1/``physics_rate_hz`` s by
``sim.continuous`` (holonomic or diff-drive, stopped by contact); odometry is published at that rate with the
preset's noise, the camera at ``camera_rate_hz``, each with the time it was taken. The sim knows nothing of
actions: a base node (base_node) executes them and says which image shows the result of each; the sim
scores every /map made from such a frame against ground truth, and stops after ``episodes`` episodes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from exploration_msgs.msg import ExplorationStatus, MoveFeedback
from geometry_msgs.msg import Twist
from nav_msgs.msg import OccupancyGrid
from std_msgs.msg import Bool

from semantic_exploration.mapping.occupancy import decode_bem
from semantic_exploration.ros import convert, frames, qos, topics
from semantic_exploration.ros.ground_truth import ground_truth_grid
from semantic_exploration.ros.lockstep import subscriber_count
from semantic_exploration.ros.parameters import declare, declare_float
from semantic_exploration.sim.continuous import DRIVES, ContinuousRobot
from semantic_exploration.sim.score import OdomMapScorer
from sim_node.common import SimWorldNode, create_sensor_publishers, declare_world

MOTIONS = ("discrete", "continuous")
"""Values of sim_node's ``motion`` parameter."""

MAX_SUBSTEPS = 5
"""Integration steps caught up in one timer call; a process starved for longer runs its physics slow."""

PENDING_LIMIT = 64
"""Maps or frame feedbacks kept while waiting for their other half (older ones are dropped)."""


@dataclass(frozen=True)
class ScoredFrame:
    """What the sim needs to score the map made from one of the base's frames."""

    episode: int
    step: int
    is_final: bool
    collisions: int
    action: int


class ContinuousSimNode(SimWorldNode):
    """One simulated robot moving continuously in a procedural building."""

    def __init__(self, **node_options: Any) -> None:
        super().__init__("sim_node", **node_options)
        self.env = declare_world(self)
        motion = str(declare(self, "motion", "continuous", f"How cmd_vel moves the robot: one of {MOTIONS}."))
        if motion != "continuous":
            raise ValueError(f"ContinuousSimNode runs motion:=continuous, got motion:={motion}")
        drive = str(declare(self, "drive", "holonomic", f"Motion model with motion:=continuous: one of {DRIVES}."))
        physics_hz = declare_float(self, "physics_rate_hz", 50.0, "Integration and odometry rate (Hz).")
        camera_hz = declare_float(self, "camera_rate_hz", 10.0, "Camera frame rate (Hz).")
        cmd_timeout_s = declare_float(self, "cmd_timeout_s", 0.5, "Stop when no cmd_vel came for this long (s).")
        self.cmd_timeout_ns = int(cmd_timeout_s * 1e9)
        self.publish_bumper = bool(declare(self, "publish_bumper", False, "Publish contact on 'bumper' (Bool)."))
        if drive not in DRIVES:
            raise ValueError(f"drive must be one of {DRIVES}, got {drive!r}")
        if not (physics_hz > 0 and camera_hz > 0):
            raise ValueError("physics_rate_hz and camera_rate_hz must be > 0")

        _, info = self.env.reset(seed=self.seed)
        self.start_pose = np.asarray(info["start_pose"][0], np.float64)
        building = self.env.building_of(0)
        odometry_rng = np.random.default_rng(np.random.SeedSequence(self.seed).spawn(2)[1])
        self.robot = ContinuousRobot(
            ~building.free, building.cell_m, self.preset.robot, drive, self.start_pose, odometry_rng
        )
        map_cfg = self.preset.map
        self.scorer = OdomMapScorer(building, self.start_pose, map_cfg.size_cells, map_cfg.cell_m)

        create_sensor_publishers(self)
        self.bumper_pub = self.create_publisher(Bool, topics.BUMPER, qos.LOCKSTEP) if self.publish_bumper else None
        self.create_subscription(Twist, topics.CMD_VEL, self.on_cmd_vel, qos.LOCKSTEP)
        self.create_subscription(MoveFeedback, topics.FRAME_FEEDBACK, self.on_frame_feedback, qos.LOCKSTEP)
        self.create_subscription(OccupancyGrid, topics.MAP, self.on_map, qos.EVERY_MAP)

        now_ns = self.get_clock().now().nanoseconds
        stamp = convert.stamp_of_ns(now_ns)
        self.tf_static_pub.publish(frames.camera_mount(self.preset.camera, stamp))
        data, resolution, origin = ground_truth_grid(building, self.start_pose)
        self.gt_pub.publish(convert.occupancy_grid_msg(data, resolution, origin, convert.header(stamp, "odom")))

        self.twist = np.zeros(3)
        self.last_cmd_ns: int | None = None
        self.period_ns = int(round(1e9 / physics_hz))
        self.integrated_until_ns = now_ns
        self.frames: dict[int, ScoredFrame] = {}
        self.maps: dict[int, OccupancyGrid] = {}
        self.collisions = 0
        self.episodes_done = 0
        self.finished = False
        self.create_timer(1.0 / physics_hz, self.on_physics_tick)
        self.create_timer(1.0 / camera_hz, self.on_camera_tick)
        self.get_logger().info(
            f"continuous motion ({drive}, physics {physics_hz:g} Hz, camera {camera_hz:g} Hz) from "
            f"({self.start_pose[0]:.2f}, {self.start_pose[1]:.2f}, {math.degrees(self.start_pose[2]):.0f} deg)"
        )

    # -- motion ----------------------------------------------------------------------------------------
    def on_cmd_vel(self, msg: Twist) -> None:
        values = np.array([msg.linear.x, msg.linear.y, msg.angular.z], np.float64)
        if not np.all(np.isfinite(values)):
            self.get_logger().warning(f"cmd_vel {values.tolist()} is not finite; stopping")
            values[:] = 0.0
        self.twist = values
        self.last_cmd_ns = self.get_clock().now().nanoseconds

    def on_physics_tick(self) -> None:
        now_ns = self.get_clock().now().nanoseconds
        steps = (now_ns - self.integrated_until_ns) // self.period_ns
        if steps <= 0:
            return
        if steps > MAX_SUBSTEPS:
            self.get_logger().warning(
                f"physics {steps * self.period_ns / 1e6:.0f} ms behind; catching up {MAX_SUBSTEPS} steps only",
                throttle_duration_sec=5.0,
            )
            self.integrated_until_ns = now_ns - MAX_SUBSTEPS * self.period_ns
            steps = MAX_SUBSTEPS
        fresh = self.last_cmd_ns is not None and now_ns - self.last_cmd_ns <= self.cmd_timeout_ns
        linear_x, linear_y, angular_z = (float(v) for v in self.twist) if fresh else (0.0, 0.0, 0.0)
        blocked = False
        for _ in range(int(steps)):
            blocked |= self.robot.tick(linear_x, linear_y, angular_z, self.period_ns / 1e9).blocked
        self.integrated_until_ns += int(steps) * self.period_ns
        stamp = convert.stamp_of_ns(self.integrated_until_ns)
        odom = convert.odometry_msg(self.robot.odom_pose, convert.header(stamp, topics.ODOM_FRAME), topics.BASE_FRAME)
        velocity = self.robot.velocity
        odom.twist.twist.linear.x, odom.twist.twist.linear.y = float(velocity[0]), float(velocity[1])
        odom.twist.twist.angular.z = float(velocity[2])
        self.odom_pub.publish(odom)
        self.tf_pub.publish(frames.odom_to_base(self.robot.odom_pose, stamp))
        if self.bumper_pub is not None:
            self.bumper_pub.publish(Bool(data=blocked))

    def on_camera_tick(self) -> None:
        # Stamped with the time the physics has reached: the image shows the pose odometry reports at that stamp.
        stamp = convert.stamp_of_ns(self.integrated_until_ns)
        view = self.env.render_at(self.robot.true_pose[None])
        header = convert.header(stamp, topics.CAMERA_FRAME)
        self.image_pub.publish(convert.image_msg(view["rgb"][0].cpu().numpy(), "rgb8", header))
        self.info_pub.publish(convert.camera_info_msg(self.preset.camera, header))
        if self.publish_extras and subscriber_count(self.depth_pub):
            self.depth_pub.publish(convert.image_msg(view["depth"][0].cpu().numpy(), "32FC1", header))
        if self.publish_extras and subscriber_count(self.semantic_pub):
            self.semantic_pub.publish(convert.image_msg(view["labels"][0].cpu().numpy(), "mono8", header))

    # -- scoring -------------------------------------------------------------------------------------
    def on_frame_feedback(self, msg: MoveFeedback) -> None:
        """The base says which image is a frame and what it follows: keep that until its map is scored."""
        if msg.episode_start:
            self.collisions = 0
        self.collisions += int(msg.collided)
        stamp_ns = convert.stamp_ns(msg.header.stamp)
        self.frames[stamp_ns] = ScoredFrame(msg.episode, msg.step, msg.episode_end, self.collisions, msg.action)
        self._forget_oldest(self.frames)
        waiting = self.maps.pop(stamp_ns, None)
        if waiting is not None:
            self.on_map(waiting)

    def on_map(self, msg: OccupancyGrid) -> None:
        stamp_ns = convert.stamp_ns(msg.header.stamp)
        frame = self.frames.get(stamp_ns)
        if frame is None:  # its feedback may still be on its way (another writer)
            self.maps[stamp_ns] = msg
            self._forget_oldest(self.maps)
            return
        try:
            grid, row0, col0 = convert.map_window_from_grid(msg, self.preset.map)
        except convert.BadMessage as error:
            self.get_logger().warning(f"/map: {error}; not scored")
            return
        del self.frames[stamp_ns]
        free, _ = decode_bem(grid)
        score = self.scorer.score(free, row0, col0)
        status = ExplorationStatus(header=msg.header, episode=frame.episode, step=frame.step)
        status.collisions = frame.collisions
        status.explored_free_area_m2 = float(score.correct_m2)
        status.falsely_free_area_m2 = float(score.false_m2)
        status.score_m2 = float(score.score_m2)
        status.last_action = int(frame.action)
        self.status_pub.publish(status)
        if frame.is_final:
            self.finish_episode(status)

    def finish_episode(self, status: ExplorationStatus) -> None:
        self.episodes_done += 1
        self.get_logger().info(
            f"episode {status.episode} done: explored {status.explored_free_area_m2:.2f} m^2, "
            f"falsely free {status.falsely_free_area_m2:.2f} m^2, score {status.score_m2:.2f} m^2, "
            f"{status.collisions} collisions"
        )
        if self.episode_budget and self.episodes_done >= self.episode_budget:
            self.finished = True
            self.get_logger().info(f"episode budget of {self.episode_budget} done")

    @staticmethod
    def _forget_oldest(pending: dict[int, Any]) -> None:
        while len(pending) > PENDING_LIMIT:
            del pending[min(pending)]
