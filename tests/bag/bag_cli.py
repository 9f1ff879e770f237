"""The explore-bag CLI as a child process, shared by the bag tests that signal or cut a running recorder."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

SRC = Path(__file__).resolve().parents[2] / "src" / "bag_tools"


def start_cli(args: list[str]) -> subprocess.Popen[str]:
    """``python -m bag_tools.cli ARGS`` with stdout and stderr merged into one text pipe."""
    return subprocess.Popen(
        [sys.executable, "-m", "bag_tools.cli", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env={**os.environ, "PYTHONPATH": str(SRC)},
    )
