"""Mapper: planning a frame from its pose and move report before its image changes nothing."""

from __future__ import annotations

import pytest
import torch

from semantic_exploration.actions import Action
from semantic_exploration.config import get_preset
from semantic_exploration.mapping.mapper import NO_ACTION, Mapper, MoveReport, attempted_poses
from semantic_exploration.mapping.maps import update_maps


def _moves() -> list[MoveReport]:
    """An episode start, a move, a refused move and a turn, for two robots."""
    def report(actions: tuple[int, int], collided: tuple[bool, bool], start: bool) -> MoveReport:
        return MoveReport(torch.tensor(actions), torch.tensor(collided), torch.tensor([start, start]))

    forward, left = int(Action.FORWARD), int(Action.TURN_LEFT)
    return [
        report((NO_ACTION, NO_ACTION), (False, False), True),
        report((forward, forward), (False, False), False),
        report((forward, forward), (True, False), False),
        report((left, forward), (False, True), False),
    ]


@pytest.mark.parametrize("preset_name", ["lite", "paper"])
def test_planned_steps_give_the_same_maps_and_crops(preset_name: str) -> None:
    preset = get_preset(preset_name)
    mapper = Mapper(preset)
    generator = torch.Generator().manual_seed(0)
    poses = torch.tensor([[0.0, 0.0, 0.0], [1.3, -0.7, 0.6]], dtype=torch.float64)
    direct, planned, reference = mapper.init_maps(2), mapper.init_maps(2), mapper.init_maps(2)
    robot = preset.robot
    for move in _moves():
        confidence = torch.rand(2, preset.camera.height, preset.camera.width, generator=generator)
        direct, free_direct, crops_direct = mapper.step(direct, confidence, poses, move)
        plan = mapper.plan(poses, move)  # before the image exists, as mapper_node does
        planned, free_planned, crops_planned = mapper.step_planned(planned, confidence, plan)
        # The reference: torch ops out of place, the footprints from update_maps's own arguments.
        translation = move.last_action.clamp(min=0) < int(Action.TURN_LEFT)
        translation &= move.last_action != NO_ACTION
        frame = mapper.projector.project(confidence, poses.float())
        reference = mapper.init_maps(2) if bool(move.episode_start.all()) else reference
        reference, free_reference = update_maps(
            reference, frame, poses.float(), move.episode_start | (translation & ~move.collided),
            move.collided & translation, attempted_poses(poses.float(), move.last_action, robot.step_m,
                                                         robot.turn_rad),
            robot, preset.map, use_kernel=False,
        )
        for name in ("aem", "bem", "bumped"):
            assert torch.equal(getattr(direct, name), getattr(planned, name)), name
            assert torch.allclose(getattr(direct, name).float(), getattr(reference, name).float()), name
        assert torch.equal(free_direct, free_planned) and torch.equal(free_direct, free_reference)
        assert torch.equal(crops_direct, crops_planned)
        poses = poses + torch.tensor([[0.4, 0.0, 0.0], [0.0, 0.4, 0.3]], dtype=torch.float64)
    assert bool(direct.bumped.any()), "the refused moves marked no cell: the test does not test the penalty"


def test_view_and_sample_are_the_projection() -> None:
    preset = get_preset("lite")
    projector = Mapper(preset).projector
    confidence = torch.rand(3, preset.camera.height, preset.camera.width, generator=torch.Generator().manual_seed(1))
    poses = torch.tensor([[0.0, 0.0, 0.0], [0.52, 1.1, 2.0], [-3.0, 0.25, -1.2]])
    projected = projector.project(confidence, poses)
    sampled = projector.sample(confidence, projector.view(poses))
    for name in ("confidence", "observed", "row0", "col0"):
        assert torch.equal(getattr(projected, name), getattr(sampled, name)), name
    with pytest.raises(ValueError, match="camera is"):
        projector.sample(confidence[:, :-1], projector.view(poses))
