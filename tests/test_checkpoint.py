"""Checkpoints: atomic writes, weights_only loads, clear errors."""

from pathlib import Path

import pytest
import torch
from torch import nn

from semantic_exploration.checkpoint import (
    CheckpointError,
    average_checkpoints,
    check_preset,
    load_checkpoint,
    load_module_weights,
    preset_fingerprint,
    save_checkpoint,
)
from semantic_exploration.config import LITE, with_overrides


def payload(module: nn.Module) -> dict:
    return {"preset": preset_fingerprint(LITE), "model": {f"policy.{k}": v for k, v in module.state_dict().items()}}


def test_round_trip_with_weights_only(tmp_path: Path) -> None:
    module = nn.Linear(3, 2)
    save_checkpoint(tmp_path / "c.pt", payload(module))
    loaded = load_checkpoint(tmp_path / "c.pt")
    other = nn.Linear(3, 2)
    load_module_weights(other, loaded, "policy", tmp_path / "c.pt")
    assert torch.equal(other.weight, module.weight)
    torch.load(tmp_path / "c.pt", weights_only=True)  # opens without pickled code


def test_corrupt_and_foreign_files(tmp_path: Path) -> None:
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError, match="corrupt"):
        load_checkpoint(tmp_path / "junk.pt")
    torch.save({"weights": 1}, tmp_path / "foreign.pt")
    with pytest.raises(CheckpointError, match="format"):
        load_checkpoint(tmp_path / "foreign.pt")
    with pytest.raises(CheckpointError, match="does not exist"):
        load_checkpoint(tmp_path / "missing.pt")
    good = tmp_path / "good.pt"
    save_checkpoint(good, payload(nn.Linear(3, 2)))
    good.write_bytes(good.read_bytes()[:-20])
    with pytest.raises(CheckpointError, match=str(good)):
        load_checkpoint(good)


def test_mismatches_are_named(tmp_path: Path) -> None:
    save_checkpoint(tmp_path / "c.pt", payload(nn.Linear(3, 2)))
    loaded = load_checkpoint(tmp_path / "c.pt")
    with pytest.raises(CheckpointError, match=r"map.crop_cells: checkpoint 65, configured 33"):
        check_preset(loaded, with_overrides(LITE, {"map.crop_cells": 33}), "c.pt", ("map",))
    with pytest.raises(CheckpointError, match="missing"):
        load_module_weights(nn.Sequential(nn.Linear(3, 2), nn.Linear(2, 2)), loaded, "policy", "c.pt")


def test_a_failed_write_keeps_the_old_file(tmp_path: Path) -> None:
    target = tmp_path / "c.pt"
    save_checkpoint(target, payload(nn.Linear(3, 2)))
    before = target.read_bytes()
    with pytest.raises(TypeError):
        save_checkpoint(target, {"model": object.__new__(type("Unpicklable", (), {"__reduce__": None}))})
    assert target.read_bytes() == before
    assert not list(tmp_path.glob(".c.pt.*"))


def test_a_field_added_after_the_checkpoint_passes_only_at_its_default(tmp_path: Path) -> None:
    stored = preset_fingerprint(LITE)
    del stored["train"]["lr_final_fraction"]  # as written before the field existed: it behaved as 1.0
    loaded = {"preset": stored}
    check_preset(loaded, with_overrides(LITE, {"train.lr_final_fraction": 1.0}), "c.pt", ("train",))
    with pytest.raises(CheckpointError, match=r"train.lr_final_fraction: checkpoint 1.0, configured 0.5"):
        check_preset(loaded, with_overrides(LITE, {"train.lr_final_fraction": 0.5}), "c.pt", ("train",))


def test_average_of_checkpoints(tmp_path: Path) -> None:
    modules = [nn.Sequential(nn.Linear(3, 2), nn.BatchNorm1d(2)) for _ in range(3)]
    paths = []
    for update, module in enumerate(modules, start=1):
        module[1].num_batches_tracked.fill_(10 * update)
        paths.append(tmp_path / f"c{update}.pt")
        save_checkpoint(paths[-1], {**payload(module), "method": "ours", "update": update, "step": 100 * update,
                                    "optimizer": {"state": {}}, "rng": {}})
    averaged = average_checkpoints(paths)
    weight = torch.stack([m[0].weight.detach() for m in modules]).mean(dim=0)
    assert torch.allclose(averaged["model"]["policy.0.weight"], weight)
    assert averaged["model"]["policy.1.num_batches_tracked"].item() == 30  # integers: the last checkpoint's
    assert (averaged["update"], averaged["step"]) == (3, 300)
    assert [entry["update"] for entry in averaged["averaged_from"]] == [1, 2, 3]
    assert "optimizer" not in averaged and "rng" not in averaged  # not resumable, and says so on --resume
    save_checkpoint(tmp_path / "avg.pt", averaged)
    other = nn.Sequential(nn.Linear(3, 2), nn.BatchNorm1d(2))
    load_module_weights(other, load_checkpoint(tmp_path / "avg.pt"), "policy", tmp_path / "avg.pt")
    assert torch.allclose(other[0].weight, weight)


def test_average_refuses_checkpoints_that_do_not_match(tmp_path: Path) -> None:
    save_checkpoint(tmp_path / "a.pt", {**payload(nn.Linear(3, 2)), "method": "ours"})
    save_checkpoint(tmp_path / "b.pt", {**payload(nn.Linear(4, 2)), "method": "ours"})
    save_checkpoint(tmp_path / "c.pt", {**payload(nn.Linear(3, 2)), "method": "rgb-lstm"})
    with pytest.raises(CheckpointError, match="other weights"):
        average_checkpoints([tmp_path / "a.pt", tmp_path / "b.pt"])
    with pytest.raises(CheckpointError, match="another method"):
        average_checkpoints([tmp_path / "a.pt", tmp_path / "c.pt"])
    with pytest.raises(CheckpointError, match="no checkpoints"):
        average_checkpoints([])
