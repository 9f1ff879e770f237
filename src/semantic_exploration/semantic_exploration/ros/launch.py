"""explore-launch: start the four nodes as separate processes from one params file, as `ros2 launch`
would; stream their logs with node prefixes; stop them all on Ctrl-C (or SIGTERM, SIGHUP) or when sim_node
finishes its episode budget. ``--record DIR`` also records every topic to a rosbag2 MCAP bag.

``--base continuous`` runs the graph as on a real robot: sim_node moves continuously (motion:=continuous,
cmd_vel a velocity), base_node executes each action closed-loop on its odometry and hands the graph one
camera frame per action (sem_seg_node and mapper_node read base_node's frame/* topics, policy_node's command
goes to exploration/action).
"""

from __future__ import annotations

import argparse
import contextlib
import os
import selectors
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from semantic_exploration.cli import check_at_least
from semantic_exploration.ros import topics

NODES = ("sim_node", "sem_seg_node", "mapper_node", "policy_node")
COLOURS = {
    "sim_node": 36, "sem_seg_node": 35, "mapper_node": 33, "policy_node": 32, "base_node": 31, "recorder": 34,
    "composed": 36,
}  # fmt: skip
BASES = ("discrete", "continuous")
"""``--base``: sim_node executes each action at once (training-equivalent), or base_node closed-loop on a
continuously moving sim_node."""
CONTINUOUS_REMAPS: dict[str, tuple[tuple[str, str], ...]] = {
    "sem_seg_node": ((topics.IMAGE, topics.FRAME_IMAGE),),
    "mapper_node": ((topics.ODOM, topics.FRAME_ODOM), (topics.MOVE_FEEDBACK, topics.FRAME_FEEDBACK)),
    "policy_node": ((topics.CMD_VEL, topics.ACTION),),
}
"""With ``--base continuous`` the graph reads base_node's frames and sends it the policy's actions."""
BRIDGE = "foxglove"
"""The Foxglove WebSocket bridge of ``--foxglove`` (ros.foxglove_bridge)."""
COMPOSED = "composed"
"""The one process of ``--compose`` (ros.compose): all of NODES on one executor."""


def default_params_file() -> Path:
    """The graph.yaml shipped with the package."""
    return Path(str(resources.files("semantic_exploration.ros") / "config" / "graph.yaml"))


def executable(name: str) -> str:
    """A console script of this environment (next to the running Python first, then PATH)."""
    local = Path(sys.executable).parent / name
    if local.exists():
        return str(local)
    found = shutil.which(name)
    if found is None:
        raise SystemExit(f"explore-launch: executable {name!r} not found; is the workspace installed (make venv)?")
    return found


@dataclass
class Child:
    """One launched process and its log prefix."""

    name: str
    process: subprocess.Popen[bytes]


def build_commands(args: argparse.Namespace) -> list[tuple[str, list[str]]]:
    """The command line of each process to start."""
    commands = []
    composed = ["--ros-args", "--params-file", str(args.params)]
    continuous = args.base == "continuous"
    for node in (*NODES, "base_node") if continuous else NODES:
        # Node-scoped (-p node:name:=value) so they win over the params file, wildcard or per-node entries.
        overrides = list(args.param)
        if node in ("sim_node", "base_node") and args.episodes is not None:
            overrides.append(f"episodes:={args.episodes}")
        if node == "sim_node" and continuous:
            overrides.append("motion:=continuous")
        if node == "base_node" and args.record:
            overrides += ["min_frame_subscribers:=2", "startup_delay_s:=3.0"]  # as the sim's below
        if node == "sim_node" and args.record and not continuous:
            # sem_seg_node / mapper_node and the recorder listening, and time for the recorder to find
            # every topic, so the bag holds the episode from its first frame
            overrides += ["min_image_subscribers:=2", "startup_delay_s:=3.0"]
        ros_args = ["--ros-args", "--params-file", str(args.params)]
        for assignment in overrides:
            ros_args += ["-p", f"{node}:{assignment}"]
            composed += ["-p", f"{node}:{assignment}"]
        for old, new in CONTINUOUS_REMAPS.get(node, ()) if continuous else ():
            ros_args += ["-r", f"{old}:={new}"]
        if not args.compose:
            commands.append((node, [executable(node), *ros_args]))
    if args.compose:
        commands.append((COMPOSED, [sys.executable, "-m", "semantic_exploration.ros.compose", *composed]))
    if args.foxglove:
        bridge = ["--ros-args", "--params-file", str(args.params), "-p", f"foxglove_bridge:port:={args.foxglove_port}"]
        commands.append((BRIDGE, [sys.executable, "-m", "semantic_exploration.ros.foxglove_bridge", *bridge]))
    if args.record:
        recorder = [executable("explore-bag"), "record", "-o", str(args.record), "-a"]
        commands.insert(0, ("recorder", [*recorder, "--compression", args.record_compression]))
    return commands


def stop(children: list[Child], timeout_s: float = 5.0) -> None:
    """SIGINT every child, wait, then SIGTERM and SIGKILL whatever is left."""
    for sig, wait_s in ((signal.SIGINT, timeout_s), (signal.SIGTERM, 2.0), (signal.SIGKILL, 1.0)):
        alive = [c for c in children if c.process.poll() is None]
        if not alive:
            return
        for child in alive:
            child.process.send_signal(sig)
        deadline = time.monotonic() + wait_s
        for child in alive:
            with contextlib.suppress(subprocess.TimeoutExpired):
                child.process.wait(max(0.0, deadline - time.monotonic()))


class Stopped(Exception):
    """The launcher was asked to stop by ``signum`` (Ctrl-C, or SIGTERM / SIGHUP as a service manager sends)."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


def _stop_on(signum: int, _frame: object) -> None:
    raise Stopped(signum)


STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
"""Each stops the graph the same way: as ros2 launch does, a launcher that is told to stop stops its nodes first
(left to the default action, SIGTERM would end the launcher alone and leave the four nodes running)."""


def run(args: argparse.Namespace) -> int:
    """Start everything, stream logs, stop cleanly; returns sim_node's exit code (128 + the signal's number when
    a signal stopped it, as a shell reports it)."""
    previous = {signum: signal.signal(signum, _stop_on) for signum in STOP_SIGNALS}
    try:
        return _run(args)
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)


def _run(args: argparse.Namespace) -> int:
    env = dict(os.environ, PYTHONUNBUFFERED="1", RCUTILS_COLORIZED_OUTPUT="0")
    children: list[Child] = []
    selector = selectors.DefaultSelector()
    colour = sys.stdout.isatty()
    stopped_by: int | None = None
    deadline = time.monotonic() + args.timeout if args.timeout else None

    def emit(name: str, line: bytes) -> None:
        prefix = f"[{name}] "
        if colour:
            prefix = f"\033[{COLOURS.get(name, 37)}m{prefix}\033[0m"
        sys.stdout.write(prefix + line.decode(errors="replace").rstrip("\n") + "\n")
        sys.stdout.flush()

    try:
        for name, command in build_commands(args):
            process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env=env)
            children.append(Child(name, process))
            selector.register(process.stdout, selectors.EVENT_READ, name)  # type: ignore[arg-type]
            if name == "recorder":
                time.sleep(1.0)  # the recorder should see the topics from their first message on
        sim = _sim(children)
        while True:
            for key, _ in selector.select(timeout=0.2):
                line = key.fileobj.readline()  # type: ignore[union-attr]
                if line:
                    emit(key.data, line)
                else:
                    selector.unregister(key.fileobj)
            if sim.process.poll() is not None:
                break
            if any(c.process.poll() not in (None, 0) for c in children):
                failed = [c.name for c in children if c.process.poll() not in (None, 0)]
                emit("launch", f"{', '.join(failed)} exited with an error; stopping the graph".encode())
                break
            if deadline and time.monotonic() > deadline:
                emit("launch", f"timeout of {args.timeout} s reached; stopping the graph".encode())
                break
    except Stopped as stopped:
        stopped_by = stopped.signum
        emit("launch", f"{stopped}: stopping the graph".encode())
    finally:
        for signum in STOP_SIGNALS:  # stop() escalates to SIGKILL by itself; a second Ctrl-C must not cut it short
            signal.signal(signum, signal.SIG_IGN)
        stop(children)
        for key in list(selector.get_map().values()):
            for line in key.fileobj.readlines():  # type: ignore[union-attr]
                emit(key.data, line)
    if stopped_by is not None:
        return 128 + stopped_by
    code = _sim(children).process.returncode
    return code if code is not None else 1


def _sim(children: list[Child]) -> Child:
    """The process whose end ends the graph: sim_node, or the composed process that holds it."""
    return next(c for c in children if c.name in ("sim_node", COMPOSED))


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="explore-launch", description=__doc__.split("\n\n")[0])
    parser.add_argument("--params", type=Path, default=default_params_file(), help="ROS params file for all nodes")
    parser.add_argument(
        "-p",
        "--param",
        action="append",
        default=[],
        metavar="NAME:=VALUE",
        help="extra -p for all nodes, e.g. thread_priority:=10 (SCHED_FIFO, the fastest lock-step graph; docs/ros.md)",
    )
    parser.add_argument(
        "--episodes", type=int, default=None, help="episode budget (overrides the params file; 0 = until stopped)"
    )
    parser.add_argument("--record", type=Path, default=None, metavar="DIR", help="record all topics to this bag")
    parser.add_argument(
        "--record-compression", default="zstd", choices=["none", "lz4", "zstd"], help="MCAP chunk compression"
    )
    parser.add_argument("--timeout", type=float, default=0.0, help="stop after this many seconds (0 = never)")
    parser.add_argument(
        "--compose", action="store_true", help="all four nodes in one process on one executor (a component container)"
    )
    parser.add_argument(
        "--foxglove", action="store_true", help="also serve the graph to Foxglove on ws://127.0.0.1:PORT (live view)"
    )
    parser.add_argument("--foxglove-port", type=int, default=8765, metavar="PORT", help="the bridge's port")
    parser.add_argument(
        "--base",
        choices=BASES,
        default="discrete",
        help="discrete: sim_node executes each action at once (the default); continuous: a continuously moving "
        "sim_node driven by base_node, as on a real robot",
    )
    args = parser.parse_args(argv)
    if args.compose and args.base != "discrete":
        parser.error("--compose runs the discrete graph only")
    try:
        check_at_least(args, 0, "episodes", "timeout")
    except ValueError as error:
        parser.error(str(error))
    if not 1 <= args.foxglove_port <= 65535:
        parser.error(f"--foxglove-port must be a TCP port (1-65535), got {args.foxglove_port}")
    return args


def main(argv: list[str] | None = None) -> None:
    sys.exit(run(parse_args(argv)))


if __name__ == "__main__":
    main()
