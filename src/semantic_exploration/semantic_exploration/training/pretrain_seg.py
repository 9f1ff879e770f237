"""explore-pretrain-seg: supervised pre-training of the segmentation network on simulator frames.

Robots wander the ``train`` buildings with uniformly random actions (short episodes, so the starts and
buildings vary a lot); every step yields a batch of RGB frames with their super-class labels. Loss:
cross-entropy weighted per class by median-frequency balancing (weights from the label counts of the first
batches, so rare clutter is not drowned by walls and floor), Adam. Pixel accuracy and floor IoU are measured
on a fixed set of frames from ``val`` buildings. The checkpoint has the training checkpoint's format with
only the ``segmenter.*`` weights, for ``explore-train --init-from``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch import nn
from torch.nn.functional import cross_entropy

from semantic_exploration.actions import NUM_ACTIONS
from semantic_exploration.checkpoint import preset_fingerprint, save_checkpoint
from semantic_exploration.cli import check_at_least, parse_dataclass_args, preset_with_overrides
from semantic_exploration.config import MapConfig, Preset
from semantic_exploration.perception import (
    FLOOR_CLASS,
    build_segmenter,
    floor_confidence,
    predicted_classes,
    rgb_to_input,
)
from semantic_exploration.sim.env import ExplorationVectorEnv
from semantic_exploration.training.metrics import JsonlLog, ProgressBar

KIND = "pretrain_seg"
"""``kind`` entry of the checkpoints written here."""


@dataclass
class PretrainArgs:
    """One pre-training run."""

    preset: str = "lite"
    """Preset name ('lite' or 'paper'); its network section decides the segmenter."""
    override: list[str] = field(default_factory=list)
    """Preset overrides 'section.field=value' (e.g. camera.width=32)."""
    steps: int = 3000
    """Optimiser steps (one batch of num_envs frames each)."""
    num_envs: int = 32
    """Robots rendering in parallel: the batch size."""
    episode_steps: int = 25
    """Random-walk episode length: short, so new starts (and buildings) come often."""
    building_pool: int = 16
    """Train buildings to draw episodes from."""
    learning_rate: float = 1e-3
    """Adam learning rate."""
    class_weighted: bool = True
    """Weight the cross-entropy by median-frequency balancing."""
    eval_every: int = 250
    """Optimiser steps between validations."""
    eval_batches: int = 4
    """Batches of num_envs val frames in the fixed validation set."""
    seed: int = 0
    """Seed of the weights, the env and the random actions."""
    device: str = "cpu"
    """'cpu' or 'cuda'."""
    out: str = "runs/pretrain_seg/segmenter.pt"
    """Checkpoint to write (a log pretrain.jsonl goes next to it); empty: write nothing."""
    threads: int = 2
    """torch intra-op threads."""
    progress: bool = True
    """Draw a progress bar with ETA on stderr."""


def median_frequency_weights(labels: torch.Tensor, num_classes: int) -> torch.Tensor:
    """Per-class weights median(freq) / freq_c of integer labels; classes never seen get weight 1."""
    counts = torch.bincount(labels.reshape(-1).long(), minlength=num_classes).double()
    present = counts > 0
    frequency = counts / counts.sum()
    weights = torch.ones(num_classes, dtype=torch.float64)
    weights[present] = frequency[present].median() / frequency[present]
    return weights.float()


def segmentation_metrics(
    logits: torch.Tensor, labels: torch.Tensor, threshold: float = MapConfig.free_threshold
) -> dict[str, float]:
    """Pixel accuracy and floor IoU of logits [B, C, H, W] against labels [B, H, W], and the floor as the BEM
    sees it: precision and recall of the pixels whose floor confidence exceeds ``threshold``
    (``map.free_threshold``), and how many non-floor pixels per image pass it (what becomes falsely free)."""
    predicted = predicted_classes(logits)
    labels = labels.to(predicted.device).long()
    floor_predicted, floor_true = predicted == FLOOR_CLASS, labels == FLOOR_CLASS
    union = (floor_predicted | floor_true).sum().item()
    confident = floor_confidence(logits) > threshold
    confident_count, true_count = confident.sum().item(), floor_true.sum().item()
    confident_floor = (confident & floor_true).sum().item()
    return {
        "pixel_accuracy": (predicted == labels).float().mean().item(),
        "floor_iou": (floor_predicted & floor_true).sum().item() / union if union else 1.0,
        "floor_precision_at_threshold": confident_floor / confident_count if confident_count else 1.0,
        "floor_recall_at_threshold": confident_floor / true_count if true_count else 1.0,
        "false_floor_pixels_per_image": (confident_count - confident_floor) / labels.shape[0],
    }


def train_step(
    segmenter: nn.Module, optimizer: torch.optim.Optimizer, rgb: torch.Tensor, labels: torch.Tensor,
    class_weights: torch.Tensor | None,
) -> float:
    """One Adam step of (weighted) cross-entropy on a batch of uint8 RGB [B, H, W, 3] and labels [B, H, W]."""
    logits = segmenter(rgb_to_input(rgb))
    loss = cross_entropy(logits, labels.long(), weight=class_weights)
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    optimizer.step()
    return loss.item()


@torch.no_grad()
def predict(
    segmenter: nn.Module, frames: list[tuple[torch.Tensor, torch.Tensor]], device: torch.device
) -> tuple[torch.Tensor, torch.Tensor]:
    """(logits [N, C, H, W], int64 labels [N, H, W]) of all ``frames`` [(rgb, labels)], in eval mode (the
    segmenter's mode is restored)."""
    was_training = segmenter.training
    segmenter.eval()
    logits = torch.cat([segmenter(rgb_to_input(rgb.to(device))) for rgb, _ in frames])
    labels = torch.cat([labels.to(device) for _, labels in frames]).long()
    segmenter.train(was_training)
    return logits, labels


@torch.no_grad()
def evaluate(
    segmenter: nn.Module, frames: list[tuple[torch.Tensor, torch.Tensor]], device: torch.device,
    threshold: float = MapConfig.free_threshold,
) -> dict[str, float]:
    """Unweighted cross-entropy and :func:`segmentation_metrics` over ``frames`` [(rgb, labels)], eval mode."""
    logits, labels = predict(segmenter, frames, device)
    return {"ce": cross_entropy(logits, labels).item(), **segmentation_metrics(logits, labels, threshold)}


class RandomWalkFrames:
    """Batches of (rgb, labels) from an env whose robots take uniformly random actions."""

    def __init__(self, env: ExplorationVectorEnv, seed: int) -> None:
        self.env = env
        self.rng = np.random.default_rng(seed)
        self.obs, _ = env.reset(seed=seed)

    def next(self) -> tuple[torch.Tensor, torch.Tensor]:
        """The current frames, then one random step for every robot (autoreset keeps the stream going)."""
        frames = (self.obs["rgb"], self.obs["labels"])
        self.obs, *_ = self.env.step(self.rng.integers(0, NUM_ACTIONS, self.env.num_envs))
        return frames


def random_walk(
    preset: Preset, split: str, args: PretrainArgs, device: torch.device, seed: int
) -> RandomWalkFrames:
    """``args.num_envs`` robots walking at random in ``args.building_pool`` buildings of ``split``."""
    env = ExplorationVectorEnv(preset, args.num_envs, split=split, device=device,
                               building_pool=args.building_pool, episode_steps=args.episode_steps)
    return RandomWalkFrames(env, seed)


def validation_frames(
    preset: Preset, args: PretrainArgs, device: torch.device
) -> list[tuple[torch.Tensor, torch.Tensor]]:
    """The fixed validation set of a run with ``args``: ``args.eval_batches`` batches from a random walk in the
    ``val`` buildings (seed + 1), every other step, so consecutive frames are not near-duplicates."""
    stream = random_walk(preset, "val", args, device, args.seed + 1)
    return [stream.next() for _ in range(2 * args.eval_batches)][::2]


@dataclass
class PretrainResult:
    """The trained network and how well it does on the validation frames."""

    segmenter: nn.Module
    """The trained segmentation network."""
    metrics: dict[str, float]
    """Last validation metrics: ce and those of :func:`segmentation_metrics`."""


def pretrain(args: PretrainArgs) -> PretrainResult:
    """Run the pre-training (writing ``args.out`` unless it is empty)."""
    torch.set_num_threads(args.threads)
    device = torch.device(args.device)
    preset = preset_with_overrides(args.preset, args.override)
    segmenter = build_segmenter(preset.network, torch.Generator().manual_seed(args.seed)).to(device).train()
    optimizer = torch.optim.Adam(segmenter.parameters(), lr=args.learning_rate)

    # The validation frames first: their pool of buildings is dropped once they are rendered, so its packing
    # (a 256-building pool peaks near 7 GB) does not come on top of the training pool.
    val_frames = validation_frames(preset, args, device)
    train_frames = random_walk(preset, "train", args, device, args.seed)
    class_weights = None
    if args.class_weighted:
        # Estimated on training frames (these batches are not trained on; the walk just moves on).
        warmup_labels = torch.cat([train_frames.next()[1] for _ in range(4)])
        class_weights = median_frequency_weights(warmup_labels, preset.network.num_classes).to(device)

    # Without an output file (the non-zero ranks of a distributed run) nothing is written at all.
    log = JsonlLog(Path(args.out).with_name("pretrain.jsonl")) if args.out else None
    progress = ProgressBar(args.steps * args.num_envs) if args.progress else None

    def write(record: dict[str, float | str]) -> None:
        if log is not None:
            log.write(record)

    threshold = preset.map.free_threshold

    def validate() -> dict[str, float]:
        return evaluate(segmenter, val_frames, device, threshold)

    metrics = validate()
    write({"kind": "val", "step": 0, **metrics})
    for step in range(1, args.steps + 1):
        rgb, labels = train_frames.next()
        loss = train_step(segmenter, optimizer, rgb.to(device), labels.to(device), class_weights)
        write({"kind": "train", "step": step, "frames": step * args.num_envs, "ce": loss})
        if step % args.eval_every == 0 or step == args.steps:
            metrics = validate()
            write({"kind": "val", "step": step, **metrics})
        if progress is not None:
            accuracy, iou = metrics["pixel_accuracy"], metrics["floor_iou"]
            progress.update(step * args.num_envs, f"CE {loss:.3f}  val acc {accuracy:.3f}  floor IoU {iou:.3f}")
    if progress is not None:
        progress.close()
    if log is not None:
        log.close()
        save_checkpoint(Path(args.out), {
            "kind": KIND,
            "preset": preset_fingerprint(preset),
            "model": {f"segmenter.{key}": value for key, value in segmenter.state_dict().items()},
            "optimizer": optimizer.state_dict(),
            "step": args.steps * args.num_envs,
            "update": args.steps,
            "rng": {"torch_cpu": torch.get_rng_state()},
            "args": dataclasses.asdict(args),
            "val": metrics,
        })
    return PretrainResult(segmenter, metrics)


def check_args(args: PretrainArgs) -> None:
    """ValueError for settings no pre-training can start with: an unknown preset, field or value, a count below
    its least."""
    preset_with_overrides(args.preset, args.override)
    check_at_least(
        args, 1, "steps", "num_envs", "episode_steps", "building_pool", "eval_every", "eval_batches", "threads"
    )
    if not args.learning_rate > 0:
        raise ValueError(f"--learning-rate must be positive, got {args.learning_rate:g}")


def main(argv: list[str] | None = None) -> None:
    """explore-pretrain-seg entry point."""
    args = parse_dataclass_args(PretrainArgs, argv, "explore-pretrain-seg", __doc__.split("\n\n")[0], check_args)
    metrics = pretrain(args).metrics
    print(f"val pixel accuracy {metrics['pixel_accuracy']:.3f}, floor IoU {metrics['floor_iou']:.3f}, "
          f"CE {metrics['ce']:.3f}; wrote {args.out}")


if __name__ == "__main__":
    main()
