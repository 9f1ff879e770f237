"""The one way every node process starts, spins and shuts down."""

from __future__ import annotations

import os
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import NoReturn

import rclpy
import torch
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation
from rclpy.node import Node

from semantic_exploration.checkpoint import CheckpointError


def run_node(
    make_node: Callable[[], Node], args: list[str] | None = None, until: Callable[[Node], bool] | None = None
) -> None:
    """Build the node and spin it until Ctrl-C or shutdown.

    A node that cannot start (a missing or mismatched checkpoint, a bad parameter) says why in one
    line on stderr and exits with status 2, instead of a traceback."""
    run_nodes([make_node], args, until)


def run_nodes(
    makers: Sequence[Callable[[], Node]],
    args: list[str] | None = None,
    until: Callable[[Node], bool] | None = None,
    attach: Callable[[Sequence[Node]], Callable[[], bool]] | None = None,
) -> None:
    """Build the nodes in one process and spin them on one executor until Ctrl-C, shutdown or ``until`` of the
    first one; a node that cannot start ends the process with one line and status 2 (see :func:`run_node`).
    ``attach(nodes)`` returns work to do between the executor's turns (see :func:`spin`)."""
    rclpy.init(args=args)
    torch.set_num_threads(1)  # one node per process, several processes per machine (see apply_thread_settings)
    nodes: list[Node] = []
    try:
        for make_node in makers:
            nodes.append(make_node())
        apply_thread_settings(nodes)
        work = attach(nodes) if attach is not None else None
    except (CheckpointError, ValueError) as error:
        print(f"[FATAL] {error}", file=sys.stderr)
        _stop(nodes, status=2)
    except KeyboardInterrupt:
        # Ctrl-C (or a launcher stopping the graph) while a node was still being built: as quiet as during spin.
        _stop(nodes, status=130)
    spin(nodes, until, work)


def _stop(nodes: Sequence[Node], status: int) -> NoReturn:
    for node in nodes:
        node.destroy_node()
    shutdown()
    sys.exit(status)


def shutdown() -> None:
    """``rclpy.try_shutdown()``, also when rclpy's own SIGINT handler shuts the context down on its thread at the
    same moment: try_shutdown checks that the context is up, then shuts it down, and the handler can come between."""
    try:
        rclpy.try_shutdown()
    except rclpy_implementation.RCLError:
        if rclpy.ok():
            raise


THREADS_PARAMETER = "threads"
PRIORITY_PARAMETER = "thread_priority"
MAX_PRIORITY = 99
"""The highest SCHED_FIFO priority on Linux (sched_get_priority_max)."""


def apply_thread_settings(nodes: Sequence[Node]) -> int:
    """Declare ``threads`` and ``thread_priority`` on every node and apply the largest of each that the process's
    nodes ask for; returns the thread count.

    ``threads``: torch's intra-op threads, which the C kernels share. The default 1 keeps several node processes
    on a few cores from spinning OpenMP workers against each other (see the README's graph benchmark).
    ``thread_priority``: 0 (default) leaves the OS's normal scheduling; 1-99 puts every thread of the process
    (the middleware's too) under SCHED_FIFO at that priority, as ros2_control does for its loop: a lock-step
    stage is then not preempted by the other processes' bookkeeping (four processes on a busy 2-core EPYC VM: 24
    context switches a step instead of 61, +18 % [15, 21] steps/s over 127 paired rounds). Without the right
    (root, CAP_SYS_NICE or ``ulimit -r``) the node says so and runs on normally."""
    threads = _largest(nodes, THREADS_PARAMETER, 1, 1, None, "Torch intra-op (OpenMP) threads of this node's process")
    torch.set_num_threads(threads)
    priority = _largest(
        nodes, PRIORITY_PARAMETER, 0, 0, MAX_PRIORITY,
        "SCHED_FIFO priority of every thread of this node's process (0: normal scheduling)",
    )  # fmt: skip
    if priority:
        refused = set_fifo_priority(priority)
        if refused:
            nodes[0].get_logger().warning(f"{PRIORITY_PARAMETER}:={priority} not applied ({refused}): normal priority")
    return threads


def _largest(nodes: Sequence[Node], name: str, default: int, low: int, high: int | None, description: str) -> int:
    """Declare the process-wide integer parameter ``name`` on every node and return the largest value asked for;
    a value outside [low, high] or not an integer is a ValueError naming the node."""
    descriptor = ParameterDescriptor(
        description=f"{description} (the largest of a process's nodes).",
        read_only=True,
        dynamic_typing=True,  # a wrong type gets this module's one-line error, not rclpy's exception
    )
    wanted = []
    for node in nodes:
        if not node.has_parameter(name):
            node.declare_parameter(name, default, descriptor)
        value = node.get_parameter(name).value
        if not isinstance(value, int) or isinstance(value, bool) or value < low or (high is not None and value > high):
            expected = f"an integer >= {low}" if high is None else f"an integer from {low} to {high}"
            raise ValueError(f"{node.get_name()}: parameter {name} must be {expected}, got {value!r}")
        wanted.append(value)
    return max(wanted, default=default)


def set_fifo_priority(priority: int) -> str | None:
    """Put every thread of this process under SCHED_FIFO at ``priority`` (threads started later inherit it from
    the thread that starts them); returns why not, or None when done."""
    tasks = Path("/proc/self/task")
    if not hasattr(os, "sched_setscheduler") or not tasks.is_dir():
        return "SCHED_FIFO needs Linux"
    for task in sorted(tasks.iterdir(), key=lambda path: path.name != str(os.getpid())):  # the main thread first
        try:
            os.sched_setscheduler(int(task.name), os.SCHED_FIFO, os.sched_param(priority))
        except ProcessLookupError:
            continue  # the thread ended meanwhile
        except PermissionError:
            return f"needs root, CAP_SYS_NICE or an rtprio limit of {priority} (ulimit -r)"
    return None


def make_executor(kind: str = "") -> Executor:
    """The executor a node process spins on: ``events`` (rclpy's EventsExecutor: ready callbacks are queued
    and dispatched from C++, no wait set rebuilt in Python per callback) or ``single`` (the classic
    SingleThreadedExecutor). The default comes from ``SEMEXP_EXECUTOR``, else ``events``."""
    kind = kind or os.environ.get("SEMEXP_EXECUTOR", "events")
    if kind == "events":
        return EventsExecutor()
    if kind == "single":
        return SingleThreadedExecutor()
    raise ValueError(f"unknown executor {kind!r}: expected 'events' or 'single'")


def spin(
    nodes: Node | Sequence[Node],
    until: Callable[[Node], bool] | None = None,
    work: Callable[[], bool] | None = None,
) -> None:
    """Spin ``nodes`` on one executor until Ctrl-C, shutdown or ``until(first node)``, then clean up quietly.
    ``work()`` runs before each turn of the executor (e.g. intra-process deliveries); while it says more is
    waiting, the executor's turn does not wait for events."""
    nodes = [nodes] if isinstance(nodes, Node) else list(nodes)
    executor = make_executor()
    for node in nodes:
        executor.add_node(node)
    try:
        while rclpy.ok() and not (until is not None and until(nodes[0])):
            busy = work() if work is not None else False
            executor.spin_once(timeout_sec=0.0 if busy else 0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        executor.shutdown()
        for node in nodes:
            node.destroy_node()
        shutdown()
