"""explore-launch refuses settings it cannot run, and stops its nodes whichever way it is told to stop."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from semantic_exploration.ros.launch import parse_args


@pytest.mark.parametrize(("argv", "error"), [
    (["--episodes", "-1"], "--episodes must be at least 0, got -1"),
    (["--timeout", "-5"], "--timeout must be at least 0, got -5"),
    (["--timeout", "nan"], "--timeout must be at least 0, got nan"),
    (["--foxglove", "--foxglove-port", "99999"], "--foxglove-port must be a TCP port (1-65535), got 99999"),
    (["--compose", "--base", "continuous"], "--compose runs the discrete graph only"),
])  # fmt: skip
def test_settings_no_graph_can_run_with_are_one_usage_error(
    argv: list[str], error: str, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exit_info:
        parse_args(argv)
    assert exit_info.value.code == 2 and f"explore-launch: error: {error}" in capsys.readouterr().err


def children_of(pid: int) -> list[int]:
    return [int(c) for c in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()]


def running(pid: int) -> bool:
    """Alive and not a zombie (a child the launcher left behind is re-parented, not reaped)."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False


@pytest.mark.ros
@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/task").exists(), reason="reads the process tree from Linux's /proc")
@pytest.mark.parametrize("stop_signal", [signal.SIGTERM, signal.SIGHUP])
def test_a_stop_signal_stops_the_nodes_with_the_launcher(stop_signal: signal.Signals) -> None:
    """SIGTERM (a service manager's stop, `kill`, `timeout`) or SIGHUP (the terminal closed) must not leave the four
    nodes running on their own: the launcher stops them as on Ctrl-C and exits with 128 + the signal."""
    command = [str(Path(sys.executable).parent / "explore-launch"), "--timeout", "300", "-p", "seed:=4"]
    command += ["-p", "train.episode_steps:=100000"]  # far more than the test waits for
    launcher = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    nodes: list[int] = []
    try:
        assert launcher.stdout is not None
        deadline = time.monotonic() + 180
        for line in launcher.stdout:
            if "graph is up" in line or time.monotonic() > deadline:
                break
        nodes = children_of(launcher.pid)
        assert len(nodes) == 4, "the four nodes should be running before the launcher is stopped"
        launcher.send_signal(stop_signal)
        output = launcher.communicate(timeout=60)[0]
    finally:
        if launcher.poll() is None:
            launcher.kill()
        for pid in nodes:
            if running(pid):
                os.kill(pid, signal.SIGKILL)
    assert launcher.returncode == 128 + stop_signal, output[-2000:]
    assert f"{stop_signal.name}: stopping the graph" in output
    assert not [pid for pid in nodes if running(pid)], "nodes outlived the launcher"
