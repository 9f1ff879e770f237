"""Markdown tables and matplotlib figures from an evaluation JSON (explore-evaluate writes both).

``python -m semantic_exploration.evaluation.report out/eval/evaluation.json --readme README.md`` regenerates the
tables from the JSON and replaces the README's block between ``<!-- evaluation:begin -->`` and
``<!-- evaluation:end -->``, so the README's figures always come from a run's JSON.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

KIND_NAMES = {"room": "rooms", "corridor": "corridors"}
PAPER_TABLE1 = {
    "random": (57.34, 102.80),
    "rgb-lstm": (102.55, 118.51),
    "depth-lstm-8m": (137.40, 161.17),
    "ours": (153.49, 179.27),
    "depth-lstm": (178.85, 197.85),
}
"""The paper's Table 1 (m^2 on S3DIS, rooms / corridors; its Random uses ground-truth maps). Its m^2 are not
comparable with ours (other buildings, other sizes), its ratios to Random are."""
PAPER_ABLATIONS = {"projecting-features": (18.33, 55.83), "cnn-projection": (84.40, 102.65)}
"""The paper's Table 4 (ablations of ours), same units."""
ABLATIONS = tuple(PAPER_ABLATIONS)
"""Methods reported in the ablation table rather than in Table 1."""
PAPER_ORDER = (
    ("random", "rgb-lstm"), ("rgb-lstm", "depth-lstm-8m"), ("depth-lstm-8m", "ours"), ("ours", "depth-lstm"),
    ("rgb-lstm", "ours"), ("projecting-features", "random"), ("projecting-features", "ours"),
    ("random", "cnn-projection"), ("cnn-projection", "ours"),
)
"""Pairs (lower, higher) as the paper's tables order them, from rooms and from corridors (cnn-projection and
Random tie from corridors there: 102.65 vs 102.80)."""
CLASSICAL_ORDER = (("frontier", "ours"),)
"""Pairs the paper does not have: the classical method a roboticist would deploy instead, on the same maps."""


def interval_cell(value: dict[str, Any], digits: int = 1) -> str:
    """An interval's JSON form (mean, low, high) as a table cell: ``mean [low, high]``."""
    return f"{value['mean']:.{digits}f} [{value['low']:.{digits}f}, {value['high']:.{digits}f}]"


def _cell(entry: dict[str, Any], key: str = "score_m2", digits: int = 1) -> str:
    return interval_cell(entry[key], digits)


def table1_markdown(payload: dict[str, Any], methods: tuple[str, ...] | None = None,
                    paper: dict[str, tuple[float, float]] | None = None) -> str:
    """Table 1 (or, with ``methods``, another table of the same form): score, %Cov and the paired difference to
    ours, rooms and corridors; then the ratios to Random next to the paper's (``paper``: its table)."""
    protocol = payload["protocol"]
    rows = {m: v for m, v in payload["table1"].items() if (m in methods if methods else m not in ABLATIONS)}
    paper_table = {**PAPER_TABLE1, **(paper or {})}
    lines = [
        "| Method | rooms: score m² | rooms: %Cov | rooms: − ours m² | corridors: score m² | corridors: %Cov "
        "| corridors: − ours m² |",
        "|---|---|---|---|---|---|---|",
    ]
    for method, by_kind in rows.items():
        cells = []
        for kind in ("room", "corridor"):
            entry = by_kind[kind]
            diff = _cell(entry, "difference_vs_ours_m2") if "difference_vs_ours_m2" in entry else "—"
            cells += [_cell(entry), _cell(entry, "coverage_pct"), diff]
        lines.append(f"| {method} | " + " | ".join(cells) + " |")
    ratio_lines = [
        "",
        "| Method | × Random, rooms | × Random, corridors | paper: × Random, rooms / corridors "
        "| collisions, rooms | collisions, corridors |",
        "|---|---|---|---|---|---|",
    ]
    for method, by_kind in rows.items():
        ratios = [
            (_cell(by_kind[k], "ratio_vs_random", 2) if "ratio_vs_random" in by_kind[k] else "1")
            for k in ("room", "corridor")
        ]
        paper_row = paper_table.get(method)
        base = PAPER_TABLE1["random"]
        paper_cell = f"{paper_row[0] / base[0]:.2f} / {paper_row[1] / base[1]:.2f}" if paper_row else "—"
        collisions = [_cell(by_kind[k], "collisions") for k in ("room", "corridor")]
        ratio_lines.append(f"| {method} | " + " | ".join([*ratios, paper_cell, *collisions]) + " |")
    note = (
        f"\n{protocol['starts_per_kind']} starts per kind over {protocol['buildings']} `{protocol['split']}` "
        f"buildings, {protocol['episode_steps']} steps; mean [{protocol['interval']}]."
    )
    return "\n".join(lines + ratio_lines) + note


def table1_compact_markdown(payload: dict[str, Any]) -> str:
    """Table 1 in one table for the README: score, paired difference to ours and ratio to Random per start kind,
    and the paper's ratio (%Cov and collisions: tables.md)."""
    protocol = payload["protocol"]
    lines = ["| Method | rooms: score m² | − ours | × Random | corridors: score m² | − ours | × Random "
             "| paper: × Random | training |", "|---|---|---|---|---|---|---|---|---|"]
    base = PAPER_TABLE1["random"]
    trained = payload["provenance"].get("training", {})
    for method, by_kind in payload["table1"].items():
        if method in ABLATIONS:
            continue
        record = trained.get(method)
        cells = []
        for kind in ("room", "corridor"):
            entry = by_kind[kind]
            cells += [_cell(entry),
                      _cell(entry, "difference_vs_ours_m2") if "difference_vs_ours_m2" in entry else "—",
                      _cell(entry, "ratio_vs_random", 2) if "ratio_vs_random" in entry else "1"]
        paper = PAPER_TABLE1.get(method)
        cells.append(f"{paper[0] / base[0]:.2f} / {paper[1] / base[1]:.2f}" if paper else "—")
        cells.append(_budget(record) if record else "—")
        lines.append(f"| {method} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + (
        f"\n\n{protocol['starts_per_kind']} starts per kind over {protocol['buildings']} `{protocol['split']}` "
        f"buildings, {protocol['episode_steps']} steps; mean [{protocol['interval']}]."
    )


def _budget(record: dict[str, Any]) -> str:
    """A training record as '640k steps, 16 min', with the checkpoint's own steps where validation chose an
    earlier one than the run's last: '1117k steps, 30 min (256k chosen)'."""
    budget = f"{record['run_env_steps'] / 1000:.0f}k steps, {record['run_wall_s'] / 60:.0f} min"
    if record.get("env_steps", record["run_env_steps"]) < record["run_env_steps"]:
        budget += f" ({record['env_steps'] / 1000:.0f}k chosen)"
    return budget


def ablation_markdown(payload: dict[str, Any]) -> str:
    """The paper's ablations of ours (its Table 4) beside ours and Random, same columns as Table 1."""
    present = [m for m in ABLATIONS if m in payload["table1"]]
    if not present:
        return ""
    lines = ["| Ablation | rooms: score m² | rooms: − ours m² | × Random (paper) | corridors: score m² "
             "| corridors: − ours m² | × Random (paper) | training |", "|---|---|---|---|---|---|---|---|"]
    trained = payload["provenance"].get("training", {})
    base = PAPER_TABLE1["random"]
    for method in present:
        cells = []
        for index, kind in enumerate(("room", "corridor")):
            entry = payload["table1"][method][kind]
            diff = _cell(entry, "difference_vs_ours_m2") if "difference_vs_ours_m2" in entry else "—"
            ratio = _cell(entry, "ratio_vs_random", 2) if "ratio_vs_random" in entry else "—"
            cells += [_cell(entry), diff, f"{ratio} ({PAPER_ABLATIONS[method][index] / base[index]:.2f})"]
        record = trained.get(method)
        cells.append(_budget(record) if record else "—")
        lines.append(f"| {method} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def ordering_markdown(payload: dict[str, Any]) -> str:
    """For each ordering the paper's tables show, whether it holds here: the paired difference (higher - lower)
    over the same starts, with its cluster-bootstrap interval."""
    from semantic_exploration.evaluation.statistics import interval

    table = payload["table1"]
    lines = ["| paper: lower < higher | rooms: higher − lower m² | holds? | corridors: higher − lower m² | holds? |",
             "|---|---|---|---|---|"]
    for lower, higher in (*PAPER_ORDER, *CLASSICAL_ORDER):
        if lower not in table or higher not in table:
            continue
        cells = []
        for kind in ("room", "corridor"):
            low, high = table[lower][kind]["per_episode"], table[higher][kind]["per_episode"]
            if low["building_seed"] != high["building_seed"]:
                raise ValueError(f"{lower} and {higher} did not run from the same starts")
            difference = interval(np.asarray(high["score_m2"]) - np.asarray(low["score_m2"]),
                                  np.asarray(low["building_seed"]))
            verdict = "yes" if difference.low > 0 else ("reversed" if difference.high < 0 else "tie")
            cells += [f"{difference.mean:.1f} [{difference.low:.1f}, {difference.high:.1f}]", verdict]
        label = f"{lower} < {higher}" + (" (not in the paper)" if (lower, higher) in CLASSICAL_ORDER else "")
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    if len(lines) == 2:
        return ""
    return "\n".join(lines) + (
        "\n\n'yes': the interval of the paired difference lies above zero; 'reversed': below; 'tie': it spans zero."
    )


def budget_markdown(payload: dict[str, Any]) -> str:
    """What training each learned method got (from the records stored in the checkpoints)."""
    trained = payload["provenance"].get("training", {})
    if not trained:
        return ""
    lines = ["| Method | env steps (run) | wall time (run) | selected checkpoint | seed |", "|---|---|---|---|---|"]
    for method, record in trained.items():
        if not record:
            lines.append(f"| {method} | — | — | — | — |")
            continue
        lines.append(
            f"| {method} | {record['run_env_steps']:,} | {record['run_wall_s'] / 60:.1f} min "
            f"| {record['env_steps']:,} steps | {record['seed']} |"
        )
    return "\n".join(lines)


def noise_markdown(payload: dict[str, Any]) -> str:
    """The noise tables: score per method and start kind under each odometry-noise row."""
    if not payload.get("noise"):
        return ""
    methods = [m for m in next(iter(payload["noise"].values())) if m != "setting"]
    header = (
        "| Odometry noise (mean/std per step) | "
        + " | ".join(f"{m}, {KIND_NAMES[k]}" for m in methods for k in ("room", "corridor"))
        + " |"
    )
    lines = [header, "|---|" + "---|" * (2 * len(methods))]
    table1 = payload["table1"]
    lines.append(
        "| none | "
        + " | ".join(_cell(table1[m][k]) for m in methods for k in ("room", "corridor") if m in table1)
        + " |"
    )
    for name, row in payload["noise"].items():
        lines.append(
            f"| {name} | " + " | ".join(_cell(row[m][k]) for m in methods for k in ("room", "corridor")) + " |"
        )
    protocol = payload["protocol"]
    return "\n".join(lines) + (
        f"\n\n{protocol['noise_starts_per_kind']} starts per kind per row (the same starts "
        f"for every method; the 'none' row is Table 1's); {protocol['noise']}."
    )


def write_report(payload: dict[str, Any], samples: dict[str, Any] | None, out: Path) -> None:
    """tables.md, curves.png and (with samples) maps.png and worst.png in ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    text = ["## Table 1", "", table1_markdown(payload)]
    for title, section in (("Ablations", ablation_markdown(payload)), ("The paper's ordering", ordering_markdown(
            payload)), ("Training budgets", budget_markdown(payload))):
        if section:
            text += ["", f"## {title}", "", section]
    noise = noise_markdown(payload)
    if noise:
        text += ["", "## Odometry noise", "", noise]
    (out / "tables.md").write_text("\n".join(text) + "\n")
    plot_curves(payload, out / "curves.png")
    if samples:
        plot_maps(samples, payload, out / "maps.png", out / "worst.png")


def plot_curves(payload: dict[str, Any], path: Path) -> None:
    """Score and %Cov against steps, per method and start kind, with their interval bands."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(11, 7), sharex=True)
    for col, kind in enumerate(("room", "corridor")):
        for row, (key, label) in enumerate((("score_m2", "score (m²)"), ("coverage_pct", "%Cov"))):
            ax = axes[row, col]
            for method, by_kind in payload["table1"].items():
                band = by_kind[kind]["curves"][key]
                steps = np.arange(len(band["mean"]))
                (line,) = ax.plot(steps, band["mean"], label=method)
                ax.fill_between(steps, band["low"], band["high"], color=line.get_color(), alpha=0.2)
            ax.set_title(f"start in {KIND_NAMES[kind]}")
            ax.set_ylabel(label)
            ax.grid(alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel("step")
    axes[0, 0].legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _map_image(sample: dict[str, Any], size: int) -> tuple[np.ndarray, np.ndarray]:
    bem = np.unpackbits(sample["bem"], axis=-1, count=size).astype(bool)
    truth = np.unpackbits(sample["truth"], axis=-1, count=size).astype(bool)
    image = np.ones((size, size, 3))
    image[truth] = (0.82, 0.82, 0.82)
    image[bem & truth] = (0.2, 0.7, 0.3)
    image[bem & ~truth] = (0.9, 0.2, 0.2)
    return image, bem | truth


def plot_maps(samples: dict[str, Any], payload: dict[str, Any], maps_path: Path, worst_path: Path) -> None:
    """Fig. 3-like grid (same start for every method) and the worst episodes of ours (the paper's Fig. 4)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from semantic_exploration.config import get_preset

    map_cfg = get_preset(payload["provenance"]["preset"]).map
    size, cell = map_cfg.size_cells, map_cfg.cell_m
    centre = (size - 1) / 2

    def draw(ax: Any, sample: dict[str, Any], title: str, extent: tuple[int, int, int, int] | None = None) -> None:
        image, known = _map_image(sample, size)
        poses = np.asarray(sample["odom_poses"])
        cols, rows = poses[:, 0] / cell + centre, poses[:, 1] / cell + centre
        if extent is None:
            r, c = np.nonzero(known)
            extent = (
                min(r.min(), rows.min()) - 5,
                max(r.max(), rows.max()) + 5,
                min(c.min(), cols.min()) - 5,
                max(c.max(), cols.max()) + 5,
            )
        ax.imshow(image, origin="lower")
        ax.plot(cols, rows, color="tab:blue", lw=1)
        ax.plot(cols[0], rows[0], "o", color="gold", ms=5)
        ax.set_xlim(extent[2], extent[3])
        ax.set_ylim(extent[0], extent[1])
        ax.set_title(title, fontsize=8)
        ax.set_xticks([])
        ax.set_yticks([])

    first = samples["first"]
    methods = list(payload["table1"])
    fig, axes = plt.subplots(len(first), len(methods), figsize=(2.6 * len(methods), 2.8 * len(first)), squeeze=False)
    for row, kind in enumerate(first):
        truths = [np.unpackbits(first[kind][m]["truth"], axis=-1, count=size).astype(bool) for m in first[kind]]
        r, c = np.nonzero(
            np.any(truths, axis=0)
            | np.any(
                [np.unpackbits(first[kind][m]["bem"], axis=-1, count=size).astype(bool) for m in first[kind]], axis=0
            )
        )
        extent = (r.min() - 5, r.max() + 5, c.min() - 5, c.max() + 5) if len(r) else None
        for col, method in enumerate(methods):
            ax = axes[row, col]
            if method in first[kind]:
                sample = first[kind][method]
                draw(ax, sample, f"{method}, {KIND_NAMES[kind]}: {sample['score_m2']:.1f} m²", extent)
            else:
                ax.axis("off")
    fig.tight_layout()
    fig.savefig(maps_path, dpi=110)
    plt.close(fig)
    worst = samples["worst_ours"]
    if worst:
        fig, axes = plt.subplots(1, len(worst), figsize=(3 * len(worst), 3.2), squeeze=False)
        for ax, sample in zip(axes[0], worst, strict=True):
            draw(ax, sample, f"ours, {KIND_NAMES[sample['kind']]}: {sample['score_m2']:.1f} m²")
        fig.tight_layout()
        fig.savefig(worst_path, dpi=110)
        plt.close(fig)


BEGIN, END = "<!-- evaluation:begin -->", "<!-- evaluation:end -->"


def readme_block(payload: dict[str, Any], figures: str, json_path: str | None = None) -> str:
    """The README's evaluation block: provenance line, Table 1, noise tables, figures."""
    prov = payload["provenance"]
    machine = prov["machine"]
    head = (
        f"Generated from `{json_path or figures + '/evaluation.json'}` by `scripts/readme_results.py`; "
        f"made by `{prov['command']}` at commit `{(prov['git_commit'] or '?')[:10]}` on {prov['date'][:10]} "
        f"({machine['cpu']}, {machine['cores']} cores, torch {machine['torch']}, "
        f"{payload['timing']['wall_s'] / 60:.0f} min with {payload['timing']['workers']} processes; "
        f"checkpoint sha256 `{(prov['checkpoint_sha256'] or 'none')[:12]}`)."
    )
    for run in prov.get("merged_runs", []):
        head += (
            f" Rows {', '.join(run['methods'])}: `{run['command']}` at commit `{(run['git_commit'] or '?')[:10]}` on "
            f"{run['date'][:10]} ({run['machine']['cpu']}, {run['wall_s'] / 60:.0f} min), paired with this run's "
            f"episodes (same protocol and seed, so the same starts; "
            + ("carried over from an earlier base run: rows that do not use ours' weights)." if run.get("carried_over")
               else f"ours' weights sha256 `{(run.get('checkpoint_weights_sha256') or '?')[:12]}`).")
        )
    parts = [BEGIN, head, "", table1_compact_markdown(payload)]
    for title, section in (("Ablations of ours (the paper's Table 4)", ablation_markdown(payload)),
                           ("Does the paper's ordering hold here?", ordering_markdown(payload))):
        if section:
            parts += ["", f"**{title}**", "", section]
    parts += [
        "",
        f"%Cov, collisions, the odometry-noise tables (the paper's Tables 2-3) and each learned method's training "
        f"budget: "
        f"[{figures}/tables.md]({figures}/tables.md).",
        "",
        f"![score and %Cov curves]({figures}/curves.png)",
        "",
        # One paragraph: the map figures (the base run's, each merged run's, ours' worst) side by side.
        " ".join([
            f"![final maps from the same start]({figures}/maps.png)",
            *(f"![the same starts: {', '.join(run['methods'])}]({figures}/maps_{run['methods'][0]}.png)"
              for run in prov.get("merged_runs", [])),
            f"![worst episodes of ours]({figures}/worst.png)",
        ]),
        END,
    ]
    return "\n".join(parts)


def update_readme(readme: Path, payload: dict[str, Any], figures: str) -> None:
    """Replace the block between the markers in ``readme``."""
    readme.write_text(replace_block(readme.read_text(), BEGIN, END, readme_block(payload, figures), str(readme)))


def replace_block(text: str, begin: str, end: str, block: str, where: str = "the text") -> str:
    """``text`` with everything from marker ``begin`` to marker ``end`` replaced by ``block`` (which carries the
    markers itself); ValueError naming ``where`` if either marker is missing."""
    if begin not in text or end not in text:
        raise ValueError(f"{where} has no {begin} ... {end} block")
    before, rest = text.split(begin, 1)
    return before + block + rest.split(end, 1)[1]


def main(argv: list[str] | None = None) -> None:
    """Regenerate tables (and the README block) from an evaluation JSON."""
    parser = argparse.ArgumentParser(prog="python -m semantic_exploration.evaluation.report", description=__doc__)
    parser.add_argument("json", type=Path)
    parser.add_argument("--readme", type=Path, default=None)
    parser.add_argument("--figures", default=None, help="path of the figures relative to the README")
    args = parser.parse_args(argv)
    try:
        payload = json.loads(args.json.read_text())
    except (OSError, json.JSONDecodeError) as error:
        print(f"report: error: cannot read {args.json}: {error}", file=sys.stderr)
        sys.exit(2)
    write_report(payload, None, args.json.parent)
    if args.readme:
        update_readme(args.readme, payload, args.figures or str(args.json.parent))


if __name__ == "__main__":
    main()
