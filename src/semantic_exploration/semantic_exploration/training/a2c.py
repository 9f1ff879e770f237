"""explore-train: end-to-end n-step advantage actor-critic (synchronous A3C) over a batch of simulated robots.

One file, read top to bottom (in the spirit of cleanrl's ``ppo_atari.py``):

1. ``Args``: every knob of a run, one line of doc each (``explore-train --help`` prints them).
2. The rollout: for t = 0..n-1 the policy acts on the crops of the current frame, the simulator renders
   the next frame, and the agent processes it (segmentation -> floor projection -> AEM/BEM -> crops).
   The reward of action a_t is computed from that next frame: BEM cells it turned free, pixels its
   segmentation calls floor that are not, and whether a_t collided. The policy gradient of each action
   reaches the segmenter through the floor confidence of the frame it acted on, projected into the AEM
   and cropped (``ExplorationAgent.map_step``: the maps themselves are not tracked by autograd, so the
   gradient is truncated to the current frame's evidence); the first action of a rollout acts on crops
   computed in the previous rollout, so its gradient trains the policy, not the segmenter.
3. Episode ends: the env truncates every ``episode_steps`` and resets in the same step, returning the last
   frame as ``info['final_obs']``. That frame yields the reward of the last action; the episode is then
   treated as finished (**bootstrap value 0**: the horizon is fixed and part of the task), and the new
   episode's first frame is processed on empty maps to give the next action's crops.
4. The update: n-step returns ``R_t = r_t + gamma R_{t+1}`` from ``V(s_n)``, advantage ``R_t - V(s_t)`` (or
   its generalised form, GAE with ``train.gae_lambda`` < 1, the critic then fitting the lambda-return),
   ``loss = policy + value_coef * value - entropy_coef * entropy + seg_coef * cross-entropy`` (the
   segmentation loss on the simulator's super-class labels of every processed frame), gradients averaged
   over ranks, clipped to ``max_grad_norm``, one Adam step.

Resumability. A rollout's state (simulator poses, maps) is not saved, so training runs in *segments* of
``checkpoint_every`` updates: at the first update of every segment the env is reset with a seed derived from
``(seed, rank, update)`` and the maps are emptied. A straight run does exactly the same, so resuming from a
checkpoint taken at a segment boundary reproduces the straight run bit for bit (same thread count). The
checkpoint holds the weights, Adam's state, each rank's torch CPU RNG state and action-sampling generator
state; the env's numpy generators need not be saved because the env is reseeded at the boundary. With the
defaults a segment is 50 updates x 20 steps = 1000 steps = 5 whole 200-step episodes, so the reseeding
never cuts an episode. The checkpoint written at the very end may sit inside a segment: resuming from it
continues correctly but from a fresh reset there.

Multi-process: ``torchrun --nproc_per_node K -m semantic_exploration.training.a2c ...``; every rank owns
``num_envs`` robots with its own seeds and buildings, rank 0 logs, validates and checkpoints (see
:mod:`.distributed`).

Usage, one command each::

    explore-train --preset lite --pretrain-steps 3000 --total-steps 2000000 --run-dir runs/lite
    explore-train --preset lite --total-steps 4000000 --run-dir runs/lite --resume runs/lite/checkpoint_0003100.pt
    torchrun --nproc_per_node 4 -m semantic_exploration.training.a2c --preset paper --device cuda --num-envs 8 \
        --pretrain-steps 3000 --total-steps 2000000 --run-dir runs/paper
"""

from __future__ import annotations

import dataclasses
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.distributions import Categorical
from torch.nn.functional import mse_loss

from semantic_exploration.agent import NO_ACTION, ExplorationAgent, Observed, PolicyState, select_actions
from semantic_exploration.baselines.learned import AGENT_BUILDERS, LearningAgent, build_method_agent, checkpoint_method
from semantic_exploration.checkpoint import (
    CheckpointError,
    check_preset,
    load_agent_part,
    load_checkpoint,
    preset_fingerprint,
    save_checkpoint,
)
from semantic_exploration.cli import check_at_least, parse_dataclass_args, preset_with_overrides
from semantic_exploration.config import SECTIONS
from semantic_exploration.evaluation.statistics import interval
from semantic_exploration.hardware import resolve_precision
from semantic_exploration.mapping.mapper import move_report
from semantic_exploration.mapping.maps import MapState
from semantic_exploration.sim.env import ExplorationVectorEnv
from semantic_exploration.training.distributed import (
    DistContext,
    average_float_buffers,
    average_gradients,
    broadcast_module,
    gather_objects,
    init_distributed,
    mean_over_ranks,
    shutdown_distributed,
)
from semantic_exploration.training.metrics import JsonlLog, ProgressBar, SectionTimer, plot_curves, read_jsonl
from semantic_exploration.training.pretrain_seg import PretrainArgs, pretrain
from semantic_exploration.training.rewards import RewardTerms, exploration_reward

Obs = dict[str, torch.Tensor]


@dataclass
class Args:
    """One training run."""

    preset: str = "lite"
    """Preset name ('lite' or 'paper')."""
    method: str = "ours"
    """Agent to train: 'ours', or a learned baseline of the paper (one of baselines.learned.AGENT_BUILDERS)."""
    override: list[str] = field(default_factory=list)
    """Preset overrides 'section.field=value' (e.g. camera.width=32); they become part of the checkpoint's preset."""
    total_steps: int = 2_000_000
    """Env steps to train for, summed over all robots of all ranks (rounded up to whole updates)."""
    schedule_steps: int = 0
    """Env steps over which the lr and entropy schedules decay (0: total_steps); set it to give another run the
    schedule of a run that its wall-clock budget stopped early."""
    max_minutes: float = 0.0
    """Wall-clock budget of the whole run, pre-training included (0: none); the update that crosses it is the last,
    and it is checkpointed and validated like the end of total_steps."""
    seed: int = 0
    """Seed of the weights, the env resets and the action sampling."""
    num_envs: int = 0
    """Robots per rank; 0 takes the preset's train.num_envs."""
    building_pool: int = 8
    """Train buildings each rank's env draws its episodes from (rank r takes train buildings r*pool ...)."""
    device: str = "cpu"
    """'cpu' or 'cuda' (each torchrun rank takes cuda:LOCAL_RANK)."""
    run_dir: str = "runs/a2c"
    """Where the log (train.jsonl), the curves (reward.png) and the checkpoints go."""
    checkpoint_every: int = 50
    """Updates per segment: a checkpoint is written and the env reseeded from (seed, rank, update) at each boundary."""
    eval_every: int = 100
    """Updates between validation runs on 'val' buildings (0: only at the end)."""
    eval_envs: int = 32
    """Robots (one episode each, the same starts every time) per validation run; 0 disables validation."""
    eval_buildings: int = 16
    """Validation buildings those robots start in (the paper's score gets a cluster-bootstrap interval over them)."""
    eval_greedy: bool = False
    """Validate with the most likely action instead of sampling."""
    resume: str = ""
    """Checkpoint to continue from (weights, optimiser, RNG states, step and update counters)."""
    init_from: str = ""
    """Checkpoint to initialise from: its segmenter (explore-pretrain-seg), and its policy too where it has one."""
    pretrain_steps: int = 0
    """Without resume/init-from: first pre-train the segmenter for this many steps (run_dir/segmenter.pt)."""
    threads: int = 1
    """torch intra-op threads per rank (1 measured fastest on the shared 2-core box; try 2+ on a dedicated one)."""
    plot_every: int = 25
    """Updates between redraws of reward.png."""
    progress: bool = True
    """Draw a progress bar with ETA on stderr (rank 0)."""


@dataclass
class Carry:
    """What one rollout hands to the next: the state after the last processed frame."""

    maps: MapState
    """Maps after that frame (detached at the rollout boundary)."""
    crops: torch.Tensor
    """Its policy input, on which the next action is chosen."""
    policy_state: PolicyState
    """The policy's recurrent state after the last action (detached at the rollout boundary: truncated BPTT)."""
    starts: torch.Tensor
    """[N] bool: ``crops`` is the first frame of an episode, so the recurrent state is zeroed before acting."""
    episode_return: torch.Tensor
    """[N] reward summed since the episode began."""
    episode_free_cells: torch.Tensor
    """[N] BEM cells turned free since the episode began."""


@dataclass
class Advance:
    """The outcome of one action: the next frame processed, and its reward."""

    terms: RewardTerms
    """Reward of the action, per robot."""
    seg_ce: torch.Tensor
    """[M] mean segmentation cross-entropy of every frame processed (M = N, plus one per new episode)."""
    maps: MapState
    """Maps after the frame (empty-started where a new episode began)."""
    crops: torch.Tensor
    """Policy input for the next action."""
    ended: torch.Tensor
    """[N] bool: the action ended its robot's episode."""
    obs: Obs
    """The env's observation after the action (a new episode's first frame where one began)."""
    info: dict[str, Any]
    """The env's info of the step (``final_obs`` and ``final_info`` where an episode ended)."""
    scored_maps: MapState
    """Maps after the frame that scored the action: an ended episode's final maps (``maps`` where none ended)."""
    scored_crops: torch.Tensor
    """Policy input of that frame (``crops`` where no episode ended)."""


def n_step_returns(rewards: torch.Tensor, ended: torch.Tensor, bootstrap: torch.Tensor, gamma: float) -> torch.Tensor:
    """Discounted n-step returns [T, N] of rewards [T, N], cut where ``ended`` [T, N] (the episode ended after
    step t, so nothing after it counts) and bootstrapped from ``bootstrap`` [N] = V(s_T) otherwise."""
    returns = torch.empty_like(rewards)
    running = bootstrap
    for t in reversed(range(rewards.shape[0])):
        running = rewards[t] + gamma * running * (~ended[t]).to(rewards.dtype)
        returns[t] = running
    return returns


def gae_advantages(
    rewards: torch.Tensor, values: torch.Tensor, ended: torch.Tensor, bootstrap: torch.Tensor, gamma: float,
    lam: float,
) -> torch.Tensor:
    """Generalised advantage estimates [T, N] (Schulman et al. 2016) from rewards and critic values [T, N], cut
    where ``ended`` and bootstrapped from ``bootstrap`` [N]. ``lam = 1`` gives the n-step return minus V(s_t),
    the plain A2C advantage; smaller ``lam`` trusts the critic more, trading bias for variance."""
    if lam == 1.0:  # the exact n-step advantage, bit for bit as before GAE existed
        return n_step_returns(rewards, ended, bootstrap, gamma) - values
    advantages = torch.empty_like(rewards)
    running = torch.zeros_like(bootstrap)
    next_value = bootstrap
    for t in reversed(range(rewards.shape[0])):
        alive = (~ended[t]).to(rewards.dtype)
        delta = rewards[t] + gamma * next_value * alive - values[t]
        running = delta + gamma * lam * alive * running
        advantages[t] = running
        next_value = values[t]
    return advantages


ACTION_STREAM, RESET_STREAM = 0, 1
"""Keys that keep the seeds derived for action sampling and for env resets apart."""


def derive_seed(seed: int, rank: int, stream: int, update: int = 0) -> int:
    """A 32-bit seed for one purpose (``stream``) of one rank, e.g. the env reset of the segment at ``update``."""
    return int(np.random.SeedSequence([seed, rank, stream, update]).generate_state(1)[0])


def _select_rows(obs: Obs, rows: torch.Tensor) -> Obs:
    """The robots ``rows`` of a batched observation."""
    return {key: value[rows.to(value.device)] for key, value in obs.items()}


def _where_rows(mask: torch.Tensor, chosen: Obs, other: Obs) -> Obs:
    """Per robot, ``chosen`` where ``mask`` [N] is set and ``other`` elsewhere (same keys)."""
    merged = {}
    for key, value in other.items():
        rows = mask.to(value.device).view(-1, *([1] * (value.dim() - 1)))
        merged[key] = torch.where(rows, chosen[key].to(value.device), value)
    return merged


def _merge_maps(maps: MapState, rows: torch.Tensor, replacement: MapState) -> MapState:
    """``maps`` with the robots ``rows`` replaced (differentiably for the AEM)."""
    rows = rows.to(maps.aem.device)
    features = None
    if maps.features is not None and replacement.features is not None:
        features = maps.features.index_copy(0, rows, replacement.features)
    return MapState(
        aem=maps.aem.index_copy(0, rows, replacement.aem),
        bem=maps.bem.index_copy(0, rows, replacement.bem),
        bumped=maps.bumped.index_copy(0, rows, replacement.bumped),
        features=features,
    )


class Stepper:
    """Runs frames through the agent and actions through the env, with the time of each stage recorded."""

    def __init__(
        self,
        agent: LearningAgent,
        env: ExplorationVectorEnv,
        device: torch.device,
        timer: SectionTimer,
        precision: str = "float32",
    ):
        """``precision`` is TrainConfig.precision ('bfloat16': the convolutions under autocast)."""
        self.agent = agent
        self.env = env
        self.device = device
        self.timer = timer
        self.bfloat16 = precision == "bfloat16"

    def process(self, obs: Obs, last_actions: torch.Tensor, maps: MapState) -> Observed:
        """One frame through the agent's perception and maps, with its supervised loss (the frame's labels)."""
        with self.timer("perception_maps"):
            move = move_report(obs, last_actions, self.device)
            return self.agent.observe(obs, move, maps, self.bfloat16, labels=obs["labels"])

    def reset(self, seed: int) -> tuple[MapState, torch.Tensor]:
        """Reset the env from ``seed`` and process the first frames on empty maps: (maps, crops)."""
        with self.timer("render"):
            obs, _ = self.env.reset(seed=seed)
        return self.start(obs)

    def start(self, obs: Obs) -> tuple[MapState, torch.Tensor]:
        """Process the first frames ``obs`` of new episodes in every env on empty maps: (maps, crops)."""
        empty = self.agent.init_maps(self.env.num_envs, self.device)
        no_actions = torch.full((self.env.num_envs,), NO_ACTION, dtype=torch.long)
        observed = self.process(obs, no_actions, empty)
        return observed.maps, observed.policy_input

    def advance(self, actions: torch.Tensor, maps: MapState) -> Advance:
        """Execute ``actions`` [N] (CPU long), process the resulting frame and score the actions."""
        with self.timer("render"):
            obs, _, terminated, truncated, info = self.env.step(actions.numpy())
        ended = (torch.as_tensor(terminated) | torch.as_tensor(truncated)).to(torch.bool).cpu()
        # Where an episode ended, the reward of its last action is in the final frame, not in the reset one.
        scored = _where_rows(ended, info["final_obs"], obs) if bool(ended.any()) else obs
        observed = self.process(scored, actions, maps)
        maps, crops = observed.maps, observed.policy_input
        with self.timer("loss"):
            terms = exploration_reward(observed.newly_free, observed.seg_logits, scored["labels"].to(self.device),
                                       scored["collided"], self.agent.preset.reward)
        assert observed.aux_loss is not None  # process() passes the labels
        aux_losses = [observed.aux_loss]
        scored_maps, scored_crops = maps, crops
        if bool(ended.any()):
            rows = ended.nonzero().squeeze(1)
            fresh = _select_rows(obs, rows)
            empty = self.agent.init_maps(len(rows), self.device)
            no_actions = torch.full((len(rows),), NO_ACTION, dtype=torch.long)
            start = self.process(fresh, no_actions, empty)
            maps = _merge_maps(maps, rows, start.maps)
            crops = crops.index_copy(0, rows.to(self.device), start.policy_input)
            assert start.aux_loss is not None
            aux_losses.append(start.aux_loss)
        return Advance(terms, torch.cat(aux_losses), maps, crops, ended, obs, info, scored_maps, scored_crops)


@dataclass
class Acted:
    """The policy's choice at one step, for a batch of robots."""

    actions: torch.Tensor
    """[N] CPU long."""
    log_prob: torch.Tensor
    """[N] log-probability of each action."""
    entropy: torch.Tensor
    """[N] entropy of each robot's action distribution."""
    value: torch.Tensor
    """[N] critic estimate."""
    state: PolicyState
    """The policy's recurrent state after this step."""


def act(
    agent: LearningAgent,
    crops: torch.Tensor,
    state: PolicyState,
    starts: torch.Tensor,
    generator: torch.Generator,
    greedy: bool = False,
    bfloat16: bool = False,
) -> Acted:
    """The policy on ``crops`` (its input) with recurrent ``state``, zeroed where ``starts`` [N]."""
    logits, values, state = agent.policy_step(crops, state, starts, bfloat16)
    actions = select_actions(logits.detach().cpu(), generator, greedy).to(torch.long)
    distribution = Categorical(logits=logits)
    return Acted(actions, distribution.log_prob(actions.to(logits.device)), distribution.entropy(), values, state)


def detach_state(state: PolicyState) -> PolicyState:
    """The recurrent state cut from the autograd graph (the truncation of BPTT at a rollout boundary)."""
    return tuple(tensor.detach() for tensor in state)


KIND = "a2c"
"""``kind`` entry of the checkpoints written here."""

RESUME_FIELDS = ("method", "seed", "num_envs", "building_pool", "checkpoint_every")
"""Args that must match between a checkpoint and the run resuming it (they decide the rollouts)."""


def _check_resumable(payload: dict[str, Any], args: Args, num_envs: int, world_size: int, path: str) -> None:
    """CheckpointError naming every run setting that differs from the checkpoint's."""
    if payload.get("kind") != KIND:
        raise CheckpointError(
            f"checkpoint {path} is a {payload.get('kind')!r} checkpoint, not an {KIND!r} one, so it cannot be resumed"
            " (a pre-trained segmenter goes to --init-from)"
        )
    missing = [key for key in ("optimizer", "rng", "update", "step", "args") if key not in payload]
    if missing:
        raise CheckpointError(f"checkpoint {path} lacks {', '.join(missing)}, so it cannot be resumed")
    stored = payload["args"]
    wanted = {**{name: getattr(args, name) for name in RESUME_FIELDS}, "num_envs": num_envs, "world_size": world_size}
    have = {**{name: stored.get(name) for name in RESUME_FIELDS}, "world_size": payload.get("world_size"),
            "method": checkpoint_method(payload)}
    mismatches = [f"{key}: checkpoint {have[key]!r}, configured {value!r}" for key, value in wanted.items()
                  if have[key] != value]
    if mismatches:
        raise CheckpointError(f"checkpoint {path} cannot be resumed by this run: " + "; ".join(mismatches))


@torch.no_grad()
def validate(
    agent: LearningAgent, env: ExplorationVectorEnv, seed: int, greedy: bool, device: torch.device
) -> dict[str, float]:
    """One episode per robot of ``env`` from ``reset(seed)``, eval mode: mean return, explored area, and the paper's
    score (correct minus falsely-free m^2 of the final maps) with its 95% cluster-bootstrap interval over buildings
    (the checkpoint-selection metric)."""
    was_training = agent.training
    agent.eval()
    stepper = Stepper(agent, env, device, SectionTimer(device))
    generator = torch.Generator().manual_seed(seed)
    maps, crops = stepper.reset(seed)
    score, buildings = torch.zeros(env.num_envs), np.zeros(env.num_envs, np.int64)
    state = agent.initial_state(env.num_envs, device)
    starts = torch.ones(env.num_envs, dtype=torch.bool)
    returns = torch.zeros(env.num_envs, device=device)
    free_cells = torch.zeros(env.num_envs, device=device)
    false_pixels = torch.zeros(env.num_envs, device=device)
    collisions = torch.zeros(env.num_envs, device=device)
    for _ in range(env.episode_steps):
        acted = act(agent, crops, state, starts, generator, greedy)
        state, starts = acted.state, torch.zeros_like(starts)
        step = stepper.advance(acted.actions, maps)
        maps, crops = step.maps, step.crops
        if bool(step.ended.all()):
            final = step.info["final_info"]
            free = step.scored_maps.bem & ~step.scored_maps.bumped
            score = env.score_maps(free, agent.preset.map.cell_m, final["start_pose"], final["building_index"])[2]
            buildings = np.asarray(final["building_seed"])
        returns += step.terms.total
        free_cells += step.terms.newly_free_cells
        false_pixels += step.terms.false_free_pixels
        collisions += step.terms.collisions
    agent.train(was_training)
    cell_m2 = agent.preset.map.cell_m**2
    paper_score = interval(score.cpu().double().numpy(), buildings)
    return {
        "score_m2": paper_score.mean,
        "score_m2_low": paper_score.low,
        "score_m2_high": paper_score.high,
        "return": float(returns.mean()),
        "return_std": float(returns.std(unbiased=False)),
        "explored_m2": float(free_cells.mean() * cell_m2),
        "false_free_pixels": float(false_pixels.mean()),
        "collisions": float(collisions.mean()),
    }


def _rng_state(generator: torch.Generator, context: DistContext) -> dict[str, Any]:
    """Every rank's RNG states, gathered so rank 0 can store them (tensors only: loadable with weights_only)."""
    states = gather_objects((torch.get_rng_state(), generator.get_state()), context)
    return {
        "torch_cpu": [cpu for cpu, _ in states],
        "action_sampling": [sampling for _, sampling in states],
        "env": "reset at every segment start from derive_seed(seed, rank, RESET_STREAM, update); no state to store",
    }


def load_agent_weights(agent: LearningAgent, payload: dict[str, Any], path: str) -> None:
    """Every weight of ``agent`` from a checkpoint of the same method (CheckpointError naming what differs)."""
    try:
        agent.load_state_dict(payload["model"])
    except (KeyError, RuntimeError) as error:
        raise CheckpointError(f"checkpoint {path} does not match the agent: {error}") from error


def plot_log(log_path: Path, png_path: Path) -> None:
    """reward.png: episodic training return and validation return against env steps."""
    records = read_jsonl(log_path)
    train = [(r["step"], r["return"]) for r in records if r.get("kind") == "episodes"]
    val = [(r["step"], r["return"]) for r in records if r.get("kind") == "val"]
    curves = {"train return": tuple(zip(*train, strict=True)) if train else ((), ()),
              "val return": tuple(zip(*val, strict=True)) if val else ((), ())}
    plot_curves(png_path, curves, "episode return (raw, and smoothed 0.85)")  # type: ignore[arg-type]


def train(args: Args) -> dict[str, Any]:
    """Run the training described by ``args``; returns a summary (steps, updates, steps/s, seconds per section)."""
    context, device = init_distributed(args.device)
    try:
        return _train(args, context, device)
    finally:
        shutdown_distributed(context)


def _train(args: Args, context: DistContext, device: torch.device) -> dict[str, Any]:
    run_started = time.perf_counter()
    torch.set_num_threads(args.threads)
    preset = preset_with_overrides(args.preset, args.override)
    cfg = preset.train
    num_envs = args.num_envs or cfg.num_envs
    steps_per_update = cfg.n_steps * num_envs * context.world_size
    total_updates = math.ceil(args.total_steps / steps_per_update)
    schedule_updates = math.ceil((args.schedule_steps or args.total_steps) / steps_per_update)
    run_dir = Path(args.run_dir)
    if context.is_main and (args.checkpoint_every * cfg.n_steps) % cfg.episode_steps:
        print(f"explore-train: warning: a segment ({args.checkpoint_every} updates x {cfg.n_steps} steps) is not a "
              f"whole number of {cfg.episode_steps}-step episodes, so the reseeding cuts episodes short",
              file=sys.stderr)

    agent = build_method_agent(args.method, preset, seed=args.seed, device=device).train()
    optimizer = torch.optim.Adam(agent.parameters(), lr=cfg.learning_rate)
    generator = torch.Generator().manual_seed(derive_seed(args.seed, context.rank, ACTION_STREAM))
    update = 0
    if args.resume:
        payload = load_checkpoint(args.resume)
        check_preset(payload, preset, args.resume, SECTIONS)
        _check_resumable(payload, args, num_envs, context.world_size, args.resume)
        load_agent_weights(agent, payload, args.resume)
        optimizer.load_state_dict(payload["optimizer"])
        torch.set_rng_state(payload["rng"]["torch_cpu"][context.rank])
        generator.set_state(payload["rng"]["action_sampling"][context.rank])
        update = int(payload["update"])
    elif args.init_from:
        if not isinstance(agent, ExplorationAgent):  # the camera-LSTM agents have no segmenter
            raise CheckpointError(f"--init-from loads a segmenter, and method {args.method!r} has none")
        load_agent_part(agent.segmenter, args.init_from, preset, "segmenter")
        init_payload = load_checkpoint(args.init_from)
        if any(key.startswith("policy.") for key in init_payload.get("model", {})):
            if checkpoint_method(init_payload) != args.method:
                raise CheckpointError(f"--init-from {args.init_from} holds a {checkpoint_method(init_payload)!r} "
                                      f"policy, not a {args.method!r} one")
            load_agent_part(agent.policy, args.init_from, preset, "policy")
    elif args.pretrain_steps and not isinstance(agent, ExplorationAgent):
        if context.is_main:
            print(f"explore-train: method {args.method!r} has no segmenter; --pretrain-steps ignored", file=sys.stderr)
    elif args.pretrain_steps and isinstance(agent, ExplorationAgent):
        # Every rank pre-trains the same way (same seed, same frames), so no rank waits for another's file.
        pretrained = pretrain(PretrainArgs(
            preset=args.preset, override=args.override, steps=args.pretrain_steps, seed=args.seed,
            building_pool=args.building_pool,
            device=str(device), threads=args.threads, progress=args.progress and context.is_main,
            out=str(run_dir / "segmenter.pt") if context.is_main else "",
        ))
        agent.segmenter.load_state_dict(pretrained.segmenter.state_dict())
    broadcast_module(agent, context)
    parameters = list(agent.parameters())

    timer = SectionTimer(device)
    # The simulator renders on the training device: on CUDA the frames never cross the bus.
    env = ExplorationVectorEnv(
        preset, num_envs, split="train", device=device, building_pool=args.building_pool,
        pool_start=context.rank * args.building_pool,  # each rank explores its own buildings
    )
    precision = resolve_precision(cfg.precision, device)
    if context.is_main:
        print(f"explore-train: precision {precision} (train.precision={cfg.precision!r})", file=sys.stderr)
    stepper = Stepper(agent, env, device, timer, precision)
    log = JsonlLog(run_dir / "train.jsonl") if context.is_main else None
    val_env = None
    if context.is_main and args.eval_envs > 0:
        val_env = ExplorationVectorEnv(
            preset, args.eval_envs, split="val", device=device, building_pool=args.eval_buildings
        )
    progress = ProgressBar(total_updates * steps_per_update, update * steps_per_update) if (
        context.is_main and args.progress) else None

    def checkpoint(path: Path) -> None:
        payload = {
            "kind": KIND,
            "method": args.method,
            "preset": preset_fingerprint(preset),
            "model": agent.state_dict(),
            "optimizer": optimizer.state_dict(),
            "step": update * steps_per_update,
            "update": update,
            "rng": _rng_state(generator, context),
            "args": {**dataclasses.asdict(args), "num_envs": num_envs},
            "world_size": context.world_size,
            "precision": precision,  # what train.precision resolved to on this machine ('auto' says nothing)
        }
        if context.is_main:
            save_checkpoint(path, payload)

    cell_m2 = preset.map.cell_m**2
    carry: Carry | None = None
    section_totals: dict[str, float] = {}
    started = time.perf_counter()
    first_update = update
    while update < total_updates:
        update_started = time.perf_counter()
        if carry is None or update % args.checkpoint_every == 0:
            # The first frames only seed the maps and the first crops; no loss term reaches them.
            with torch.no_grad():
                maps, crops = stepper.reset(derive_seed(args.seed, context.rank, RESET_STREAM, update))
            zeros = torch.zeros(num_envs, device=device)
            carry = Carry(maps, crops, agent.initial_state(num_envs, device), torch.ones(num_envs, dtype=torch.bool),
                          zeros, zeros.clone())
        maps, crops, state, starts = carry.maps, carry.crops, carry.policy_state, carry.starts
        # Linear schedules over the planned updates (cleanrl's anneal_lr); a resumed run continues them exactly.
        done_fraction = min(update / schedule_updates, 1.0)
        entropy_coef = cfg.entropy_coef * (1.0 - (1.0 - cfg.entropy_final_fraction) * done_fraction)
        learning_rate = cfg.learning_rate * (1.0 - (1.0 - cfg.lr_final_fraction) * done_fraction)
        for group in optimizer.param_groups:
            group["lr"] = learning_rate
        log_probs, entropies, values, rewards, ended, seg_ce, terms = [], [], [], [], [], [], []
        episodes: list[dict[str, float]] = []
        for _ in range(cfg.n_steps):
            with timer("policy"):
                acted = act(agent, crops, state, starts, generator, bfloat16=stepper.bfloat16)
            step = stepper.advance(acted.actions, maps)
            maps, crops, state, starts = step.maps, step.crops, acted.state, step.ended
            log_probs.append(acted.log_prob)
            entropies.append(acted.entropy)
            values.append(acted.value)
            rewards.append(step.terms.total)
            ended.append(step.ended.to(device))
            seg_ce.append(step.seg_ce)
            terms.append(
                torch.stack([step.terms.newly_free_cells, step.terms.false_free_pixels, step.terms.collisions])
            )
            carry.episode_return += step.terms.total
            carry.episode_free_cells += step.terms.newly_free_cells
            for robot in step.ended.nonzero().squeeze(1).tolist():
                episodes.append({"return": float(carry.episode_return[robot]),
                                 "explored_m2": float(carry.episode_free_cells[robot] * cell_m2)})
                carry.episode_return[robot] = 0.0
                carry.episode_free_cells[robot] = 0.0

        with timer("loss"):
            with torch.no_grad():
                bootstrap = agent.policy_step(crops, state, starts, stepper.bfloat16)[1]
            values_t = torch.stack(values)
            advantages = gae_advantages(torch.stack(rewards), values_t.detach(), torch.stack(ended), bootstrap,
                                        cfg.gamma, cfg.gae_lambda)
            returns = advantages + values_t.detach()  # the critic's target: the lambda-return
            policy_loss = -(advantages * torch.stack(log_probs)).mean()
            value_loss = mse_loss(values_t, returns)
            entropy = torch.stack(entropies).mean()
            seg_loss = torch.cat(seg_ce).mean()
            loss = policy_loss + cfg.value_coef * value_loss - entropy_coef * entropy + cfg.seg_coef * seg_loss
        with timer("backward"):
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
        with timer("optimizer"):
            average_gradients(parameters, context)
            grad_norm = torch.nn.utils.clip_grad_norm_(parameters, cfg.max_grad_norm)
            optimizer.step()
            average_float_buffers(agent, context)
        carry.maps, carry.crops = maps.detached(), crops.detach()
        carry.policy_state, carry.starts = detach_state(state), starts
        update += 1

        local_stats = torch.stack([loss.detach(), policy_loss.detach(), value_loss.detach(), entropy.detach(),
                                   seg_loss.detach(), grad_norm.detach().to(loss.device), returns.mean().detach(),
                                   torch.stack(rewards).mean(), *torch.stack(terms).float().mean(dim=(0, 2))])
        stats = mean_over_ranks(local_stats, context).tolist()
        all_episodes = [episode for rank_episodes in gather_objects(episodes, context) for episode in rank_episodes]
        seconds = timer.pop()
        for name, value in seconds.items():
            section_totals[name] = section_totals.get(name, 0.0) + value
        step_count = update * steps_per_update
        if context.is_main and log is not None:
            elapsed = time.perf_counter() - update_started
            log.write({
                "kind": "update", "update": update, "step": step_count, "steps_per_s": steps_per_update / elapsed,
                "wall_s": time.perf_counter() - run_started,
                "loss": stats[0], "policy_loss": stats[1], "value_loss": stats[2], "entropy": stats[3],
                "seg_ce": stats[4], "grad_norm": stats[5], "entropy_coef": entropy_coef,
                "learning_rate": learning_rate, "return_target": stats[6], "reward": stats[7],
                "new_free_cells": stats[8], "explored_m2_per_step": stats[8] * cell_m2,
                "false_free_pixels": stats[9], "collisions": stats[10], "seconds": seconds,
            })
            if all_episodes:
                log.write({
                    "kind": "episodes", "update": update, "step": step_count, "count": len(all_episodes),
                    "return": float(np.mean([e["return"] for e in all_episodes])),
                    "explored_m2": float(np.mean([e["explored_m2"] for e in all_episodes])),
                })
            if progress is not None:
                progress.update(step_count, f"reward {stats[7]:+.3f}  seg CE {stats[4]:.3f}")
        over_budget = args.max_minutes > 0 and time.perf_counter() - run_started > 60 * args.max_minutes
        # Every rank stops at the same update: rank 0's clock decides.
        flag = torch.tensor([float(over_budget and context.is_main)], device=device)
        over_budget = bool(mean_over_ranks(flag, context)[0] > 0)
        finished = update == total_updates or over_budget
        if context.is_main and val_env is not None and log is not None and (
                finished or (args.eval_every and update % args.eval_every == 0)):
            with timer("validation"):
                result = validate(agent, val_env, args.seed, args.eval_greedy, device)
            log.write({"kind": "val", "update": update, "step": step_count, "greedy": args.eval_greedy, **result})
        if update % args.checkpoint_every == 0 or finished:
            checkpoint(run_dir / f"checkpoint_{update:07d}.pt")
            if context.is_main:
                save_checkpoint_link(run_dir, update)
        if context.is_main and log is not None and (finished or update % args.plot_every == 0):
            plot_log(log.path, run_dir / "reward.png")
        if finished:
            break

    elapsed = time.perf_counter() - started
    if progress is not None:
        progress.close()
    if log is not None:
        log.close()
    trained_steps = (update - first_update) * steps_per_update
    return {
        "updates": update,
        "steps": update * steps_per_update,
        "steps_per_s": trained_steps / elapsed if elapsed > 0 else 0.0,
        "seconds": elapsed,
        "sections": section_totals,
        "agent": agent,
        "rank": context.rank,
    }


def save_checkpoint_link(run_dir: Path, update: int) -> None:
    """Point ``latest.txt`` at the newest checkpoint (a text file, so it also works where symlinks do not)."""
    (run_dir / "latest.txt").write_text(f"checkpoint_{update:07d}.pt\n")


def check_args(args: Args) -> None:
    """ValueError for settings no run can start with: an unknown method, preset, field or value, a count below
    its least."""
    if args.method not in AGENT_BUILDERS:
        raise ValueError(f"unknown --method {args.method!r}; one of {', '.join(AGENT_BUILDERS)}")
    preset_with_overrides(args.preset, args.override)
    check_at_least(
        args, 1, "total_steps", "building_pool", "checkpoint_every", "eval_buildings", "threads", "plot_every"
    )
    check_at_least(args, 0, "schedule_steps", "max_minutes", "num_envs", "eval_every", "eval_envs", "pretrain_steps")


def main(argv: list[str] | None = None) -> None:
    """explore-train entry point."""
    args = parse_dataclass_args(Args, argv, "explore-train", __doc__.split("\n\n")[0], check_args)
    try:
        summary = train(args)
    except CheckpointError as error:
        sys.exit(f"explore-train: {error}")
    if summary["rank"] == 0:
        print(f"trained {summary['steps']} env steps in {summary['updates']} updates, "
              f"{summary['steps_per_s']:.0f} steps/s; run directory {args.run_dir}")


if __name__ == "__main__":
    main()
