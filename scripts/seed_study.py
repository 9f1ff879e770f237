"""How much of Table 1 is the training run: several trained models of one recipe (other seeds, another
precision), each evaluated on the same test starts, gathered into one JSON and compared recipe against recipe.

    .venv/bin/python scripts/seed_study.py gather --run ours=benchmarks/results/evaluation.json \
        --run ours=out/seed-ours1/evaluation.json --run depth-lstm-8m=benchmarks/results/evaluation.json \
        --run depth-lstm-8m=out/seed-depth1/evaluation.json --compare ours:depth-lstm-8m \
        --out benchmarks/results/evaluation/seeds.json
    .venv/bin/python scripts/seed_study.py gather --onto benchmarks/results/evaluation/seeds.json \
        --run depth-lstm-8m=out/seed-depth3/evaluation.json --out benchmarks/results/evaluation/seeds.json
    .venv/bin/python scripts/seed_study.py table benchmarks/results/evaluation/seeds.json --readme MODELS_README

``--run GROUP=JSON`` takes the Table 1 rows of method GROUP from an ``explore-evaluate`` JSON (``GROUP=JSON:METHOD``
for another row name; ``...@VAL_JSON`` adds the same model's validation rows, on which it was selected;
``...|NOTE`` describes the run in the table, e.g. its seed and precision). Every run must
share the protocol and the starts (checked), so runs pair episode by episode. A comparison's interval resamples
buildings and each recipe's runs (``runs_difference_interval``).
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src" / "semantic_exploration"))

from semantic_exploration.checkpoint import CheckpointError, load_checkpoint  # noqa: E402
from semantic_exploration.evaluation.evaluate import (  # noqa: E402
    START_KINDS,
    differing_protocol_field,
    weights_digest,
)
from semantic_exploration.evaluation.report import interval_cell, replace_block  # noqa: E402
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
            "precision": state.get("precision"),
            "env_steps": state["step"],
            "run_dir": args.get("run_dir"),
        }
    record = payload["provenance"].get("training", {}).get(method, {})
    return {"seed": record.get("seed"), "command": record.get("command"), "env_steps": record.get("env_steps")}


@dataclass(frozen=True)
class RunSpec:
    """One trained model of a recipe: where its test rows are, and optionally its validation rows."""

    group: str
    test: Path
    method: str
    val: Path | None = None
    note: str = ""


def _same_protocol(payloads: list[tuple[Path, dict[str, Any]]]) -> None:
    first = payloads[0][1]["protocol"]
    for path, payload in payloads[1:]:
        key = differing_protocol_field(first, payload["protocol"])
        if key is not None:
            raise ValueError(f"{path}: protocol {key} is {payload['protocol'].get(key)!r}, not {first.get(key)!r}")


def gather(
    runs: list[RunSpec], comparisons: list[tuple[str, str]], onto: dict[str, Any] | None = None
) -> dict[str, Any]:
    """The study's JSON: every run's rows and per-episode scores, and each comparison of two recipes. ``onto``: an
    earlier study whose runs are kept (a new run goes after the last of its recipe's) and whose comparisons are
    made again with every run, unless ``comparisons`` names others."""
    tests = [(run.test, json.loads(run.test.read_text())) for run in runs]
    vals = [(run.val, json.loads(run.val.read_text())) for run in runs if run.val is not None]
    _same_protocol([(Path("the --onto study"), onto), *tests] if onto is not None else tests)
    if vals:
        _same_protocol(vals)  # type: ignore[arg-type]
    study: dict[str, Any] = {"protocol": tests[0][1]["protocol"], "runs": [], "comparisons": []}
    if onto is not None:
        study["runs"] = list(onto["runs"])
        comparisons = comparisons or [(c["first"], c["second"]) for c in onto["comparisons"]]
    for run, (path, payload) in zip(runs, tests, strict=True):
        if run.method not in payload["table1"]:
            raise ValueError(f"{path} has no {run.method!r} rows")
        checkpoint, sha256 = _checkpoint_of(payload, run.method)
        rows = {}
        for kind in START_KINDS:
            entry = payload["table1"][run.method][kind]
            rows[kind] = {"score_m2": entry["score_m2"], "per_episode": entry["per_episode"]}
        record = {
            "group": run.group, "method": run.method, "note": run.note, "source": str(path),
            "evaluated_by": payload["provenance"]["command"], "checkpoint": checkpoint, "checkpoint_sha256": sha256,
            "training": _training_of(payload, run.method, checkpoint), "rows": rows,
        }  # fmt: skip
        if run.val is not None:
            record["val"] = _val_rows(run, checkpoint, sha256)
        study["runs"].append(record)
    first_seen: dict[str, int] = {}
    for record in study["runs"]:
        first_seen.setdefault(record["group"], len(first_seen))
    study["runs"].sort(key=lambda record: first_seen[record["group"]])  # stable: a recipe's runs stay in order
    for kind in START_KINDS:
        starts = [np.asarray(run["rows"][kind]["per_episode"]["building_seed"]) for run in study["runs"]]
        if any(not np.array_equal(s, starts[0]) for s in starts):
            raise ValueError(f"the runs did not start from the same {kind} starts")
    for first, second in comparisons:
        study["comparisons"].append(compare(study, first, second))
    return study


def _same_weights(first: str, second: str) -> bool:
    """Whether two checkpoint files hold the same weights (a shipped model is re-saved, e.g. without Adam's
    moments, so its file differs from the run's checkpoint it came from); False where either is not here."""
    try:
        return weights_digest(first) == weights_digest(second)
    except (CheckpointError, OSError):
        return False


def _val_rows(run: RunSpec, test_path: str, test_sha256: str) -> dict[str, Any]:
    """The validation scores of the model whose test rows ``run`` names (the same weights: checked)."""
    assert run.val is not None
    payload = json.loads(run.val.read_text())
    if payload["protocol"].get("split") != "val" or run.method not in payload["table1"]:
        raise ValueError(f"{run.val} has no validation-split {run.method!r} rows")
    val_path, val_sha256 = _checkpoint_of(payload, run.method)
    if val_sha256 != test_sha256 and not _same_weights(val_path, test_path):
        raise ValueError(f"{run.val} evaluated other weights than {run.test}")
    return {kind: payload["table1"][run.method][kind]["score_m2"] for kind in START_KINDS}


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


def _model_of(run: dict[str, Any]) -> tuple[str, str]:
    """(run directory or file, ", update N" where known) of the model a run's rows came from."""
    training, checkpoint = run["training"], Path(run["checkpoint"])
    if "update" in training:
        return training.get("run_dir") or checkpoint.name, f", update {training['update']}"
    if checkpoint.stem.startswith("checkpoint_") and checkpoint.stem[11:].isdigit():  # a run's own checkpoint file
        return str(checkpoint.parent), f", update {int(checkpoint.stem[11:])}"
    return checkpoint.name, ""


def table(study: dict[str, Any]) -> str:
    """Markdown: one row per run, then one per comparison."""
    lines = [
        "| recipe | model | training | env steps (chosen) | val rooms / corridors (m²) | test rooms (m²) "
        "| test corridors (m²) |",
        "|---|---|---|---|---|---|---|",
    ]
    for run in study["runs"]:
        training = run["training"]
        steps = training.get("env_steps")
        where, update = _model_of(run)
        score = {k: run["rows"][k]["score_m2"] for k in START_KINDS}
        cells = [interval_cell(score[k]) for k in START_KINDS]
        steps_text = f"{steps / 1000:.0f}k" if steps else "—"
        seed = training.get("seed")
        described = run.get("note") or (f"seed {seed}" if seed is not None else "—")
        val = " / ".join(f"{run['val'][k]['mean']:.1f}" for k in START_KINDS) if "val" in run else "—"
        lines.append(
            f"| {run['group']} | `{where}`{update} | {described} | {steps_text} | {val} | {cells[0]} | {cells[1]} |"
        )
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
            cells += [interval_cell(d), f"{p['min']:.1f} to {p['max']:.1f}"]
        runs = c["room"]["runs"]
        lines.append(f"| {c['first']} − {c['second']} | {runs[0]} vs {runs[1]} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


BEGIN, END = "<!-- seeds:begin -->", "<!-- seeds:end -->"
"""Markers of the generated block in a markdown file."""


def with_block(text: str, markdown: str) -> str:
    """``text`` with the block between the markers replaced by ``markdown``."""
    return replace_block(text, BEGIN, END, f"{BEGIN}\n{markdown}\n{END}")


def _run_spec(text: str) -> RunSpec:
    spec, _, note = text.partition("|")
    spec, _, val = spec.partition("@")
    group, _, rest = spec.partition("=")
    path, _, method = rest.partition(":")
    if not group or not path:
        raise argparse.ArgumentTypeError(f"--run takes GROUP=TEST_JSON[:METHOD][@VAL_JSON][|NOTE], not {text!r}")
    return RunSpec(group, Path(path), method or group, Path(val) if val else None, note)


def _comparison(text: str) -> tuple[str, str]:
    first, _, second = text.partition(":")
    if not first or not second:
        raise argparse.ArgumentTypeError(f"--compare takes FIRST:SECOND, not {text!r}")
    return first, second


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    commands = parser.add_subparsers(dest="command", required=True)
    gathering = commands.add_parser("gather", help="collect runs' rows into one JSON")
    gathering.add_argument(
        "--run", type=_run_spec, action="append", required=True, help="GROUP=TEST_JSON[:METHOD][@VAL_JSON][|NOTE]"
    )
    gathering.add_argument("--compare", type=_comparison, action="append", default=[], help="FIRST:SECOND")
    gathering.add_argument(
        "--onto", type=Path, help="an earlier study JSON: keep its runs, add these, and make its comparisons again"
    )
    gathering.add_argument("--out", type=Path, required=True)
    tabling = commands.add_parser("table", help="markdown tables of a gathered JSON")
    tabling.add_argument("study", type=Path)
    tabling.add_argument("--readme", type=Path, help=f"rewrite the block between {BEGIN} and {END} in this file")
    tabling.add_argument("--check", action="store_true", help="with --readme: exit 1 if the block is stale")
    args = parser.parse_args(argv)
    try:
        if args.command == "gather":
            onto = json.loads(args.onto.read_text()) if args.onto is not None else None
            study = gather(args.run, args.compare, onto)
            args.out.write_text(json.dumps(study, indent=1) + "\n")
            print(table(study))
            return 0
        markdown = table(json.loads(args.study.read_text()))
        if args.readme is None:
            print(markdown)
            return 0
        text = args.readme.read_text()
        updated = with_block(text, markdown)
        if args.check:
            if updated != text:
                print(f"seed_study: the table in {args.readme} is not what {args.study} gives", file=sys.stderr)
                return 1
            return 0
        args.readme.write_text(updated)
    except (ValueError, OSError, KeyError) as error:
        print(f"seed_study: {error}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
