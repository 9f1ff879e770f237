"""README.md's result blocks and benchmarks/README.md are what scripts/readme_results.py makes of the JSON under
benchmarks/results/, and a changed figure makes them stale."""

from __future__ import annotations

import importlib.util
import json
import shutil
import subprocess
import sys
from pathlib import Path
from types import ModuleType
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _script(name: str, path: Path) -> ModuleType:
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


readme_results = _script("readme_results", ROOT / "scripts" / "readme_results.py")


def test_readme_and_benchmarks_readme_are_up_to_date():
    run = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "readme_results.py"), "--check"],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert run.returncode == 0, run.stderr


def test_check_fails_on_a_stale_benchmarks_readme(tmp_path, monkeypatch, capsys):
    stale = tmp_path / "README.md"
    stale.write_text(readme_results.render_benchmarks_readme().replace("| 0 of ", "| 1 of "))
    monkeypatch.setattr(readme_results, "BENCHMARKS_README", stale)
    monkeypatch.setattr(sys, "argv", ["readme_results.py", "--check"])
    with pytest.raises(SystemExit, match="README.md out of date: run python scripts/readme_results.py") as exit_:
        readme_results.main()
    assert exit_.value.code != 0
    assert stale.read_text() != readme_results.render_benchmarks_readme()  # --check writes nothing


def _set(data: dict[str, Any], keys: tuple[Any, ...], value: Any) -> None:
    for key in keys[:-1]:
        data = data[key]
    data[keys[-1]] = value


@pytest.mark.parametrize(
    ("name", "keys", "value", "shown"),
    [
        ("bag", ("write_throughput", "ratio_ours_to_plain"), 0.5, "| 0.50 (755 / 719 MB/s) | ≥ 0.8 |"),
        ("train", ("runs", 0, "steps_per_s"), 123.4, "| 1 × 1 | 123 |"),
        ("graph", ("machine", "cpu"), "Some Other CPU", "Machine: Some Other CPU, 2 cores"),
        ("render", ("results", 1, "fps_median"), 4321.0, "| 128×128 | 64 | 2 | 4321 |"),
        (
            "graph",
            ("idle_gate",),
            {"cpu_ms_per_step_max": 9.25, "rejected": [{"probe_cpu_ms_per_step": 12.5}]},
            "most 9.25 CPU-ms per step; set aside on the busy host, and kept in the JSON: 1 probes or repeats "
            "(in-process probes up to 12.5 CPU-ms per step).",
        ),
        ("graph", ("timing",), "windows of 9 s", ". Timing: windows of 9 s."),
    ],
    ids=["bag-ratio", "train-steps", "graph-machine", "render-fps", "graph-idle-gate", "graph-timing"],
)
def test_a_changed_figure_is_in_the_regenerated_benchmarks_readme(tmp_path, name, keys, value, shown):
    results = tmp_path / "results"
    shutil.copytree(readme_results.RESULTS, results)
    path = results / f"{name}.json"
    data = json.loads(path.read_text())
    _set(data, keys, value)
    path.write_text(json.dumps(data))
    regenerated = readme_results.render_benchmarks_readme(results)
    assert shown in regenerated and shown not in readme_results.BENCHMARKS_README.read_text()


def test_a_results_json_without_a_section_is_an_error(tmp_path):
    results = tmp_path / "results"
    shutil.copytree(readme_results.RESULTS, results)
    (results / "new_benchmark.json").write_text("{}")
    with pytest.raises(SystemExit, match="no section for new_benchmark.json"):
        readme_results.render_benchmarks_readme(results)


def test_every_section_but_the_evaluation_names_its_benchmark_script():
    text = readme_results.BENCHMARKS_README.read_text()
    for name in set(readme_results.SECTIONS) - {"evaluation"}:
        assert (ROOT / "benchmarks" / f"{name}.py").is_file()
        command = f'make bench ARGS="--only {name}"' if name in readme_results.MAKE_BENCH else f"benchmarks/{name}.py"
        assert f"`{command}" in text or command in text


@pytest.mark.parametrize(
    ("machine", "expected"),
    [
        ({"cpu": "AMD EPYC", "avx2": True}, "AMD EPYC (AVX2)"),
        ({"cpu": "AMD EPYC", "avx2": True, "cpu_steal_fraction": 0.01}, "AMD EPYC (AVX2)"),
        (
            {"cpu": "AMD EPYC", "avx2": True, "avx512": True, "cpu_steal_fraction": 0.42},
            "AMD EPYC (AVX2, AVX512), 42% CPU steal",
        ),
        ({"cpu": "Xeon", "amx": True, "cpu_steal_fraction": None}, "Xeon (AMX)"),
    ],
)
def test_machine_column_says_when_the_vm_was_contended(machine: dict[str, Any], expected: str) -> None:
    assert readme_results._machine({"machine": machine}) == expected
