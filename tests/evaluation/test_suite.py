"""The evaluation suite end to end on a few short episodes: metrics, methods, determinism, outputs, bad input."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from semantic_exploration.agent import build_agent
from semantic_exploration.baselines.learned import build_method_agent
from semantic_exploration.checkpoint import shipped_checkpoint
from semantic_exploration.config import LITE
from semantic_exploration.evaluation import evaluate
from semantic_exploration.evaluation.methods import GROUND_TRUTH, METHODS, StepInputs
from semantic_exploration.evaluation.rollout import run_method_episodes
from semantic_exploration.sim.env import ExplorationVectorEnv
from semantic_exploration.sim.score import score_odom_map

STEPS = 12


@pytest.fixture(scope="module")
def agent() -> torch.nn.Module:
    torch.set_num_threads(1)
    return build_agent(LITE, checkpoint=str(shipped_checkpoint("lite")))


_LEARNED: dict[str, torch.nn.Module] = {}


def _agent_of(method: str, ours: torch.nn.Module) -> torch.nn.Module:
    """The agent a method runs with: ours, or a learned baseline's own, loaded from its committed checkpoint."""
    name = METHODS[method].learned_agent
    if name is None:
        return ours
    if name not in _LEARNED:
        path = shipped_checkpoint(f"lite-{name}")
        assert path is not None, f"no committed checkpoint for {name}"
        _LEARNED[name] = build_method_agent(name, LITE, checkpoint=str(path))
    return _LEARNED[name]


def _env(kind: str = "room", steps: int = STEPS, batch: int = 3) -> ExplorationVectorEnv:
    return ExplorationVectorEnv(LITE, num_envs=batch, split="val", start_kind=kind, building_pool=2,
                                episode_steps=steps)


@pytest.mark.parametrize("method", sorted(METHODS))
def test_final_metrics_equal_the_paper_score_of_the_final_map(agent: torch.nn.Module, method: str) -> None:
    env = _env()
    episodes = run_method_episodes(_agent_of(method, agent), env, METHODS[method], seed=3)
    assert episodes.score_m2.shape == (3, STEPS + 1)
    assert episodes.actions.shape == (3, STEPS)
    for i in range(3):
        building = next(b for b in env.buildings if b.seed == episodes.building_seed[i])
        expected = score_odom_map(episodes.bem[i], LITE.map.cell_m, episodes.start_pose[i], building)
        assert episodes.correct_m2[i, -1] == pytest.approx(expected.correct_m2)
        assert episodes.false_m2[i, -1] == pytest.approx(expected.false_m2)
    assert np.all((episodes.coverage >= 0) & (episodes.coverage <= 1))
    assert np.all(np.diff(episodes.collisions, axis=1) >= 0)
    # BEM only grows (bumped cells can remove some): correct free area never falls by more than a footprint.
    assert np.all(np.diff(episodes.correct_m2, axis=1) > -1.0)


def test_all_methods_start_from_the_same_poses(agent: torch.nn.Module) -> None:
    starts = {name: run_method_episodes(_agent_of(name, agent), _env(steps=2), method, seed=5).start_pose
              for name, method in METHODS.items()}
    first = next(iter(starts.values()))
    for pose in starts.values():
        np.testing.assert_array_equal(pose, first)


def test_random_maps_come_from_ground_truth_segmentation(agent: torch.nn.Module,
                                                         monkeypatch: pytest.MonkeyPatch) -> None:
    assert METHODS["random"].perception == GROUND_TRUTH and METHODS["frontier-gt"].perception == GROUND_TRUTH
    seen: list[np.ndarray] = []
    controller_type = type(METHODS["random"].make_controller(1, LITE))
    original = controller_type.act

    def spy(self: object, inputs: StepInputs) -> np.ndarray:
        seen.append(inputs.floor.copy())
        return original(self, inputs)  # type: ignore[arg-type]

    monkeypatch.setattr(controller_type, "act", spy)
    env = _env(steps=3)
    obs, _ = env.reset(seed=11)
    truth = (obs["labels"] == 0).numpy()
    run_method_episodes(agent, env, METHODS["random"], seed=11)
    np.testing.assert_array_equal(seen[0], truth)
    with torch.no_grad():
        segmented = (agent.perceive(obs["rgb"])[0].argmax(dim=1) == 0).numpy()
    assert not np.array_equal(segmented, truth), "the segmenter differs from ground truth on these frames"


def test_episodes_are_deterministic_by_seed(agent: torch.nn.Module) -> None:
    for method in ("ours", "frontier", "rgb-lstm"):
        a = run_method_episodes(_agent_of(method, agent), _env(), METHODS[method], seed=7)
        b = run_method_episodes(_agent_of(method, agent), _env(), METHODS[method], seed=7)
        np.testing.assert_array_equal(a.actions, b.actions)
        np.testing.assert_array_equal(a.score_m2, b.score_m2)


def test_frontier_collides_less_than_random_on_ground_truth_maps(agent: torch.nn.Module) -> None:
    env = _env(kind="corridor", steps=40, batch=4)
    frontier = run_method_episodes(agent, env, METHODS["frontier-gt"], seed=2)
    random = run_method_episodes(agent, env, METHODS["random"], seed=2)
    assert frontier.collisions[:, -1].sum() < random.collisions[:, -1].sum()
    # On ground-truth maps its plans avoid what the camera saw: refused moves are rare (Table 1: 0.1 per episode).
    assert frontier.collisions[:, -1].sum() <= 1
    assert frontier.score_m2[:, -1].mean() > random.score_m2[:, -1].mean()


def test_cli_writes_json_tables_and_figures(tmp_path: Path) -> None:
    evaluate.main(["--methods", "ours", "random", "frontier", "--starts", "2", "--batch", "2", "--buildings", "2",
                   "--noise-starts", "2", "--split", "val", "--workers", "1", "--no-progress",
                   "--override", "train.episode_steps=6", "--out", str(tmp_path)])
    payload = json.loads((tmp_path / "evaluation.json").read_text())
    prov = payload["provenance"]
    for key in ("git_commit", "checkpoint_sha256", "preset_sha256", "command", "machine", "date"):
        assert prov[key], key
    assert prov["machine"]["cpu"] and "avx2" in prov["machine"]
    assert len(prov["checkpoint_sha256"]) == 64
    table = payload["table1"]
    assert set(table) == {"ours", "random", "frontier"}
    assert table["ours"]["room"]["episodes"] == 2
    assert "difference_vs_ours_m2" in table["frontier"]["corridor"]
    assert len(table["random"]["room"]["curves"]["coverage_pct"]["mean"]) == 7
    assert set(payload["noise"]) == {row.name for row in evaluate.NOISE_ROWS}
    for name in ("tables.md", "curves.png", "maps.png", "worst.png"):
        assert (tmp_path / name).stat().st_size > 0, name
    assert "| frontier |" in (tmp_path / "tables.md").read_text()


@pytest.mark.parametrize("argv, message", [
    (["--methods", "nonsense"], "invalid choice"),
    (["--checkpoint", "/nonexistent.pt"], "does not exist"),
    (["--override", "camera.nofield=3"], "unknown preset field"),
    (["--override", "camera.width=abc"], "preset field 'camera.width' must be int, got 'abc'"),
    (["--starts", "0"], "at least 1"),
    (["--replace"], "--replace needs --merge"),
    (["--carry-over", "a.json", "--merge", "b.json"], "cannot be merged into another"),
    (["--carry-over", "/nonexistent.json"], "cannot read --carry-over"),
])
def test_bad_input_is_one_line_and_exit_2(argv: list[str], message: str, tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_info:
        evaluate.main([*argv, "--out", str(tmp_path), "--no-progress"])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert message in err
    assert "Traceback" not in err
    assert not (tmp_path / "evaluation.json").exists()


def test_a_merge_that_cannot_be_made_is_refused_before_the_run(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    base = Path(__file__).parents[2] / "benchmarks/results/evaluation.json"
    monkeypatch.setattr(evaluate, "_worker_init", lambda *args: pytest.fail("a job ran"))
    for argv, message in ((["--starts", "2"], "protocol starts_per_kind"), ([], "'depth-lstm' is in both runs")):
        with pytest.raises(SystemExit) as exit_info:
            evaluate.main(["--methods", "depth-lstm", *argv, "--workers", "1", "--no-progress", "--merge", str(base),
                           "--out", str(tmp_path)])
        assert exit_info.value.code == 2
        assert message in capsys.readouterr().err
    with pytest.raises(SystemExit) as exit_info:  # the same for rows carried over from an earlier run
        evaluate.main(["--methods", "ours", "random", "--starts", "2", "--workers", "1", "--no-progress",
                       "--carry-over", str(base), "--out", str(tmp_path)])
    assert exit_info.value.code == 2
    assert "cannot carry over: protocol starts_per_kind" in capsys.readouterr().err
    assert not (tmp_path / "evaluation.json").exists()


def test_json_is_written_atomically(tmp_path: Path) -> None:
    path = tmp_path / "evaluation.json"
    evaluate.write_json_atomically({"a": 1}, path)

    class Unserialisable:
        pass

    with pytest.raises(TypeError):
        evaluate.write_json_atomically({"a": Unserialisable()}, path)
    assert json.loads(path.read_text()) == {"a": 1}, "a failed write leaves the previous file"
    assert [p.name for p in tmp_path.iterdir()] == ["evaluation.json"]


def test_the_shipped_model_scores_what_table_1_records(agent: torch.nn.Module) -> None:
    """Round 0 of ours from rooms exactly as `explore-evaluate` runs it scores what the committed
    benchmarks/results/evaluation.json records for those 25 starts: to the rounding of the JSON on a CPU with the
    same vector unit as the one that made it, the mean within 15% on another (its float rounding can tip one
    sampled action, and the episode goes elsewhere from there)."""
    from semantic_exploration.hardware import capability

    payload = json.loads((Path(__file__).parents[2] / "benchmarks/results/evaluation.json").read_text())
    protocol, recorded = payload["protocol"], payload["table1"]["ours"]["room"]["per_episode"]
    batch = protocol["batch"]
    env = ExplorationVectorEnv(LITE, num_envs=batch, split=protocol["split"], start_kind="room",
                               building_pool=protocol["buildings"])
    episodes = run_method_episodes(agent, env, METHODS["ours"], protocol["seed"])
    assert list(episodes.building_seed) == recorded["building_seed"][:batch]
    scores, expected = episodes.score_m2[:, -1], np.asarray(recorded["score_m2"][:batch])
    if capability()["aten_cpu_capability"] == payload["provenance"]["machine"]["aten_cpu_capability"]:
        np.testing.assert_allclose(scores, expected, atol=0.01)
    else:
        assert abs(scores.mean() - expected.mean()) <= 0.15 * expected.mean()
