"""Segmentation pre-training: class weights, metrics, the CE going down, and a checkpoint A2C can start from."""

from pathlib import Path

import pytest
import torch

from semantic_exploration.agent import ExplorationAgent
from semantic_exploration.checkpoint import load_agent_part
from semantic_exploration.cli import preset_with_overrides
from semantic_exploration.perception import build_segmenter
from semantic_exploration.sim.env import ExplorationVectorEnv
from semantic_exploration.training.metrics import read_jsonl
from semantic_exploration.training.pretrain_seg import (
    PretrainArgs,
    RandomWalkFrames,
    median_frequency_weights,
    pretrain,
    segmentation_metrics,
    train_step,
)

TINY = ["camera.width=32", "camera.height=32", "map.size_cells=161", "map.crop_cells=33"]


def test_median_frequency_weights_by_hand() -> None:
    labels = torch.tensor([0] * 6 + [1] * 3 + [2] * 1)  # frequencies 0.6, 0.3, 0.1; class 3 absent
    weights = median_frequency_weights(labels, 4)
    assert torch.allclose(weights, torch.tensor([0.5, 1.0, 3.0, 1.0]))


def test_metrics_by_hand() -> None:
    labels = torch.tensor([[[0, 0, 1, 2]]])
    predicted = torch.tensor([[[0, 1, 0, 2]]])
    logits = torch.nn.functional.one_hot(predicted, 4).permute(0, 3, 1, 2).float()
    metrics = segmentation_metrics(logits, labels)
    assert metrics["pixel_accuracy"] == 0.5
    assert abs(metrics["floor_iou"] - 1 / 3) < 1e-9  # floor: 1 pixel in both, 3 in either


def test_metrics_at_the_bem_threshold_by_hand() -> None:
    labels = torch.tensor([[[0, 0, 1, 2]], [[0, 3, 3, 3]]])
    floor_logit = torch.tensor([[[9.0, 0.0, 9.0, 1.0]], [[9.0, 9.0, 9.0, 0.0]]])  # others 0: softmax 0.9997 at 9
    logits = torch.stack([floor_logit, *(torch.zeros_like(floor_logit),) * 3], dim=1)
    metrics = segmentation_metrics(logits, labels, threshold=0.8)
    # Above 0.8: (0, 0) floor, (0, 2) not; (1, 0) floor, (1, 1), (1, 2) not. Floor pixels: 3.
    assert metrics["floor_precision_at_threshold"] == 2 / 5
    assert metrics["floor_recall_at_threshold"] == 2 / 3
    assert metrics["false_floor_pixels_per_image"] == 3 / 2
    assert segmentation_metrics(logits, labels, threshold=0.99999)["false_floor_pixels_per_image"] == 0.0


def test_cross_entropy_falls_on_a_fixed_batch() -> None:
    torch.manual_seed(0)
    preset = preset_with_overrides("lite", TINY)
    env = ExplorationVectorEnv(preset, 4, split="train", building_pool=1)
    rgb, labels = RandomWalkFrames(env, seed=3).next()
    segmenter = build_segmenter(preset.network, torch.Generator().manual_seed(0)).train()
    optimizer = torch.optim.Adam(segmenter.parameters(), lr=3e-3)
    losses = [train_step(segmenter, optimizer, rgb, labels, None) for _ in range(8)]
    assert losses[-1] < 0.8 * losses[0], losses


def test_pretrain_writes_a_segmenter_checkpoint_for_a2c(tmp_path: Path) -> None:
    out = tmp_path / "seg.pt"
    pretrain(PretrainArgs(override=TINY, steps=3, num_envs=2, building_pool=1, eval_every=2, eval_batches=1,
                          out=str(out), threads=1, progress=False))
    records = read_jsonl(tmp_path / "pretrain.jsonl")
    assert [r["step"] for r in records if r["kind"] == "val"] == [0, 2, 3]
    assert all(0.0 <= r["floor_iou"] <= 1.0 for r in records if r["kind"] == "val")
    agent = ExplorationAgent(preset_with_overrides("lite", TINY))
    load_agent_part(agent.segmenter, out, agent.preset, "segmenter")
    written = torch.load(out, weights_only=True)["model"]
    assert torch.equal(agent.segmenter.classifier.weight, written["segmenter.classifier.weight"])


@pytest.mark.parametrize(("argv", "error"), [
    (["--preset", "huge"], "unknown preset 'huge'"),
    (["--override", "map.crop_scales=a,b"], "preset field 'map.crop_scales' must be a list of int"),
    (["--steps", "0"], "--steps must be at least 1, got 0"),
    (["--learning-rate", "0"], "--learning-rate must be positive, got 0"),
])  # fmt: skip
def test_settings_no_pretraining_can_start_with_are_one_usage_error(
    argv: list[str], error: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from semantic_exploration.training.pretrain_seg import main

    out = tmp_path / "seg" / "segmenter.pt"
    with pytest.raises(SystemExit) as exit_info:
        main([*argv, "--out", str(out)])
    assert exit_info.value.code == 2
    assert f"explore-pretrain-seg: error: {error}" in capsys.readouterr().err
    assert not out.parent.exists()
