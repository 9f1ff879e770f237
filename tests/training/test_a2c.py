"""A2C: n-step returns and GAE, gradients into the segmenter, finite losses, exact resume, clear checkpoint errors."""

import math
from pathlib import Path

import pytest
import torch

from semantic_exploration.agent import build_agent
from semantic_exploration.baselines.learned import AGENT_BUILDERS, build_method_agent
from semantic_exploration.checkpoint import CheckpointError, load_agent_part, load_checkpoint, save_checkpoint
from semantic_exploration.cli import preset_with_overrides
from semantic_exploration.config import LITE
from semantic_exploration.hardware import resolve_precision
from semantic_exploration.training.a2c import Args, gae_advantages, n_step_returns, train
from semantic_exploration.training.metrics import read_jsonl

TINY = [
    "camera.width=32",
    "camera.height=32",
    "map.size_cells=161",
    "map.crop_cells=33",
    "train.num_envs=2",
    "train.n_steps=4",
    "train.episode_steps=8",
]
STEPS_PER_UPDATE = 2 * 4


def tiny_args(run_dir: Path, updates: int, **changes: object) -> Args:
    """A run of ``updates`` tiny updates, no progress bar, validation on 2 robots at the end only."""
    fields: dict[str, object] = {
        "override": list(TINY),
        "total_steps": updates * STEPS_PER_UPDATE,
        "building_pool": 1,
        "run_dir": str(run_dir),
        "checkpoint_every": 2,
        "eval_every": 0,
        "eval_envs": 2,
        "eval_buildings": 1,
        "threads": 1,
        "progress": False,
    }
    fields.update(changes)
    return Args(**fields)  # type: ignore[arg-type]


def test_n_step_returns_by_hand() -> None:
    rewards = torch.tensor([[1.0, 0.0], [2.0, 0.0], [3.0, 1.0]])
    ended = torch.tensor([[False, False], [True, False], [False, False]])
    bootstrap = torch.tensor([10.0, 4.0])
    returns = n_step_returns(rewards, ended, bootstrap, gamma=0.5)
    # Robot 0: R2 = 3 + 0.5 * 10 = 8; the episode ends after step 1, so R1 = 2; R0 = 1 + 0.5 * 2 = 2.
    # Robot 1: R2 = 1 + 0.5 * 4 = 3; R1 = 0 + 0.5 * 3 = 1.5; R0 = 0.75.
    assert torch.allclose(returns, torch.tensor([[2.0, 0.75], [2.0, 1.5], [8.0, 3.0]]))


def test_gae_by_hand_and_lambda_one_is_the_n_step_advantage() -> None:
    rewards = torch.tensor([[1.0, 0.0], [2.0, 0.0], [3.0, 1.0]])
    values = torch.tensor([[0.5, 1.0], [1.0, 2.0], [4.0, 0.0]])
    ended = torch.tensor([[False, False], [True, False], [False, False]])
    bootstrap = torch.tensor([10.0, 4.0])
    plain = n_step_returns(rewards, ended, bootstrap, gamma=0.5) - values
    assert torch.equal(gae_advantages(rewards, values, ended, bootstrap, gamma=0.5, lam=1.0), plain)
    # lam = 0: one-step TD errors. Robot 0, step 1 ends its episode: delta = 2 - 1 = 1.
    td = gae_advantages(rewards, values, ended, bootstrap, gamma=0.5, lam=0.0)
    assert torch.allclose(td, torch.tensor([[1.0 + 0.5 * 1.0 - 0.5, 0.5 * 2.0 - 1.0], [1.0, 0.0 - 2.0],
                                            [3.0 + 5.0 - 4.0, 1.0 + 2.0]]))
    # Any lam by hand, robot 1: A2 = 3, A1 = -2 + 0.5 * 0.5 * 3 = -1.25, A0 = 0 + 0.25 * -1.25 = -0.3125.
    half = gae_advantages(rewards, values, ended, bootstrap, gamma=0.5, lam=0.5)
    assert torch.allclose(half[:, 1], torch.tensor([-0.3125, -1.25, 3.0]))
    # The general recursion at lam -> 1 agrees with the n-step advantage (not the exact branch).
    assert torch.allclose(gae_advantages(rewards, values, ended, bootstrap, gamma=0.5, lam=0.999999), plain,
                          atol=1e-4)


def test_policy_loss_alone_trains_the_segmenter(tmp_path: Path) -> None:
    only_policy = ["train.seg_coef=0", "train.value_coef=0", "train.entropy_coef=0"]
    # Same seed as the run: the weights the run starts from.
    initial = build_agent(preset_with_overrides("lite", TINY), seed=0)
    before = {name: value.clone() for name, value in initial.segmenter.named_parameters()}
    agent = train(tiny_args(tmp_path / "run", 1, override=TINY + only_policy))["agent"]
    # Adam moves a parameter only where its gradient is non-zero: any change proves the policy gradient got there.
    changed = [name for name, value in agent.segmenter.named_parameters() if not torch.equal(value, before[name])]
    assert "classifier.weight" in changed
    assert any(name.startswith("backbone.") for name in changed)


def test_one_update_logs_finite_losses_curves_and_a_checkpoint(tmp_path: Path) -> None:
    train(tiny_args(tmp_path, 2))
    records = read_jsonl(tmp_path / "train.jsonl")
    updates = [r for r in records if r["kind"] == "update"]
    assert [r["update"] for r in updates] == [1, 2]
    losses = ("loss", "policy_loss", "value_loss", "entropy", "seg_ce")
    for key in (*losses, "reward", "steps_per_s", "explored_m2_per_step"):
        assert math.isfinite(updates[-1][key]), key
    assert updates[-1]["entropy"] > 0
    # One tiny update is 4 steps, an episode 8: the second update ends every robot's episode.
    episodes = [r for r in records if r["kind"] == "episodes"]
    assert [(r["update"], r["count"]) for r in episodes] == [(2, 2)]
    assert any(r["kind"] == "val" and math.isfinite(r["return"]) for r in records)
    validation = next(r for r in records if r["kind"] == "val")
    assert validation["score_m2_low"] <= validation["score_m2"] <= validation["score_m2_high"]
    assert (tmp_path / "reward.png").stat().st_size > 0
    payload = torch.load(tmp_path / "checkpoint_0000002.pt", weights_only=True)
    assert payload["update"] == 2 and payload["step"] == 2 * STEPS_PER_UPDATE
    assert payload["precision"] == resolve_precision(LITE.train.precision, "cpu")  # 'auto' resolved, as it trained
    prefixes = {key.split(".")[0] for key in payload["model"]}
    assert prefixes == {"segmenter", "policy"}


def test_learning_rate_and_entropy_bonus_decay_linearly(tmp_path: Path) -> None:
    schedules = ["train.learning_rate=1e-3", "train.lr_final_fraction=0", "train.entropy_coef=0.04",
                 "train.entropy_final_fraction=0.5"]
    train(tiny_args(tmp_path, 4, override=TINY + schedules))
    updates = [r for r in read_jsonl(tmp_path / "train.jsonl") if r["kind"] == "update"]
    assert [r["learning_rate"] for r in updates] == pytest.approx([1e-3, 0.75e-3, 0.5e-3, 0.25e-3])
    assert [r["entropy_coef"] for r in updates] == pytest.approx([0.04, 0.035, 0.03, 0.025])
    # A schedule planned over twice the steps (the run a wall-clock budget stopped halfway) decays half as fast.
    train(tiny_args(tmp_path / "longer", 2, override=TINY + schedules, schedule_steps=4 * STEPS_PER_UPDATE))
    updates = [r for r in read_jsonl(tmp_path / "longer" / "train.jsonl") if r["kind"] == "update"]
    assert [r["learning_rate"] for r in updates] == pytest.approx([1e-3, 0.75e-3])


def test_resume_reproduces_the_straight_run(tmp_path: Path) -> None:
    straight = train(tiny_args(tmp_path / "straight", 4))["agent"].state_dict()
    # The half run plans the straight run's schedule (lite's learning rate and entropy bonus decay).
    halfway = train(tiny_args(tmp_path / "half", 2, schedule_steps=4 * STEPS_PER_UPDATE))["agent"].state_dict()
    resumed = train(tiny_args(tmp_path / "resumed", 4, resume=str(tmp_path / "half" / "checkpoint_0000002.pt")))
    assert resumed["updates"] == 4
    state = resumed["agent"].state_dict()
    assert all(torch.equal(state[k], straight[k]) for k in straight)
    assert not all(torch.equal(halfway[k], straight[k]) for k in straight)


def test_resume_continues_the_decaying_schedules(tmp_path: Path) -> None:
    # The checkpoint halfway through a 4-update run is what a run killed there leaves behind.
    decaying = TINY + ["train.lr_final_fraction=0.2", "train.entropy_final_fraction=0.5"]
    decaying += ["train.learning_rate=3e-4"]
    straight = train(tiny_args(tmp_path / "straight", 4, override=decaying))["agent"].state_dict()
    halfway = tmp_path / "straight" / "checkpoint_0000002.pt"
    resumed = train(tiny_args(tmp_path / "resumed", 4, override=decaying, resume=str(halfway)))["agent"].state_dict()
    assert all(torch.equal(resumed[k], straight[k]) for k in straight)
    records = read_jsonl(tmp_path / "resumed" / "train.jsonl")
    assert [r["learning_rate"] for r in records if r["kind"] == "update"] == pytest.approx([1.8e-4, 1.2e-4])


def test_bad_checkpoints_are_named(tmp_path: Path) -> None:
    train(tiny_args(tmp_path / "run", 2))
    good = tmp_path / "run" / "checkpoint_0000002.pt"
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"no checkpoint here")
    with pytest.raises(CheckpointError, match="corrupt"):
        train(tiny_args(tmp_path / "a", 4, resume=str(junk)))
    with pytest.raises(CheckpointError, match=r"map\.crop_cells: checkpoint 33, configured 31"):
        train(tiny_args(tmp_path / "b", 4, resume=str(good), override=TINY + ["map.crop_cells=31"]))
    with pytest.raises(CheckpointError, match="num_envs: checkpoint 2, configured 3"):
        train(tiny_args(tmp_path / "c", 4, resume=str(good), num_envs=3))
    segmenter_only = load_checkpoint(good)
    segmenter_only["kind"] = "pretrain_seg"
    save_checkpoint(tmp_path / "seg.pt", segmenter_only)
    with pytest.raises(CheckpointError, match="init-from"):
        train(tiny_args(tmp_path / "d", 4, resume=str(tmp_path / "seg.pt")))


def test_pretrain_steps_start_from_a_pretrained_segmenter(tmp_path: Path) -> None:
    agent = train(tiny_args(tmp_path, 0, pretrain_steps=2))["agent"]
    pretrained = build_agent(preset_with_overrides("lite", TINY), seed=0)
    load_agent_part(pretrained.segmenter, tmp_path / "segmenter.pt", pretrained.preset, "segmenter")
    assert all(torch.equal(a, b) for a, b in zip(agent.segmenter.state_dict().values(),
                                                 pretrained.segmenter.state_dict().values(), strict=True))
    untrained = build_agent(preset_with_overrides("lite", TINY), seed=0)
    assert not torch.equal(agent.segmenter.classifier.weight, untrained.segmenter.classifier.weight)


LEARNED = [name for name in AGENT_BUILDERS if name != "ours"]
PARTS = {
    "rgb-lstm": {"policy"},
    "depth-lstm": {"policy"},
    "depth-lstm-8m": {"policy"},
    "projecting-features": {"segmenter", "policy"},
    "cnn-projection": {"segmenter", "policy", "projection_net"},
}


@pytest.mark.parametrize("method", LEARNED)
def test_one_update_of_each_learned_method_changes_all_its_networks(tmp_path: Path, method: str) -> None:
    preset = preset_with_overrides("lite", TINY)
    before = {k: v.clone() for k, v in build_method_agent(method, preset, seed=0).state_dict().items()}
    agent = train(tiny_args(tmp_path, 2, method=method))["agent"]
    after = agent.state_dict()
    assert {key.split(".")[0] for key in after} == PARTS[method]
    changed = {key.split(".")[0] for key in before if not torch.equal(before[key], after[key])}
    assert changed == PARTS[method]
    records = read_jsonl(tmp_path / "train.jsonl")
    assert all(math.isfinite(r["loss"]) for r in records if r["kind"] == "update")
    checkpoint = tmp_path / "checkpoint_0000002.pt"
    assert load_checkpoint(checkpoint)["method"] == method
    reloaded = build_method_agent(method, preset, checkpoint=str(checkpoint)).state_dict()
    assert all(torch.equal(reloaded[key], after[key]) for key in after)


def test_recurrent_resume_reproduces_the_straight_run(tmp_path: Path) -> None:
    # Episodes of 6 steps in rollouts of 4: episodes end inside rollouts, so the LSTM state is zeroed mid-rollout
    # and carried over rollout boundaries; a segment (3 updates, 12 steps) is two whole episodes.
    override = [*TINY, "train.episode_steps=6"]
    changes = {"method": "rgb-lstm", "override": override, "checkpoint_every": 3}
    straight = train(tiny_args(tmp_path / "straight", 6, **changes))["agent"].state_dict()
    train(tiny_args(tmp_path / "half", 3, schedule_steps=6 * STEPS_PER_UPDATE, **changes))
    resumed = train(tiny_args(tmp_path / "resumed", 6, resume=str(tmp_path / "half" / "checkpoint_0000003.pt"),
                              **changes))["agent"].state_dict()
    assert all(torch.equal(resumed[k], straight[k]) for k in straight)


def test_a_checkpoint_of_another_method_is_refused(tmp_path: Path) -> None:
    train(tiny_args(tmp_path / "run", 1, method="rgb-lstm"))
    checkpoint = tmp_path / "run" / "checkpoint_0000001.pt"
    with pytest.raises(CheckpointError, match="method: checkpoint 'rgb-lstm', configured 'depth-lstm'"):
        train(tiny_args(tmp_path / "b", 2, method="depth-lstm", resume=str(checkpoint)))
    with pytest.raises(CheckpointError, match="holds a 'rgb-lstm' agent, not a 'cnn-projection' one"):
        build_method_agent("cnn-projection", preset_with_overrides("lite", TINY), checkpoint=str(checkpoint))


@pytest.mark.parametrize(("argv", "error"), [
    (["--method", "lstm-of-dreams"], "unknown --method 'lstm-of-dreams'; one of ours,"),
    (["--preset", "huge"], "unknown preset 'huge'; known presets: paper, lite"),
    (["--override", "map.nope=3"], "unknown preset field 'map.nope'"),
    (["--override", "train.learning_rate=fast"], "preset field 'train.learning_rate' must be float, got 'fast'"),
    (["--total-steps", "-5"], "--total-steps must be at least 1, got -5"),
    (["--num-envs", "-1"], "--num-envs must be at least 0, got -1"),
    (["--building-pool", "0"], "--building-pool must be at least 1, got 0"),
    (["--max-minutes", "-1"], "--max-minutes must be at least 0, got -1"),
])  # fmt: skip
def test_settings_no_run_can_start_with_are_one_usage_error(
    argv: list[str], error: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from semantic_exploration.training.a2c import main

    with pytest.raises(SystemExit) as exit_info:
        main([*argv, "--run-dir", str(tmp_path / "run")])
    assert exit_info.value.code == 2
    assert f"explore-train: error: {error}" in capsys.readouterr().err
    assert not (tmp_path / "run").exists()  # refused before anything is written
