"""scripts/seed_study.py: runs of two recipes gathered from evaluation JSONs and compared start by start."""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path
from types import ModuleType
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _script() -> ModuleType:
    spec = importlib.util.spec_from_file_location("seed_study", ROOT / "scripts" / "seed_study.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["seed_study"] = module  # its dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


seed_study = _script()


def _payload(method: str, room: list[float], corridor: list[float], buildings: list[int]) -> dict[str, Any]:
    def row(scores: list[float]) -> dict[str, Any]:
        return {"score_m2": {"mean": sum(scores) / len(scores), "low": min(scores), "high": max(scores)},
                "per_episode": {"building_seed": buildings, "score_m2": scores}}  # fmt: skip

    return {
        "protocol": {"split": "test", "starts_per_kind": len(buildings), "buildings": 2, "batch": 25, "seed": 0,
                     "episode_steps": 200},
        "provenance": {"command": "explore-evaluate ...", "checkpoint": "missing.pt", "checkpoint_weights_sha256": "ab",
                       "baseline_checkpoints": {}},
        "table1": {method: {"room": row(room), "corridor": row(corridor)}},
    }  # fmt: skip


def _write(tmp_path: Path, name: str, payload: dict[str, Any]) -> Path:
    path = tmp_path / f"{name}.json"
    path.write_text(json.dumps(payload))
    return path


def test_gather_pairs_runs_and_averages_each_recipe(tmp_path: Path) -> None:
    buildings = [1, 1, 2, 2]
    val = _payload("ours", [5, 5, 5, 5], [7, 7, 7, 7], buildings)
    val["protocol"]["split"] = "val"
    run = seed_study.RunSpec
    runs = [
        run("ours", _write(tmp_path, "a", _payload("ours", [10, 12, 14, 16], [20] * 4, buildings)), "ours",
            _write(tmp_path, "a_val", val), "seed 0"),
        run("ours", _write(tmp_path, "b", _payload("ours", [6, 8, 10, 12], [30] * 4, buildings)), "ours"),
        run("depth", _write(tmp_path, "c", _payload("depth", [9, 9, 9, 9], [25] * 4, buildings)), "depth"),
    ]  # fmt: skip
    study = seed_study.gather(runs, [("ours", "depth")])
    comparison = study["comparisons"][0]
    assert comparison["room"]["difference_m2"]["mean"] == pytest.approx(11.0 - 9.0)
    assert comparison["room"]["single_pairs_m2"] == {"min": pytest.approx(0.0), "max": pytest.approx(4.0)}
    assert comparison["corridor"]["difference_m2"]["mean"] == pytest.approx(0.0)
    assert comparison["corridor"]["single_pairs_m2"] == {"min": pytest.approx(-5.0), "max": pytest.approx(5.0)}
    assert comparison["room"]["runs"] == [2, 1]
    markdown = seed_study.table(study)
    assert "| ours − depth | 2 vs 1 | 2.0 [" in markdown
    assert markdown.count("| ours |") == 2
    assert markdown.count("| seed 0 | — | 5.0 / 7.0 |") == 1  # the run's note and validation scores
    assert markdown.count("| — | — | — |") == 2  # no note, training record or validation rows for the others


def test_gather_onto_an_earlier_study_adds_runs_and_compares_again(tmp_path: Path) -> None:
    buildings = [1, 1, 2, 2]
    run = seed_study.RunSpec
    earlier = seed_study.gather(
        [
            run("ours", _write(tmp_path, "a", _payload("ours", [10, 12, 14, 16], [20] * 4, buildings)), "ours"),
            run("depth", _write(tmp_path, "c", _payload("depth", [9, 9, 9, 9], [25] * 4, buildings)), "depth"),
        ],
        [("ours", "depth")],
    )
    onto = _write(tmp_path, "study", earlier)
    more = _write(tmp_path, "d", _payload("depth", [13, 13, 13, 13], [25] * 4, buildings))
    ours_again = _write(tmp_path, "f", _payload("ours", [11, 13, 15, 17], [20] * 4, buildings))
    out = tmp_path / "study2.json"
    argv = ["gather", "--onto", str(onto), "--run", f"depth={more}|seed 1", "--run", f"ours={ours_again}"]
    assert seed_study.main([*argv, "--out", str(out)]) == 0
    study = json.loads(out.read_text())
    # The earlier runs unchanged, each new one after the last of its recipe's.
    assert [(r["group"], r["source"]) for r in study["runs"]] == [
        ("ours", str(tmp_path / "a.json")), ("ours", str(ours_again)), ("depth", str(tmp_path / "c.json")),
        ("depth", str(more)),
    ]  # fmt: skip
    assert [study["runs"][0], study["runs"][2]] == earlier["runs"]
    (comparison,) = study["comparisons"]  # the earlier comparison, made again with the new run
    assert comparison["room"]["runs"] == [2, 2]
    assert comparison["room"]["difference_m2"]["mean"] == pytest.approx((13.0 + 14.0) / 2 - (9.0 + 13.0) / 2)
    other = _payload("depth", [13, 13, 13, 13], [25] * 4, buildings)
    other["protocol"]["seed"] = 1
    other_run = _write(tmp_path, "e", other)
    assert seed_study.main(["gather", "--onto", str(onto), "--run", f"depth={other_run}", "--out", str(out)]) == 2


def test_gather_refuses_runs_from_other_starts(tmp_path: Path) -> None:
    first = _write(tmp_path, "a", _payload("ours", [1, 2, 3, 4], [1, 2, 3, 4], [1, 1, 2, 2]))
    other_buildings = _write(tmp_path, "b", _payload("ours", [1, 2, 3, 4], [1, 2, 3, 4], [1, 2, 2, 2]))
    with pytest.raises(ValueError, match="same room starts"):
        seed_study.gather(
            [seed_study.RunSpec("ours", first, "ours"), seed_study.RunSpec("ours", other_buildings, "ours")], []
        )
    other_protocol = _payload("ours", [1, 2, 3, 4], [1, 2, 3, 4], [1, 1, 2, 2])
    other_protocol["protocol"]["seed"] = 1
    with pytest.raises(ValueError, match="protocol seed"):
        seed_study.gather(
            [
                seed_study.RunSpec("ours", first, "ours"),
                seed_study.RunSpec("ours", _write(tmp_path, "c", other_protocol), "ours"),
            ],
            [],
        )
    other_weights = _payload("ours", [1, 2, 3, 4], [1, 2, 3, 4], [1, 1, 2, 2])
    other_weights["protocol"]["split"] = "val"
    other_weights["provenance"]["checkpoint_weights_sha256"] = "cd"
    with pytest.raises(ValueError, match="other weights"):
        seed_study.gather([seed_study.RunSpec("ours", first, "ours", _write(tmp_path, "d", other_weights))], [])
    assert seed_study.main(["gather", "--run", f"ours={first}:depth", "--out", str(tmp_path / "x.json")]) == 2


def test_models_readme_shows_what_the_committed_study_gives() -> None:
    study = ROOT / "benchmarks" / "results" / "evaluation" / "seeds.json"
    readme = ROOT / "src" / "semantic_exploration" / "semantic_exploration" / "models" / "README.md"
    assert seed_study.main(["table", str(study), "--readme", str(readme), "--check"]) == 0
    assert seed_study.with_block(readme.read_text(), "stale") != readme.read_text()  # the check can fail
