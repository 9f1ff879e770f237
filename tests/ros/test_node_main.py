"""How node processes start: the per-process thread count and priority, one line with status 2 for a bad one,
and a quiet exit when stopped while still starting."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from rclpy.node import Node
from ros_harness import Harness

from semantic_exploration.ros import node_main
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


@pytest.mark.parametrize(
    ("parameter", "value", "message"),
    [
        ("threads", "0", "parameter threads must be an integer >= 1"),
        ("threads", "two", "parameter threads must be an integer >= 1"),
        ("threads", "1.5", "parameter threads must be an integer >= 1"),
        ("thread_priority", "-1", "parameter thread_priority must be an integer from 0 to 99"),
        ("thread_priority", "100", "parameter thread_priority must be an integer from 0 to 99"),
        ("thread_priority", "high", "parameter thread_priority must be an integer from 0 to 99"),
    ],
)
def test_a_bad_thread_setting_stops_the_node_with_one_line(parameter: str, value: str, message: str) -> None:
    node = Path(sys.executable).parent / "policy_node"
    result = subprocess.run([str(node), "--ros-args", "-p", f"{parameter}:={value}"], capture_output=True, timeout=120)
    assert result.returncode == 2
    stderr = result.stderr.decode()
    fatal = [line for line in stderr.splitlines() if line.startswith("[FATAL]")]
    assert len(fatal) == 1 and message in fatal[0], stderr
    assert "Traceback" not in stderr


def _fifo_allowed() -> bool:
    """Whether this machine lets a process of this user take SCHED_FIFO (asked in a throwaway process)."""
    probe = "import os; os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))"
    return subprocess.run([sys.executable, "-c", probe], capture_output=True, timeout=60).returncode == 0


@pytest.mark.skipif(not hasattr(os, "sched_setscheduler"), reason="SCHED_FIFO is Linux's")
def test_a_thread_priority_puts_every_thread_of_the_process_under_sched_fifo() -> None:
    # In a process of its own: the test runner must keep its normal scheduling.
    script = (
        "import json, os, threading, rclpy\n"
        "from rclpy.node import Node\n"
        "from semantic_exploration.ros.node_main import apply_thread_settings\n"
        "rclpy.init()\n"
        "node = Node('prioritised', cli_args=['--ros-args', '-p', 'thread_priority:=7'])\n"
        "apply_thread_settings([node])\n"
        "later = []\n"
        "t = threading.Thread(target=lambda: later.append(os.sched_getscheduler(0))); t.start(); t.join()\n"
        "tasks = [int(task) for task in os.listdir('/proc/self/task')]\n"
        "print(json.dumps({'policies': [os.sched_getscheduler(task) for task in tasks],\n"
        "                  'priorities': [os.sched_getparam(task).sched_priority for task in tasks],\n"
        "                  'later': later}))\n"
    )
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, timeout=120)
    assert result.returncode == 0, result.stderr.decode()
    threads = json.loads(result.stdout.decode().splitlines()[-1])
    assert len(threads["policies"]) > 1  # the middleware's threads are there too
    if _fifo_allowed():
        assert set(threads["policies"]) == {os.SCHED_FIFO} and set(threads["priorities"]) == {7}
        assert threads["later"] == [os.SCHED_FIFO] and b"not applied" not in result.stderr
    else:
        assert set(threads["policies"]) == {os.SCHED_OTHER}
        assert b"thread_priority:=7 not applied" in result.stderr


def test_a_refused_priority_is_reported_and_the_node_runs_on(ros: Harness, monkeypatch: pytest.MonkeyPatch) -> None:
    def refuse(*_: object) -> None:
        raise PermissionError("not permitted")

    monkeypatch.setattr(node_main.os, "sched_setscheduler", refuse)
    assert "ulimit -r" in (node_main.set_fifo_priority(3) or "")
    node = ros.add(Node("refused_priority", cli_args=["--ros-args", "-p", "thread_priority:=3", "-p", "threads:=1"]))
    assert apply_thread_settings([node]) == 1 and node.get_parameter("thread_priority").value == 3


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


def test_shutdown_tolerates_the_signal_handler_shutting_down_in_between() -> None:
    # The race behind a Ctrl-C that once ended a starting node with an RCLError traceback: try_shutdown saw the
    # context up, rclpy's SIGINT handler shut it down on its own thread, then try_shutdown's shutdown failed. Here
    # the context's first ok() answers from before the handler's shutdown. A process of its own: it ends rclpy.
    script = """
import rclpy
from semantic_exploration.ros import node_main

class StaleContext:
    def __init__(self, context):
        self.context, self.asked = context, False
    def __enter__(self):
        return self.context.__enter__()
    def __exit__(self, *exc):
        self.context.__exit__(*exc)
    def ok(self):
        first, self.asked = not self.asked, True
        return first or self.context.ok()
    def __getattr__(self, name):
        return getattr(self.context, name)

rclpy.init()
context = rclpy.get_default_context()
context._Context__context.shutdown()  # what the handler does
context._Context__context = StaleContext(context._Context__context)
node_main.shutdown()
assert not rclpy.ok()
print("quiet")
"""
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0 and done.stdout == "quiet\n", done.stderr
