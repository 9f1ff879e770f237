"""explore-demo: the main job. Launches the ROS 2 graph on a test building with the shipped `lite`
checkpoint (or, said loudly, the untrained agent), runs one 200-step episode, records it to a bag,
prints the explored area and writes a PNG of the map with the trajectory.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from importlib import resources
from pathlib import Path

import cv2
import numpy as np
import rclpy
from exploration_msgs.msg import ExplorationStatus
from nav_msgs.msg import OccupancyGrid
from nav_msgs.msg import Path as PathMsg
from rclpy.node import Node

from semantic_exploration.evaluation.map_image import map_picture
from semantic_exploration.ros import convert, qos, topics
from semantic_exploration.ros.launch import executable
from semantic_exploration.sim.cli import map_image, view_image


def shipped_checkpoint() -> Path | None:
    """The lite checkpoint committed with the package, if there is one."""
    path = Path(str(resources.files("semantic_exploration") / "models" / "lite.pt"))
    return path if path.is_file() else None


class EpisodeListener(Node):
    """Keeps the latest map, trajectory, ground truth and status of the running graph."""

    def __init__(self) -> None:
        super().__init__("demo_listener")
        self.map: OccupancyGrid | None = None
        self.ground_truth: OccupancyGrid | None = None
        self.path: PathMsg | None = None
        self.statuses: list[ExplorationStatus] = []
        self.create_subscription(OccupancyGrid, topics.MAP, lambda m: setattr(self, "map", m), qos.LATCHED_MAP)
        self.create_subscription(
            OccupancyGrid, topics.GROUND_TRUTH_MAP, lambda m: setattr(self, "ground_truth", m), qos.LATCHED_MAP
        )
        self.create_subscription(PathMsg, topics.TRAJECTORY, lambda m: setattr(self, "path", m), qos.LATCHED_MAP)
        self.create_subscription(ExplorationStatus, topics.STATUS, self.statuses.append, qos.LOCKSTEP)


def grid_geometry(msg: OccupancyGrid) -> tuple[np.ndarray, float, tuple[float, float, float]]:
    """(int8 data, resolution, origin (x, y, yaw)) of an OccupancyGrid."""
    origin = msg.info.origin
    yaw = convert.yaw_of_quaternion(origin.orientation)
    return convert.array_from_occupancy_grid(msg), msg.info.resolution, (origin.position.x, origin.position.y, yaw)


def write_picture(listener: EpisodeListener, path: Path) -> None:
    """The map PNG: ground truth, correct and falsely-free cells, trajectory."""
    assert listener.map is not None
    data, resolution, origin = grid_geometry(listener.map)
    truth = grid_geometry(listener.ground_truth) if listener.ground_truth is not None else None
    poses = listener.path.poses if listener.path is not None else []
    trajectory = np.array([[p.pose.position.x, p.pose.position.y] for p in poses]).reshape(-1, 2)
    picture = map_picture(data == 0, resolution, origin[:2], truth, trajectory)
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), picture)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="explore-demo", description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=Path("out/demo"), help="where the PNG and the bag go")
    parser.add_argument("--checkpoint", type=Path, default=None, help="default: the shipped lite checkpoint")
    parser.add_argument("--no-record", action="store_true", help="do not record a bag")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--timeout", type=float, default=600.0, help="give up after this many seconds")
    args = parser.parse_args(argv)

    checkpoint = args.checkpoint or shipped_checkpoint()
    if checkpoint is None:
        print("=" * 78 + "\nNO TRAINED CHECKPOINT FOUND: running the UNTRAINED agent (random weights).\n" + "=" * 78)
    else:
        print(f"using checkpoint {checkpoint}")
    command = [executable("explore-launch"), "--episodes", "1", "--timeout", str(args.timeout)]
    command += ["-p", f"seed:={args.seed}"] + (["-p", f"checkpoint:={checkpoint}"] if checkpoint else [])
    bag = args.out / "bag"
    if not args.no_record:
        if bag.exists():
            import shutil

            shutil.rmtree(bag)
        command += ["--record", str(bag)]

    rclpy.init()
    listener = EpisodeListener()
    started = time.perf_counter()
    launcher = subprocess.Popen(command)
    try:
        while launcher.poll() is None:
            rclpy.spin_once(listener, timeout_sec=0.1)
        for _ in range(20):
            rclpy.spin_once(listener, timeout_sec=0.05)
    except KeyboardInterrupt:
        launcher.wait()
    wall = time.perf_counter() - started
    if launcher.returncode != 0 or listener.map is None or not listener.statuses:
        listener.destroy_node()
        rclpy.try_shutdown()
        sys.exit(f"explore-demo: the graph did not finish an episode (launcher exit code {launcher.returncode})")
    final = listener.statuses[-1]
    picture = args.out / "map.png"
    write_picture(listener, picture)
    # The building the graph explored (test building 0, as graph.yaml's building_pool 1 draws it) and a view.
    cv2.imwrite(str(args.out / "building.png"), np.ascontiguousarray(map_image("test", 0)[..., ::-1]))
    cv2.imwrite(str(args.out / "view.png"), np.ascontiguousarray(view_image("test", 0, "paper", args.seed)[..., ::-1]))
    listener.destroy_node()
    rclpy.try_shutdown()
    print(
        f"\nepisode {final.episode}: {final.step} steps in {wall:.1f} s\n"
        f"  explored free area (truly free): {final.explored_free_area_m2:.2f} m^2\n"
        f"  falsely free area:               {final.falsely_free_area_m2:.2f} m^2\n"
        f"  score (paper's metric):          {final.score_m2:.2f} m^2\n"
        f"  collisions:                      {final.collisions}\n"
        f"  map picture: {picture} (building: {args.out / 'building.png'}, a view: {args.out / 'view.png'})"
        + ("" if args.no_record else f"\n  bag: {bag}")
    )


if __name__ == "__main__":
    main()
