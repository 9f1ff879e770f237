"""The mapping stage alone: one frame's floor confidence folded into the AEM/BEM, and the policy's crops.

The agent composes a :class:`Mapper`; mapper_node uses one by itself, so it holds no network.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from semantic_exploration.actions import ACTION_UNIT_DELTAS, Action
from semantic_exploration.config import Preset
from semantic_exploration.mapping.crops import crops_with_window_gradient
from semantic_exploration.mapping.maps import (
    Footprints,
    MapState,
    evidence_gain,
    fold_in_place,
    footprints,
    init_maps,
    reset_maps,
)
from semantic_exploration.mapping.occupancy import policy_input
from semantic_exploration.mapping.projection import FloorProjector, ProjectedFrame, ViewGeometry

NO_ACTION = -1
"""``MoveReport.last_action`` of the first frame of an episode."""

_TRANSLATIONS = (Action.FORWARD, Action.BACKWARD, Action.LEFT, Action.RIGHT)


@dataclass
class MoveReport:
    """What the robot base reports about the command it just executed (the bump signal)."""

    last_action: torch.Tensor
    """[B] long: the action just executed, NO_ACTION on the first frame of an episode."""
    collided: torch.Tensor
    """[B] bool: the move was refused and the robot did not move."""
    episode_start: torch.Tensor
    """[B] bool: this frame starts a new episode, so the maps start empty."""


def move_report(
    obs: dict[str, torch.Tensor], last_actions: torch.Tensor, device: torch.device | str = "cpu"
) -> MoveReport:
    """The base's report of the move that produced the simulator observation ``obs`` (its ``episode_start`` and
    ``collided`` flags), with ``last_actions`` replaced by NO_ACTION where an episode starts; on ``device``."""
    starts = obs["episode_start"].to(torch.bool).cpu()
    actions = torch.where(starts, torch.full_like(last_actions, NO_ACTION), last_actions.cpu())
    return MoveReport(actions.to(device), obs["collided"].to(torch.bool).to(device), starts.to(device))


def attempted_poses(poses: torch.Tensor, actions: torch.Tensor, step_m: float, turn_rad: float) -> torch.Tensor:
    """Where each robot would be after ``actions`` from ``poses`` [B, 3] (ignoring NO_ACTION)."""
    unit = torch.as_tensor(ACTION_UNIT_DELTAS, dtype=poses.dtype, device=poses.device)
    delta = unit[actions.clamp(min=0)] * torch.tensor(
        [step_m, step_m, turn_rad], dtype=poses.dtype, device=poses.device
    )
    cos, sin = torch.cos(poses[:, 2]), torch.sin(poses[:, 2])
    return torch.stack(
        [
            poses[:, 0] + cos * delta[:, 0] - sin * delta[:, 1],
            poses[:, 1] + sin * delta[:, 0] + cos * delta[:, 1],
            poses[:, 2] + delta[:, 2],
        ],
        dim=1,
    )


@dataclass(frozen=True)
class FramePlan:
    """What a frame's mapping works out from the poses and the base's report alone, before its image is
    segmented: where the camera's pixels land and where the visit bonus and bump penalty go. mapper_node plans
    a frame when its odometry and move feedback are in, while the frame's image is still being segmented."""

    poses: torch.Tensor
    """[B, 3] float32 odom poses of the frame."""
    move: MoveReport
    view: ViewGeometry
    footprints: Footprints

    def changed_cells(self, robot: int = 0) -> tuple[slice, slice] | None:
        """The (rows, cols) window of the map (it may reach outside it) that holds every BEM and bumped cell of
        ``robot`` that folding this frame can change: its projection window, and where a move was refused the
        cells around the move's target (the bump penalty's; the visit bonus changes the AEM only). None at an
        episode's start, where the maps are emptied."""
        if bool(self.move.episode_start[robot]):
            return None
        row0, col0 = int(self.view.row0[robot]), int(self.view.col0[robot])
        size = self.view.observed.shape[-1]
        rows, cols = (row0, row0 + size), (col0, col0 + size)
        if bool(self.move.collided[robot]):
            target = self.footprints.target
            target_rows, target_cols = target.row[robot, [0, -1], 0].tolist(), target.col[robot, 0, [0, -1]].tolist()
            rows = (min(rows[0], target_rows[0]), max(rows[1], target_rows[1] + 1))
            cols = (min(cols[0], target_cols[0]), max(cols[1], target_cols[1] + 1))
        return slice(*rows), slice(*cols)


class Mapper:
    """Floor projection + AEM/BEM update + egocentric crops, for one preset."""

    def __init__(self, preset: Preset) -> None:
        self.preset = preset
        self.projector = FloorProjector(preset.camera, preset.map)

    def init_maps(self, batch: int, device: torch.device | str = "cpu") -> MapState:
        """Empty maps for ``batch`` robots."""
        return init_maps(batch, self.preset.map, torch.device(device))

    def step(
        self, maps: MapState, confidence: torch.Tensor, poses: torch.Tensor, move: MoveReport
    ) -> tuple[MapState, torch.Tensor, torch.Tensor]:
        """Fold one frame's floor confidence into the maps; returns (maps, newly free cells, policy input).

        The maps are updated in place and are never tracked by autograd: copying a full map per step (and
        back-propagating through it) would cost more than everything else. The gradient of the policy
        input reaches the floor confidence through this frame's projected evidence instead: crops are
        linear in the map, so crop(A_t) = crop(A_{t-1} + M_t) has the derivative of crop(M_t). Evidence
        of earlier frames enters as a constant, i.e. the map's gradient is truncated to the current frame.
        """
        return self.step_planned(maps, confidence, self.plan(poses.to(confidence.device), move))

    def plan(self, poses: torch.Tensor, move: MoveReport) -> FramePlan:
        """The part of :meth:`step` that needs no image (on the poses' device); :meth:`step_planned` does the rest."""
        poses = poses.to(torch.float32)
        return FramePlan(poses, move, self.projector.view(poses), self._footprints(poses, move, poses.device))

    def step_planned(
        self, maps: MapState, confidence: torch.Tensor, plan: FramePlan
    ) -> tuple[MapState, torch.Tensor, torch.Tensor]:
        """:meth:`step` of the frame that ``plan`` was made for: the same maps and policy input."""
        frame = self.projector.sample(confidence, plan.view)
        return self._fold(maps, frame, plan.poses, plan.move, plan.footprints)

    def step_frame(
        self, maps: MapState, frame: ProjectedFrame, poses: torch.Tensor, move: MoveReport
    ) -> tuple[MapState, torch.Tensor, torch.Tensor]:
        """:meth:`step` for a frame already on the map's grid (the floor projection's, or a baseline's own:
        a depth camera's free space, a learned projection)."""
        poses = poses.to(torch.float32)
        return self._fold(maps, frame, poses, move, self._footprints(poses, move, maps.aem.device))

    def _footprints(self, poses: torch.Tensor, move: MoveReport, device: torch.device) -> Footprints:
        """Where the visit bonus goes (the robot stands somewhere new: a translation succeeded or the episode
        just started) and where the bump penalty goes (a translation was refused)."""
        robot = self.preset.robot
        is_translation = torch.zeros_like(move.collided)
        for action in _TRANSLATIONS:
            is_translation |= move.last_action == int(action)
        moved = move.episode_start | (is_translation & ~move.collided)
        bumped = move.collided & is_translation & ~move.episode_start
        target = attempted_poses(poses, move.last_action, robot.step_m, robot.turn_rad)
        return footprints(poses, moved, bumped, target, robot, self.preset.map, device)

    def _fold(
        self, maps: MapState, frame: ProjectedFrame, poses: torch.Tensor, move: MoveReport, marks: Footprints
    ) -> tuple[MapState, torch.Tensor, torch.Tensor]:
        """Fold the projected frame and the step's footprints (``marks``) into the maps; crop them."""
        map_cfg = self.preset.map
        maps = reset_maps(maps, move.episode_start, in_place=True)
        with torch.no_grad():
            maps, newly_free = fold_in_place(maps, frame.detached(), marks, map_cfg)
        # The value is exactly crop(A_t); only the gradient of crop(M_t) flows (M_t's slope in c times the
        # confidence's), scaled as configured.
        evidence = frame.evidence(map_cfg.size_cells) if frame.confidence.requires_grad else None
        crops = crops_with_window_gradient(maps.aem, evidence, poses, map_cfg, (frame.row0, frame.col0),
                                           self.preset.train.segmenter_policy_grad * evidence_gain(map_cfg))
        return maps, newly_free, policy_input(crops, map_cfg.aem_saturation)
