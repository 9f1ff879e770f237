"""The learned baselines' agents: their maps, their policy inputs, and what each shares with ours."""

import math
from pathlib import Path

import pytest
import torch

from semantic_exploration.agent import NO_ACTION, ExplorationAgent, build_agent
from semantic_exploration.baselines.learned import (
    AGENT_BUILDERS,
    DEPTH_8M,
    BirdViewPatch,
    CameraLSTMAgent,
    ProjectingFeaturesAgent,
    build_method_agent,
)
from semantic_exploration.checkpoint import CheckpointError, preset_fingerprint, save_checkpoint
from semantic_exploration.config import LITE, with_overrides
from semantic_exploration.mapping.mapper import move_report
from semantic_exploration.mapping.projection import FloorProjector
from semantic_exploration.perception import FLOOR_CLASS
from semantic_exploration.sim.classes import SuperClass
from semantic_exploration.sim.env import ExplorationVectorEnv


@pytest.fixture(scope="module")
def first_frames() -> dict[str, torch.Tensor]:
    env = ExplorationVectorEnv(LITE, 3, split="train", building_pool=2)
    return env.reset(seed=5)[0]


def _start(obs: dict[str, torch.Tensor]):  # noqa: ANN202
    return move_report(obs, torch.full((len(obs["odom"]),), NO_ACTION, dtype=torch.long))


@pytest.mark.parametrize("method", list(AGENT_BUILDERS))
def test_every_method_maps_a_frame_and_acts(method: str, first_frames: dict[str, torch.Tensor]) -> None:
    agent = build_method_agent(method, LITE, seed=1)
    maps = agent.init_maps(3)
    with torch.no_grad():
        observed = agent.observe(first_frames, _start(first_frames), maps, labels=first_frames["labels"])
        logits, value, state = agent.policy_step(observed.policy_input, agent.initial_state(3),
                                                 torch.ones(3, dtype=torch.bool))
    assert logits.shape == (3, 6) and value.shape == (3,) and torch.isfinite(logits).all()
    assert observed.aux_loss is not None and observed.aux_loss.shape == (3,)
    if method.startswith(("rgb", "depth")):  # ground truth or depth maps free space even untrained
        assert bool((observed.newly_free > 0).all())
    assert len(state) == (2 if agent.recurrent else 0)


def test_rgb_lstm_maps_the_ground_truth_floor_as_ours_projects_it(first_frames: dict[str, torch.Tensor]) -> None:
    baseline = CameraLSTMAgent(LITE, "rgb")
    ours = ExplorationAgent(LITE)
    floor = (first_frames["labels"] == int(SuperClass.FLOOR)).float()
    expected, _, _ = ours.map_step(ours.init_maps(3), floor, first_frames["odom"], _start(first_frames))
    observed = baseline.observe(first_frames, _start(first_frames), baseline.init_maps(3))
    assert torch.equal(observed.maps.bem, expected.bem) and torch.equal(observed.maps.aem, expected.aem)
    assert observed.policy_input.shape == (3, 3, 32, 32)
    assert observed.policy_input.min() >= -1 and observed.policy_input.max() <= 1


def test_depth_input_is_scaled_by_the_camera_range(first_frames: dict[str, torch.Tensor]) -> None:
    near = CameraLSTMAgent(LITE, "depth", DEPTH_8M)
    far = CameraLSTMAgent(LITE, "depth")
    depth = torch.linspace(0.0, 25.0, 3 * 32 * 32).view(3, 32, 32)  # readings on both sides of both ranges
    frames = dict(first_frames, depth=depth)
    near_input, far_input = (agent.camera_input(frames, torch.device("cpu"))[:, 0] for agent in (near, far))
    assert far.depth_range_m == LITE.camera.max_depth_m and near.depth_range_m == DEPTH_8M
    torch.testing.assert_close(near_input, depth.clamp(max=DEPTH_8M) / DEPTH_8M * 2 - 1)
    torch.testing.assert_close(far_input, depth.clamp(max=LITE.camera.max_depth_m) / LITE.camera.max_depth_m * 2 - 1)
    assert not torch.equal(near_input, far_input)
    bad = dict(first_frames, depth=torch.full_like(depth, math.nan))
    assert torch.equal(near.camera_input(bad, torch.device("cpu")), torch.ones_like(near_input)[:, None])


def test_projecting_features_floor_channel_is_ours_and_the_rest_are_mapped(
    first_frames: dict[str, torch.Tensor],
) -> None:
    features = ProjectingFeaturesAgent(LITE, torch.Generator().manual_seed(0))
    ours = ExplorationAgent(LITE)
    ours.segmenter.load_state_dict(features.segmenter.state_dict())
    with torch.no_grad():
        observed = features.observe(first_frames, _start(first_frames), features.init_maps(3))
        _, confidence = ours.perceive(first_frames["rgb"])
        expected, _, crops = ours.map_step(ours.init_maps(3), confidence, first_frames["odom"], _start(first_frames))
    scales = len(LITE.map.crop_scales)
    assert observed.policy_input.shape == (3, 4 * scales, LITE.map.crop_cells, LITE.map.crop_cells)
    assert torch.equal(observed.policy_input[:, :scales], crops)
    assert torch.equal(observed.maps.bem, expected.bem)
    assert observed.maps.features is not None and bool((observed.maps.features.sum(dim=(2, 3)) > 0).all())
    # Each feature map is its class's probability projected on its own: the paper's AEM (no negative evidence)
    # without the visit bonus.
    probabilities = torch.softmax(ours.perceive(first_frames["rgb"])[0], dim=1)
    others = [k for k in range(probabilities.shape[1]) if k != FLOOR_CLASS]
    paper_aem = ExplorationAgent(with_overrides(LITE, {"map.non_floor_evidence": 0.0}))
    with torch.no_grad():
        bonus_only = paper_aem.map_step(paper_aem.init_maps(3), torch.zeros_like(confidence), first_frames["odom"],
                                        _start(first_frames))[0].aem
        for channel, k in enumerate(others):
            alone = paper_aem.map_step(paper_aem.init_maps(3), probabilities[:, k], first_frames["odom"],
                                       _start(first_frames))[0]
            torch.testing.assert_close(observed.maps.features[:, channel], alone.aem - bonus_only, rtol=0, atol=1e-5)
        assert bool((observed.maps.features[:, channel] > 0).any())
    # A new episode empties the feature maps with the AEM.
    again = features.observe(first_frames, _start(first_frames), observed.maps)
    assert torch.allclose(again.maps.features, observed.maps.features)


@pytest.mark.parametrize("yaw", [0.0, math.pi / 2, math.pi, -math.pi / 2])
def test_the_bird_view_patch_lies_where_the_calibrated_projection_does(yaw: float) -> None:
    patch = BirdViewPatch(LITE.camera, LITE.map)
    all_floor = torch.zeros((1, LITE.camera.height, LITE.camera.width), dtype=torch.long)  # FLOOR is 0
    pose = torch.tensor([[0.4, -0.8, yaw]])
    placed = patch.place(patch.target(all_floor), pose, LITE.map)
    calibrated = FloorProjector(LITE.camera, LITE.map).project(torch.ones((1, 32, 32)), pose)

    def cells(frame) -> set[tuple[int, int]]:  # noqa: ANN001
        rows, cols = torch.nonzero(frame.confidence[0] > 0.5, as_tuple=True)
        return set(zip((rows + frame.row0[0]).tolist(), (cols + frame.col0[0]).tolist(), strict=True))

    learned_target, projected = cells(placed), cells(calibrated)
    overlap = len(learned_target & projected) / len(learned_target | projected)
    assert overlap > 0.9, overlap


@pytest.mark.parametrize("method", [m for m in AGENT_BUILDERS if m != "ours"])
def test_every_baseline_builds_at_the_papers_sizes(method: str) -> None:
    from semantic_exploration.config import PAPER

    agent = AGENT_BUILDERS[method](PAPER, torch.Generator().manual_seed(0))
    size = sum(p.numel() for p in agent.parameters())
    assert size > 10_000_000  # a ResNet trunk (50 for the recurrent baselines, 18 for the map policies)


def test_a_baseline_maps_its_input_as_its_checkpoint_was_trained(tmp_path: Path) -> None:
    assert LITE.map.non_floor_evidence == 0.5  # the lite preset's AEM marks cells seen as not floor
    paper_aem = with_overrides(LITE, {"map.non_floor_evidence": 0.0})
    features = ProjectingFeaturesAgent(paper_aem, torch.Generator().manual_seed(0))
    fingerprint = preset_fingerprint(paper_aem)
    save_checkpoint(tmp_path / "pf.pt", {"method": "projecting-features", "preset": fingerprint,
                                         "model": features.state_dict()})
    loaded = build_method_agent("projecting-features", LITE, checkpoint=str(tmp_path / "pf.pt"))
    assert isinstance(loaded, ProjectingFeaturesAgent) and loaded.mapper.preset.map.non_floor_evidence == 0.0
    # A checkpoint written before the field existed was trained with its default (0), whatever the preset says.
    del fingerprint["map"]["non_floor_evidence"]
    save_checkpoint(tmp_path / "old.pt", {"method": "projecting-features", "preset": fingerprint,
                                          "model": features.state_dict()})
    old = build_method_agent("projecting-features", LITE, checkpoint=str(tmp_path / "old.pt"))
    assert isinstance(old, ProjectingFeaturesAgent) and old.mapper.preset.map.non_floor_evidence == 0.0
    signed = with_overrides(paper_aem, {"map.non_floor_evidence": 0.5})
    signed_features = ProjectingFeaturesAgent(signed, torch.Generator().manual_seed(0))
    save_checkpoint(tmp_path / "pf-signed.pt", {"method": "projecting-features", "preset": preset_fingerprint(signed),
                                                "model": signed_features.state_dict()})
    loaded = build_method_agent("projecting-features", paper_aem, checkpoint=str(tmp_path / "pf-signed.pt"))
    assert isinstance(loaded, ProjectingFeaturesAgent) and loaded.mapper.preset.map.non_floor_evidence == 0.5
    # Ours is still checked against the preset: in the node graph mapper_node maps with the configured one.
    ours = ExplorationAgent(paper_aem, torch.Generator().manual_seed(0))
    save_checkpoint(tmp_path / "ours.pt", {"preset": preset_fingerprint(paper_aem), "model": ours.state_dict()})
    with pytest.raises(CheckpointError, match="map.non_floor_evidence: checkpoint 0.0, configured 0.5"):
        build_agent(LITE, checkpoint=str(tmp_path / "ours.pt"))
