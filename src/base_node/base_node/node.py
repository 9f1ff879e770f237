"""base_node: the policy's discrete actions executed closed-loop on any base with a velocity interface and
odometry (a real robot, or sim_node with motion:=continuous), and the lock-step frames the graph maps.

Each action (``exploration/action``, in the Twist encoding of ``actions``: policy_node's cmd_vel remapped) is
run by ``base.executor`` on every ``odom`` message, commanding real velocities on ``cmd_vel``; a stall, the
bumper (``use_bumper``) or the timeout refuse it. When it ends the base is stopped and ``base/move_feedback``
reports it, stamped with the time it ended. The first camera image stamped ``settle_s`` after that becomes
the next frame: republished on ``frame/image_raw`` with the odometry at its stamp (``frame/odom``) and the
feedback restamped to it (``frame/move_feedback``), which sem_seg_node and mapper_node read in place of the
camera, odometry and feedback topics (the same lock-step contract as the discrete sim's frames).

The base is stopped on every error (the process ends through ``destroy_node``, which commands zero), when
odometry goes stale for ``odom_timeout_s`` (the move is aborted and reported once odometry is back, not as
a bump), and on shutdown (SIGINT/SIGTERM leave the context alive until the stop command is acknowledged).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from exploration_msgs.msg import MoveFeedback
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry
from rclpy.duration import Duration
from rclpy.node import Node
from sensor_msgs.msg import Image
from std_msgs.msg import Bool

from semantic_exploration.actions import action_from_twist
from semantic_exploration.base.executor import STOP, MoveExecutor, MoveResult, Outcome, Velocity
from semantic_exploration.base.frames import FrameGate, FrameReport, Phase
from semantic_exploration.base.odometry import OdomHistory
from semantic_exploration.ros import convert, qos, topics
from semantic_exploration.ros.base import declare_base_config, stop_on_signals, twist_msg
from semantic_exploration.ros.node_main import run_node
from semantic_exploration.ros.parameters import declare, declare_float, declare_int, declare_preset

WATCHDOG_PERIOD_S = 0.05
"""How often odometry freshness and the startup conditions are checked."""


class BaseNode(Node):
    """One robot base: executes actions, reports them, picks the frames."""

    def __init__(self, **node_options: Any) -> None:
        super().__init__("base_node", **node_options)
        self.preset = declare_preset(self, ("robot", "train"))
        self.config = declare_base_config(self)
        episodes = declare_int(self, "episodes", 0, "Stop taking frames after this many episodes; 0 = never.")
        settle_s = declare_float(self, "settle_s", 0.1, "A frame is the first image stamped this long after a move.")
        self.odom_timeout_ns = int(
            1e9 * declare_float(self, "odom_timeout_s", 0.5, "Stop the base when odometry is this old (s).")
        )
        self.use_bumper = bool(declare(self, "use_bumper", False, "Refuse a move when 'bumper' (Bool) is true."))
        self.startup_delay_s = declare_float(self, "startup_delay_s", 1.0, "Wait this long once the graph is up.")
        self.min_frame_subscribers = declare_int(
            self, "min_frame_subscribers", 1, "Start once this many listen to frames (a recorder too)."
        )
        self.resend_after_s = declare_float(
            self, "resend_after_s", 30.0, "Publish the current frame again if no action answers it this long."
        )
        if self.odom_timeout_ns <= 0 or settle_s < 0:
            raise ValueError("odom_timeout_s must be > 0 and settle_s >= 0")
        robot = self.preset.robot
        self.mover = MoveExecutor(self.config, robot.step_m, robot.turn_rad)
        self.gate = FrameGate(self.preset.train.episode_steps, episodes, int(settle_s * 1e9))
        self.odom = OdomHistory()

        self.cmd_pub = self.create_publisher(Twist, topics.CMD_VEL, qos.LOCKSTEP)
        self.feedback_pub = self.create_publisher(MoveFeedback, topics.MOVE_FEEDBACK, qos.LOCKSTEP)
        self.frame_image_pub = self.create_publisher(Image, topics.FRAME_IMAGE, qos.LOCKSTEP)
        self.frame_odom_pub = self.create_publisher(Odometry, topics.FRAME_ODOM, qos.LOCKSTEP)
        self.frame_feedback_pub = self.create_publisher(MoveFeedback, topics.FRAME_FEEDBACK, qos.LOCKSTEP)
        self.create_subscription(Odometry, topics.ODOM, self.on_odom, qos.SENSOR)
        self.create_subscription(Image, topics.IMAGE, self.on_image, qos.SENSOR)
        self.action_sub = self.create_subscription(Twist, topics.ACTION, self.on_action, qos.LOCKSTEP)
        if self.use_bumper:
            self.create_subscription(Bool, topics.BUMPER, self.on_bumper, qos.SENSOR)

        self.bumped = False
        self.started = False
        self.ready_since_ns: int | None = None
        self.pending_frame: tuple[Image, FrameReport] | None = None
        self.stale_result: MoveResult | None = None
        """A move aborted for stale odometry, reported once odometry is back."""
        self.last_frame: list[tuple[Any, Any]] = []
        self.last_frame_ns = 0
        self.last_result: MoveResult | None = None
        self.shutdown_requested = False
        self.actions_done = 0
        self.action_time_s = 0.0
        self.episode_started_ns = 0
        self.create_timer(WATCHDOG_PERIOD_S, self.on_watchdog)
        self.create_timer(0.5, self.resend_if_stalled)

    @property
    def finished(self) -> bool:
        """Has the episode budget been spent?"""
        return self.gate.finished

    def now_ns(self) -> int:
        return self.get_clock().now().nanoseconds

    # -- inputs --------------------------------------------------------------------------------------------
    def on_odom(self, msg: Odometry) -> None:
        try:
            pose = convert.pose_from_odometry(msg)
        except convert.BadMessage as error:
            self.get_logger().warning(f"{topics.ODOM}: {error}; dropped", throttle_duration_sec=5.0)
            return
        now_ns = self.now_ns()
        was_stale = self.odom.is_stale(now_ns, self.odom_timeout_ns)
        warning = self.odom.add(convert.stamp_ns(msg.header.stamp), pose, now_ns)
        if warning:
            self.get_logger().warning(f"{topics.ODOM}: {warning}", throttle_duration_sec=5.0)
            return
        if was_stale and self.stale_result is not None:
            self.get_logger().info("odometry is back; reporting the aborted move")
            aborted, self.stale_result = self.stale_result, None
            self.end_move(aborted)
        if self.mover.busy:
            command, result = self.mover.update(pose, now_ns / 1e9, self.bumped)
            self.command(command)
            if result is not None:
                self.end_move(result)
        if self.pending_frame is not None:
            self.publish_frame()

    def on_bumper(self, msg: Bool) -> None:
        self.bumped = bool(msg.data)

    def on_image(self, msg: Image) -> None:
        report = self.gate.offer_image(convert.stamp_ns(msg.header.stamp))
        if report is not None:
            self.pending_frame = (msg, report)
            self.publish_frame()

    def on_action(self, msg: Twist) -> None:
        action = action_from_twist(msg.linear.x, msg.linear.y, msg.angular.z)
        if action is None:
            self.get_logger().warning(
                f"{topics.ACTION} ({msg.linear.x:.3f}, {msg.linear.y:.3f}, {msg.angular.z:.3f}) is no known action; "
                "dropped"
            )
            return
        if not self.gate.accept_action():
            self.get_logger().warning(f"action {action} arrived while no frame awaits one ({self.gate.phase.value})")
            return
        now_ns = self.now_ns()
        latest = self.odom.latest()
        if latest is None or self.odom.is_stale(now_ns, self.odom_timeout_ns):
            self.get_logger().error(f"action {action}: odometry is stale; not moving until it is back")
            pose = latest[1] if latest is not None else np.zeros(3)
            self.stale_result = MoveResult(action, Outcome.ABORTED, "odometry stale", pose, 0.0)
            return
        immediate = self.mover.start(action, latest[1], now_ns / 1e9)
        if immediate is not None:
            self.end_move(immediate)
            return
        command, result = self.mover.update(latest[1], now_ns / 1e9, self.bumped)
        self.command(command)
        if result is not None:
            self.end_move(result)

    # -- moves ---------------------------------------------------------------------------------------------
    def command(self, velocity: Velocity) -> None:
        self.cmd_pub.publish(twist_msg(velocity))

    def end_move(self, result: MoveResult) -> None:
        """Stop, report the move (stamped now), and wait for the frame after it."""
        self.command(STOP)
        end_ns = self.now_ns()
        log = self.get_logger().info if result.outcome is Outcome.DONE else self.get_logger().warning
        if result.outcome is not Outcome.DONE:
            log(f"action {result.action} {result.outcome.value}: {result.reason}")
        self.last_result = result
        report = self.gate.move_finished(result.action, result.refused, end_ns)
        self.feedback_pub.publish(self.feedback_msg(report, end_ns))
        self.actions_done += 1
        self.action_time_s += result.duration_s

    def feedback_msg(self, report: FrameReport, stamp_ns: int) -> MoveFeedback:
        msg = MoveFeedback(header=convert.header(convert.stamp_of_ns(stamp_ns), topics.BASE_FRAME))
        msg.episode, msg.step, msg.action = report.episode, report.step, report.action
        msg.collided, msg.episode_start, msg.episode_end = report.collided, report.episode_start, report.episode_end
        return msg

    # -- frames --------------------------------------------------------------------------------------------
    def publish_frame(self) -> None:
        """Publish the pending frame once odometry at its stamp is known."""
        assert self.pending_frame is not None
        image, report = self.pending_frame
        stamp_ns = convert.stamp_ns(image.header.stamp)
        pose = self.odom.pose_at(stamp_ns)
        if pose is None:
            return  # the image is newer than the latest odometry: wait for the next pose
        self.pending_frame = None
        if report.episode_start:
            self.mover.reset()  # a new episode starts where the robot stands
            self.episode_started_ns = stamp_ns
            self.get_logger().info(f"episode {report.episode}: first frame")
        odom_header = convert.header(image.header.stamp, topics.ODOM_FRAME)
        # The image first: segmenting it is the next step of the lock-step loop; the rest is needed later.
        outputs = [
            (self.frame_image_pub, image),
            (self.frame_odom_pub, convert.odometry_msg(pose, odom_header, topics.BASE_FRAME)),
            (self.frame_feedback_pub, self.feedback_msg(report, stamp_ns)),
        ]
        for publisher, msg in outputs:
            publisher.publish(msg)
        self.last_frame, self.last_frame_ns = outputs, self.now_ns()
        if report.episode_end:
            actions = max(self.actions_done, 1)
            elapsed_s = (stamp_ns - self.episode_started_ns) / 1e9
            self.get_logger().info(
                f"episode {report.episode} done: {self.actions_done} actions in {elapsed_s:.1f} s "
                f"({elapsed_s / actions:.2f} s per action, moving {self.action_time_s / actions:.2f} s of it)"
            )
            self.actions_done, self.action_time_s = 0, 0.0
            if self.gate.finished:
                self.get_logger().info("episode budget done; the base stays stopped")

    # -- watchdog ------------------------------------------------------------------------------------------
    def on_watchdog(self) -> None:
        now_ns = self.now_ns()
        if self.mover.busy and self.odom.is_stale(now_ns, self.odom_timeout_ns):
            latest = self.odom.latest()
            pose = latest[1] if latest is not None else np.zeros(3)
            result = self.mover.abort("odometry stale", pose, now_ns / 1e9)
            self.command(STOP)
            self.get_logger().error(
                f"no odometry for {self.odom_timeout_ns / 1e9:.2f} s: stopped the base; "
                "the move is reported once odometry is back"
            )
            self.stale_result = result
        if not self.started:
            self.try_start(now_ns)

    def try_start(self, now_ns: int) -> None:
        """Take the first frame once the graph listens, the policy can answer and odometry flows."""
        if (
            self.action_sub.get_publisher_count() == 0
            or self.frame_image_pub.get_subscription_count() < self.min_frame_subscribers
            or self.odom.is_stale(now_ns, self.odom_timeout_ns)
        ):
            self.ready_since_ns = None
            return
        self.ready_since_ns = self.ready_since_ns or now_ns
        if now_ns - self.ready_since_ns >= self.startup_delay_s * 1e9:
            self.started = True
            self.get_logger().info("graph is up and odometry flows; taking the first frame")
            self.gate.begin(now_ns)

    def resend_if_stalled(self) -> None:
        """A frame lost while the graph was connecting would stall lock-step forever: say it again (the mapper
        and the policy answer a repeated stamp again without mapping it twice)."""
        if not self.last_frame or self.resend_after_s <= 0 or self.gate.phase is not Phase.AWAIT_ACTION:
            return
        if self.now_ns() - self.last_frame_ns < self.resend_after_s * 1e9:
            return
        self.get_logger().warning(f"no action for the last frame in {self.resend_after_s:.1f} s; publishing it again")
        for publisher, msg in self.last_frame:
            publisher.publish(msg)
        self.last_frame_ns = self.now_ns()

    # -- shutdown ------------------------------------------------------------------------------------------
    def request_shutdown(self) -> None:
        """Ask the spin loop to end (SIGINT/SIGTERM); destroy_node then stops the base."""
        self.shutdown_requested = True

    def destroy_node(self) -> None:
        """Stop the base before going: on shutdown and on any error that ends the process."""
        if self.context.ok():
            self.command(STOP)
            self.cmd_pub.wait_for_all_acked(Duration(seconds=0.5))
        super().destroy_node()


def make_base_node() -> BaseNode:
    """The node, with SIGINT/SIGTERM ending its spin while the context still lets it stop the robot."""
    node = BaseNode()
    stop_on_signals(node.request_shutdown)
    return node


def main(args: list[str] | None = None) -> None:
    run_node(make_base_node, args, until=lambda node: node.shutdown_requested)  # type: ignore[attr-defined]
