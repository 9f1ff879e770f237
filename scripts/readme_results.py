"""Regenerate the README's result blocks from the JSON under benchmarks/results/ (no figure is copied by hand).

    .venv/bin/python scripts/readme_results.py            # rewrite both blocks in README.md
    .venv/bin/python scripts/readme_results.py --check    # exit 1 if README.md is not what the JSON gives

Blocks: ``<!-- evaluation:begin/end -->`` from ``benchmarks/results/evaluation.json`` (made by ``make eval``, then
copied there with its figures by ``--take out/eval``), and ``<!-- benchmarks:begin/end -->`` from the other JSON.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"
FIGURES = "benchmarks/results/evaluation"
sys.path.insert(0, str(ROOT / "src" / "semantic_exploration"))

from semantic_exploration.evaluation.report import readme_block  # noqa: E402


def _load(name: str) -> dict[str, Any] | None:
    path = RESULTS / f"{name}.json"
    return json.loads(path.read_text()) if path.is_file() else None


def _machine(data: dict[str, Any]) -> str:
    machine = data.get("machine", {})
    flags = [name for name in ("avx2", "avx512", "amx") if machine.get(name)]
    cpu = machine.get("cpu", "?")
    return f"{cpu}" + (f" ({', '.join(f.upper() for f in flags)})" if flags else "")


def benchmark_rows() -> list[tuple[str, str, str, str]]:
    """(what, figure, goal, machine) for every benchmark JSON present."""
    rows: list[tuple[str, str, str, str]] = []
    if render := _load("render"):
        for width, goal in ((128, 3000), (257, 500)):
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
    if agent := _load("agent"):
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
    if train := _load("train"):
        for run in train["runs"]:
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
    if graph := _load("graph"):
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
    if bag := _load("bag"):
        rows.append(
            (
                "bag writing / plain mcap writer",
                f"{bag['write_throughput']['ratio_ours_to_plain']:.2f}",
                "≥ 0.8",
                _machine(bag),
            )
        )
        rows.append(("bag recording at 30 Hz: messages lost", str(bag["recording_loss"]["lost"]), "0", _machine(bag)))
    if speed := _load("evaluation_speed"):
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
    if base := _load("base"):
        ratio = base.get("ratio") or base.get("area_ratio") or base.get("mean_ratio")
        if isinstance(ratio, (int, float)):
            rows.append(("base_node continuous / discrete mapped area", f"{ratio:.2f}", "≥ 0.8", _machine(base)))
    return rows


def benchmarks_block() -> str:
    rows = benchmark_rows()
    lines = ["<!-- benchmarks:begin -->", "| benchmark | figure | goal | machine |", "|---|---|---|---|"]
    lines += [f"| {what} | {figure} | {goal} | {machine} |" for what, figure, goal, machine in rows]
    return "\n".join([*lines, "<!-- benchmarks:end -->"])


def _replace(text: str, begin: str, end: str, block: str) -> str:
    if begin not in text or end not in text:
        raise SystemExit(f"README.md has no {begin} ... {end} block")
    before, rest = text.split(begin, 1)
    return before + block + rest.split(end, 1)[1]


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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--check", action="store_true", help="only check that README.md is up to date")
    parser.add_argument("--take", type=Path, default=None, help="first copy this evaluation output directory in")
    args = parser.parse_args()
    if args.take:
        take(args.take)
    readme = ROOT / "README.md"
    text = readme.read_text()
    new = render_readme(text)
    if args.check:
        sys.exit(0 if new == text else "README.md is out of date: run python scripts/readme_results.py")
    readme.write_text(new)


if __name__ == "__main__":
    main()
