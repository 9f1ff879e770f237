"""How much of Table 1 is the training run: several trained models of one recipe (other seeds, another
precision), each evaluated on the same test starts, gathered into one JSON and compared recipe against recipe.

    .venv/bin/python scripts/seed_study.py gather --run ours=benchmarks/results/evaluation.json \
        --run ours=out/seed-ours1/evaluation.json --run depth-lstm-8m=benchmarks/results/evaluation.json \
        --run depth-lstm-8m=out/seed-depth1/evaluation.json --compare ours:depth-lstm-8m \
        --out benchmarks/results/seeds.json
    .venv/bin/python scripts/seed_study.py table benchmarks/results/seeds.json    # markdown for models/README.md

``--run GROUP=JSON`` takes the Table 1 rows of method GROUP from an ``explore-evaluate`` JSON (``GROUP=JSON:METHOD``
for another row name; ``...|NOTE`` describes the run in the table, e.g. its seed and precision). Every run must
share the protocol and the starts (checked), so runs pair episode by episode. A comparison's interval resamples
buildings and each recipe's runs (``runs_difference_interval``).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src" / "semantic_exploration"))

from semantic_exploration.checkpoint import CheckpointError, load_checkpoint  # noqa: E402
from semantic_exploration.evaluation.evaluate import MERGE_PROTOCOL, START_KINDS  # noqa: E402
from semantic_exploration.evaluation.statistics import interval, runs_difference_interval  # noqa: E402


def _checkpoint_of(payload: dict[str, Any], method: str) -> tuple[str, str]:
    """(path, sha256) of the weights that made ``method``'s rows."""
    provenance = payload["provenance"]
    if method in provenance.get("baseline_checkpoints", {}):
        entry = provenance["baseline_checkpoints"][method]
        return entry["path"], entry["sha256"]
    return str(provenance.get("checkpoint")), str(provenance.get("checkpoint_weights_sha256"))


def _training_of(payload: dict[str, Any], method: str, checkpoint: str) -> dict[str, Any]:
    """Seed, overrides, update and env steps of the model: from its checkpoint where it is here to read, else
    from the evaluation's record of a shipped model."""
    try:
        state = load_checkpoint(checkpoint)
    except (CheckpointError, OSError):
        state = None
    if state is not None:
        args = state.get("args", {})
        return {
            "seed": args.get("seed"),
            "overrides": list(args.get("override", [])),
            "update": state["update"],
            "env_steps": state["step"],
            "run_dir": args.get("run_dir"),
        }
    record = payload["provenance"].get("training", {}).get(method, {})
    return {"seed": record.get("seed"), "command": record.get("command"), "env_steps": record.get("env_steps")}


def gather(runs: list[tuple[str, Path, str, str]], comparisons: list[tuple[str, str]]) -> dict[str, Any]:
    """The study's JSON: every run's rows and per-episode scores, and each comparison of two recipes."""
    payloads = [json.loads(path.read_text()) for _, path, _, _ in runs]
    protocol = {key: payloads[0]["protocol"].get(key) for key in MERGE_PROTOCOL}
    study: dict[str, Any] = {"protocol": payloads[0]["protocol"], "runs": [], "comparisons": []}
    for (group, path, method, note), payload in zip(runs, payloads, strict=True):
        for key, value in protocol.items():
            if payload["protocol"].get(key) != value:
                raise ValueError(f"{path}: protocol {key} is {payload['protocol'].get(key)!r}, not {value!r}")
        if method not in payload["table1"]:
            raise ValueError(f"{path} has no {method!r} rows")
        checkpoint, sha256 = _checkpoint_of(payload, method)
        rows = {}
        for kind in START_KINDS:
            entry = payload["table1"][method][kind]
            rows[kind] = {"score_m2": entry["score_m2"], "per_episode": entry["per_episode"]}
        training = _training_of(payload, method, checkpoint)
        study["runs"].append({
            "group": group, "method": method, "source": str(path), "evaluated_by": payload["provenance"]["command"],
            "checkpoint": checkpoint, "checkpoint_sha256": sha256, "training": training, "note": note, "rows": rows,
        })  # fmt: skip
    for kind in START_KINDS:
        starts = [np.asarray(run["rows"][kind]["per_episode"]["building_seed"]) for run in study["runs"]]
        if any(not np.array_equal(s, starts[0]) for s in starts):
            raise ValueError(f"the runs did not start from the same {kind} starts")
    for first, second in comparisons:
        study["comparisons"].append(compare(study, first, second))
    return study


def _scores(study: dict[str, Any], group: str, kind: str) -> np.ndarray:
    rows = [run["rows"][kind]["per_episode"]["score_m2"] for run in study["runs"] if run["group"] == group]
    if not rows:
        raise ValueError(f"no runs of {group!r}")
    return np.asarray(rows, np.float64)


def compare(study: dict[str, Any], first: str, second: str) -> dict[str, Any]:
    """``first`` − ``second`` per start kind: run-averaged, the spread of single-run pairs, and the interval."""
    result: dict[str, Any] = {"first": first, "second": second}
    for kind in START_KINDS:
        clusters = np.asarray(study["runs"][0]["rows"][kind]["per_episode"]["building_seed"])
        a, b = _scores(study, first, kind), _scores(study, second, kind)
        pairs = [interval(x - y, clusters).mean for x in a for y in b]
        result[kind] = {
            "runs": [len(a), len(b)],
            "difference_m2": runs_difference_interval(a, b, clusters).as_dict(),
            "single_pairs_m2": {"min": min(pairs), "max": max(pairs)},
        }
    return result


def table(study: dict[str, Any]) -> str:
    """Markdown: one row per run, then one per comparison."""
    lines = [
        "| recipe | model | training | env steps | test rooms (m²) | test corridors (m²) |",
        "|---|---|---|---|---|---|",
    ]
    for run in study["runs"]:
        training = run["training"]
        steps = training.get("env_steps")
        where = training.get("run_dir") or Path(run["checkpoint"]).name
        update = f", update {training['update']}" if "update" in training else ""
        score = {k: run["rows"][k]["score_m2"] for k in START_KINDS}
        cells = [f"{score[k]['mean']:.1f} [{score[k]['low']:.1f}, {score[k]['high']:.1f}]" for k in START_KINDS]
        steps_text = f"{steps / 1000:.0f}k" if steps else "—"
        seed = training.get("seed")
        described = run.get("note") or (f"seed {seed}" if seed is not None else "—")
        lines.append(f"| {run['group']} | `{where}`{update} | {described} | {steps_text} | {cells[0]} | {cells[1]} |")
    lines += [
        "",
        "| comparison | runs | rooms: run-averaged difference (m²) | rooms: single pairs | "
        "corridors: run-averaged difference (m²) | corridors: single pairs |",
        "|---|---|---|---|---|---|",
    ]
    for c in study["comparisons"]:
        cells = []
        for kind in START_KINDS:
            d, p = c[kind]["difference_m2"], c[kind]["single_pairs_m2"]
            cells += [f"{d['mean']:.1f} [{d['low']:.1f}, {d['high']:.1f}]", f"{p['min']:.1f} to {p['max']:.1f}"]
        runs = c["room"]["runs"]
        lines.append(f"| {c['first']} − {c['second']} | {runs[0]} vs {runs[1]} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _run_spec(text: str) -> tuple[str, Path, str, str]:
    spec, _, note = text.partition("|")
    group, _, rest = spec.partition("=")
    path, _, method = rest.partition(":")
    if not group or not path:
        raise argparse.ArgumentTypeError(f"--run takes GROUP=JSON[:METHOD][|NOTE], not {text!r}")
    return group, Path(path), method or group, note


def _comparison(text: str) -> tuple[str, str]:
    first, _, second = text.partition(":")
    if not first or not second:
        raise argparse.ArgumentTypeError(f"--compare takes FIRST:SECOND, not {text!r}")
    return first, second


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    commands = parser.add_subparsers(dest="command", required=True)
    gathering = commands.add_parser("gather", help="collect runs' rows into one JSON")
    gathering.add_argument("--run", type=_run_spec, action="append", required=True, help="GROUP=JSON[:METHOD][|NOTE]")
    gathering.add_argument("--compare", type=_comparison, action="append", default=[], help="FIRST:SECOND")
    gathering.add_argument("--out", type=Path, required=True)
    tabling = commands.add_parser("table", help="markdown tables of a gathered JSON")
    tabling.add_argument("study", type=Path)
    args = parser.parse_args(argv)
    try:
        if args.command == "gather":
            study = gather(args.run, args.compare)
            args.out.write_text(json.dumps(study, indent=1) + "\n")
            print(table(study))
        else:
            print(table(json.loads(args.study.read_text())))
    except (ValueError, OSError, KeyError) as error:
        print(f"seed_study: {error}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
