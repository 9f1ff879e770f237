"""Regenerate the README's result blocks and benchmarks/README.md from the JSON under benchmarks/results/ (no
figure is copied by hand).

    .venv/bin/python scripts/readme_results.py            # rewrite README.md's blocks and benchmarks/README.md
    .venv/bin/python scripts/readme_results.py --check    # exit 1 if either is not what the JSON gives

README.md's blocks: ``<!-- evaluation:begin/end -->`` from ``benchmarks/results/evaluation.json`` (made by ``make
eval``, then copied there with its figures by ``--take out/eval``), and ``<!-- benchmarks:begin/end -->`` from the
other JSON. benchmarks/README.md is generated whole: per JSON what it measures (its script's docstring), the
command, the machine it ran on and its figures.
"""

from __future__ import annotations

import argparse
import ast
import json
import shutil
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"
BENCHMARKS_README = ROOT / "benchmarks" / "README.md"
FIGURES = "benchmarks/results/evaluation"
sys.path.insert(0, str(ROOT / "src" / "semantic_exploration"))
sys.path.insert(0, str(ROOT / "benchmarks"))

# The benchmarks `make bench` runs.
from run_all import BENCHMARKS as MAKE_BENCH  # noqa: E402

from semantic_exploration.evaluation.report import readme_block, replace_block  # noqa: E402


def _load(name: str, results: Path = RESULTS) -> dict[str, Any] | None:
    path = results / f"{name}.json"
    return json.loads(path.read_text()) if path.is_file() else None


def _machine(data: dict[str, Any]) -> str:
    machine = data.get("machine", {})
    flags = [name for name in ("avx2", "avx512", "amx") if machine.get(name)]
    cpu = machine.get("cpu", "?")
    steal = machine.get("cpu_steal_fraction")
    contended = f", {steal:.0%} CPU steal" if steal is not None and steal >= STEAL_WORTH_SAYING else ""
    return f"{cpu}" + (f" ({', '.join(f.upper() for f in flags)})" if flags else "") + contended


STEAL_WORTH_SAYING = 0.05
"""Share of CPU time taken by the hypervisor from which a figure's machine column says so."""


RENDER_GOALS = {128: 3000, 257: 500}
"""Frames/s goal of the native renderer at batch 64, by image width."""


def benchmark_rows(results: Path = RESULTS) -> list[tuple[str, str, str, str]]:
    """(what, figure, goal, machine) for every benchmark JSON present."""
    rows: list[tuple[str, str, str, str]] = []
    if render := _load("render", results):
        for width, goal in RENDER_GOALS.items():
            best = [
                r for r in render["results"] if r["backend"] == "native" and r["width"] == width and r["batch"] == 64
            ]
            if best:
                rows.append(
                    (
                        f"renderer {width}×{width}, batch 64",
                        f"{best[0]['fps_median']:.0f} frames/s",
                        f"≥ {goal}",
                        _machine(render),
                    )
                )
    if agent := _load("agent", results):
        for preset, threads, goal in (("lite", 2, 10), ("paper", 1, 300)):
            run = [r for r in agent["runs"] if (r["preset"], r["batch"], r["threads"]) == (preset, 1, threads)]
            if run:
                rows.append(
                    (
                        f"agent step, {preset}, batch 1, {threads} thread(s)",
                        f"{run[0]['median_ms']:.1f} ms",
                        f"≤ {goal} ms",
                        _machine(agent),
                    )
                )
    if train := _load("train", results):
        for run in train["runs"]:
            if run.get("method", "ours") != "ours":  # the goal is ours'; ablations' figures: benchmarks/README.md
                continue
            precision = run.get("precision", "")
            label = run["name"] + (f" ({precision})" if precision and precision not in run["name"] else "")
            rows.append(
                (
                    f"training env steps/s: {label}, {run['threads']} thread(s) × {run.get('processes', 1)}",
                    f"{run['steps_per_s']:.0f}",
                    f"≥ {train.get('goal_steps_per_s', 500):.0f}",
                    _machine(train),
                )
            )
    if graph := _load("graph", results):
        rows.append(
            (
                "graph: composed / in-process steps/s",
                f"{graph['composed_ratio']:.2f}",
                f"≥ {graph['composed_ratio_goal']}",
                _machine(graph),
            )
        )
        rows.append(
            ("graph: four processes / in-process", f"{graph['ratio']:.2f}", f"≥ {graph['ratio_goal']}", _machine(graph))
        )
        if "graph_fifo_ratio" in graph:
            label = f"graph: four processes, thread_priority:={graph['thread_priority']} / in-process"
            rows.append((label, f"{graph['graph_fifo_ratio']:.2f}", f"≥ {graph['ratio_goal']}", _machine(graph)))
    if bag := _load("bag", results):
        rows.append(
            (
                "bag writing / plain mcap writer",
                f"{bag['write_throughput']['ratio_ours_to_plain']:.2f}",
                "≥ 0.8",
                _machine(bag),
            )
        )
        rows.append(("bag recording at 30 Hz: messages lost", str(bag["recording_loss"]["lost"]), "0", _machine(bag)))
    if speed := _load("evaluation_speed", results):
        rows.append(
            (
                "frontier planning, CPU ms per robot-step (worst case)",
                f"{speed['frontier_planning_cpu_ms_per_robot_step_max']:.2f}",
                "≤ 2",
                _machine(speed),
            )
        )
        if "suite" in speed:
            suite = speed["suite"]
            rows.append(
                (
                    f"evaluation suite at its defaults, {suite['workers']} processes",
                    f"{suite['minutes']:.0f} min",
                    "≤ 30 min",
                    _machine({"machine": suite["machine"]}),
                )
            )
    if base := _load("base", results):
        ratio = base.get("ratio") or base.get("area_ratio") or base.get("mean_ratio")
        if isinstance(ratio, (int, float)):
            rows.append(("base_node continuous / discrete mapped area", f"{ratio:.2f}", "≥ 0.8", _machine(base)))
    return rows


def _table(header: list[str], rows: list[list[str]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    return lines + ["| " + " | ".join(row) + " |" for row in rows]


def _summary_table(results: Path = RESULTS) -> list[str]:
    rows = [list(row) for row in benchmark_rows(results)]
    return _table(["benchmark", "figure", "goal", "machine"], rows)


def benchmarks_block(results: Path = RESULTS) -> str:
    return "\n".join(["<!-- benchmarks:begin -->", *_summary_table(results), "<!-- benchmarks:end -->"])


# ---------------------------------------------------------------- benchmarks/README.md

BENCHMARK_SCRIPTS = ROOT / "benchmarks"


def _purpose(name: str) -> str:
    """The first paragraph of benchmarks/NAME.py's docstring, on one line (read without importing it)."""
    docstring = ast.get_docstring(ast.parse((BENCHMARK_SCRIPTS / f"{name}.py").read_text())) or ""
    return " ".join(docstring.split("\n\n")[0].split())


def _command(name: str) -> str:
    if name in MAKE_BENCH:
        return f'make bench ARGS="--only {name}"'
    return f".venv/bin/python benchmarks/{name}.py"


def _machine_line(machine: dict[str, Any]) -> str:
    """The machine record in words: CPU, cores, ISA, memory, torch and its threads, GPU."""
    parts = [str(machine.get("cpu") or "unknown CPU")]
    cores = machine.get("cores") or machine.get("cpu_count")
    if cores:
        parts.append(f"{cores} cores")
    flags = [label for key, label in (("avx2", "AVX2"), ("avx512", "AVX-512"), ("amx", "AMX")) if machine.get(key)]
    if flags:
        parts.append(", ".join(flags))
    elif "avx2" in machine:
        parts.append("no AVX2")
    if machine.get("memory_gib"):
        parts.append(f"{machine['memory_gib']} GiB")
    if machine.get("torch"):
        threads = machine.get("torch_threads")
        parts.append(f"torch {machine['torch']}" + (f" ({threads} thread{'s' * (threads != 1)})" if threads else ""))
    parts.append(f"GPU {machine['cuda']}" if machine.get("cuda") else "no GPU")
    if machine.get("rmw"):
        parts.append(f"RMW {machine['rmw']}")
    return ", ".join(parts)


def _render_key(run: dict[str, Any]) -> tuple[int, int, int]:
    return run["width"], run["batch"], run["threads"]


def _render_figures(data: dict[str, Any]) -> list[str]:
    runs = data["results"]
    rows = []
    for run in (r for r in runs if r["backend"] == "native"):
        torch_run = next((r for r in runs if r["backend"] == "torch" and _render_key(r) == _render_key(run)), None)
        goal = RENDER_GOALS.get(run["width"]) if run["batch"] == 64 else None
        rows.append([
            f"{run['width']}×{run['height']}", str(run["batch"]), str(run["threads"]), f"{run['fps_median']:.0f}",
            f"{run['frames_per_cpu_s']:.0f}", f"{torch_run['fps_median']:.0f}" if torch_run else "—",
            f"≥ {goal}" if goal else "",
        ])  # fmt: skip
    header = ["size", "batch", "threads", "native frames/s (median)", "native frames per CPU-s", "torch frames/s",
              "goal"]  # fmt: skip
    return [f"Setup: {data['benchmark']}.", "", *_table(header, rows)]


def _agent_figures(data: dict[str, Any]) -> list[str]:
    rows = [
        [
            run["preset"], str(run["batch"]), str(run["threads"]), f"{run['median_ms']:.1f}",
            f"{run['ms_per_robot']:.2f}", f"{run['flops_per_robot_step'] / 1e9:.2f}",
            f"{run['fraction_of_matmul_rate']:.0%}",
            f"{run['peak_rss_mib']:.0f} MiB", f"≤ {run['goal_ms']:g} ms" if run.get("goal_ms") else "",
        ]
        for run in data["runs"]
    ]  # fmt: skip
    header = ["preset", "batch", "threads", "ms per step", "ms per robot", "GFLOP per robot-step", "share of GEMM rate",
              "peak RSS growth", "goal"]  # fmt: skip
    gemm = f"This CPU's float32 GEMM: {data['matmul_gflops']:.0f} GFLOP/s on {data['matmul_threads']} threads."
    return [gemm, "", *_table(header, rows)]


def _train_figures(data: dict[str, Any]) -> list[str]:
    rows = []
    for run in data["runs"]:
        stages = sorted(run["ms_per_env_step"].items(), key=lambda item: -item[1])
        rows.append([
            run["name"], run.get("precision", ""), f"{run.get('processes', 1)} × {run['threads']}",
            f"{run['steps_per_s']:.0f}", ", ".join(f"{stage} {ms:.2f}" for stage, ms in stages),
        ])  # fmt: skip
    header = ["variant", "precision", "processes × threads", "env steps/s", "ms per env step by stage"]
    return [f"Goal: {data.get('goal_steps_per_s', 500):.0f} env steps/s.", "", *_table(header, rows)]


def _graph_figures(data: dict[str, Any]) -> list[str]:
    loops = (("in-process loop", "in_process", None, None), ("composed graph (`--compose`)", "composed",
             data["composed_ratio"], data["composed_ratio_goal"]), ("four-process graph", "graph", data["ratio"],
             data["ratio_goal"]))  # fmt: skip
    if "graph_fifo" in data:
        label = f"four-process graph, `thread_priority:={data['thread_priority']}`"
        loops += ((label, "graph_fifo", data["graph_fifo_ratio"], data["ratio_goal"]),)
    rows = []
    for label, key, ratio, goal in loops:
        each = ", ".join(f"{v:.1f}" for v in data.get(f"{key}_steps_per_s_each", []))
        paired = data.get("ratio_each" if key == "graph" else f"{key}_ratio_each")
        spread = f" ({min(paired):.2f}-{max(paired):.2f})" if paired else ""
        rows.append([
            label, f"{data[key]['steps_per_s']:.1f}" + (f" ({each})" if each else ""),
            "1" if ratio is None else f"{ratio:.2f}{spread}", "" if goal is None else f"≥ {goal}",
            f"{data[key]['cpu_ms_per_step']:.1f}",
        ])  # fmt: skip
    paired = "ratio_each" in data  # older JSON: the ratio of the medians
    ratio_header = "ratio to in-process, median of repeats (range)" if paired else "ratio to in-process"
    header = ["loop", "steps/s, median (runs)", ratio_header, "goal", "CPU-ms per step"]
    timing = f" Timing: {data['timing']}." if "timing" in data else ""
    lines = [f"Conditions: {data['conditions']}.{timing}", "", *_table(header, rows)]
    if gate := data.get("idle_gate"):
        rejected = gate["rejected"]
        top = max((r["probe_cpu_ms_per_step"] for r in rejected), default=None)
        busiest = "" if top is None else f" (in-process probes up to {top:.1f} CPU-ms per step)"
        lines += ["", f"Idle gate: a repeat counts only where the in-process runs beside it (see Timing) spent at "
                      f"most {gate['cpu_ms_per_step_max']} CPU-ms per step; set aside on the busy host, and kept in "
                      f"the JSON: {len(rejected)} probes or repeats{busiest}."]  # fmt: skip
    if hop := data.get("hop_257x257_rgb8"):
        lines += ["", f"One 257×257 rgb8 image between two processes: {hop['median_ms']:.2f} ms median, "
                      f"p99 {hop['p99_ms']:.1f} ms ({hop['messages']} messages)."]  # fmt: skip
    if "ratio_bound_from_empty_ring" in data:
        ring = data["empty_ring"]
        lines += ["", f"Four processes passing lite-sized messages round and doing nothing else: "
                      f"{ring['ms_per_round_trip']:.2f} ms per round trip, a bound of "
                      f"{data['ratio_bound_from_empty_ring']:.2f} on the four-process ratio."]  # fmt: skip
    if "ratio_bound_from_cold_stages" in data:
        stages = data["stage_ms_median"]
        cold, warm = (sum(stages[f"in_process_idle_{ms}ms"].values()) for ms in (5, 0))
        one = stages.get("in_process_idle_1ms")
        after_1ms = f"{sum(one.values()):.1f} after 1 ms, " if one else ""
        lines += ["", f"Each in-process stage after idling (as every graph stage starts in a process that has just "
                      f"waited): {after_1ms}{cold:.1f} after 5 ms, against {warm:.1f} ms per step back-to-back; with "
                      f"the ring, {data['ratio_bound_from_cold_stages']:.2f} for the four-process ratio if every stage "
                      f"paid that 5 ms penalty (an estimate, not a bound: a graph whose stages wait less pays less)."]
    if study := data.get("halt_poll_study"):
        (as_set, as_run), (polling, poll_run) = study.items()
        lines += ["", f"The guest kernel's handling of idle vCPUs ({as_set}: an idle vCPU halts at once), against "
                      f"polling for 2 ms before halting ({polling}), alternating, "
                      f"{len(as_run['steps_per_s_each']['graph'])} repeats each: four processes "
                      f"{as_run['ratio']:.2f} against {poll_run['ratio']:.2f}, composed {as_run['composed_ratio']:.2f} "
                      f"against {poll_run['composed_ratio']:.2f} (medians of the paired ratios)."]
    if (breakdown := data.get("graph_thread_breakdown")) and (study := data.get("threads_study")):
        variants = "; ".join(f"{name}: {run['steps_per_s']:.1f}" for name, run in study.items())
        single = data["graph_single_threaded_executor"]["steps_per_s"]
        lines += ["", f"What slows the four-process graph, one run each (steps/s): {variants}; SingleThreadedExecutor: "
                      f"{single:.1f}; the benchmark reading every thread's CPU time from /proc while it runs: "
                      f"{breakdown['steps_per_s']:.1f}."]  # fmt: skip
        if switches := breakdown.get("context_switches_per_step"):
            top = "; ".join(f"{thread} {counts['voluntary']:.1f} + {counts['involuntary']:.1f}"
                            for thread, counts in list(switches.items())[:6])  # fmt: skip
            total = sum(sum(counts.values()) for counts in switches.values())
            lines += ["", f"Context switches per step in that run, waits + preemptions (a preemption: a thread that "
                          f"could have run on was put aside), the most switching threads: {top}; {total:.0f} in all."]
    return lines


def _bag_figures(data: dict[str, Any]) -> list[str]:
    write, loss, replay = data["write_throughput"], data["recording_loss"], data["replay_timing"]
    rows = [
        ["writing 257×257 rgb8 images: ours / plain mcap writer",
         f"{write['ratio_ours_to_plain']:.2f} ({write['ours']['MB_per_s']:.0f} / {write['plain_mcap']['MB_per_s']:.0f}"
         " MB/s)", "≥ 0.8"],
        [f"recording at {loss['rate_hz']:g} Hz over DDS: messages lost", f"{loss['lost']} of {loss['published']}", "0"],
        [f"replay timing error ({replay['messages']} messages)",
         f"median {replay['error_median_ms']:.2f} ms, p99 {replay['error_p99_ms']:.1f} ms", ""],
    ]  # fmt: skip
    return _table(["what", "figure", "goal"], rows)


def _evaluation_speed_figures(data: dict[str, Any]) -> list[str]:
    goals = data["goals"]
    rows = [
        [where, f"{run['cpu_ms']:.2f}", f"{run['wall_ms']:.2f}", str(run["robot_steps"])]
        for where, run in data["frontier_planning"].items()
    ]
    lines = [
        f"Frontier planning per robot-step (goal ≤ {goals['frontier_planning_ms_per_robot_step']:g} CPU-ms):",
        "",
        *_table(["method/start", "CPU ms", "wall ms", "robot-steps"], rows),
    ]
    if suite := data.get("suite"):
        per_method = ", ".join(f"{method} {ms:.1f}" for method, ms in suite["cpu_ms_per_robot_step"].items())
        lines += ["", f"The whole suite (`{suite['command']}`): {suite['minutes']:.0f} min with {suite['workers']} "
                      f"processes (goal ≤ {goals['suite_minutes']:g} min) on {_machine_line(suite['machine'])}; "
                      f"CPU-ms per robot-step: {per_method}."]  # fmt: skip
    return lines


def _base_figures(data: dict[str, Any]) -> list[str]:
    explored = data["mean_explored_m2"]
    rows = [
        ["continuous / discrete mean explored area", f"{data['ratio']:.2f}", f"≥ {data['goal_ratio']:g}"],
        ["starts at or above the goal", f"{data['starts_at_or_above_goal']} of {data['starts']}", ""],
        ["mean explored free area, discrete / continuous",
         f"{explored['discrete']:.1f} / {explored['continuous']:.1f} m²", ""],
        ["time per action, continuous (moving)", f"{data['mean_time_per_action_s']:.2f} s "
         f"({data['mean_moving_per_action_s']:.2f} s)", ""],
    ]  # fmt: skip
    return [f"Setup: {data['what']}.", "", *_table(["what", "figure", "goal"], rows)]


def _evaluation_figures(data: dict[str, Any]) -> list[str]:
    table = data["table1"]
    rows = [
        [method, *(f"{table[method][kind]['score_m2']['mean']:.1f}" for kind in ("room", "corridor"))]
        for method in table
    ]
    wall = data["timing"]["wall_s"] / 60
    return [
        f"{wall:.0f} min with {data['timing']['workers']} processes. Mean score (m²) per method; the intervals, "
        "coverage, noise tables and figures are in the [README's Results](../README.md#results).",
        "",
        *_table(["method", "rooms", "corridors"], rows),
    ]


SECTIONS: dict[str, tuple[str, Callable[[dict[str, Any]], list[str]]]] = {
    "render": ("Renderer", _render_figures),
    "agent": ("Agent step", _agent_figures),
    "graph": ("ROS graph", _graph_figures),
    "bag": ("Bags", _bag_figures),
    "train": ("Training", _train_figures),
    "evaluation_speed": ("Evaluation speed", _evaluation_speed_figures),
    "base": ("base_node", _base_figures),
    "evaluation": ("Evaluation", _evaluation_figures),
}
"""Each results JSON's section: title and figures."""


def render_benchmarks_readme(results: Path = RESULTS) -> str:
    """benchmarks/README.md from the JSON in ``results``. Raises SystemExit for a JSON it has no section for."""
    names = [path.stem for path in sorted(results.glob("*.json"))]
    unknown = sorted(set(names) - set(SECTIONS))
    if unknown:
        raise SystemExit(f"scripts/readme_results.py has no section for {', '.join(f'{n}.json' for n in unknown)}")
    lines = [
        "<!-- Generated from benchmarks/results/*.json by `python scripts/readme_results.py`; not edited by hand. -->",
        "# Benchmarks",
        "",
        '`make bench` runs the benchmarks in turn (`make bench ARGS="--only NAME"` one of them, `ARGS=--quick` '
        "shorter and noisier runs); each writes `benchmarks/results/NAME.json` with the machine it ran on. A figure "
        "holds only for the CPU it names.",
        "",
        *_summary_table(results),
    ]
    for name in (n for n in SECTIONS if n in names):
        data = _load(name, results)
        assert data is not None
        title, figures = SECTIONS[name]
        if name == "evaluation":
            prov = data["provenance"]
            purpose = ("The evaluation suite: every method from the same starts on the held-out test buildings, "
                       "scored at every step.")  # fmt: skip
            command = (f"`make eval`, then `python scripts/readme_results.py --take out/eval` (this run: "
                       f"`{prov['command']}`)")  # fmt: skip
            machine = prov["machine"]
        else:
            purpose, command, machine = _purpose(name), f"`{_command(name)}`", data.get("machine", {})
        lines += [
            "",
            f"## {title} (`{name}.json`)",
            "",
            purpose,
            "",
            f"Command: {command}",
            "",
            f"Machine: {_machine_line(machine)}.",
            "",
            *figures(data),
        ]
    return "\n".join(lines) + "\n"


def _replace(text: str, begin: str, end: str, block: str) -> str:
    try:
        return replace_block(text, begin, end, block, "README.md")
    except ValueError as error:
        raise SystemExit(str(error)) from None


def render_readme(text: str) -> str:
    """README text with both blocks regenerated."""
    evaluation = _load("evaluation")
    if evaluation is not None:
        block = readme_block(evaluation, FIGURES, "benchmarks/results/evaluation.json")
        text = _replace(text, "<!-- evaluation:begin -->", "<!-- evaluation:end -->", block)
    return _replace(text, "<!-- benchmarks:begin -->", "<!-- benchmarks:end -->", benchmarks_block())


def take(directory: Path) -> None:
    """Copy an evaluation run (JSON and figures) into benchmarks/results/."""
    target = ROOT / FIGURES
    target.mkdir(parents=True, exist_ok=True)
    shutil.copy(directory / "evaluation.json", RESULTS / "evaluation.json")
    for name in ("curves.png", "maps.png", "worst.png", "tables.md"):
        if (directory / name).is_file():
            shutil.copy(directory / name, target / name)
    for merged in directory.glob("maps_*.png"):  # a merged run's own map figure
        shutil.copy(merged, target / merged.name)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--check", action="store_true", help="only check that both files are up to date")
    parser.add_argument("--take", type=Path, default=None, help="first copy this evaluation output directory in")
    args = parser.parse_args()
    if args.take:
        take(args.take)
    readme = ROOT / "README.md"
    text = readme.read_text()
    targets = {readme: render_readme(text), BENCHMARKS_README: render_benchmarks_readme()}
    if args.check:
        stale = [path for path, new in targets.items() if not path.is_file() or path.read_text() != new]
        if stale:
            names = " and ".join(str(path.relative_to(ROOT) if path.is_relative_to(ROOT) else path) for path in stale)
            sys.exit(f"{names} out of date: run python scripts/readme_results.py")
        return
    for path, new in targets.items():
        path.write_text(new)


if __name__ == "__main__":
    main()
