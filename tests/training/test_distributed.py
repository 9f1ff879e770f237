"""Two CPU processes (gloo) train data-parallel: gradients are averaged and the ranks stay identical."""

import os
import socket
from pathlib import Path

import torch
import torch.distributed as dist
import torch.multiprocessing as mp

from semantic_exploration.training.a2c import Args, train
from semantic_exploration.training.distributed import DistContext, average_gradients, init_distributed

TINY = [
    "camera.width=32",
    "camera.height=32",
    "map.size_cells=161",
    "map.crop_cells=33",
    "train.num_envs=2",
    "train.n_steps=4",
    "train.episode_steps=8",
]
WORLD_SIZE = 2


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def _worker(rank: int, port: int, out_dir: str) -> None:
    """One torchrun-like rank: the environment variables torchrun would set, then a tiny training run."""
    os.environ.update(
        {"MASTER_ADDR": "127.0.0.1", "MASTER_PORT": str(port), "RANK": str(rank), "LOCAL_RANK": str(rank),
         "WORLD_SIZE": str(WORLD_SIZE)}
    )
    torch.set_num_threads(1)
    context, _ = init_distributed("cpu")  # joins through the environment, as under torchrun
    assert dist.get_backend() == "gloo" and context == DistContext(rank, WORLD_SIZE, rank)
    # The averaging itself: rank r contributes gradient r, everybody ends with the mean 0.5.
    parameter = torch.nn.Parameter(torch.zeros(3))
    parameter.grad = torch.full((3,), float(rank))
    average_gradients([parameter], context)
    summary = train(
        Args(override=TINY, total_steps=WORLD_SIZE * 2 * 4, building_pool=1, run_dir=out_dir, eval_envs=0,
             threads=1, progress=False)
    )
    torch.save(
        {"grad": parameter.grad, "state": summary["agent"].state_dict(), "updates": summary["updates"]},
        Path(out_dir) / f"rank{rank}.pt",
    )


def test_two_gloo_ranks_stay_identical(tmp_path: Path) -> None:
    mp.spawn(_worker, args=(_free_port(), str(tmp_path)), nprocs=WORLD_SIZE, join=True)
    ranks = [torch.load(tmp_path / f"rank{r}.pt", weights_only=True) for r in range(WORLD_SIZE)]
    for result in ranks:
        assert torch.equal(result["grad"], torch.full((3,), 0.5))
        assert result["updates"] == 1
    first, second = ranks[0]["state"], ranks[1]["state"]
    assert all(torch.equal(first[name], second[name]) for name in first), "weights or BatchNorm buffers differ"
    # Only rank 0 writes the log and the checkpoint; it records both ranks' steps.
    payload = torch.load(tmp_path / "checkpoint_0000001.pt", weights_only=True)
    assert payload["step"] == WORLD_SIZE * 2 * 4 and payload["world_size"] == WORLD_SIZE
    assert len(payload["rng"]["action_sampling"]) == WORLD_SIZE
