"""The venv as a ROS 2 user's shell sees it: one sourced file (.venv/setup.bash), `ros2 run` entry points in
lib/<pkg>/<exe> found through AMENT_PREFIX_PATH as ament_index finds them, and interface libraries that load
in a process whose library path is another environment's."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from ament_index_python.packages import get_package_prefix
from ament_index_python.resources import get_resource
from exploration_msgs.msg import ExplorationStatus
from geometry_msgs.msg import Twist
from ros_harness import Harness
from sensor_msgs.msg import Image

from semantic_exploration.ros import qos

pytestmark = pytest.mark.ros

VENV = Path(sys.prefix)
ROOT = Path(__file__).resolve().parents[2]
SETUP = VENV / "setup.bash"
NODES = ("sim_node", "sem_seg_node", "mapper_node", "policy_node")
OUR_INTERFACES = ("exploration_msgs", "tf2_msgs")
DDS_SETTINGS = ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE")


def clean_environment(**extra: str) -> dict[str, str]:
    """A login-less environment with nothing of this test process's ROS or Python set, plus its DDS domain."""
    env = {"PATH": "/usr/bin:/bin", "HOME": os.environ.get("HOME", "/root"), "LANG": "C.UTF-8"}
    env.update({key: os.environ[key] for key in DDS_SETTINGS if key in os.environ})
    env.update(extra)
    return env


def sourced(env: dict[str, str], times: int = 1) -> dict[str, str]:
    """``env`` after sourcing setup.bash ``times`` times in a POSIX shell."""
    script = " && ".join([f". {SETUP}"] * times + ["env -0"])
    out = subprocess.run(["/bin/sh", "-c", script], env=env, capture_output=True, check=True).stdout
    return dict(entry.split("=", 1) for entry in out.decode().split("\0") if "=" in entry)


def foreign_library_dir(tmp_path: Path) -> str:
    """LD_LIBRARY_PATH of another environment with the same ROS wheels: every library of the venv's lib/ except
    our interface packages', plus the wheels' bundled library folders."""
    other = tmp_path / "other_lib"
    other.mkdir()
    for library in (VENV / "lib").glob("*.so*"):
        if not library.name.startswith(tuple(f"lib{name}__" for name in OUR_INTERFACES)):
            (other / library.name).symlink_to(library)
    site = Path(next(p for p in sys.path if p.endswith("site-packages")))
    return ":".join([str(other), *sorted(str(p) for p in site.glob("ros_*.libs"))])


def entry_point(env: dict[str, str], package: str, executable: str, monkeypatch: pytest.MonkeyPatch) -> Path:
    """What `ros2 run package executable` runs: <prefix>/lib/<package>/<executable>, prefix by ament_index."""
    monkeypatch.setenv("AMENT_PREFIX_PATH", env["AMENT_PREFIX_PATH"])
    path = Path(get_package_prefix(package)) / "lib" / package / executable
    assert os.access(path, os.X_OK), f"{path} is not executable"
    return path


def test_sourcing_appends_only_our_paths_once_after_what_the_shell_has() -> None:
    before = clean_environment(
        AMENT_PREFIX_PATH="/opt/ros/jazzy", PYTHONPATH="/opt/ros/jazzy/lib/python3.12/site-packages",
        LD_LIBRARY_PATH="/opt/ros/jazzy/lib",
    )  # fmt: skip
    env = sourced(before, times=2)
    assert env["AMENT_PREFIX_PATH"] == f"/opt/ros/jazzy:{VENV}"
    assert env["PYTHONPATH"] == f"/opt/ros/jazzy/lib/python3.12/site-packages:{VENV}/ros/python"
    assert env["LD_LIBRARY_PATH"] == f"/opt/ros/jazzy/lib:{VENV}/ros/lib"
    assert env["PATH"] == f"/usr/bin:/bin:{VENV}/ros/bin"
    alone = sourced(clean_environment())
    assert alone["AMENT_PREFIX_PATH"] == str(VENV) and alone["PYTHONPATH"] == f"{VENV}/ros/python"
    # Only our own packages are on the added paths: nothing there can shadow a ROS install's rclpy or numpy.
    assert sorted(p.name for p in (VENV / "ros" / "python").iterdir()) == sorted(OUR_INTERFACES)
    assert all(p.name.startswith(("libexploration_msgs__", "libtf2_msgs__")) for p in (VENV / "ros" / "lib").iterdir())


@pytest.mark.parametrize("interface", ["exploration_msgs/msg/ExplorationStatus", "tf2_msgs/msg/TFMessage"])
def test_interfaces_are_indexed_where_ros2_interface_show_reads_them(
    interface: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    env = sourced(clean_environment())
    monkeypatch.setenv("AMENT_PREFIX_PATH", env["AMENT_PREFIX_PATH"])
    package, kind, name = interface.split("/")
    content, prefix = get_resource("rosidl_interfaces", package)
    assert f"{kind}/{name}.msg" in content.splitlines()
    source = ROOT / "msgs" / ("tf2_msgs/" if package == "tf2_msgs" else "") / kind / f"{name}.msg"
    assert (Path(prefix) / "share" / package / kind / f"{name}.msg").read_text() == source.read_text()


@pytest.mark.parametrize("with_setup_file", [False, True], ids=["rpath-only", "sourced"])
def test_our_messages_load_where_the_library_path_is_another_environments(
    tmp_path: Path, with_setup_file: bool
) -> None:
    """As in a ros2 CLI of another environment (its LD_LIBRARY_PATH, its bootstrap already done): the
    typesupport libraries that the middleware dlopen()s by name are found, by RPATH alone or with the file."""
    env = clean_environment(LD_LIBRARY_PATH=foreign_library_dir(tmp_path), _ROS_WHEELS_BOOTSTRAP_COMPLETE="1")
    if with_setup_file:
        env = sourced(env)
    program = """
import rclpy
from exploration_msgs.msg import ExplorationStatus
from geometry_msgs.msg import Twist
from rclpy.serialization import deserialize_message, serialize_message
from tf2_msgs.msg import TFMessage
rclpy.init()
node = rclpy.create_node("foreign_environment_probe")
for msg_type, topic in ((ExplorationStatus, "/probe/status"), (TFMessage, "/probe/tf")):
    node.create_publisher(msg_type, topic, 1)
    node.create_subscription(msg_type, topic, lambda _: None, 1)
    assert deserialize_message(serialize_message(msg_type()), msg_type) == msg_type()
print("loaded")
"""
    result = subprocess.run([str(VENV / "bin" / "python"), "-c", program], env=env, capture_output=True, timeout=60)
    assert result.returncode == 0 and b"loaded" in result.stdout, result.stderr.decode()[-2000:]


def _stop(process: subprocess.Popen[bytes]) -> str:
    """The output of a node sent SIGINT; a node that has not stopped after 60 s (a loaded 2-core machine starts
    four torch processes slowly) is killed and the test fails."""
    try:
        return process.communicate(timeout=60)[0].decode()
    except subprocess.TimeoutExpired:
        process.kill()
        output = process.communicate()[0].decode()
        raise AssertionError(f"{process.args[0]} did not stop within 60 s of SIGINT:\n{output[-2000:]}") from None


def test_ros2_run_entry_points_run_the_graph_from_a_shell_with_only_the_file_sourced(
    ros: Harness, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    env = sourced(clean_environment())
    statuses = ros.collect(ExplorationStatus, "/exploration/status", qos.LOCKSTEP)
    # The sim starts only once this test listens to its camera too, so the 3-step episode is not over before this
    # process has matched the graph's publishers (with a fixed delay alone it was, about once in three runs).
    ros.collect(Image, "/camera/image_raw", qos.LOCKSTEP)
    args = ["--ros-args", "-p", "train.episode_steps:=3", "-p", "episodes:=1", "-p", "startup_delay_s:=1.0",
            "-p", "min_image_subscribers:=2"]
    processes = {
        node: subprocess.Popen(
            [str(entry_point(env, node, node, monkeypatch)), *args],
            env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
        )  # fmt: skip
        for node in NODES
    }
    try:
        sim = processes["sim_node"]
        assert ros.spin_until(lambda: sim.poll() is not None, timeout_s=120), "sim_node did not finish its episode"
        ros.spin_until(lambda: any(s.step == 3 for s in statuses), timeout_s=5)
    finally:
        for process in processes.values():
            if process.poll() is None:
                process.send_signal(signal.SIGINT)
        logs = {name: _stop(process) for name, process in processes.items()}
    assert sim.returncode == 0, logs["sim_node"][-2000:]
    assert "trained weights from" in logs["policy_node"]  # the shipped model, by default
    assert [s.step for s in statuses][-1] == 3, logs


def test_an_entry_point_ignores_a_foreign_python_path_and_library_path(
    ros: Harness, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A shell with a system ROS 2 of another Python sourced: its PYTHONPATH holds an rclpy this interpreter
    cannot import, its LD_LIBRARY_PATH lacks our libraries and the wheels' bootstrap counts as done."""
    foreign_site = tmp_path / "python3.12" / "site-packages"
    (foreign_site / "rclpy").mkdir(parents=True)
    (foreign_site / "rclpy" / "__init__.py").write_text("raise ImportError('an rclpy built for another Python')\n")
    foreign = clean_environment(
        PYTHONPATH=str(foreign_site), LD_LIBRARY_PATH=foreign_library_dir(tmp_path), _ROS_WHEELS_BOOTSTRAP_COMPLETE="1"
    )
    env = sourced(foreign)
    # A command publisher and an image subscriber are what the sim waits for before its first frame.
    ros.probe.create_publisher(Twist, "/foreign_shell/cmd_vel", qos.LOCKSTEP)
    images = ros.collect(Image, "/foreign_shell/camera/image_raw", qos.LOCKSTEP)
    sim = subprocess.Popen(
        [str(entry_point(env, "sim_node", "sim_node", monkeypatch)), "--ros-args", "-r", "__ns:=/foreign_shell",
         "-p", "startup_delay_s:=0.2", "-p", "wait_for_loop:=false"],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
    )  # fmt: skip
    try:
        started = ros.spin_until(lambda: len(images) > 0, 90)
    finally:
        sim.send_signal(signal.SIGINT)
        log = sim.communicate(timeout=20)[0].decode()
    assert started, log[-2000:]
    assert sim.returncode == 0, log[-2000:]


def test_an_entry_point_refuses_a_middleware_the_venv_does_not_have(monkeypatch: pytest.MonkeyPatch) -> None:
    env = sourced(clean_environment(RMW_IMPLEMENTATION="rmw_cyclonedds_cpp"))
    started = time.monotonic()
    result = subprocess.run([str(entry_point(env, "sim_node", "sim_node", monkeypatch))], env=env, capture_output=True)
    assert result.returncode == 2 and time.monotonic() - started < 5
    lines = result.stderr.decode().strip().splitlines()
    assert len(lines) == 1 and "rmw_cyclonedds_cpp is not installed" in lines[0]
