"""explore-launch --base continuous: the five processes, their remaps, and one short episode of the shipped
model end to end, read back from its bag."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from exploration_msgs.msg import ExplorationStatus, MoveFeedback
from geometry_msgs.msg import Twist
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import Image

from bag_tools.reader import BagReader
from semantic_exploration.actions import action_from_twist
from semantic_exploration.ros import convert
from semantic_exploration.ros.launch import build_commands, parse_args

FAST = ["max_linear_mps:=0.8", "linear_accel_mps2:=2.0", "max_angular_rps:=3.0", "angular_accel_rps2:=8.0"]


def arguments(command: list[str], flag: str) -> list[str]:
    return [command[i + 1] for i, word in enumerate(command) if word == flag]


def test_continuous_base_starts_base_node_and_remaps_the_graph_onto_its_frames() -> None:
    commands = dict(build_commands(parse_args(["--base", "continuous", "--episodes", "2", "--record", "out/x"])))
    assert set(commands) == {"recorder", "sim_node", "sem_seg_node", "mapper_node", "policy_node", "base_node"}
    assert "sim_node:motion:=continuous" in arguments(commands["sim_node"], "-p")
    assert {"sim_node:episodes:=2", "base_node:episodes:=2"} <= {
        *arguments(commands["sim_node"], "-p"), *arguments(commands["base_node"], "-p")
    }  # fmt: skip
    assert "base_node:min_frame_subscribers:=2" in arguments(commands["base_node"], "-p")
    assert arguments(commands["sem_seg_node"], "-r") == ["camera/image_raw:=frame/image_raw"]
    assert arguments(commands["mapper_node"], "-r") == ["odom:=frame/odom", "base/move_feedback:=frame/move_feedback"]
    assert arguments(commands["policy_node"], "-r") == ["cmd_vel:=exploration/action"]
    discrete = dict(build_commands(parse_args([])))
    assert "base_node" not in discrete and not any("-r" in c for c in discrete.values())
    assert not any("motion" in a for a in arguments(discrete["sim_node"], "-p"))


@pytest.mark.ros
@pytest.mark.slow
def test_an_episode_of_the_shipped_model_runs_end_to_end(tmp_path: Path) -> None:
    steps = 8
    command = [str(Path(sys.executable).parent / "explore-launch"), "--base", "continuous", "--timeout", "150"]
    command += ["--record", str(tmp_path / "bag"), "-p", f"train.episode_steps:={steps}", "-p", "seed:=2"]
    for assignment in FAST:
        command += ["-p", assignment]
    launcher = subprocess.run(command, timeout=200, capture_output=True, text=True)
    assert launcher.returncode == 0, launcher.stdout[-3000:]
    assert "policy: trained weights from" in launcher.stdout  # the shipped model
    reader = BagReader(tmp_path / "bag")

    def recorded(topic: str, msg_type: type) -> list:
        return [deserialize_message(m.data, msg_type) for m in reader.messages(topics=[topic])]

    statuses = recorded("/exploration/status", ExplorationStatus)
    assert [s.step for s in statuses] == list(range(steps + 1)) and statuses[-1].explored_free_area_m2 > 0
    moves = recorded("/base/move_feedback", MoveFeedback)
    frames = recorded("/frame/move_feedback", MoveFeedback)
    images = recorded("/frame/image_raw", Image)
    actions = [action_from_twist(t.linear.x, t.linear.y, t.angular.z) for t in recorded("/exploration/action", Twist)]
    assert len(moves) == steps and len(frames) == len(images) == steps + 1 and None not in actions
    assert [m.action for m in moves] == actions[:steps] == [f.action for f in frames[1:]]
    for move, frame, image in zip(moves, frames[1:], images[1:], strict=True):
        # The frame is the first image taken settle_s after the move ended, and carries its feedback.
        assert convert.stamp_ns(image.header.stamp) == convert.stamp_ns(frame.header.stamp)
        assert convert.stamp_ns(frame.header.stamp) > convert.stamp_ns(move.header.stamp) + 100_000_000
        assert (frame.step, frame.collided) == (move.step, move.collided)
    assert frames[-1].episode_end and frames[0].episode_start
    velocities = recorded("/cmd_vel", Twist)
    assert len(velocities) > 10 * steps and velocities[-1] == Twist()  # real velocities, and stopped at the end
