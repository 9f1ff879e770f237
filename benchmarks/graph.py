"""ROS graph throughput against the in-process loop, and the per-hop latency of a camera image.

1. The four nodes (one process each, lock-step over DDS) run one 1000-step episode of the `lite` preset on
   the default test building with the shipped model, from 3 s after the graph is up; steps/s comes from the
   arrival times of /exploration/status. The same four nodes composed in one process (explore-launch
   --compose) run it too, and the in-process loop (evaluation.rollout, batch 1, same preset, building, seed
   and checkpoint). The three alternate --repeats times (7; once with --quick); each ratio is the median over the
   repeats of one run against the in-process run beside it (this VM's speed drifts by tens of percent within
   minutes, so runs minutes apart are not compared), with the CPU time the processes spent per step; with
   --idle-gate, a repeat counts only where the in-process loop just before it and in it ran at the host's idle
   speed (others are recorded as rejected: a busy host slows the four processes far more than one). With
   --interleave, each graph is launched once for episodes until stopped and timed in 2 s windows, paused in
   between (sim_node's ~/pause), each window against the in-process episodes before and after it: a round takes
   seconds where a repeat takes a launch, for a host that is idle only in short spells (--min-repeats N keeps
   what the gate found when --gate-wait-s is over, if at least N). One more
   graph run with the nodes on rclpy's SingleThreadedExecutor, runs with other thread settings of the node
   processes (threads:=2, OMP_WAIT_POLICY=PASSIVE, all on one CPU), a breakdown of the processes' CPU time by
   thread, and one with an observer on the stage topics, whose arrival times split the step into sim,
   sem_seg, mapper and policy; the in-process stages are timed with 0, 1 and 5 ms of idle before each, as
   every graph stage starts in a process just woken up. With --halt-poll-study (root), the graphs once more
   with the guest kernel polling idle vCPUs for 2 ms before halting them.
2. A 257x257 rgb8 Image goes from one process to another N times; latency = receive time - send stamp.
3. An empty ring: four processes pass lite-sized messages round in lock-step (image 12 kB -> confidence
   16 kB -> crops 8.4 kB -> command) and do nothing else. Its round trip is the least any four-process
   lock-step graph adds to the in-process step on this machine, so it bounds the reachable ratio.
Writes benchmarks/results/graph.json.
Usage: python benchmarks/graph.py [--quick] [--interleave] [--idle-gate CPU_MS [--min-repeats N]]
       [--halt-poll-study] [--conditions TEXT]
"""

from __future__ import annotations

import argparse
import contextlib
import itertools
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from semantic_exploration.config import LITE

sys.path.insert(0, str(Path(__file__).parent))
from machine import machine_info  # noqa: E402

RESULTS = Path(__file__).parent / "results" / "graph.json"
Runs = list[dict[str, Any]]
"""Timed runs or windows, each a dict with steps_per_s and cpu_ms_per_step."""
HOP_TOPIC = "/bench/image"
_PIXELS, _CROP_CELLS = LITE.camera.width * LITE.camera.height, LITE.map.crop_cells**2
RING_BYTES = (_PIXELS * 3, _PIXELS * 4, len(LITE.map.crop_scales) * _CROP_CELLS, 48)
"""Payload of each hop of the empty ring, as lite's graph sends them: image, confidence, crops, command."""


STARTUP_DELAY_S = 3.0
"""The sim's wait between seeing the loop and its first frame: time for discovery to settle (and for this
benchmark's observer to be matched) before the steps are timed; the nodes' default is 1 s."""


CPU_SAMPLE_PERIOD_S = 0.25
"""How often the benchmark reads the launched processes' CPU time from /proc while they step."""


STAGE_TOPICS = ("/cmd_vel", "/camera/image_raw", "/floor_confidence", f"/policy/crop_s{LITE.map.crop_scales[-1]}")
"""Where each stage of a lock-step step ends, as an observer hears it: sim (command -> image), sem_seg
(image -> confidence), mapper (confidence -> lite's last-published crop), policy
(crop -> command)."""
STAGE_NAMES = (
    "sim (cmd_vel -> image)",
    "sem_seg (image -> floor_confidence)",
    "mapper (floor_confidence -> crops)",
    "policy (crops -> cmd_vel)",
)


def graph_steps_per_s(*args: Any, attempts: int = 3, **kwargs: Any) -> dict[str, Any]:
    """:func:`graph_run` until its observer hears the episode: the sim does not wait for the benchmark's
    subscription, and on a loaded machine discovery can take longer than a short episode. Each failed attempt
    is reported; after ``attempts`` the benchmark stops."""
    for attempt in range(1, attempts + 1):
        try:
            return graph_run(*args, **kwargs)
        except GraphRunFailed as failure:
            print(f"{failure} (attempt {attempt} of {attempts})", file=sys.stderr, flush=True)
    raise SystemExit(f"the graph benchmark heard no full episode in {attempts} attempts")


def launch_command(steps: int, seed: int, episodes: int, compose: bool, params: tuple[str, ...] = ()) -> list[str]:
    """explore-launch for ``episodes`` episodes (0: until stopped) of ``steps`` steps, four processes or composed."""
    return [
        str(Path(sys.executable).parent / "explore-launch"), "--episodes", str(episodes), "-p", f"seed:={seed}",
        "-p", f"train.episode_steps:={steps}", "-p", f"startup_delay_s:={STARTUP_DELAY_S}",
        *(a for p in params for a in ("-p", p)), *(["--compose"] if compose else []),
    ]  # fmt: skip


class GraphRunFailed(RuntimeError):
    """One launched episode that failed or that the observer did not hear."""


def graph_run(
    steps: int,
    seed: int,
    observe_stages: bool = False,
    executor: str = "events",
    compose: bool = False,
    env: dict[str, str] | None = None,
    params: tuple[str, ...] = (),
    thread_breakdown: bool = False,
    cpus: set[int] | None = None,
    node_cpus: dict[str, set[int]] | None = None,
) -> dict[str, Any]:
    """Launch the graph for one episode of ``steps`` steps; time its status messages. ``observe_stages``
    also listens to the stage topics (more subscribers, so only for the breakdown, not the ratio);
    ``executor`` is the nodes' executor (ros.node_main.make_executor); ``compose`` runs the four nodes in one
    process (explore-launch --compose); ``env`` adds environment variables, ``params`` -p assignments.
    The CPU time of the launched processes (user + system, all of them) is reported per step; with
    ``thread_breakdown`` also the CPU seconds of each of their threads by name (main thread, DDS, OpenMP...).
    ``cpus``: the CPUs the launched processes may run on (all of them by default); ``node_cpus``: node name ->
    the CPUs that node's process (every thread of it) is pinned to, as soon as the process is seen."""
    import rclpy
    from exploration_msgs.msg import ExplorationStatus
    from geometry_msgs.msg import Twist
    from nav_msgs.msg import OccupancyGrid
    from sensor_msgs.msg import Image

    from semantic_exploration.ros import convert, qos
    from semantic_exploration.ros.node_main import make_executor

    rclpy.init()
    node = rclpy.create_node("graph_benchmark")
    spinner = make_executor()
    spinner.add_node(node)
    # A deep history: an observer that falls behind must not lose (keep-last) the messages it times.
    deep = qos.deeper(qos.LOCKSTEP, 10 * steps)
    statuses: list[tuple[int, float]] = []  # (step, arrival)

    def on_status(msg: ExplorationStatus) -> None:
        statuses.append((msg.step, time.perf_counter()))

    node.create_subscription(ExplorationStatus, "/exploration/status", on_status, deep)
    # Arrivals by frame stamp (the lock-step frame's stamp is shared by image, confidence and crops); /cmd_vel
    # has no header, so its arrivals are kept in order.
    heard: dict[str, dict[int, float]] = {topic: {} for topic in STAGE_TOPICS[1:]}
    commands: list[float] = []
    if observe_stages:
        node.create_subscription(Twist, STAGE_TOPICS[0], lambda _: commands.append(time.perf_counter()), deep)
        for topic in STAGE_TOPICS[1:]:

            def on_stage(msg: Image | OccupancyGrid, arrivals: dict[int, float] = heard[topic]) -> None:
                arrivals.setdefault(convert.stamp_ns(msg.header.stamp), time.perf_counter())

            node.create_subscription(OccupancyGrid if "crop" in topic else Image, topic, on_stage, deep)
    launcher = subprocess.Popen(
        [*launch_command(steps, seed, episodes=1, compose=compose, params=params), "--timeout", "900"],
        stdout=subprocess.DEVNULL,
        env={**os.environ, "SEMEXP_EXECUTOR": executor, **(env or {})},
        preexec_fn=None if cpus is None else lambda: os.sched_setaffinity(0, cpus),
    )  # fmt: skip
    cpu_samples: list[tuple[int, float]] = []  # (statuses heard, CPU seconds of the launched processes so far)
    ticks: dict[int, int] = {}  # the latest CPU ticks of every process seen (one that exited keeps its last)
    threads: dict[str, float] = {}
    switches: list[tuple[int, dict[str, tuple[int, int]]]] = []  # (statuses heard, context switches by thread)
    next_sample = 0.0
    unpinned = dict(node_cpus or {})
    while launcher.poll() is None:
        spinner.spin_once(timeout_sec=0.05)
        if unpinned:
            _pin_nodes(launcher.pid, unpinned)
        # Reading /proc costs the 2 cores that the graph runs on: sample a few times a second, not per status.
        if statuses and statuses[-1][0] < steps and time.monotonic() >= next_sample:
            next_sample = time.monotonic() + CPU_SAMPLE_PERIOD_S
            ticks.update(_descendants(launcher.pid))
            cpu_samples.append((len(statuses), sum(ticks.values()) / os.sysconf("SC_CLK_TCK")))
            if thread_breakdown:
                threads = _thread_cpu_s(launcher.pid) or threads
                switches.append((len(statuses), _thread_switches(launcher.pid)))
    drain_until = time.monotonic() + 2.0
    while (not statuses or statuses[-1][0] < steps) and time.monotonic() < drain_until:
        spinner.spin_once(timeout_sec=0.05)
    spinner.shutdown()
    node.destroy_node()
    rclpy.try_shutdown()
    label = f"graph ({'composed, ' if compose else ''}{executor} executor{', observed' if observe_stages else ''})"
    if env or params or cpus is not None or node_cpus:
        pinned = [] if cpus is None else [f"cpus={sorted(cpus)}"]
        pinned += [f"{name} on {sorted(on)}" for name, on in (node_cpus or {}).items()]
        label += f" {' '.join([*(f'{k}={v}' for k, v in (env or {}).items()), *params, *pinned])}"
    # The sim does not wait for this observer, so the first statuses may pass before it is discovered:
    # the rate is taken over the steps heard.
    if launcher.returncode != 0 or len(statuses) < steps // 2:
        raise GraphRunFailed(f"{label} failed (exit {launcher.returncode}, {len(statuses)} statuses heard)")
    (first_step, first_time), (last_step, last_time) = statuses[0], statuses[-1]
    timed = last_step - first_step
    seconds = last_time - first_time
    result: dict[str, Any] = {"steps": timed, "seconds": seconds, "steps_per_s": timed / seconds}
    # CPU time the graph's processes spent per step while stepping: the work, plus any spinning or polling.
    if len(cpu_samples) >= 2 and cpu_samples[-1][0] > cpu_samples[0][0]:
        (n0, cpu0), (n1, cpu1) = cpu_samples[0], cpu_samples[-1]
        result["cpu_ms_per_step"] = 1e3 * (cpu1 - cpu0) / (n1 - n0)
    print(f"{label}: {result['steps_per_s']:.1f} steps/s over {timed} steps, "
          f"{result.get('cpu_ms_per_step', float('nan')):.1f} CPU-ms per step", flush=True)  # fmt: skip
    if observe_stages:
        result["stage_ms"] = _stage_ms(heard, commands)
    if thread_breakdown:
        result["thread_cpu_s"] = threads
        if len(switches) >= 2 and switches[-1][0] > switches[0][0]:
            result["context_switches_per_step"] = _switches_per_step(switches[0], switches[-1])
    return result


def _pin_nodes(root: int, unpinned: dict[str, set[int]]) -> None:
    """Pin every thread of each of ``root``'s descendant node processes named in ``unpinned`` (node name -> CPUs)
    to its CPUs, and forget the ones pinned (threads started later inherit the affinity of their creator)."""
    for pid in _descendants(root):
        try:
            command = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        for name in [name for name in unpinned if any(part.endswith(name.encode()) for part in command)]:
            for task in Path(f"/proc/{pid}/task").iterdir():
                with contextlib.suppress(OSError):  # the thread ended meanwhile
                    os.sched_setaffinity(int(task.name), unpinned[name])
            del unpinned[name]


def _descendants(root: int) -> dict[int, int]:
    """{pid: CPU ticks (user + system)} of process ``root`` and its descendants (from /proc)."""
    parents, cpu = {}, {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue  # exited meanwhile
        pid = int(stat.parent.name)
        parents[pid], cpu[pid] = int(fields[1]), int(fields[11]) + int(fields[12])
    mine = {}
    for pid, ticks in cpu.items():
        ancestor = pid
        while ancestor not in (0, 1, root) and ancestor in parents:
            ancestor = parents[ancestor]
        if ancestor == root:
            mine[pid] = ticks
    return mine


def _threads(root: int) -> Iterator[tuple[str, Path]]:
    """("process: thread name", /proc task directory) of every thread of ``root``'s descendants (a node's main
    thread is "main"; Fast DDS names its threads dds.*; OpenMP workers would be extra threads named like the
    process). Processes that exit meanwhile are skipped."""
    for pid in _descendants(root):
        try:
            process = Path(f"/proc/{pid}/comm").read_text().strip()
            tasks = list(Path(f"/proc/{pid}/task").iterdir())
        except OSError:
            continue
        for task in tasks:
            with contextlib.suppress(OSError):
                name = "main" if task.name == str(pid) else (task / "comm").read_text().strip()
                yield f"{process}: {name}", task


def _thread_cpu_s(root: int) -> dict[str, float]:
    """CPU seconds of the threads of ``root``'s descendants, summed by "process: thread name"."""
    out: dict[str, float] = {}
    tick = os.sysconf("SC_CLK_TCK")
    for key, task in _threads(root):
        with contextlib.suppress(OSError):
            fields = (task / "stat").read_text().rsplit(")", 1)[1].split()
            out[key] = out.get(key, 0.0) + (int(fields[11]) + int(fields[12])) / tick
    return {key: round(value, 2) for key, value in sorted(out.items(), key=lambda kv: -kv[1]) if value > 0}


def _thread_switches(root: int) -> dict[str, tuple[int, int]]:
    """(voluntary, involuntary) context switches so far of the threads of ``root``'s descendants, summed by
    "process: thread name". Involuntary: preempted while it could have run on."""
    out: dict[str, tuple[int, int]] = {}
    for key, task in _threads(root):
        with contextlib.suppress(OSError, KeyError):
            lines = (task / "status").read_text().splitlines()
            status = dict(line.split(":\t", 1) for line in lines if ":\t" in line)
            voluntary, involuntary = out.get(key, (0, 0))
            out[key] = (
                voluntary + int(status["voluntary_ctxt_switches"]),
                involuntary + int(status["nonvoluntary_ctxt_switches"]),
            )
    return out


def _switches_per_step(
    first: tuple[int, dict[str, tuple[int, int]]], last: tuple[int, dict[str, tuple[int, int]]]
) -> dict[str, dict[str, float]]:
    """Context switches per step of each thread between two samples (threads with at least 0.05 a step)."""
    steps = last[0] - first[0]
    out = {}
    for key, (voluntary, involuntary) in last[1].items():
        before = first[1].get(key, (0, 0))
        per_step = {"voluntary": (voluntary - before[0]) / steps, "involuntary": (involuntary - before[1]) / steps}
        if sum(per_step.values()) >= 0.05:
            out[key] = {name: round(value, 2) for name, value in per_step.items()}
    return dict(sorted(out.items(), key=lambda kv: -sum(kv[1].values())))


def _stage_ms(heard: dict[str, dict[int, float]], commands: list[float]) -> dict[str, float]:
    """Median ms per stage from arrival times: frame k's image, confidence and crop (by stamp), then the first
    command after that crop, then frame k + 1's image."""
    image, confidence, crop = (heard[t] for t in STAGE_TOPICS[1:])
    frames = sorted(set(image) & set(confidence) & set(crop))
    command_times = np.array(commands)
    gaps: dict[str, list[float]] = {name: [] for name in STAGE_NAMES}
    for stamp, next_stamp in itertools.pairwise(frames):
        after = np.searchsorted(command_times, crop[stamp])
        if after == len(command_times) or command_times[after] > image[next_stamp]:
            continue  # the command of this frame was not heard
        command = float(command_times[after])
        for name, gap in zip(
            STAGE_NAMES,
            (image[next_stamp] - command, confidence[stamp] - image[stamp], crop[stamp] - confidence[stamp],
             command - crop[stamp]),
            strict=True,
        ):  # fmt: skip
            gaps[name].append(gap)
    if len(gaps[STAGE_NAMES[0]]) < len(frames) // 2:
        raise SystemExit(f"stage topics incomplete: {len(frames)} frames, {len(commands)} commands")
    return {name: float(np.median(values) * 1e3) for name, values in gaps.items()}


def in_process_stage_ms(steps: int, seed: int, idle_s: float) -> dict[str, float]:
    """Median ms of each stage of the in-process loop, with ``idle_s`` of sleep before each stage: in the
    graph every stage runs in a process that has just woken up, caches cold from the others' work."""
    import torch

    from semantic_exploration.agent import NO_ACTION, build_agent
    from semantic_exploration.checkpoint import shipped_checkpoint
    from semantic_exploration.config import get_preset
    from semantic_exploration.evaluation.rollout import move_report
    from semantic_exploration.sim.env import ExplorationVectorEnv

    torch.set_num_threads(1)
    preset = get_preset("lite")
    agent = build_agent(preset, seed=seed, checkpoint=str(shipped_checkpoint("lite")))  # as the nodes load
    env = ExplorationVectorEnv(preset, num_envs=1, split="test", building_pool=1)
    obs, _ = env.reset(seed=seed)
    maps = agent.init_maps(1, torch.device("cpu"))
    last = torch.full((1,), NO_ACTION, dtype=torch.long)
    times: dict[str, list[float]] = {"sim": [], "segmentation": [], "mapping": [], "policy": []}

    def timed(stage: str, work: Callable[..., Any], *args: Any) -> Any:
        time.sleep(idle_s)
        start = time.perf_counter()
        result = work(*args)
        times[stage].append(time.perf_counter() - start)
        return result

    generator = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for _ in range(steps):
            _, confidence = timed("segmentation", agent.perceive, obs["rgb"])
            maps, _, crops = timed("mapping", agent.map_step, maps, confidence, obs["odom"], move_report(obs, last))
            logits, _ = timed("policy", agent.act, crops)
            last = torch.multinomial(torch.softmax(logits, -1), 1, generator=generator)[:, 0]
            obs, _, _, truncated, info = timed("sim", env.step, last.numpy())
            if bool(truncated.all()):
                obs = info["final_obs"]
    return {stage: float(np.median(values) * 1e3) for stage, values in times.items()}


def in_process_steps_per_s(steps: int, seed: int) -> dict[str, float]:
    """The same episode in one process, batch 1, one thread per node's worth of work."""
    import torch

    from semantic_exploration.agent import build_agent
    from semantic_exploration.checkpoint import shipped_checkpoint
    from semantic_exploration.config import get_preset, with_overrides
    from semantic_exploration.evaluation.methods import METHODS
    from semantic_exploration.evaluation.rollout import run_method_episodes
    from semantic_exploration.sim.env import ExplorationVectorEnv

    torch.set_num_threads(1)  # as each node process does
    preset = with_overrides(get_preset("lite"), {"train.episode_steps": steps})
    agent = build_agent(preset, seed=seed, checkpoint=str(shipped_checkpoint("lite")))  # as the nodes load
    env = ExplorationVectorEnv(preset, num_envs=1, split="test", building_pool=1)
    start, cpu_start = time.perf_counter(), time.process_time()
    run_method_episodes(agent, env, METHODS["ours"], seed=seed)  # scored every step, as sim_node's status is
    elapsed, cpu_s = time.perf_counter() - start, time.process_time() - cpu_start
    print(f"in-process: {steps / elapsed:.1f} steps/s, {1e3 * cpu_s / steps:.1f} CPU-ms per step", flush=True)
    return {"steps": steps, "seconds": elapsed, "steps_per_s": steps / elapsed, "cpu_ms_per_step": 1e3 * cpu_s / steps}


def hop_peer(count: int) -> None:
    """The publishing side of the hop benchmark (runs in its own process)."""
    import rclpy
    from sensor_msgs.msg import Image

    from semantic_exploration.ros import convert, qos

    rclpy.init()
    node = rclpy.create_node("hop_publisher")
    publisher = node.create_publisher(Image, HOP_TOPIC, qos.LOCKSTEP)
    while publisher.get_subscription_count() == 0:
        rclpy.spin_once(node, timeout_sec=0.05)
    time.sleep(0.5)
    rgb = np.random.default_rng(0).integers(0, 256, (257, 257, 3), dtype=np.uint8)
    for _ in range(count):
        msg = convert.image_msg(rgb, "rgb8", convert.header(convert.stamp_of_ns(0), "camera"))
        msg.header.stamp = convert.stamp_of_ns(time.time_ns())  # the hop starts at publish, not at conversion
        publisher.publish(msg)
        time.sleep(0.02)
    time.sleep(0.5)
    node.destroy_node()
    rclpy.try_shutdown()


def hop_latency_ms(count: int) -> dict[str, float]:
    """Receive-time minus send-stamp of 257x257 rgb8 images from another process."""
    import rclpy
    from sensor_msgs.msg import Image

    from semantic_exploration.ros import convert, qos
    from semantic_exploration.ros.node_main import make_executor

    rclpy.init()
    node = rclpy.create_node("hop_subscriber")
    latencies: list[float] = []

    def on_image(msg: Image) -> None:
        latencies.append((time.time_ns() - convert.stamp_ns(msg.header.stamp)) / 1e6)

    node.create_subscription(Image, HOP_TOPIC, on_image, qos.LOCKSTEP)
    executor = make_executor()  # as the nodes spin
    executor.add_node(node)
    peer = subprocess.Popen([sys.executable, __file__, "--hop-peer", str(count)])
    deadline = time.monotonic() + 60 + count * 0.05
    while len(latencies) < count and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    peer.wait(10)
    executor.shutdown()
    node.destroy_node()
    rclpy.try_shutdown()
    values = np.sort(np.array(latencies))
    return {"messages": int(len(values)), "sent": count, "median_ms": float(np.median(values)),
            "p99_ms": float(np.percentile(values, 99)), "min_ms": float(values[0])}  # fmt: skip


def _ring_topic(hop: int) -> str:
    return f"/bench/ring_{hop}"


def ring_peer(hop: int) -> None:
    """A relay of the empty ring (its own process): answers each message of hop ``hop`` with one of the
    next hop's size and the same stamp, as a node answers its input."""
    import rclpy
    from sensor_msgs.msg import Image

    from semantic_exploration.ros import qos
    from semantic_exploration.ros.node_main import spin

    rclpy.init()
    node = rclpy.create_node(f"ring_relay_{hop}")
    publisher = node.create_publisher(Image, _ring_topic(hop + 1), qos.LOCKSTEP)
    payload = bytes(RING_BYTES[hop])

    def relay(msg: Image) -> None:
        out = Image(header=msg.header, height=1, width=len(payload), encoding="mono8", step=len(payload))
        out.data = payload
        publisher.publish(out)

    node.create_subscription(Image, _ring_topic(hop), relay, qos.LOCKSTEP)
    spin(node)  # as the nodes spin, until the ring's head interrupts it


def empty_ring(count: int) -> dict[str, float]:
    """Lock-step round trips per second through three relay processes and back, no work done."""
    import rclpy
    from sensor_msgs.msg import Image

    from semantic_exploration.ros import convert, qos
    from semantic_exploration.ros.node_main import make_executor

    rclpy.init()
    node = rclpy.create_node("ring_head")
    publisher = node.create_publisher(Image, _ring_topic(0), qos.LOCKSTEP)
    answered: list[int] = []

    def on_answer(msg: Image) -> None:
        answered.append(convert.stamp_ns(msg.header.stamp))

    node.create_subscription(Image, _ring_topic(3), on_answer, qos.LOCKSTEP)
    executor = make_executor()
    executor.add_node(node)
    relays = [subprocess.Popen([sys.executable, __file__, "--ring-peer", str(hop)]) for hop in (0, 1, 2)]
    payload = bytes(RING_BYTES[3])

    def round_trip(stamp: int, timeout_s: float) -> bool:
        msg = Image(header=convert.header(convert.stamp_of_ns(stamp), "bench"), height=1, width=len(payload))
        msg.encoding, msg.step, msg.data = "mono8", len(payload), payload
        publisher.publish(msg)
        deadline = time.monotonic() + timeout_s
        while stamp not in answered[-1:] and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=timeout_s)
        return stamp in answered[-1:]

    try:
        # Until every relay has matched its neighbours, a message can be lost: keep knocking.
        warm = next((s for s in range(1, 600) if round_trip(s, 0.1)), None)
        if warm is None:
            raise RuntimeError("the empty ring never closed")
        for stamp in range(warm + 1, warm + 21):
            round_trip(stamp, 5.0)
        started = time.perf_counter()
        done = sum(round_trip(warm + 100 + i, 5.0) for i in range(count))
        elapsed = time.perf_counter() - started
    finally:
        for relay in relays:
            relay.send_signal(signal.SIGINT)
        for relay in relays:
            try:
                relay.wait(10)
            except subprocess.TimeoutExpired:
                relay.kill()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return {"round_trips": done, "seconds": elapsed, "round_trips_per_s": done / elapsed,
            "ms_per_round_trip": 1e3 * elapsed / done}  # fmt: skip


def compare_versions(trees: dict[str, str], steps: int, seed: int, repeats: int) -> None:
    """The four-process graph of each source tree (its src/ packages first on PYTHONPATH, so its launcher and
    nodes run) and of this one, alternating on the same machine at the same time; merged into graph.json."""
    packages = ("semantic_exploration", "sim_node", "sem_seg_node", "mapper_node", "policy_node")
    runs: dict[str, list[dict[str, Any]]] = {name: [] for name in (*trees, "this tree")}
    for _ in range(repeats):
        for name in runs:
            env = None if name == "this tree" else {"PYTHONPATH": ":".join(f"{trees[name]}/src/{p}" for p in packages)}
            result = graph_steps_per_s(steps, seed, env=env)
            runs[name].append({key: result.get(key) for key in ("steps_per_s", "cpu_ms_per_step")})
    payload = json.loads(RESULTS.read_text()) if RESULTS.exists() else {"machine": machine_info()}
    payload["code_versions"] = {
        "what": "the four-process graph of older source trees and of this one, alternated on this machine at the "
        "same time (each tree's own lite preset and default checkpoint)",
        "trees": trees,
        "runs": runs,
    }
    RESULTS.write_text(json.dumps(payload, indent=2) + "\n")
    print(json.dumps(runs))


HALT_POLL_NS = Path("/sys/module/haltpoll/parameters/guest_halt_poll_ns")
"""How long an idle vCPU of a KVM guest with the haltpoll cpuidle driver polls before it halts (0: at once)."""


def _read_halt_poll_ns() -> int | None:
    try:
        return int(HALT_POLL_NS.read_text())
    except (OSError, ValueError):
        return None


def one_round(steps: int, seed: int) -> tuple[dict[str, Any], dict[str, Any], dict[str, Any]]:
    """A four-process, a composed and an in-process run, back to back: the runs each paired ratio compares."""
    graph, composed = graph_steps_per_s(steps, seed), graph_steps_per_s(steps, seed, compose=True)
    return graph, composed, in_process_steps_per_s(steps, seed)


def halt_poll_study(steps: int, seed: int, repeats: int) -> dict[str, Any]:
    """The four-process and composed graphs and the in-process loop, as set and with idle vCPUs polling for 2 ms
    before they halt, alternating; whether the graphs' shortfall is the guest halting its vCPUs between stages."""
    before = _read_halt_poll_ns()
    if before is None or not os.access(HALT_POLL_NS, os.W_OK):
        raise SystemExit(f"--halt-poll-study needs a writable {HALT_POLL_NS} (root, haltpoll cpuidle driver)")
    runs: dict[str, dict[str, list[float]]] = {}
    try:
        for _ in range(repeats):
            for label, poll_ns in ((f"guest_halt_poll_ns {before}", before), ("guest_halt_poll_ns 2000000", 2_000_000)):
                HALT_POLL_NS.write_text(str(poll_ns))
                loops = runs.setdefault(label, {"graph": [], "composed": [], "in_process": []})
                for key, run in zip(loops, one_round(steps, seed), strict=True):
                    loops[key].append(run["steps_per_s"])
    finally:
        HALT_POLL_NS.write_text(str(before))
    return {
        label: {
            "steps_per_s_each": loops,
            "ratio": float(np.median([g / i for g, i in zip(loops["graph"], loops["in_process"], strict=True)])),
            "composed_ratio": float(
                np.median([c / i for c, i in zip(loops["composed"], loops["in_process"], strict=True)])
            ),
        }
        for label, loops in runs.items()
    }


def alternating_repeats(
    steps: int, seed: int, repeats: int, idle_gate_ms: float | None, wait_s: float, min_repeats: int | None = None
) -> tuple[Runs, Runs, Runs, dict[str, Any] | None]:
    """The four-process, composed and in-process runs, alternating: this VM's speed drifts by tens of percent
    within minutes, so each ratio pairs runs seconds apart. With an idle gate (CPU-ms per in-process step), a
    repeat counts only when an in-process probe just before it and its own in-process run both stay under it: on a
    host whose other tenants take the CPU for minutes at a time (no steal time is reported, so a busy host
    shows as more CPU-ms per step), the four-process graph suffers far more than one process, and such a
    repeat measures the host. Rejected repeats are kept in the record; after wait_s without enough it stops, or
    with at least ``min_repeats`` keeps those (see :func:`_gave_up`)."""
    graphs: Runs = []
    composed_runs: Runs = []
    in_processes: Runs = []
    rejected: list[dict[str, Any]] = []
    deadline = time.monotonic() + wait_s
    while len(graphs) < repeats:
        probe = None
        if idle_gate_ms is not None:
            if time.monotonic() > deadline:
                _gave_up(len(graphs), repeats, "repeats", wait_s, min_repeats)
                break
            probe = in_process_steps_per_s(steps, seed)["cpu_ms_per_step"]  # like with like: the same episode
            if probe > idle_gate_ms:
                rejected.append({"probe_cpu_ms_per_step": probe})
                time.sleep(10.0)
                continue
        graph, composed, in_process = one_round(steps, seed)
        if idle_gate_ms is not None and in_process["cpu_ms_per_step"] > idle_gate_ms:
            rejected.append({"probe_cpu_ms_per_step": probe, "in_process": in_process, "runs": [graph, composed]})
            continue
        graphs.append(graph)
        composed_runs.append(composed)
        in_processes.append(in_process)
    gate = None if idle_gate_ms is None else {"cpu_ms_per_step_max": idle_gate_ms, "rejected": rejected}
    return graphs, composed_runs, in_processes, gate


def _gave_up(found: int, wanted: int, what: str, wait_s: float, enough: int | None) -> None:
    """The idle gate's wait is over with ``found`` of ``wanted``: exit, unless at least ``enough`` (then say so and
    let the caller keep them; the record's ``repeats`` is the number kept)."""
    message = f"only {found} of {wanted} {what} found the host idle in {wait_s:.0f} s"
    if enough is None or found < enough:
        sys.exit(f"graph.py: {message}")
    print(f"graph.py: {message}; keeping them (--min-repeats {enough})", file=sys.stderr, flush=True)


WINDOW_S = 2.0
"""How long each graph of an --interleave round is timed (about 400 lite steps on an idle 2-core VM)."""

WINDOW_WARMUP_S = 0.3
"""Untimed start of each window: the graph was paused, and its processes' caches are cold."""


class PausableGraph:
    """A graph launched once for episodes until stopped, in a ROS domain of its own, paused (sim_node's ~/pause
    service: the nodes then wait for messages, as between any two frames) between the windows in which its steps
    are timed: a window costs seconds, not a launch."""

    def __init__(self, steps: int, seed: int, compose: bool, domain_id: int, params: tuple[str, ...] = ()) -> None:
        import rclpy
        from exploration_msgs.msg import ExplorationStatus
        from rclpy.experimental import EventsExecutor
        from std_srvs.srv import SetBool

        from semantic_exploration.ros import qos

        self.label = ("composed" if compose else "four processes") + "".join(f" {p}" for p in params)
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node(f"graph_benchmark_{'composed' if compose else 'four'}", context=self.context)
        self.executor = EventsExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.arrivals: list[float] = []
        self.node.create_subscription(
            ExplorationStatus, "/exploration/status", lambda _: self.arrivals.append(time.perf_counter()),
            qos.deeper(qos.LOCKSTEP, 10_000),
        )  # fmt: skip
        self.pause_client = self.node.create_client(SetBool, "/sim_node/pause")
        self.launcher = subprocess.Popen(
            launch_command(steps, seed, episodes=0, compose=compose, params=params),
            stdout=subprocess.DEVNULL,
            env={**os.environ, "ROS_DOMAIN_ID": str(domain_id)},
        )  # fmt: skip

    def start(self, timeout_s: float = 120.0) -> None:
        """Wait until its statuses come (discovery done, the episode running), let it step a while longer (the
        first steps of a process are slower), then pause it."""
        deadline = time.monotonic() + timeout_s
        while len(self.arrivals) < 50 or not self.pause_client.service_is_ready():
            if self.launcher.poll() is not None or time.monotonic() > deadline:
                raise GraphRunFailed(f"{self.label}: no steps heard (launcher exit {self.launcher.poll()})")
            self.executor.spin_once(timeout_sec=0.05)
        self._spin_for(2.0)
        self._pause(True)

    def window(self) -> dict[str, Any]:
        """Let it run for WINDOW_WARMUP_S + WINDOW_S; steps/s and CPU-ms per step over the timed part."""
        self._pause(False)
        self._spin_for(WINDOW_WARMUP_S)
        self.arrivals.clear()
        ticks = sum(_descendants(self.launcher.pid).values())
        self._spin_for(WINDOW_S)
        ticks = sum(_descendants(self.launcher.pid).values()) - ticks
        self._pause(True)
        if self.launcher.poll() is not None or len(self.arrivals) < 10:
            raise GraphRunFailed(f"{self.label}: {len(self.arrivals)} steps in a window (exit {self.launcher.poll()})")
        steps, seconds = len(self.arrivals) - 1, self.arrivals[-1] - self.arrivals[0]
        cpu_ms = 1e3 * ticks / os.sysconf("SC_CLK_TCK") / len(self.arrivals)
        return {"steps": steps, "seconds": seconds, "steps_per_s": steps / seconds, "cpu_ms_per_step": cpu_ms}

    def close(self) -> None:
        if self.launcher.poll() is None:
            self.launcher.send_signal(signal.SIGINT)  # the launcher stops its nodes as on Ctrl-C
            try:
                self.launcher.wait(30)
            except subprocess.TimeoutExpired:
                self.launcher.kill()
        self.executor.shutdown()
        self.node.destroy_node()
        self.context.try_shutdown()

    def _spin_for(self, seconds: float) -> None:
        end = time.perf_counter() + seconds
        while time.perf_counter() < end:
            self.executor.spin_once(timeout_sec=min(0.05, max(end - time.perf_counter(), 0.0)))

    def _pause(self, paused: bool, timeout_s: float = 10.0) -> None:
        future = self.pause_client.call_async(self.pause_client.srv_type.Request(data=paused))
        deadline = time.monotonic() + timeout_s
        while not future.done():
            if time.monotonic() > deadline:
                raise GraphRunFailed(f"{self.label}: sim_node's pause service did not answer")
            self.executor.spin_once(timeout_sec=0.05)


def interleaved_rounds(
    steps: int,
    seed: int,
    rounds: int,
    idle_gate_ms: float | None,
    wait_s: float,
    min_rounds: int | None = None,
    thread_priority: int = 0,
) -> tuple[Runs, Runs, Runs, dict[str, Any] | None, Runs]:
    """Both graphs launched once and kept paused between windows; each round times the four-process graph and
    the composed graph for WINDOW_S each, then runs the in-process episode; each window is paired with the mean
    of the in-process runs before and after it, seconds apart. With an idle gate a round counts only when both
    of those in-process runs stay under it (CPU-ms per step). The same question as :func:`alternating_repeats`,
    for a host whose idle spells last a minute or two: a round takes ~8 s on it where a repeat takes ~40.
    With ``thread_priority``, a third graph, the four processes with ``thread_priority:=N`` (SCHED_FIFO), is
    timed in each round too, after the other two.

    Checked against :func:`alternating_repeats` on the same busy 2-core EPYC VM (in-process ~6 CPU-ms per step
    against 3.5 idle), in alternating blocks over 100 minutes: 112 rounds against 30 repeats, medians minus those
    of the repeats (bootstrap 95% interval) four processes +0.005 [-0.03, +0.04], composed -0.04 [-0.09, +0.04]."""
    base_domain = 102 + os.getpid() % 100
    four = PausableGraph(steps, seed, compose=False, domain_id=base_domain)
    composed = PausableGraph(steps, seed, compose=True, domain_id=base_domain + 1)
    fifo = None
    if thread_priority:
        params = (f"thread_priority:={thread_priority}",)
        fifo = PausableGraph(steps, seed, compose=False, domain_id=base_domain + 2, params=params)
    fifo_runs: Runs = []
    graphs: Runs = []
    composed_runs: Runs = []
    in_processes: Runs = []
    rejected: list[dict[str, Any]] = []
    # The graphs run until stopped and must not outlive this process: a kill runs the finally below, as Ctrl-C does.
    signal.signal(signal.SIGTERM, lambda *_: sys.exit("graph.py: terminated"))
    try:
        for launched in (four, composed, fifo):
            if launched is not None:
                launched.start()
        before = in_process_steps_per_s(steps, seed)
        deadline = time.monotonic() + wait_s
        while len(graphs) < rounds:
            if idle_gate_ms is not None and time.monotonic() > deadline:
                _gave_up(len(graphs), rounds, "rounds", wait_s, min_rounds)
                break
            four_window, composed_window = four.window(), composed.window()
            fifo_window = fifo.window() if fifo is not None else None
            after = in_process_steps_per_s(steps, seed)
            pair = [before, after]
            before = after
            beside = {
                key: float(np.mean([run[key] for run in pair])) for key in ("steps_per_s", "cpu_ms_per_step")
            }
            print(f"round: four processes {four_window['steps_per_s']:.1f}, composed "
                  f"{composed_window['steps_per_s']:.1f}, in-process {beside['steps_per_s']:.1f} steps/s"
                  + (f", four processes FIFO {fifo_window['steps_per_s']:.1f}" if fifo_window else ""), flush=True)
            worst = max(run["cpu_ms_per_step"] for run in pair)
            if idle_gate_ms is not None and worst > idle_gate_ms:
                windows = [four_window, composed_window, *([fifo_window] if fifo_window else [])]
                rejected.append({"probe_cpu_ms_per_step": worst, "in_process": pair, "runs": windows})
                continue
            graphs.append(four_window)
            composed_runs.append(composed_window)
            if fifo_window is not None:
                fifo_runs.append(fifo_window)
            in_processes.append({"steps": steps, **beside, "runs": pair})
    finally:
        for launched in (four, composed, fifo):
            if launched is not None:
                launched.close()
    gate = None if idle_gate_ms is None else {"cpu_ms_per_step_max": idle_gate_ms, "rejected": rejected}
    return graphs, composed_runs, in_processes, gate, fifo_runs


def _median_run(runs: list[dict[str, float]]) -> dict[str, float]:
    return sorted(runs, key=lambda run: run["steps_per_s"])[len(runs) // 2]


def cold_stage_bound(in_process_ms: float, stages: dict[str, dict[str, float]], ring_ms: float) -> float:
    """The four-process ratio if the graph added nothing but the empty ring's round trip and what each stage loses
    by starting in a process that has just been idle (its in-process time after 5 ms of sleep, against
    back-to-back): on this VM the same work runs markedly slower after a pause. An estimate, not a bound: stages
    that wait less than 5 ms lose less (a faster graph exceeds it)."""
    cold = sum(stages["in_process_idle_5ms"].values()) - sum(stages["in_process_idle_0ms"].values())
    return in_process_ms / (in_process_ms + max(cold, 0.0) + ring_ms)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument(
        "--repeats", type=int, default=7,
        help="alternating rounds of the four-process, composed and in-process loops; the ratios are their medians",
    )  # fmt: skip
    parser.add_argument(
        "--halt-poll-study", action="store_true",
        help="also run the graphs with the guest kernel polling idle vCPUs for 2 ms before halting them (needs root "
        "and the haltpoll cpuidle driver; the setting is restored afterwards)",
    )
    parser.add_argument(
        "--idle-gate", type=float, default=None, metavar="CPU_MS",
        help="count a repeat only when the in-process loop, probed just before it and run in it, spends at most "
        "this many CPU-ms per step (e.g. 1.1 x its figure on an idle host); the others are recorded as rejected",
    )
    parser.add_argument(
        "--gate-wait-s", type=float, default=3600.0,
        help="with --idle-gate: give up after this long without enough idle repeats",
    )
    parser.add_argument(
        "--min-repeats", type=int, default=None, metavar="N",
        help="with --idle-gate: when --gate-wait-s is over, keep the idle repeats (or rounds) found if there are at "
        "least N, instead of giving up",
    )
    parser.add_argument(
        "--interleave", action="store_true",
        help="launch each graph once and time it in windows of a few seconds (paused in between), "
        "interleaved with in-process episodes; --repeats then counts rounds (for a host idle only in short spells; "
        "on one busy host its medians agreed with the default timing's, see interleaved_rounds)",
    )
    parser.add_argument(
        "--thread-priority", type=int, default=0, metavar="N",
        help="with --interleave: also time the four processes with thread_priority:=N (SCHED_FIFO, 1-99) in each "
        "round (needs the right to it: root, CAP_SYS_NICE or ulimit -r)",
    )
    parser.add_argument(
        "--conditions", default="not recorded",
        help="what else ran on the machine meanwhile (stored in the JSON as it is)",
    )
    parser.add_argument(
        "--versions",
        nargs="+",
        default=[],
        metavar="NAME=TREE",
        help="only compare the four-process graph of other source trees (e.g. `git archive COMMIT src | tar -x "
        "-C TREE`) with this one, alternating, and add the result to the existing graph.json as code_versions",
    )
    parser.add_argument("--hop-peer", type=int, default=0, help=argparse.SUPPRESS)
    parser.add_argument("--ring-peer", type=int, default=-1, help=argparse.SUPPRESS)
    args = parser.parse_args()
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    # A domain of its own: another graph running on this machine (a test, a colleague's demo) must not mix in.
    os.environ.setdefault("ROS_DOMAIN_ID", str(102 + os.getpid() % 100))
    if args.hop_peer:
        hop_peer(args.hop_peer)
        return
    if args.ring_peer >= 0:
        ring_peer(args.ring_peer)
        return
    # Episodes of 1000 steps (lite's are 200): a run of a few seconds, so that the last of discovery's traffic at
    # startup (whose share of a 200-step run of 0.7 s varied from run to run) does not decide the ratio.
    steps, seed, repeats = (50 if args.quick else 1000), 0, (1 if args.quick else args.repeats)
    if repeats < 1:
        parser.error("--repeats must be at least 1")
    if args.thread_priority and (not args.interleave or not 1 <= args.thread_priority <= 99):
        parser.error("--thread-priority takes N from 1 to 99 and needs --interleave")
    if args.min_repeats is not None and (args.idle_gate is None or args.min_repeats < 1):
        parser.error("--min-repeats takes N >= 1 and needs --idle-gate")
    if args.versions:
        compare_versions(dict(v.split("=", 1) for v in args.versions), steps, seed, repeats=2)
        return
    fifo_runs: Runs = []
    if args.interleave:
        graphs, composed_runs, in_processes, gate, fifo_runs = interleaved_rounds(
            steps, seed, repeats, args.idle_gate, args.gate_wait_s, args.min_repeats, args.thread_priority
        )
    else:
        graphs, composed_runs, in_processes, gate = alternating_repeats(
            steps, seed, repeats, args.idle_gate, args.gate_wait_s, args.min_repeats
        )
    asked, repeats = repeats, len(graphs)
    graph, composed, in_process = _median_run(graphs), _median_run(composed_runs), _median_run(in_processes)

    def paired_ratios(runs: Runs) -> list[float]:
        return [run["steps_per_s"] / beside["steps_per_s"] for run, beside in zip(runs, in_processes, strict=True)]

    ratio_each, composed_ratio_each = paired_ratios(graphs), paired_ratios(composed_runs)
    fifo = {
        "thread_priority": args.thread_priority,
        "graph_fifo": _median_run(fifo_runs),
        "graph_fifo_steps_per_s_each": [run["steps_per_s"] for run in fifo_runs],
        "graph_fifo_ratio": float(np.median(paired_ratios(fifo_runs))),
        "graph_fifo_ratio_each": paired_ratios(fifo_runs),
    } if fifo_runs else {}  # fmt: skip
    # The breakdown reads every thread's /proc entry while the graph runs, which slows it: a run of its own.
    breakdown = graph_steps_per_s(steps, seed, thread_breakdown=True)
    single = graph_steps_per_s(steps, seed, executor="single")
    # Thread settings of the node processes (the suspects for a slower four-process graph), next to a default run.
    threads_study = {
        "default (threads 1)": graph_steps_per_s(steps, seed),
        "threads:=2 in every node": graph_steps_per_s(steps, seed, params=("threads:=2",)),
        "OMP_WAIT_POLICY=PASSIVE": graph_steps_per_s(steps, seed, env={"OMP_WAIT_POLICY": "PASSIVE"}),
        "every process on CPU 0": graph_steps_per_s(steps, seed, cpus={0}),
        **({"sim, sem_seg on CPU 0; mapper, policy on CPU 1": graph_steps_per_s(
            steps, seed, node_cpus={"sim_node": {0}, "sem_seg_node": {0}, "mapper_node": {1}, "policy_node": {1}}
        )} if len(os.sched_getaffinity(0)) >= 2 else {}),
        "in-process (reference)": in_process_steps_per_s(steps, seed),
    }
    observed = graph_steps_per_s(steps, seed, observe_stages=True)
    stages = {"graph": observed["stage_ms"]}
    for idle_ms in (0, 1, 5):
        stages[f"in_process_idle_{idle_ms}ms"] = in_process_stage_ms(steps, seed, idle_ms / 1e3)
    halt_poll = halt_poll_study(steps, seed, repeats=6) if args.halt_poll_study else None
    hop = hop_latency_ms(100 if args.quick else 500)
    ring = empty_ring(100 if args.quick else 500)
    in_process_ms = 1e3 / in_process["steps_per_s"]
    payload = {
        "machine": machine_info(),
        "conditions": args.conditions,
        "preset": "lite",
        "checkpoint": "shipped (models/lite.pt), in the graph and in-process alike",
        "repeats": repeats,
        **({"repeats_asked": asked} if asked != repeats else {}),
        "timing": (
            f"interleaved: each graph launched once, timed in {WINDOW_S:.0f} s windows (paused between them "
            "by sim_node's ~/pause), each window against the mean of the in-process episodes before and after it"
            if args.interleave
            else "alternating: a launch of each graph per repeat, each against the in-process episode after it "
            "(with --idle-gate also probed before it)"
        ),
        **({"idle_gate": gate} if gate else {}),
        "graph": graph,
        "composed": composed,
        "in_process": in_process,
        "graph_steps_per_s_each": [run["steps_per_s"] for run in graphs],
        "composed_steps_per_s_each": [run["steps_per_s"] for run in composed_runs],
        "in_process_steps_per_s_each": [run["steps_per_s"] for run in in_processes],
        "graph_thread_breakdown": breakdown,
        "graph_single_threaded_executor": single,
        # Each run against the in-process run of its own repeat; the medians of those paired ratios.
        "ratio": float(np.median(ratio_each)),
        "ratio_each": ratio_each,
        "ratio_goal": 0.7,
        "composed_ratio": float(np.median(composed_ratio_each)),
        "composed_ratio_each": composed_ratio_each,
        "composed_ratio_goal": 0.9,
        # The four processes with thread_priority:=N (every thread under SCHED_FIFO), timed in the same rounds.
        **fifo,
        # CPU spent per step by all processes of each run against the in-process loop's (the median runs').
        "cpu_ms_per_step": {
            "graph": graph.get("cpu_ms_per_step"),
            "composed": composed.get("cpu_ms_per_step"),
            "in_process": in_process["cpu_ms_per_step"],
        },
        "threads_study": threads_study,
        "stage_ms_median": stages,
        "guest_halt_poll_ns": _read_halt_poll_ns(),
        **({"halt_poll_study": halt_poll} if halt_poll else {}),
        "hop_257x257_rgb8": hop,
        "empty_ring": ring,
        # The graph's step is at least the in-process step plus the empty ring's round trip.
        "ratio_bound_from_empty_ring": in_process_ms / (in_process_ms + ring["ms_per_round_trip"]),
        "ratio_bound_from_cold_stages": cold_stage_bound(in_process_ms, stages, ring["ms_per_round_trip"]),
    }
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps(payload, indent=2) + "\n")
    print(
        f"graph {graph['steps_per_s']:.1f} steps/s, composed {composed['steps_per_s']:.1f}, in-process "
        f"{in_process['steps_per_s']:.1f}: ratios {payload['ratio']:.2f} and {payload['composed_ratio']:.2f}"
    )
    print(f"image hop median {hop['median_ms']:.2f} ms, p99 {hop['p99_ms']:.2f} ms")
    print(
        f"empty ring: {ring['ms_per_round_trip']:.2f} ms per round trip; ratio bound "
        f"{payload['ratio_bound_from_empty_ring']:.2f}"
    )
    print(f"stage medians (ms): {json.dumps(stages)}")
    print(f"wrote {RESULTS}")


if __name__ == "__main__":
    with tempfile.TemporaryDirectory():
        main()
