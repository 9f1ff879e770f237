"""How node processes start: the per-process thread setting, one line with status 2 for a bad one, and a quiet
exit when stopped while still starting."""

from __future__ import annotations

import signal
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from rclpy.node import Node
from ros_harness import Harness

from semantic_exploration.ros.node_main import apply_thread_settings

pytestmark = pytest.mark.ros


def test_the_process_takes_the_largest_thread_count_its_nodes_ask_for(ros: Harness) -> None:
    before = torch.get_num_threads()
    try:
        nodes = [ros.add(Node(f"threads_{i}", cli_args=["--ros-args", "-p", f"threads:={i}"])) for i in (1, 2)]
        assert apply_thread_settings(nodes) == 2 and torch.get_num_threads() == 2
        default = ros.add(Node("threads_default"))
        assert apply_thread_settings([default]) == 1 and default.get_parameter("threads").value == 1
    finally:
        torch.set_num_threads(before)


@pytest.mark.parametrize("value", ["0", "two", "1.5"])
def test_a_bad_thread_count_stops_the_node_with_one_line(value: str) -> None:
    node = Path(sys.executable).parent / "policy_node"
    result = subprocess.run([str(node), "--ros-args", "-p", f"threads:={value}"], capture_output=True, timeout=120)
    assert result.returncode == 2
    stderr = result.stderr.decode()
    fatal = [line for line in stderr.splitlines() if line.startswith("[FATAL]")]
    assert len(fatal) == 1 and "parameter threads must be an integer >= 1" in fatal[0], stderr
    assert "Traceback" not in stderr


def test_ctrl_c_while_a_node_is_still_being_built_exits_quietly() -> None:
    # A launcher stopping the graph (or Ctrl-C) can reach a node while it builds its world or loads its model.
    script = (
        "import time\n"
        "from semantic_exploration.ros.node_main import run_nodes\n"
        "def slow_node():\n"
        "    print('building', flush=True)\n"
        "    time.sleep(60)\n"
        "run_nodes([slow_node])\n"
    )
    process = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        assert process.stdout is not None and process.stdout.readline() == b"building\n"
        process.send_signal(signal.SIGINT)
        _, stderr = process.communicate(timeout=30)
    finally:
        process.kill()
    assert process.returncode == 130 and b"Traceback" not in stderr, stderr.decode()
