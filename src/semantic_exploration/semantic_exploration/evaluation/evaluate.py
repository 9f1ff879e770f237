"""explore-evaluate: the paper's Table 1 and noise tables on held-out buildings, with classical frontier exploration.

Every method runs from the same starts (same env seeds): ``--starts`` per start kind (rooms, corridors) drawn over
``--buildings`` buildings of ``--split``. Each step of each episode is measured: the paper's score (correctly free
minus falsely free m^2), both areas, %Cov (the share of the free area reachable from the start that the map marks
free) and collisions. Means come with 95% intervals from a bootstrap over buildings, and every method with its
paired difference to ``ours`` on the same starts. The noise tables rerun ``ours``, ``frontier`` and ``random``
with odometry noise (no retraining). Writes one JSON (atomically), Markdown tables and PNG figures.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import hashlib
import json
import os
import platform
import shutil
import subprocess
import sys
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import torch

from semantic_exploration.agent import build_agent
from semantic_exploration.baselines.learned import build_method_agent
from semantic_exploration.checkpoint import (
    CheckpointError,
    load_checkpoint,
    preset_field_default,
    preset_fingerprint,
    resolve_checkpoint,
    with_agent_input_fields,
)
from semantic_exploration.cli import check_at_least, parse_override
from semantic_exploration.config import Preset, get_preset, with_overrides
from semantic_exploration.evaluation.methods import METHODS, get_method
from semantic_exploration.evaluation.rollout import MethodEpisodes, run_method_episodes
from semantic_exploration.evaluation.statistics import curve_band, interval, ratio_interval
from semantic_exploration.hardware import capability, cpu_time_split, steal_fraction
from semantic_exploration.sim.env import ExplorationVectorEnv

START_KINDS = ("room", "corridor")
TABLE1_METHODS = ("ours", "ours-gt", "random", "random-seg", "frontier", "frontier-gt", "rgb-lstm", "depth-lstm",
                  "depth-lstm-8m", "projecting-features", "cnn-projection")
NOISE_METHODS = ("ours", "frontier", "random")


@dataclass(frozen=True)
class NoiseRow:
    """One row of the paper's noise tables: per-step odometry errors (Gaussian, mean and std)."""

    name: str
    trans_mean_cm: float = 0.0
    trans_std_cm: float = 0.0
    rot_mean_deg: float = 0.0
    rot_std_deg: float = 0.0

    def overrides(self) -> dict[str, object]:
        """Preset overrides of this row."""
        return {
            "robot.odom_trans_mean_m": self.trans_mean_cm / 100,
            "robot.odom_trans_std_m": self.trans_std_cm / 100,
            "robot.odom_rot_mean_deg": self.rot_mean_deg,
            "robot.odom_rot_std_deg": self.rot_std_deg,
        }


NOISE_ROWS = (
    NoiseRow("translation 0/3 cm", trans_std_cm=3),
    NoiseRow("translation 0/5 cm", trans_std_cm=5),
    NoiseRow("translation 2/3 cm", trans_mean_cm=2, trans_std_cm=3),
    NoiseRow("translation 2/5 cm", trans_mean_cm=2, trans_std_cm=5),
    NoiseRow("orientation 0/0.5 deg", rot_std_deg=0.5),
    NoiseRow("orientation 0.2/0.5 deg", rot_mean_deg=0.2, rot_std_deg=0.5),
    NoiseRow("orientation 0/0.5 deg + translation 0/2 cm", trans_std_cm=2, rot_std_deg=0.5),
    NoiseRow("orientation 0.2/0.5 deg + translation 0/2 cm", trans_std_cm=2, rot_mean_deg=0.2, rot_std_deg=0.5),
)
"""The paper's Tables 2-3 (the 0/0 rows are Table 1). Translation error: along each executed move (its length),
not on turns or refused moves; orientation error: on every step, turns included (sim/robot.py Odometry)."""


@dataclass(frozen=True)
class Job:
    """One batch of episodes: a method from one start kind under one noise row, one seed round."""

    method: str
    kind: str
    noise: str
    round_index: int
    overrides: tuple[tuple[str, object], ...]
    keep_maps: bool


@dataclass
class SuiteArgs:
    """What one evaluation run does."""

    preset: str = "lite"
    checkpoint: str = "shipped"
    methods: tuple[str, ...] = TABLE1_METHODS
    split: str = "test"
    starts: int = 200
    buildings: int = 20
    batch: int = 25
    seed: int = 0
    overrides: dict[str, object] = field(default_factory=dict)
    baseline_checkpoints: dict[str, str] = field(default_factory=dict)
    """Checkpoint setting per learned baseline (method -> 'shipped' or a file); absent: the shipped one."""
    noise_tables: bool = True
    noise_starts: int = 50
    workers: int = 1
    threads: int = 1
    progress: bool = True


# --- running -------------------------------------------------------------------------------------------------

_WORKER: dict[str, Any] = {}


def _worker_init(
    preset: Preset, checkpoint: str | None, split: str, buildings: int, batch: int, threads: int, seed: int,
    baseline_checkpoints: dict[str, str] | None = None,
) -> None:
    torch.set_num_threads(threads)
    cv2.setNumThreads(threads)  # the frontier planner's small images gain nothing from OpenCV's pool
    _WORKER.update(
        preset=preset,
        checkpoint=checkpoint,
        split=split,
        buildings=buildings,
        batch=batch,
        seed=seed,
        envs={},
        agents={
            "ours": build_agent(preset, seed=seed, checkpoint=checkpoint),
            **{
                name: build_method_agent(name, preset, seed, path)
                for name, path in (baseline_checkpoints or {}).items()
            },
        },
    )


def _run_job(job: Job) -> dict[str, Any]:
    preset = with_overrides(_WORKER["preset"], dict(job.overrides))
    key = (job.kind, job.overrides)
    if key not in _WORKER["envs"]:
        _WORKER["envs"] = {
            key: ExplorationVectorEnv(
                preset,
                num_envs=_WORKER["batch"],
                split=_WORKER["split"],
                start_kind=job.kind,
                building_pool=_WORKER["buildings"],
            )
        }
    env = _WORKER["envs"][key]
    started = time.process_time()
    method = get_method(job.method)
    agent = _WORKER["agents"][method.learned_agent or "ours"]
    episodes = run_method_episodes(agent, env, method, _WORKER["seed"] + 1000 * job.round_index)
    return {"job": job, "cpu_s": time.process_time() - started, **_compact(episodes, env, job.keep_maps)}


def _compact(episodes: MethodEpisodes, env: ExplorationVectorEnv, keep_maps: bool) -> dict[str, Any]:
    """What the parent keeps of a batch: final values, curves, and (for pictures) maps and trajectories."""
    result = {
        "building_seed": episodes.building_seed,
        "start_pose": episodes.start_pose,
        "score": episodes.score_m2,
        "correct": episodes.correct_m2,
        "false": episodes.false_m2,
        "coverage": episodes.coverage,
        "collisions": episodes.collisions,
        "reachable_m2": episodes.reachable_m2,
    }
    if keep_maps:
        from semantic_exploration.evaluation.rollout import EpisodeGroundTruth

        info = {
            "start_pose": episodes.start_pose,
            "building_index": [
                next(i for i, b in enumerate(env.buildings) if b.seed == s) for s in episodes.building_seed
            ],
        }
        truth = EpisodeGroundTruth(env, info, env.preset.map).truly_free.numpy()
        result.update(
            bem=np.packbits(episodes.bem, axis=-1),
            truth=np.packbits(truth, axis=-1),
            odom_poses=episodes.odom_poses.astype(np.float32),
        )
    return result


def plan_jobs(args: SuiteArgs) -> list[Job]:
    """Every batch the run needs: Table 1 (all methods) and, if asked, the noise rows (NOISE_METHODS present)."""
    jobs = []
    rounds = -(-args.starts // args.batch)
    base = tuple(sorted(args.overrides.items()))
    for method in args.methods:
        for kind in START_KINDS:
            for r in range(rounds):
                jobs.append(Job(method, kind, "none", r, base, keep_maps=(method == "ours" or r == 0)))
    if args.noise_tables:
        noise_rounds = -(-args.noise_starts // args.batch)
        for row in NOISE_ROWS:
            overrides = tuple(sorted({**args.overrides, **row.overrides()}.items()))
            for method in (m for m in NOISE_METHODS if m in args.methods):
                for kind in START_KINDS:
                    for r in range(noise_rounds):
                        jobs.append(Job(method, kind, row.name, r, overrides, keep_maps=False))
    return jobs


def run_suite(
    args: SuiteArgs, check: Callable[[dict[str, Any]], object] | None = None
) -> tuple[dict[str, Any], dict[str, Any]]:
    """Run every job (over ``args.workers`` processes) and summarise: (JSON payload, sample maps). ``check`` is
    called with the payload's head (:func:`payload_head`) before any job runs, e.g. to refuse a merge that would
    fail after the whole run."""
    preset = with_overrides(get_preset(args.preset), args.overrides)
    path = resolve_checkpoint(args.checkpoint, args.preset)
    checkpoint = str(path) if path is not None else None
    build_agent(preset, seed=args.seed, checkpoint=checkpoint)  # fail early on a mismatched checkpoint
    baselines = resolve_baseline_checkpoints(args)
    for name, baseline_checkpoint in baselines.items():
        build_method_agent(name, preset, args.seed, baseline_checkpoint)
    origin = provenance(args, preset, checkpoint, baselines)  # the commit the run starts from, not the one it ends at
    if check is not None:
        check(payload_head(args, preset, origin))
    jobs = sorted(plan_jobs(args), key=lambda j: (str(j.overrides), j.kind, j.method, j.round_index))
    initargs = (preset, checkpoint, args.split, args.buildings, args.batch, args.threads, args.seed, baselines)
    bar = _progress_bar(len(jobs) * args.batch * preset.train.episode_steps, args.progress)
    started, cpu_split = time.perf_counter(), cpu_time_split()
    results: list[dict[str, Any]] = []
    if args.workers <= 1:
        _worker_init(*initargs)
        for job in jobs:
            results.append(_run_job(job))
            bar.update(args.batch * preset.train.episode_steps)
    else:
        import multiprocessing

        with ProcessPoolExecutor(
            args.workers, mp_context=multiprocessing.get_context("spawn"), initializer=_worker_init, initargs=initargs
        ) as pool:
            for result in pool.map(_run_job, jobs):
                results.append(result)
                bar.update(args.batch * preset.train.episode_steps)
    bar.close()
    wall = time.perf_counter() - started
    origin["machine"]["cpu_steal_fraction"] = steal_fraction(cpu_split)  # how contended the VM was meanwhile
    return summarise(args, preset, checkpoint, results, wall, origin)


def _progress_bar(total: int, enabled: bool) -> Any:
    from tqdm import tqdm

    return tqdm(
        total=total,
        unit="robot-step",
        unit_scale=True,
        disable=not enabled,
        file=sys.stderr,
        desc="explore-evaluate",
        smoothing=0.05,
    )


# --- summarising ---------------------------------------------------------------------------------------------


def _gather(results: list[dict[str, Any]], method: str, kind: str, noise: str, starts: int) -> dict[str, np.ndarray]:
    parts = sorted(
        (r for r in results if (r["job"].method, r["job"].kind, r["job"].noise) == (method, kind, noise)),
        key=lambda r: r["job"].round_index,
    )
    keys = ("building_seed", "score", "correct", "false", "coverage", "collisions", "reachable_m2", "start_pose")
    return {k: np.concatenate([p[k] for p in parts])[:starts] for k in keys}


def _summary(
    data: dict[str, np.ndarray], reference: dict[str, np.ndarray] | None, random: dict[str, np.ndarray] | None
) -> dict[str, Any]:
    clusters = data["building_seed"]
    final = {name: data[name][:, -1] for name in ("score", "correct", "false", "collisions")}
    coverage = 100 * data["coverage"]
    summary: dict[str, Any] = {
        "episodes": len(clusters),
        "buildings": len(np.unique(clusters)),
        "score_m2": interval(final["score"], clusters).as_dict(),
        "correct_m2": interval(final["correct"], clusters).as_dict(),
        "false_m2": interval(final["false"], clusters).as_dict(),
        "coverage_pct": interval(coverage[:, -1], clusters).as_dict(),
        "coverage_auc_pct": interval(coverage.mean(axis=1), clusters).as_dict(),
        "collisions": interval(final["collisions"], clusters).as_dict(),
        "curves": {"score_m2": curve_band(data["score"], clusters), "coverage_pct": curve_band(coverage, clusters)},
        "per_episode": {
            "building_seed": clusters.tolist(),
            "score_m2": final["score"].round(4).tolist(),
            "coverage_pct": coverage[:, -1].round(3).tolist(),
        },
    }
    for name, other in (("vs_ours", reference), ("vs_random", random)):
        if other is not None:
            if not np.array_equal(other["building_seed"], clusters) or not np.allclose(
                other["start_pose"], data["start_pose"]
            ):
                raise RuntimeError("methods did not run from the same starts")
            summary[f"difference_{name}_m2"] = interval(final["score"] - other["score"][:, -1], clusters).as_dict()
            summary[f"ratio_{name}"] = ratio_interval(final["score"], other["score"][:, -1], clusters).as_dict()
    return summary


def payload_head(args: SuiteArgs, preset: Preset, origin: dict[str, Any]) -> dict[str, Any]:
    """What a run's JSON says before its results: provenance, protocol (two runs with the same protocol ran the
    same starts) and methods."""
    return {
        "provenance": origin,
        "protocol": {
            "split": args.split,
            "starts_per_kind": args.starts,
            "buildings": args.buildings,
            "noise_starts_per_kind": args.noise_starts,
            "batch": args.batch,
            "seed": args.seed,
            "episode_steps": preset.train.episode_steps,
            "interval": "95% cluster bootstrap over buildings",
            "noise": "translation error along each executed move; orientation error on every step",
        },
        "methods": {m: METHODS[m].description for m in args.methods},
    }


def summarise(
    args: SuiteArgs, preset: Preset, checkpoint: str | None, results: list[dict[str, Any]], wall_s: float,
    origin: dict[str, Any] | None = None,
) -> tuple[dict[str, Any], dict[str, Any]]:
    """The JSON payload of a run (``origin``: its provenance taken at the start), and the sample maps for its
    figures."""
    table: dict[str, dict[str, Any]] = {}
    gathered = {(m, k): _gather(results, m, k, "none", args.starts) for m in args.methods for k in START_KINDS}
    for method in args.methods:
        table[method] = {}
        for kind in START_KINDS:
            reference = gathered.get(("ours", kind)) if method != "ours" else None
            random = gathered.get(("random", kind)) if method != "random" else None
            table[method][kind] = _summary(gathered[(method, kind)], reference, random)
    noise: dict[str, dict[str, dict[str, Any]]] = {}
    if args.noise_tables:
        for row in NOISE_ROWS:
            noise[row.name] = {"setting": dataclasses.asdict(row)}
            for method in (m for m in NOISE_METHODS if m in args.methods):
                noise[row.name][method] = {}
                for kind in START_KINDS:
                    data = _gather(results, method, kind, row.name, args.noise_starts)
                    reference = (
                        _gather(results, "ours", kind, row.name, args.noise_starts)
                        if method != "ours" and "ours" in args.methods
                        else None
                    )
                    entry = _summary(data, reference, None)
                    entry.pop("curves")
                    entry.pop("per_episode")
                    noise[row.name][method][kind] = entry
    cpu = {m: sum(r["cpu_s"] for r in results if r["job"].method == m) for m in args.methods}
    steps = {m: sum(r["score"].size - len(r["score"]) for r in results if r["job"].method == m) for m in args.methods}
    return {
        **payload_head(args, preset, origin or provenance(args, preset, checkpoint)),
        "table1": table,
        "noise": noise,
        "timing": {
            "wall_s": wall_s,
            "workers": args.workers,
            "threads_per_worker": args.threads,
            "cpu_ms_per_robot_step": {m: 1000 * cpu[m] / max(steps[m], 1) for m in args.methods},
        },
    }, _samples(results, args)


FIELDS_ADDED_SINCE_DIGESTS: tuple[tuple[str, str], ...] = (("map", "non_floor_evidence"),)
"""Preset fields added after evaluation JSONs recorded digests: left out of the digest while at their default
(which behaves as before the field existed), so runs from before and after still merge."""


def preset_digest(preset: Preset, without: tuple[str, ...] = ()) -> str:
    """SHA-256 of the preset's fingerprint, leaving out the sections ``without``."""
    sections = {key: value for key, value in preset_fingerprint(preset).items() if key not in without}
    for section, key in FIELDS_ADDED_SINCE_DIGESTS:
        if section in sections and sections[section].get(key) == preset_field_default(section, key):
            del sections[section][key]
    return hashlib.sha256(json.dumps(sections, sort_keys=True, default=list).encode()).hexdigest()


def preset_eval_digest(preset: Preset) -> str:
    """SHA-256 of the preset without its ``train`` section: what an evaluation's numbers depend on."""
    return preset_digest(preset, without=("train",))


def preset_pairing_digest(preset: Preset) -> str:
    """:func:`preset_eval_digest` with checkpoint.AGENT_INPUT_FIELDS at their defaults: what two runs must share
    for their rows to pair (merge, carry over). Those fields shape only the input ours' own policy computes (each
    learned baseline maps as its checkpoint records), so a row that depends on them comes from ours' checkpoint,
    whose settings check_preset ties to the preset and whose weights :func:`merge_base` compares. At the defaults
    the fields leave the digest (FIELDS_ADDED_SINCE_DIGESTS), so it equals the eval digest runs recorded before."""
    return preset_eval_digest(with_agent_input_fields({}, preset))  # a payload without a preset: the defaults


MERGE_PROTOCOL = ("split", "starts_per_kind", "buildings", "batch", "seed", "episode_steps")
"""Protocol fields two runs must share for their tables to be merged (then every method ran the same starts)."""


def differing_protocol_field(first: dict[str, Any], second: dict[str, Any]) -> str | None:
    """The first MERGE_PROTOCOL field in which two runs' protocols differ (None: they ran the same starts)."""
    return next((key for key in MERGE_PROTOCOL if first.get(key) != second.get(key)), None)


def merged_maps_name(methods: list[str]) -> str:
    """File name of the map figure of a merged run's methods (one per merged run, beside the base's maps.png)."""
    return f"maps_{methods[0]}.png"


def merge_payloads(base: dict[str, Any], extra: dict[str, Any], replace: bool = False) -> dict[str, Any]:
    """``base`` (an earlier run's JSON with ours and random) with the Table 1 rows of ``extra`` added: each new row
    gets its paired difference and ratio to ours and to random from the base run's episodes, which started from
    the same poses (same protocol and seed). ValueError where the runs cannot be merged (:func:`merge_base`)."""
    merged = merge_base(base, extra, replace)
    for method, by_kind in extra["table1"].items():
        for kind, entry in by_kind.items():
            clusters = np.asarray(entry["per_episode"]["building_seed"])
            final = np.asarray(entry["per_episode"]["score_m2"])
            for name, reference in (("vs_ours", "ours"), ("vs_random", "random")):
                other = base["table1"][reference][kind]["per_episode"]
                if not np.array_equal(np.asarray(other["building_seed"]), clusters):
                    raise ValueError(f"cannot merge: {method} and {reference} did not run in the same buildings")
                other_score = np.asarray(other["score_m2"])
                entry[f"difference_{name}_m2"] = interval(final - other_score, clusters).as_dict()
                entry[f"ratio_{name}"] = ratio_interval(final, other_score, clusters).as_dict()
        merged["table1"][method] = by_kind
        merged["methods"][method] = extra["methods"][method]
        merged["timing"]["cpu_ms_per_robot_step"][method] = extra["timing"]["cpu_ms_per_robot_step"][method]
    # Only the merged methods' training records: every run also records ours', which the base run's stands for.
    training = extra["provenance"].get("training", {})
    merged["provenance"].setdefault("training", {}).update({m: training[m] for m in extra["table1"] if m in training})
    merged["provenance"].setdefault("baseline_checkpoints", {}).update(extra["provenance"]["baseline_checkpoints"])
    merged["provenance"].setdefault("merged_runs", []).append(
        {**extra["provenance"], "methods": list(extra["table1"]), "wall_s": extra["timing"]["wall_s"]})
    # A retrained method's rows keep their place among the others (the tables list methods in this order).
    for section in (merged["table1"], merged["methods"]):
        ordered = sorted(section.items(), key=lambda item: _registry_position(item[0]))
        section.clear()
        section.update(ordered)
    merged["provenance"]["merged_runs"].sort(key=lambda run: _registry_position(run["methods"][0]))
    return merged


def carry_over_merged_runs(base: dict[str, Any], earlier: dict[str, Any]) -> dict[str, Any]:
    """``base`` (a new run of ours and random, e.g. for retrained weights of ours) with the rows that ``earlier``
    had merged in, re-paired with the new run's ours and random: their episodes started from the same poses and
    do not depend on ours' weights, so they need not run again. A merged run whose methods use ours' weights
    (or a protocol that differs) is refused with ValueError: evaluate it again with --merge."""
    check_carry_over(earlier, base)
    payload = base
    for run in earlier["provenance"].get("merged_runs", []):
        methods = run["methods"]
        rows = {
            method: {kind: _unpaired(entry) for kind, entry in earlier["table1"][method].items()} for method in methods
        }
        extra = {
            "protocol": earlier["protocol"],
            "provenance": {**run, "carried_over": True},
            "methods": {method: earlier["methods"][method] for method in methods},
            "table1": rows,
            "timing": {
                "wall_s": run["wall_s"],
                "cpu_ms_per_robot_step": {m: earlier["timing"]["cpu_ms_per_robot_step"][m] for m in methods},
            },
        }
        payload = merge_payloads(payload, extra)
    return payload


def check_carry_over(earlier: dict[str, Any], head: dict[str, Any]) -> None:
    """ValueError where :func:`carry_over_merged_runs` could not take ``earlier``'s merged rows into the run whose
    :func:`payload_head` (or payload) is ``head``: another protocol, or rows that use ours' weights."""
    key = differing_protocol_field(earlier["protocol"], head["protocol"])
    if key is not None:
        raise ValueError(f"cannot carry over: protocol {key} is {earlier['protocol'].get(key)!r} in the earlier run "
                         f"and {head['protocol'].get(key)!r} in this one")
    for run in earlier["provenance"].get("merged_runs", []):
        dependent = [m for m in run["methods"] if m not in METHODS or METHODS[m].uses_checkpoint]
        if dependent:
            raise ValueError(f"cannot carry over {dependent}: they use ours' weights; evaluate them again")


def _unpaired(entry: dict[str, Any]) -> dict[str, Any]:
    """A merged Table 1 entry without what was computed against its base run's ours and random."""
    return {key: value for key, value in entry.items() if not key.startswith(("difference_vs_", "ratio_vs_"))}


def _registry_position(method: str) -> int:
    """Where ``method`` stands in :data:`METHODS` (unknown names after all known ones)."""
    return list(METHODS).index(method) if method in METHODS else len(METHODS)


def merge_base(base: dict[str, Any], head: dict[str, Any], replace: bool = False) -> dict[str, Any]:
    """A copy of ``base`` ready for the rows of the run whose :func:`payload_head` is ``head``, or ValueError where
    the two cannot be merged: another protocol or preset, a method in both, or other weights of ours where one
    of the run's methods uses them. With ``replace``, rows of a method already merged into ``base`` (a retrained
    model) are dropped, a whole earlier merged run at a time, so that each map figure keeps its methods."""
    methods = list(head["methods"])
    key = differing_protocol_field(base["protocol"], head["protocol"])
    if key is not None:
        raise ValueError(f"cannot merge: protocol {key} is {base['protocol'].get(key)!r} in the base run and "
                         f"{head['protocol'].get(key)!r} in this one")
    # Training hyper-parameters and the agent-input fields do not change a row that pairs (preset_pairing_digest);
    # a run recorded before the pairing digest has its eval digest (equal where those fields were at defaults).
    runs = (base["provenance"], head["provenance"])
    if all("preset_eval_sha256" in run for run in runs):
        digests = [run.get("preset_pairing_sha256", run["preset_eval_sha256"]) for run in runs]
    else:  # recorded before the eval digest too: the whole preset
        digests = [run["preset_sha256"] for run in runs]
    if digests[0] != digests[1]:
        raise ValueError("cannot merge: the runs used different presets")
    key = "checkpoint_weights_sha256"
    weights = (base["provenance"].get(key), head["provenance"].get(key))
    dependent = [m for m in methods if m not in METHODS or METHODS[m].uses_checkpoint]
    if None not in weights and weights[0] != weights[1] and dependent:
        # Rows that do not use ours' checkpoint (ground-truth maps, learned baselines' own weights) stay valid.
        raise ValueError(f"cannot merge: the runs evaluated different weights of ours, which {dependent} use")
    for needed in ("ours", "random"):
        if needed not in base["table1"]:
            raise ValueError(f"cannot merge: the base run has no {needed!r} rows to pair the new ones with")
    merged = json.loads(json.dumps(base))
    if replace:
        _drop_merged_runs(merged, set(methods))
    for method in methods:
        if method in merged["table1"]:
            raise ValueError(f"cannot merge: {method!r} is in both runs")
    return merged


def _drop_merged_runs(payload: dict[str, Any], methods: set[str]) -> None:
    """Remove from ``payload`` the earlier merged runs that evaluated ``methods``, with their rows."""
    kept = []
    for run in payload["provenance"].get("merged_runs", []):
        replaced = methods.intersection(run["methods"])
        if not replaced:
            kept.append(run)
            continue
        if replaced != set(run["methods"]):
            rest = sorted(set(run["methods"]) - replaced)
            raise ValueError(f"cannot replace {sorted(replaced)} alone: they were merged with {rest}; "
                             f"evaluate those again in the same run")
        for method in run["methods"]:
            del payload["table1"][method], payload["methods"][method]
            payload["timing"]["cpu_ms_per_robot_step"].pop(method, None)
    payload["provenance"]["merged_runs"] = kept


def _samples(results: list[dict[str, Any]], args: SuiteArgs) -> dict[str, Any]:
    """Maps for the figures: the first start of each kind for every method, and the worst episodes of ours."""
    samples: dict[str, Any] = {"first": {}, "worst_ours": []}
    for kind in START_KINDS:
        for method in args.methods:
            part = next(
                (r for r in results if r["job"] == Job(method, kind, "none", 0, r["job"].overrides, True)), None
            )
            if part is not None:
                samples["first"].setdefault(kind, {})[method] = _episode_sample(part, 0)
        ours = [r for r in results if (r["job"].method, r["job"].kind, r["job"].noise) == ("ours", kind, "none")]
        flat = [(float(r["score"][i, -1]), r, i) for r in ours for i in range(len(r["score"]))]
        for _, part, i in sorted(flat, key=lambda item: item[0])[:2]:
            samples["worst_ours"].append({"kind": kind, **_episode_sample(part, i)})
    return samples


def _episode_sample(part: dict[str, Any], i: int) -> dict[str, Any]:
    return {
        "building_seed": int(part["building_seed"][i]),
        "score_m2": float(part["score"][i, -1]),
        "bem": part["bem"][i],
        "truth": part["truth"][i],
        "odom_poses": part["odom_poses"][i],
    }


def resolve_baseline_checkpoints(args: SuiteArgs) -> dict[str, str]:
    """The checkpoint file of every learned baseline the run evaluates (method -> path); CheckpointError where a
    baseline has neither a shipped model nor an existing file."""
    unknown = sorted(set(args.baseline_checkpoints) - {m for m in args.methods if METHODS[m].learned_agent})
    if unknown:
        raise ValueError(f"--baseline-checkpoint for {', '.join(unknown)}, which this run does not evaluate")
    paths = {}
    for method in args.methods:
        name = METHODS[method].learned_agent
        if name is None:
            continue
        setting = args.baseline_checkpoints.get(method, "shipped")
        try:
            path = resolve_checkpoint(setting, f"{args.preset}-{name}")
        except CheckpointError as error:
            raise CheckpointError(f"method {method}: {error}") from error
        if path is None:
            raise CheckpointError(f"method {method} needs trained weights, not {setting!r}")
        paths[method] = str(path)
    return paths


def weights_digest(path: str) -> str:
    """sha256 of a checkpoint's weights alone (names, shapes, dtypes and values of its model tensors): equal for
    two files that hold the same networks whatever else they record."""
    model = load_checkpoint(path).get("model", {})
    digest = hashlib.sha256()
    for name in sorted(model):
        tensor = model[name].contiguous()
        digest.update(f"{name}:{tuple(tensor.shape)}:{tensor.dtype}".encode())
        digest.update(tensor.numpy().tobytes() if tensor.dtype != torch.bfloat16 else tensor.float().numpy().tobytes())
    return digest.hexdigest()


def provenance(
    args: SuiteArgs, preset: Preset, checkpoint: str | None, baselines: dict[str, str] | None = None
) -> dict[str, Any]:
    """Where the numbers come from: commit, checkpoint hash, preset fingerprint, command, machine, date."""

    def git(*cmd: str) -> str | None:
        try:
            return subprocess.run(
                ["git", *cmd], capture_output=True, text=True, check=True, cwd=Path(__file__).parent
            ).stdout.strip()
        except (OSError, subprocess.CalledProcessError):
            return None

    digest = hashlib.sha256(Path(checkpoint).read_bytes()).hexdigest() if checkpoint else None
    weights = weights_digest(checkpoint) if checkpoint else None
    return {
        "git_commit": git("rev-parse", "HEAD"),
        "git_dirty": bool(git("status", "--porcelain", "--untracked-files=no")),
        "checkpoint": checkpoint,
        "checkpoint_sha256": digest,
        "checkpoint_weights_sha256": weights,
        "training": {
            name: load_checkpoint(path).get("training")
            for name, path in {**({"ours": checkpoint} if checkpoint else {}), **(baselines or {})}.items()
        },
        "baseline_checkpoints": {
            name: {"path": path, "sha256": hashlib.sha256(Path(path).read_bytes()).hexdigest()}
            for name, path in (baselines or {}).items()
        },
        "preset": preset.name,
        "preset_sha256": preset_digest(preset),
        "preset_eval_sha256": preset_eval_digest(preset),
        "preset_pairing_sha256": preset_pairing_digest(preset),
        "overrides": args.overrides,
        "command": " ".join([Path(sys.argv[0]).name, *sys.argv[1:]]),
        "machine": {**capability(), "hostname": platform.node()},
        "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
    }


def write_json_atomically(payload: dict[str, Any], path: Path) -> None:
    """Write ``payload`` so that a killed run leaves the previous file or none, never half of one."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        tmp.write_text(json.dumps(payload, indent=1, default=_json_default))
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def _json_default(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


# --- command line --------------------------------------------------------------------------------------------


def _parse_override(text: str) -> tuple[str, object]:
    try:
        return parse_override(text)
    except ValueError as error:
        raise argparse.ArgumentTypeError(str(error)) from None


def _parse_baseline_checkpoint(text: str) -> tuple[str, str]:
    method, sep, path = text.partition("=")
    if not sep or method not in METHODS or METHODS[method].learned_agent is None:
        learned = ", ".join(m for m, spec in METHODS.items() if spec.learned_agent)
        raise argparse.ArgumentTypeError(f"expected METHOD=FILE with METHOD one of {learned}, not {text!r}")
    return method, path


def build_parser() -> argparse.ArgumentParser:
    """The explore-evaluate command line."""
    parser = argparse.ArgumentParser(prog="explore-evaluate", description=__doc__.split("\n\n")[0])
    parser.add_argument("--preset", default="lite")
    parser.add_argument("--checkpoint", default="shipped", help="'shipped' (default), a file, or 'none' (untrained)")
    parser.add_argument(
        "--methods",
        nargs="+",
        default=list(TABLE1_METHODS),
        choices=list(METHODS),
        metavar="METHOD",
        help=f"any of {', '.join(METHODS)} (default: all)",
    )
    parser.add_argument(
        "--baseline-checkpoint",
        action="append",
        default=[],
        type=_parse_baseline_checkpoint,
        metavar="METHOD=FILE",
        help="weights of a learned baseline instead of its shipped model (repeatable)",
    )
    parser.add_argument("--split", default="test", choices=["train", "val", "test"])
    parser.add_argument("--starts", type=int, default=200, help="episodes per start kind (Table 1)")
    parser.add_argument("--buildings", type=int, default=20, help="buildings of the split the starts are drawn in")
    parser.add_argument("--batch", type=int, default=25, help="robots simulated at once")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--override",
        action="append",
        default=[],
        type=_parse_override,
        metavar="SECTION.FIELD=VALUE",
        help="preset override for every method, e.g. camera.pixel_noise_std=8 (repeatable)",
    )
    parser.add_argument(
        "--noise-tables",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="also the paper's odometry-noise tables for ours, frontier and random",
    )
    parser.add_argument("--noise-starts", type=int, default=50, help="episodes per start kind per noise row")
    parser.add_argument("--workers", type=int, default=max(1, (os.cpu_count() or 1)), help="processes")
    parser.add_argument("--threads", type=int, default=1, help="torch threads per process")
    parser.add_argument("--out", type=Path, default=Path("out/eval"), help="JSON, tables and figures go here")
    parser.add_argument("--no-progress", action="store_true")
    parser.add_argument(
        "--merge",
        type=Path,
        default=None,
        metavar="EVALUATION_JSON",
        help="add this run's methods to an earlier run's JSON of the same protocol (paired with its ours and random)",
    )
    parser.add_argument(
        "--carry-over",
        type=Path,
        default=None,
        metavar="EVALUATION_JSON",
        help="a new base run (e.g. retrained ours): also take the rows an earlier JSON of the same protocol had "
             "merged, re-paired with this run's ours and random (rows that use ours' weights must run again)",
    )
    parser.add_argument(
        "--replace",
        action="store_true",
        help="with --merge: this run's rows replace those the earlier JSON merged for the same methods (a "
             "retrained model); all methods of an earlier merged run must be evaluated again together",
    )
    return parser


def _read_json_argument(path: Path | None, option: str) -> dict[str, Any] | None:
    """The JSON file an option names (None without one); a clear error and exit 2 where it cannot be read."""
    if path is None:
        return None
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as error:
        print(f"explore-evaluate: error: cannot read {option} {path}: {error}", file=sys.stderr)
        sys.exit(2)


def main(argv: list[str] | None = None) -> None:
    """explore-evaluate entry point."""
    parser = build_parser()
    ns = parser.parse_args(argv)
    try:
        check_at_least(ns, 1, "starts", "buildings", "batch", "noise_starts", "workers", "threads")
    except ValueError as error:
        parser.error(str(error))
    args = SuiteArgs(
        preset=ns.preset,
        checkpoint=ns.checkpoint,
        methods=tuple(dict.fromkeys(ns.methods)),
        split=ns.split,
        starts=ns.starts,
        buildings=ns.buildings,
        batch=ns.batch,
        seed=ns.seed,
        overrides=dict(ns.override),
        baseline_checkpoints=dict(ns.baseline_checkpoint),
        noise_tables=ns.noise_tables,
        noise_starts=ns.noise_starts,
        workers=ns.workers,
        threads=ns.threads,
        progress=not ns.no_progress,
    )
    if ns.replace and ns.merge is None:
        parser.error("--replace needs --merge")
    if ns.carry_over is not None and ns.merge is not None:
        parser.error("--carry-over makes a new base run; it cannot be merged into another (--merge)")
    base, earlier = _read_json_argument(ns.merge, "--merge"), _read_json_argument(ns.carry_over, "--carry-over")
    try:
        with_overrides(get_preset(args.preset), args.overrides)
        check: Callable[[dict[str, Any]], object] | None = None
        if base is not None:
            check = lambda head: merge_base(base, head, replace=ns.replace)  # noqa: E731 (refused before any job)
        if earlier is not None:
            check = lambda head: check_carry_over(earlier, head)  # noqa: E731
        payload, samples = run_suite(args, check)  # a merge that cannot be made is refused before the run
        run_payload = payload
        if base is not None:
            payload = merge_payloads(base, payload, replace=ns.replace)
        if earlier is not None:
            payload = carry_over_merged_runs(payload, earlier)
    except (CheckpointError, ValueError, TypeError) as error:
        print(f"explore-evaluate: error: {error}", file=sys.stderr)
        sys.exit(2)
    from semantic_exploration.evaluation.report import plot_maps, write_report

    json_path = ns.out / "evaluation.json"
    write_json_atomically(payload, json_path)
    if base is None:
        write_report(payload, samples, ns.out)
        for run in payload["provenance"].get("merged_runs", []) if earlier is not None else []:
            figure = ns.carry_over.parent / merged_maps_name(run["methods"])  # the carried rows' maps, if beside it
            if figure.exists() and figure.parent.resolve() != ns.out.resolve():
                shutil.copyfile(figure, ns.out / figure.name)
    else:  # the base run's map figures stay; this run's methods get their own
        write_report(payload, None, ns.out)
        name = merged_maps_name(list(run_payload["table1"]))
        plot_maps(samples, run_payload, ns.out / name, ns.out / "worst_merged.png")
    print((ns.out / "tables.md").read_text())
    print(f"wrote {json_path}, {ns.out / 'tables.md'} and figures in {ns.out} "
          f"({run_payload['timing']['wall_s']:.0f} s)")


if __name__ == "__main__":
    main()
