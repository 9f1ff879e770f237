"""Average the model weights of several checkpoints of one run into one checkpoint (evaluate it with
``explore-evaluate --checkpoint FILE``, ship it with ``ship_model.py RUN --checkpoint FILE``).

    .venv/bin/python scripts/average_checkpoints.py runs/lite10 1700 1750 1800 1850 --out runs/lite10/avg.pt
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from semantic_exploration.checkpoint import CheckpointError, average_checkpoints, save_checkpoint


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("updates", type=int, nargs="+", help="updates whose checkpoints are averaged")
    parser.add_argument("--out", type=Path, required=True, help="the averaged checkpoint to write")
    ns = parser.parse_args(argv)
    paths = [ns.run_dir / f"checkpoint_{update:07d}.pt" for update in ns.updates]
    try:
        averaged = average_checkpoints(paths)
    except CheckpointError as error:
        sys.exit(f"average_checkpoints: {error}")
    save_checkpoint(ns.out, averaged)
    print(f"{ns.out}: the mean of updates {', '.join(map(str, ns.updates))} of {ns.run_dir}")


if __name__ == "__main__":
    main()
