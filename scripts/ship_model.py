"""Ship a trained checkpoint as a package model: the checkpoint of the best validation return of a run, with the
record of how it was trained (command, seed, env steps, wall time) stored in it, and its reward curve beside it.

    .venv/bin/python scripts/ship_model.py runs/baselines/rgb-lstm --name lite-rgb-lstm

The selection rule: the highest in-training validation score (the paper's m^2, ``val`` records of train.jsonl,
validation buildings only), or for runs that logged no score the highest validation return (how ``lite.pt`` was
chosen). The run's budget is its env steps and wall time to its last
checkpoint (from the updates' ``wall_s``, or for runs logged before that field from the birth time of ``RUN.log``
beside the run directory); a resumed run's processes add up.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
from pathlib import Path

from semantic_exploration.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from semantic_exploration.hardware import capability
from semantic_exploration.training.metrics import read_jsonl

MAX_BYTES = 20_000_000
"""The most a shipped model may take."""
MODELS = Path(__file__).resolve().parents[1] / "src" / "semantic_exploration" / "semantic_exploration" / "models"


def run_wall_s(run_dir: Path, checkpoint: Path, records: list[dict]) -> float:
    """Seconds from the run's start to ``checkpoint`` being written."""
    logged = [r["wall_s"] for r in records if r.get("kind") == "update" and "wall_s" in r]
    log = run_dir.with_suffix(".log")
    if not logged and log.exists():
        started = os.stat(log).st_birthtime if hasattr(os.stat(log), "st_birthtime") else None
        if started is None:  # Linux: statx birth time via the stat command
            import subprocess

            started = float(subprocess.run(["stat", "-c", "%W", str(log)], capture_output=True, text=True,
                                           check=True).stdout)
        return checkpoint.stat().st_mtime - started
    # A resumed run logs on into the same train.jsonl with its clock restarted: add up the processes' times.
    update = int(load_checkpoint(checkpoint)["update"])
    total, previous = 0.0, 0.0
    for record in (r for r in records if r.get("kind") == "update" and "wall_s" in r):
        if record["wall_s"] < previous:
            total += previous
        previous = record["wall_s"]
        if record["update"] == update:
            break
    return total + previous


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("--name", required=True, help="model name: models/NAME.pt (e.g. lite-rgb-lstm)")
    parser.add_argument("--command", default="", help="the training command, recorded in the model")
    parser.add_argument("--metric", choices=("auto", "score_m2", "return"), default="auto",
                        help="validation metric to select by (auto: score_m2 where the run logged it)")
    parser.add_argument("--update", type=int, default=0,
                        help="ship this update's checkpoint (one chosen with explore-evaluate --split val) instead")
    parser.add_argument("--checkpoint", type=Path, default=None,
                        help="ship this file (e.g. an average of the run's checkpoints, average_checkpoints.py)")
    parser.add_argument("--selected-by", default="",
                        help="with --update or --checkpoint: how it was chosen, recorded in the model")
    ns = parser.parse_args(argv)
    records = read_jsonl(ns.run_dir / "train.jsonl")
    validations = [r for r in records if r.get("kind") == "val"]
    if not validations:
        parser.error(f"{ns.run_dir} has no validation records")
    # The paper's score on the validation buildings where the run logged it, else the validation return.
    metric = ns.metric
    if metric == "auto":
        metric = "score_m2" if all("score_m2" in r for r in validations) else "return"
    best = max(validations, key=lambda r: r[metric])
    selected_by = f"highest validation {metric} of the run (train.jsonl 'val' records)"
    if ns.update:
        best, selected_by = {"update": ns.update}, ns.selected_by or f"update {ns.update}, chosen by hand"
    checkpoint = ns.run_dir / f"checkpoint_{best['update']:07d}.pt"
    if ns.checkpoint is not None:
        checkpoint, selected_by = ns.checkpoint, ns.selected_by or f"{ns.checkpoint}, chosen by hand"
    try:
        payload = load_checkpoint(checkpoint)
    except CheckpointError as error:
        sys.exit(f"ship_model: {error}")
    last_update = max(r["update"] for r in records if r.get("kind") == "update")
    last_checkpoint = ns.run_dir / (ns.run_dir / "latest.txt").read_text().strip()
    payload["training"] = {
        "command": ns.command,
        "seed": payload["args"]["seed"],
        "precision": payload.get("precision", "not recorded"),  # older checkpoints lack it
        "method": payload.get("method", "ours"),
        "env_steps": int(payload["step"]),
        "run_env_steps": int(last_update * payload["step"] / max(payload["update"], 1)),
        "run_wall_s": round(run_wall_s(ns.run_dir, last_checkpoint, records), 1),
        "machine": "{cpu}, {cores} cores, {vector}, torch {torch}".format(**{**capability(), "vector": ", ".join(
            name for name in ("avx2", "avx512", "amx") if capability().get(name)) or "no AVX2"}),
        "selected_by": selected_by,
        "validation": {int(r["update"]): round(float(r[metric]), 2) for r in validations},
    }
    if "averaged_from" in payload:
        payload["training"]["averaged_updates"] = [int(entry["update"]) for entry in payload["averaged_from"]]
    if "optimizer" not in payload:
        payload["training"]["resumable"] = False
    out = MODELS / f"{ns.name}.pt"
    save_checkpoint(out, {k: v for k, v in payload.items() if k != "format"})
    if out.stat().st_size > MAX_BYTES:
        # Adam's two moments are twice the weights: without them the model still loads and evaluates by name,
        # and training can start from it (--init-from), but --resume cannot continue it.
        payload["training"]["resumable"] = False
        save_checkpoint(out, {k: v for k, v in payload.items() if k not in ("format", "optimizer")})
    if (ns.run_dir / "reward.png").exists():
        shutil.copyfile(ns.run_dir / "reward.png", MODELS / f"{ns.name}_reward.png")
    size_mb = out.stat().st_size / 1e6
    training = payload["training"]
    print(f"{out}: update {payload['update']} of {last_update}, {payload['step']} env steps; the run: "
          f"{training['run_env_steps']} env steps in {training['run_wall_s'] / 60:.1f} min; {size_mb:.1f} MB")
    if out.stat().st_size > MAX_BYTES:
        sys.exit(f"ship_model: {out} is {size_mb:.1f} MB, over the 20 MB a shipped model may take")


if __name__ == "__main__":
    main()
