"""sim_node: the simulated robot. Publishes camera, odometry and the base's move feedback; executes
each /cmd_vel Twist as one discrete action; scores each /map it hears against ground truth.

Lock-step by default: the next frame is published right after the action it follows. With
``rate_hz > 0`` at most ``rate_hz`` actions are executed per second (the latest command waits). The
``~/pause`` service (std_srvs/SetBool) pauses and resumes the simulation, as a simulator's pause: a command that
comes while paused waits, and is executed on resume.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from exploration_msgs.msg import ExplorationStatus, MoveFeedback
from geometry_msgs.msg import Twist
from nav_msgs.msg import OccupancyGrid
from rclpy.node import Node
from std_srvs.srv import SetBool

from semantic_exploration.actions import action_from_twist
from semantic_exploration.mapping.occupancy import decode_bem
from semantic_exploration.ros import convert, frames, qos, topics
from semantic_exploration.ros.ground_truth import ground_truth_grid
from semantic_exploration.ros.lockstep import subscriber_count
from semantic_exploration.ros.node_main import run_node
from semantic_exploration.ros.parameters import declare, declare_float, declare_int
from semantic_exploration.sim.score import OdomMapScorer
from sim_node.common import SimWorldNode, create_sensor_publishers, declare_world
from sim_node.continuous import MOTIONS, ContinuousSimNode

FRAME_PERIOD_NS = 100_000_000
"""Stamps of consecutive frames are this far apart (the lock-step clock)."""


@dataclass(frozen=True)
class FrameRecord:
    """What the sim needs to score the map made from one published frame."""

    episode: int
    step: int
    is_final: bool
    scorer: OdomMapScorer
    collisions: int
    """Refused moves of the episode up to this frame: its map can arrive after the next command was executed."""
    action: int
    """The action this frame follows (ExplorationStatus.NO_ACTION at an episode's start)."""


class SimNode(SimWorldNode):
    """One simulated robot in a procedural building."""

    def __init__(self, **node_options: Any) -> None:
        super().__init__("sim_node", **node_options)
        self.env = declare_world(self)
        self.rate_hz = declare_float(self, "rate_hz", 0.0, "Actions per second; 0 = lock-step.")
        self.startup_delay_s = declare_float(
            self, "startup_delay_s", 1.0, "Wait this long after a /cmd_vel publisher appears."
        )
        self.min_image_subscribers = declare_int(
            self, "min_image_subscribers", 1, "Start once this many listen to camera/odom (a recorder too)."
        )
        self.resend_after_s = declare_float(
            self, "resend_after_s", 30.0, "Publish the current frame again if nothing answers it this long."
        )
        self.wait_for_loop = bool(declare(
            self, "wait_for_loop", True,
            "Before the first frame, also wait for the rest of the lock-step loop: a listener on odom and move "
            "feedback, and both ends of floor_confidence and of every crop topic (false: a command publisher and "
            "min_image_subscribers suffice, e.g. for a policy of your own).",
        ))  # fmt: skip
        self.startup_resend_s = declare_float(
            self, "startup_resend_s", 2.0,
            "With wait_for_loop: until the first /map comes back, publish the first frame again this often.",
        )  # fmt: skip
        self.map_heard = False  # a /map answered one of our frames: every link up to the mapper works
        crop_topics = [topics.crop_topic(s) for s in self.preset.map.crop_scales]
        self.loop_links = [self.resolve_topic_name(t) for t in (topics.FLOOR_CONFIDENCE, *crop_topics)]
        create_sensor_publishers(self)
        self.feedback_pub = self.create_publisher(MoveFeedback, topics.MOVE_FEEDBACK, qos.LOCKSTEP)
        self.cmd_sub = self.create_subscription(Twist, topics.CMD_VEL, self.on_cmd_vel, qos.LOCKSTEP)
        self.map_sub = self.create_subscription(OccupancyGrid, topics.MAP, self.on_map, qos.EVERY_MAP)

        self.frame_index = 0
        self.stamp_base_ns = self.get_clock().now().nanoseconds
        self.tf_static_pub.publish(frames.camera_mount(self.preset.camera, convert.stamp_of_ns(self.stamp_base_ns)))
        self.frames: dict[int, FrameRecord] = {}
        self.scorer: OdomMapScorer  # the current episode's, made when it starts
        self.collisions = 0
        self.last_action = ExplorationStatus.NO_ACTION
        self.episodes_done = 0
        self.pending_action: int | None = None  # a command waiting for the rate's tick or for the resume
        self.paused = False
        self.create_service(SetBool, "~/pause", self.on_pause)
        self.next_episode_obs: tuple[dict, dict] | None = None
        self.waiting_for_final_map: int | None = None
        self.finished = False
        self.obs, self.info = self.env.reset(seed=self.seed)
        self.started = False
        self.ready_since_ns: int | None = None
        self.last_frame: list[tuple[Any, Any]] = []
        self.last_frame_ns = 0  # time.monotonic_ns() of the last publish: a stall is wall time, and cheap to read
        self.create_timer(0.05, self.try_start)
        self.create_timer(0.5, self.resend_if_stalled)
        if self.rate_hz > 0:
            self.create_timer(1.0 / self.rate_hz, self.on_rate_tick)

    # -- startup -------------------------------------------------------------------------------------
    def try_start(self) -> None:
        """Publish the first frame once the graph is there (lock-step frames must not be lost)."""
        if self.started:
            return
        missing = self.missing_links()
        if missing:
            self.ready_since_ns = None
            self.get_logger().info(
                f"waiting for {', '.join(missing)}", throttle_duration_sec=10.0, skip_first=True
            )
            return
        now = self.get_clock().now().nanoseconds
        self.ready_since_ns = self.ready_since_ns or now
        if now - self.ready_since_ns >= self.startup_delay_s * 1e9:
            self.started = True
            self.get_logger().info("graph is up; publishing the first frame")
            self.publish_episode_start()

    def missing_links(self) -> list[str]:
        """The links of the lock-step loop not there yet, as this node has discovered the graph. A first frame
        published before the nodes downstream have matched each other is lost, and the loop would wait
        ``resend_after_s`` for its resend: a node that starts late (the mapper loads no network and announces
        nothing) is waited for."""
        missing = []
        if self.cmd_sub.get_publisher_count() == 0:
            missing.append(f"a {topics.CMD_VEL} publisher")
        if self.image_pub.get_subscription_count() < self.min_image_subscribers:
            missing.append(f"{self.min_image_subscribers} {topics.IMAGE} subscriber(s)")
        if not self.wait_for_loop:
            return missing
        for publisher in (self.odom_pub, self.feedback_pub):
            if publisher.get_subscription_count() == 0:
                missing.append(f"a {publisher.topic_name} subscriber")
        for topic in self.loop_links:
            if self.count_publishers(topic) == 0 or self.count_subscribers(topic) == 0:
                missing.append(f"both ends of {topic}")
        return missing

    def resend_if_stalled(self) -> None:
        """A frame lost while the graph was still connecting would stall lock-step forever: say it again.
        Downstream nodes recognise the repeated stamp and answer it again without mapping it twice.

        A reader that matched its writer only after a message was written never gets it (volatile durability),
        and at startup, with every process still loading, that happens even after the writers have seen their
        readers. Until a /map has come back the first frame is re-sent every ``startup_resend_s``: the mapper
        sends /map right after the crops the policy answers, so a frame that long without a /map was lost, not
        answered (a command on its way would be duplicated by the re-send). After that, only a frame unanswered
        for ``resend_after_s`` is re-sent."""
        if not self.started or self.finished or not self.last_frame or self.paused or self.pending_action is not None:
            return  # (paused, or a command is waiting: the frame was answered)
        limit_s = self.resend_after_s
        if self.wait_for_loop and not self.map_heard and self.startup_resend_s > 0:
            limit_s = min(limit_s, self.startup_resend_s) if limit_s > 0 else self.startup_resend_s
        if limit_s <= 0 or time.monotonic_ns() - self.last_frame_ns < limit_s * 1e9:
            return
        self.get_logger().warning(f"no answer to the last frame for {limit_s:.1f} s; publishing it again")
        for publisher, msg in self.last_frame:
            publisher.publish(msg)
        self.last_frame_ns = time.monotonic_ns()

    # -- commands ------------------------------------------------------------------------------------
    def on_cmd_vel(self, msg: Twist) -> None:
        action = action_from_twist(msg.linear.x, msg.linear.y, msg.angular.z)
        if action is None:
            self.get_logger().warning(
                f"/cmd_vel ({msg.linear.x:.3f}, {msg.linear.y:.3f}, {msg.angular.z:.3f}) is no known action; dropped"
            )
            return
        if self.finished or not self.started or self.waiting_for_final_map is not None:
            self.get_logger().warning("command arrived while no frame awaits an action; dropped")
            return
        if self.rate_hz > 0 or self.paused:
            self.pending_action = action
        else:
            self.execute(action)

    def on_rate_tick(self) -> None:
        if not self.paused:
            self.execute_pending()

    def execute_pending(self) -> None:
        """Execute the command that waited (for the rate's tick or the resume), if one did."""
        if self.pending_action is not None:
            action, self.pending_action = self.pending_action, None
            self.execute(action)

    def on_pause(self, request: SetBool.Request, response: SetBool.Response) -> SetBool.Response:
        """Pause (``data`` true) or resume the simulation; on resume a waiting command is executed (lock-step)."""
        was_paused, self.paused = self.paused, bool(request.data)
        if was_paused and not self.paused:
            self.last_frame_ns = time.monotonic_ns()  # the pause was no stall
            if self.rate_hz <= 0:
                self.execute_pending()
        response.success, response.message = True, "paused" if self.paused else "running"
        return response

    def execute(self, action: int) -> None:
        self.obs, rewards, terminated, truncated, self.info = self.env.step(np.array([action]))
        collided = bool(self.obs["collided"][0]) if not truncated[0] else bool(self.info["final_obs"]["collided"][0])
        self.collisions += int(collided)
        self.last_action = action
        if truncated[0]:
            self.next_episode_obs = (self.obs, self.info)
            final_obs = self.info["final_obs"]
            final_info = self.info["final_info"]
            self.waiting_for_final_map = self.publish_frame(final_obs, final_info, action, collided, is_final=True)
        else:
            self.publish_frame(self.obs, self.info, action, collided, is_final=False)

    # -- frames --------------------------------------------------------------------------------------
    def publish_episode_start(self) -> None:
        map_cfg = self.preset.map
        start_pose = np.asarray(self.info["start_pose"][0])
        self.scorer = OdomMapScorer(self.env.building_of(0), start_pose, map_cfg.size_cells, map_cfg.cell_m)
        self.collisions = 0
        self.last_action = ExplorationStatus.NO_ACTION
        self.publish_ground_truth()
        self.publish_frame(self.obs, self.info, MoveFeedback.NO_ACTION, False, is_final=False)

    def publish_frame(self, obs: dict, info: dict, action: int, collided: bool, is_final: bool) -> int:
        """Publish one frame on every sensor topic with one shared stamp; returns the stamp."""
        stamp_ns = self.stamp_base_ns + self.frame_index * FRAME_PERIOD_NS
        self.frame_index += 1
        stamp = convert.stamp_of_ns(stamp_ns)
        camera_header = convert.header(stamp, topics.CAMERA_FRAME)
        # The image first, built and sent before anything else: segmenting it is the next step of the lock-step
        # loop, and the rest is needed only after that (the mapper plans the frame from odom and feedback).
        outputs = [(self.image_pub, convert.image_msg(obs["rgb"][0].cpu().numpy(), "rgb8", camera_header))]
        self.image_pub.publish(outputs[0][1])
        episode, step = int(info["episode"][0]), int(info["step"][0])
        self.frames[stamp_ns] = FrameRecord(
            episode, step, is_final, self.scorer, self.collisions, int(self.last_action)
        )
        feedback = convert.build(
            MoveFeedback, header=convert.header(stamp, topics.BASE_FRAME), episode=episode, step=step,
            action=int(action), collided=collided, episode_start=bool(obs["episode_start"][0]), episode_end=is_final,
        )  # fmt: skip
        odom_header = convert.header(stamp, topics.ODOM_FRAME)
        outputs += [
            (self.odom_pub, convert.odometry_msg(obs["odom"][0].cpu().numpy(), odom_header)),
            (self.feedback_pub, feedback),
        ]
        # camera_info, depth and labels are volatile, for checks, baselines and recordings: built only when
        # someone listens (the mapper checks camera_info once, then unsubscribes).
        if subscriber_count(self.info_pub):
            outputs.append((self.info_pub, convert.camera_info_msg(self.preset.camera, camera_header)))
        if self.publish_extras and subscriber_count(self.depth_pub):
            outputs.append((self.depth_pub, convert.image_msg(obs["depth"][0].cpu().numpy(), "32FC1", camera_header)))
        if self.publish_extras and subscriber_count(self.semantic_pub):
            outputs.append(
                (self.semantic_pub, convert.image_msg(obs["labels"][0].cpu().numpy(), "mono8", camera_header))
            )
        if subscriber_count(self.tf_pub):  # /tf is volatile: a late listener gets the next frame's
            outputs.append((self.tf_pub, frames.odom_to_base(obs["odom"][0].cpu().numpy(), stamp)))
        for publisher, msg in outputs[1:]:
            publisher.publish(msg)
        self.last_frame = outputs
        self.last_frame_ns = time.monotonic_ns()
        return stamp_ns

    def publish_ground_truth(self) -> None:
        building = self.env.building_of(0)
        data, resolution, origin = ground_truth_grid(building, np.asarray(self.info["start_pose"][0]))
        stamp = convert.stamp_of_ns(self.stamp_base_ns + self.frame_index * FRAME_PERIOD_NS)
        self.gt_pub.publish(convert.occupancy_grid_msg(data, resolution, origin, convert.header(stamp, "odom")))

    # -- scoring -------------------------------------------------------------------------------------
    def on_map(self, msg: OccupancyGrid) -> None:
        stamp_ns = convert.stamp_ns(msg.header.stamp)
        frame = self.frames.get(stamp_ns)
        if frame is None:
            return  # a map this sim did not cause (e.g. a latched one from an earlier run)
        try:
            grid, row0, col0 = convert.map_window_from_grid(msg, self.preset.map)
        except convert.BadMessage as error:
            self.get_logger().warning(f"/map: {error}; not scored")
            return  # the frame still waits for a good map
        del self.frames[stamp_ns]
        self.map_heard = True
        free, _ = decode_bem(grid)
        score = frame.scorer.score(free, row0, col0)
        status = convert.build(
            ExplorationStatus, header=msg.header, episode=frame.episode, step=frame.step,
            explored_free_area_m2=float(score.correct_m2), falsely_free_area_m2=float(score.false_m2),
            score_m2=float(score.score_m2), collisions=frame.collisions, last_action=frame.action,
        )  # fmt: skip
        self.status_pub.publish(status)
        if frame.is_final and stamp_ns == self.waiting_for_final_map:
            self.finish_episode(status)

    def finish_episode(self, status: ExplorationStatus) -> None:
        self.episodes_done += 1
        self.get_logger().info(
            f"episode {status.episode} done: explored {status.explored_free_area_m2:.2f} m^2, "
            f"falsely free {status.falsely_free_area_m2:.2f} m^2, score {status.score_m2:.2f} m^2, "
            f"{status.collisions} collisions"
        )
        self.waiting_for_final_map = None
        if self.episode_budget and self.episodes_done >= self.episode_budget:
            self.finished = True
            self.get_logger().info(f"episode budget of {self.episode_budget} done")
            return
        self.obs, self.info = self.next_episode_obs  # type: ignore[misc]
        self.next_episode_obs = None
        self.publish_episode_start()


def make_sim_node(**node_options: Any) -> Node:
    """SimNode, or with ``motion:=continuous`` the continuous-motion sim (sim_node.continuous); the parameter is
    read by a short-lived node of the same name, so params files and ``-p`` select the mode as for any other."""
    probe = Node("sim_node", **node_options)
    motion = str(declare(probe, "motion", "discrete", f"How cmd_vel moves the robot: one of {MOTIONS}."))
    probe.destroy_node()
    if motion not in MOTIONS:
        raise ValueError(f"motion must be one of {MOTIONS}, got {motion!r}")
    return ContinuousSimNode(**node_options) if motion == "continuous" else SimNode(**node_options)


def main(args: list[str] | None = None) -> None:
    run_node(make_sim_node, args, until=lambda node: node.finished)  # type: ignore[attr-defined]
