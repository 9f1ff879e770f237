"""The whole graph, one node per process over DDS, against the in-process agent loop."""

from __future__ import annotations

import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import rclpy
import torch
from exploration_msgs.msg import ExplorationStatus
from geometry_msgs.msg import Twist
from nav_msgs.msg import OccupancyGrid
from rclpy.serialization import deserialize_message
from ros_harness import Harness

from bag_tools.player import Player
from bag_tools.reader import BagReader
from mapper_node.node import MapperNode
from sem_seg_node.node import SemSegNode
from semantic_exploration.actions import action_from_twist
from semantic_exploration.agent import build_agent
from semantic_exploration.checkpoint import preset_fingerprint, save_checkpoint
from semantic_exploration.config import LITE, with_overrides
from semantic_exploration.evaluation.methods import METHODS
from semantic_exploration.evaluation.rollout import run_method_episodes
from semantic_exploration.mapping.occupancy import decode_bem
from semantic_exploration.ros import convert, qos
from semantic_exploration.sim.env import ExplorationVectorEnv

OVERRIDES = {
    "camera.width": 32, "camera.height": 32, "map.size_cells": 321, "map.crop_cells": 33,
    "map.projection_range_m": 3.0, "train.episode_steps": 25,
}  # fmt: skip
SEED = 7

pytestmark = pytest.mark.ros


def floor_biased_checkpoint(tmp_path: Path) -> Path:
    """Weights that call most pixels floor, so the BEM is far from empty (an untrained net never says > 0.8)."""
    agent = build_agent(with_overrides(LITE, OVERRIDES), seed=SEED)
    with torch.no_grad():
        agent.segmenter.classifier.bias[0] += 3.0
    path = tmp_path / "biased.pt"
    save_checkpoint(path, {"preset": preset_fingerprint(agent.preset), "model": agent.state_dict()})
    return path


def params_file(tmp_path: Path) -> Path:
    lines = ["/**:", "  ros__parameters:", "    preset: lite", f"    seed: {SEED}"]
    lines += [f"    checkpoint: {floor_biased_checkpoint(tmp_path)}"]
    lines += [f"    {key}: {value}" for key, value in OVERRIDES.items()]
    lines += ["sim_node:", "  ros__parameters:", "    split: test", "    building_pool: 1", "    episodes: 1"]
    path = tmp_path / "graph.yaml"
    path.write_text("\n".join(lines) + "\n")
    return path


@dataclass
class GraphRun:
    """What one launched episode left behind."""

    tmp_path: Path
    actions: list[int | None]
    final_free: np.ndarray
    statuses: list[ExplorationStatus]
    bag: Path


def launched_run(tmp_path_factory: pytest.TempPathFactory, compose: bool) -> GraphRun:
    tmp_path = tmp_path_factory.mktemp("composed" if compose else "graph")
    actions, free, statuses = run_graph(tmp_path, compose)
    return GraphRun(tmp_path, actions, free, statuses, tmp_path / "bag")


@pytest.fixture(scope="module")
def four_process_run(tmp_path_factory: pytest.TempPathFactory) -> GraphRun:
    return launched_run(tmp_path_factory, compose=False)


@pytest.fixture(scope="module")
def composed_run(tmp_path_factory: pytest.TempPathFactory) -> GraphRun:
    """The same graph with the four nodes in one process on one executor (explore-launch --compose)."""
    return launched_run(tmp_path_factory, compose=True)


@pytest.fixture(scope="module", params=["four_process_run", "composed_run"])
def graph_run(request: pytest.FixtureRequest) -> GraphRun:
    return request.getfixturevalue(request.param)


def recorded(bag: Path, topic: str, msg_type: type) -> list:
    """Every message of ``topic`` in the bag, in order."""
    return [deserialize_message(m.data, msg_type) for m in BagReader(bag).messages(topics=[topic])]


def recorded_topics(bag: Path) -> dict[str, tuple[str, str, str]]:
    """Each recorded topic's type, type hash and offered QoS."""
    return {t.name: (t.type, t.type_description_hash, t.offered_qos_profiles) for t in BagReader(bag).topics()}


def run_graph(tmp_path: Path, compose: bool = False) -> tuple[list[int | None], np.ndarray, list[ExplorationStatus]]:
    """Launch the four nodes (in one process with ``compose``) and record a bag; return the actions taken, the
    final BEM and the statuses.

    Everything is read back from the recording: the launcher holds the sim until the recorder listens, so
    the bag has every message from the first frame on (a probe subscribing here could join late)."""
    launcher = subprocess.run(
        [
            str(Path(sys.executable).parent / "explore-launch"),
            *("--params", str(params_file(tmp_path)), "--timeout", "150", "--record", str(tmp_path / "bag")),
            *(["--compose"] if compose else []),
        ],
        timeout=180,
    )
    assert launcher.returncode == 0, "the graph did not finish its episode"
    bag = tmp_path / "bag"
    actions = [action_from_twist(t.linear.x, t.linear.y, t.angular.z) for t in recorded(bag, "/cmd_vel", Twist)]
    maps = recorded(bag, "/map", OccupancyGrid)
    free, _ = decode_bem(convert.full_map_from_grid(maps[-1], with_overrides(LITE, OVERRIDES).map))
    return actions, free, recorded(bag, "/exploration/status", ExplorationStatus)


def test_graph_reproduces_the_in_process_episode(graph_run: GraphRun) -> None:
    actions, graph_free, statuses, tmp_path = (
        graph_run.actions,
        graph_run.final_free,
        graph_run.statuses,
        graph_run.tmp_path,
    )

    preset = with_overrides(LITE, OVERRIDES)
    agent = build_agent(preset, seed=SEED, checkpoint=str(tmp_path / "biased.pt"))
    env = ExplorationVectorEnv(preset, num_envs=1, split="test", building_pool=1)
    torch.set_num_threads(1)
    episode = run_method_episodes(agent, env, METHODS["ours"], seed=SEED)

    assert actions == episode.actions[0].tolist()
    np.testing.assert_array_equal(graph_free, episode.bem[0])
    final = statuses[-1]
    assert final.step == OVERRIDES["train.episode_steps"]
    assert final.score_m2 == pytest.approx(float(episode.score_m2[0, -1]), abs=1e-3)
    assert episode.bem[0].sum() > 100  # the comparison above is not between two empty maps
    assert [s.step for s in statuses] == list(range(OVERRIDES["train.episode_steps"] + 1))
    assert final.explored_free_area_m2 + final.falsely_free_area_m2 > 0


def test_the_composed_graph_takes_the_four_process_graphs_actions(
    four_process_run: GraphRun, composed_run: GraphRun
) -> None:
    assert composed_run.actions == four_process_run.actions
    np.testing.assert_array_equal(composed_run.final_free, four_process_run.final_free)
    composed_scores = [(s.step, s.score_m2, s.collisions) for s in composed_run.statuses]
    assert composed_scores == [(s.step, s.score_m2, s.collisions) for s in four_process_run.statuses]
    assert recorded_topics(composed_run.bag) == recorded_topics(four_process_run.bag)  # same types and QoS


def test_replaying_the_bag_into_segmentation_and_mapping_reproduces_the_recorded_maps(
    four_process_run: GraphRun,
) -> None:
    graph_run = four_process_run
    reader = BagReader(graph_run.bag)
    assert reader.complete and not reader.problems
    recorded = [
        convert.array_from_occupancy_grid(deserialize_message(m.data, OccupancyGrid)).copy()
        for m in reader.messages(topics=["/map"])
    ]
    assert len(recorded) == OVERRIDES["train.episode_steps"] + 1
    node_args = ["--ros-args", *(a for k, v in OVERRIDES.items() for a in ("-p", f"{k}:={v}"))]
    node_args += ["-p", f"checkpoint:={graph_run.tmp_path / 'biased.pt'}", "-p", f"seed:={SEED}"]
    rclpy.init()
    harness = Harness()
    try:
        harness.add(SemSegNode(cli_args=node_args))
        harness.add(MapperNode(cli_args=node_args))
        replayed = harness.collect(OccupancyGrid, "/map", qos.LATCHED_MAP)
        player = harness.add(Player(graph_run.bag, topics=["/camera/image_raw", "/odom", "/base/move_feedback"]))
        assert player.wait_for_subscribers(1, timeout_s=10.0)
        assert harness.spin_until(lambda: harness.probe.count_publishers("/floor_confidence") >= 1)
        harness.spin_for(1.0)  # let sem_seg_node -> mapper_node match before the first frame
        player.start()
        harness.spin_until(lambda: len(replayed) == len(recorded), timeout_s=60)
        player.wait(5.0)
    finally:
        for node in harness.nodes:
            node.destroy_node()
        rclpy.try_shutdown()
    assert len(replayed) == len(recorded)
    for replay, record in zip(replayed, recorded, strict=True):
        np.testing.assert_array_equal(convert.array_from_occupancy_grid(replay), record)
