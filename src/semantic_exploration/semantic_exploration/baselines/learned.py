"""The paper's learned baselines and ablations, as agents the trainer and the evaluation run like ours.

Every agent here has the interface of :class:`~semantic_exploration.agent.ExplorationAgent` that the trainer
(``explore-train --method NAME``) and the evaluation (``explore-evaluate --methods NAME``) use: ``init_maps``,
``observe`` (one simulator observation -> :class:`~semantic_exploration.agent.Observed`), ``initial_state`` and
``policy_step``. The maps they build are the maps they are rewarded and scored on.

* ``rgb-lstm`` (Table 1 "RGB+LSTM"): the current RGB frame -> CNN -> LSTM -> actor-critic. As in the paper its
  map comes from the ground-truth free-space segmentation projected like ours, so it has no segmentation error.
* ``depth-lstm`` / ``depth-lstm-8m`` ("depth+LSTM", "depth+LSTM (8m)"): the current depth image -> CNN -> LSTM;
  its map is the free space the depth camera sees (floor points and free rays up to each hit,
  :mod:`~semantic_exploration.mapping.depth_free_space`) within the simulator's full depth range, or 8 m.
* ``projecting-features`` (ablation): the segmenter's class probabilities (all four super-classes, the paper's
  "semantic features") are projected and accumulated instead of the floor confidence alone; the policy reads
  crops of all four maps (the floor one is the AEM, with its visit bonus and bump penalty). The BEM it is
  scored on is ours (floor confidence > threshold).
* ``cnn-projection`` (ablation): a CNN maps the floor-confidence image to a bird-view patch in the robot's frame
  instead of the calibrated homography; the patch is placed on the map with the odometry. The calibration is
  used only to make its training target (the ground-truth floor image projected into the patch), as a
  simulator gives for free; the deployed network needs none.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import torch
from torch import nn
from torch.nn.functional import binary_cross_entropy_with_logits, grid_sample

from semantic_exploration.agent import (
    ExplorationAgent,
    Observed,
    PolicyState,
    build_agent,
    per_frame_cross_entropy,
)
from semantic_exploration.checkpoint import (
    NETWORK_SECTIONS,
    CheckpointError,
    check_preset,
    load_checkpoint,
    with_agent_input_fields,
)
from semantic_exploration.config import CameraConfig, MapConfig, Preset
from semantic_exploration.mapping.crops import crops_with_window_gradient
from semantic_exploration.mapping.depth_free_space import DepthFreeSpaceProjector
from semantic_exploration.mapping.grid import cell_centre_xy, nearest_cell
from semantic_exploration.mapping.mapper import Mapper, MoveReport
from semantic_exploration.mapping.maps import MapState
from semantic_exploration.mapping.occupancy import policy_input
from semantic_exploration.mapping.projection import ProjectedFrame, ground_to_camera_matrix
from semantic_exploration.perception import FLOOR_CLASS, predicted_floor, rgb_to_input
from semantic_exploration.policy import build_policy
from semantic_exploration.policy.actor_critic import _orthogonal
from semantic_exploration.policy.recurrent import build_recurrent_policy

DEPTH_8M = 8.0
"""Range of the ``depth-lstm-8m`` camera (m): the Kinect 2's, the paper's argument for a real depth sensor."""


class CameraLSTMAgent(nn.Module):
    """RGB+LSTM or depth+LSTM: the policy sees only the current frame and remembers through its LSTM."""

    recurrent = True

    def __init__(
        self, preset: Preset, sensor: str, depth_range_m: float | None = None,
        generator: torch.Generator | None = None,
    ) -> None:
        """``sensor``: 'rgb' (map from ground-truth floor segmentation) or 'depth' (map from depth free space
        within ``depth_range_m``, default the simulator's max depth)."""
        super().__init__()
        if sensor not in ("rgb", "depth"):
            raise ValueError(f"sensor must be 'rgb' or 'depth', not {sensor!r}")
        self.preset = preset
        self.sensor = sensor
        self.mapper = Mapper(preset)
        camera = preset.camera
        self.depth_range_m = min(depth_range_m or camera.max_depth_m, camera.max_depth_m)
        self.depth_projector = None
        if sensor == "depth":
            self.depth_projector = DepthFreeSpaceProjector(camera, preset.map, self.depth_range_m)
        channels = 3 if sensor == "rgb" else 1
        self.policy = build_recurrent_policy(preset.network, channels, (camera.height, camera.width), generator)

    def init_maps(self, batch: int, device: torch.device | str = "cpu") -> MapState:
        """Empty maps for ``batch`` robots."""
        return self.mapper.init_maps(batch, device)

    def camera_input(self, obs: dict[str, torch.Tensor], device: torch.device) -> torch.Tensor:
        """The policy's image [B, C, H, W] in [-1, 1]: RGB, or depth over the camera's range (no return = range)."""
        if self.sensor == "rgb":
            return rgb_to_input(obs["rgb"].to(device)) * 2.0 - 1.0
        depth = torch.nan_to_num(obs["depth"].to(device), nan=self.depth_range_m).clamp(0.0, self.depth_range_m)
        return (depth / self.depth_range_m * 2.0 - 1.0)[:, None]

    def observe(
        self, obs: dict[str, torch.Tensor], move: MoveReport, maps: MapState, bfloat16: bool = False,
        labels: torch.Tensor | None = None,
    ) -> Observed:
        """Map the frame (ground-truth floor, or depth free space) and take the frame itself as policy input."""
        device = maps.aem.device
        odom = obs["odom"].to(device).to(torch.float32)
        if self.depth_projector is None:
            floor = obs["labels"].to(device) == FLOOR_CLASS
            maps, newly_free, _ = self.mapper.step(maps, floor.to(torch.float32), odom, move)
        else:
            frame = self.depth_projector.project(obs["depth"].to(device), odom)
            maps, newly_free, _ = self.mapper.step_frame(maps, frame, odom, move)
            floor = torch.zeros(obs["depth"].shape, dtype=torch.bool, device=device)
        aux = torch.zeros(len(odom), device=device) if labels is not None else None
        return Observed(maps, newly_free, self.camera_input(obs, device), None, aux, floor)

    def initial_state(self, batch: int, device: torch.device | str = "cpu") -> PolicyState:
        """Zero LSTM state."""
        return self.policy.initial_state(batch, device)

    def policy_step(
        self, policy_input: torch.Tensor, state: PolicyState, starts: torch.Tensor, bfloat16: bool = False
    ) -> tuple[torch.Tensor, torch.Tensor, PolicyState]:
        """One LSTM step; the state is zeroed where ``starts``."""
        h, c = state
        return self.policy(policy_input, (h, c), starts)


class ProjectingFeaturesAgent(ExplorationAgent):
    """Ours with every super-class probability projected and mapped, not the floor confidence alone."""

    def __init__(self, preset: Preset, generator: torch.Generator | None = None) -> None:
        super().__init__(preset, generator)
        classes = preset.network.num_classes
        self.policy = build_policy(preset.network, preset.map.crop_cells, classes * len(preset.map.crop_scales),
                                   generator)

    def init_maps(self, batch: int, device: torch.device | str = "cpu") -> MapState:
        """Ours plus one accumulated map per non-floor class."""
        maps = self.mapper.init_maps(batch, device)
        size = self.preset.map.size_cells
        features = torch.zeros((batch, self.preset.network.num_classes - 1, size, size), device=device)
        return MapState(maps.aem, maps.bem, maps.bumped, features)

    def observe(
        self, obs: dict[str, torch.Tensor], move: MoveReport, maps: MapState, bfloat16: bool = False,
        labels: torch.Tensor | None = None,
    ) -> Observed:
        """Segment, map the floor as ours does, and project and crop the other classes the same way."""
        device = maps.aem.device
        seg_logits, _ = self.perceive(obs["rgb"].to(device), bfloat16)
        probabilities = torch.softmax(seg_logits, dim=1)
        odom = obs["odom"].to(device).to(torch.float32)
        # Every class on one projection geometry; the floor's channel is exactly the frame ours maps.
        frame = self.projector.project(probabilities, odom)
        maps, newly_free, floor_input = self.mapper.step_frame(maps, frame.select(FLOOR_CLASS), odom, move)
        assert maps.features is not None, "maps from init_maps() of this agent carry the feature maps"
        map_cfg, size = self.preset.map, self.preset.map.size_cells
        batch, classes = probabilities.shape[:2]
        others = [k for k in range(classes) if k != FLOOR_CLASS]
        # The non-floor classes of every robot as one batch of B * (C - 1) maps, robot-major as the feature
        # maps [B, C - 1, S, S] lie in memory: one map update and one crop for all of them.
        features = frame.select(others)
        poses = odom.repeat_interleave(len(others), dim=0)
        evidence = features.evidence(size)
        with torch.no_grad():
            _add_window(maps.features, evidence.detach().view(batch, len(others), *evidence.shape[-2:]),
                        frame.row0, frame.col0)
        crops = crops_with_window_gradient(maps.features.view(batch * len(others), size, size), evidence, poses,
                                           map_cfg, (features.row0, features.col0),
                                           self.preset.train.segmenter_policy_grad)
        # [B * (C - 1), scales, c, c] -> [B, (C - 1) * scales, c, c]: class-major channels after the floor's.
        feature_input = policy_input(crops, map_cfg.aem_saturation).reshape(batch, -1, *crops.shape[-2:])
        aux = per_frame_cross_entropy(seg_logits, labels) if labels is not None else None
        policy_inputs = torch.cat((floor_input, feature_input), dim=1)
        return Observed(maps, newly_free, policy_inputs, seg_logits, aux, predicted_floor(seg_logits))


def _add_window(maps: torch.Tensor, window: torch.Tensor, row0: torch.Tensor, col0: torch.Tensor) -> None:
    """``maps`` [B, n, S, S] += ``window`` [B, n, K, K] placed at map cell (row0[b], col0[b]), clipped to the map,
    in place: one slice per robot for all its n maps."""
    size, cells = maps.shape[-1], window.shape[-1]
    for robot, (r0, c0) in enumerate(zip(row0.tolist(), col0.tolist(), strict=True)):
        rows, cols = slice(max(r0, 0), min(r0 + cells, size)), slice(max(c0, 0), min(c0 + cells, size))
        if rows.start < rows.stop and cols.start < cols.stop:
            maps[robot, :, rows, cols] += window[robot, :, rows.start - r0 : rows.stop - r0,
                                                 cols.start - c0 : cols.stop - c0]


class BirdViewPatch:
    """The robot-frame bird-view patch a learned projection writes: rows forward 0 .. R, columns left +R .. -R...
    precisely column j is ``(j - half) * cell`` to the left and row i is ``i * cell`` forward (R: projection range).
    """

    def __init__(self, camera: CameraConfig, map_cfg: MapConfig) -> None:
        self.cell_m = map_cfg.cell_m
        self.range_m = map_cfg.projection_range_m
        self.half = math.floor(self.range_m / self.cell_m)
        self.rows, self.cols = self.half + 1, 2 * self.half + 1
        forward = torch.arange(self.rows, dtype=torch.float64)[:, None] * self.cell_m
        left = (torch.arange(self.cols, dtype=torch.float64)[None, :] - self.half) * self.cell_m
        forward, left = forward.expand(self.rows, self.cols), left.expand(self.rows, self.cols)
        optical = torch.stack((forward, left, torch.ones_like(forward)), dim=-1) @ ground_to_camera_matrix(camera).T
        depth = optical[..., 2]
        in_front = depth > 1e-6
        safe = torch.where(in_front, depth, 1.0)
        u = torch.round(camera.fx * optical[..., 0] / safe + camera.cx).long()
        v = torch.round(camera.fy * optical[..., 1] / safe + camera.cy).long()
        visible = in_front & (u >= 0) & (u < camera.width) & (v >= 0) & (v < camera.height)
        visible &= forward.square() + left.square() <= self.range_m**2
        self.pixel = torch.where(visible, v * camera.width + u, 0)
        """[rows, cols] flat pixel index of each patch cell's floor point (0 where ``visible`` is False)."""
        self.visible = visible
        """[rows, cols] bool: the cell's floor point is in the image and within range (the calibrated view)."""

    def target(self, labels: torch.Tensor) -> torch.Tensor:
        """[B, rows, cols] float: 1 where the cell's floor point is visible and labelled floor (training target)."""
        flat = labels.flatten(1)
        pixel, visible = self.pixel.to(labels.device), self.visible.to(labels.device)
        floor = flat[:, pixel.flatten()].view(-1, *pixel.shape) == FLOOR_CLASS
        return (floor & visible).to(torch.float32)

    def place(self, patch: torch.Tensor, pose: torch.Tensor, map_cfg: MapConfig) -> ProjectedFrame:
        """The patch [B, rows, cols] resampled (bilinearly, differentiably) onto a map-aligned window around the
        robot at odom ``pose`` [B, 3]; every window cell inside the patch's range is observed."""
        device = patch.device
        pose = pose.to(device=device, dtype=torch.float64)
        x, y, yaw = pose.unbind(dim=1)
        row_c, col_c = nearest_cell(x, y, map_cfg)
        half = self.half + 1
        offsets = torch.arange(-half, half + 1, device=device)
        rows, cols = row_c[:, None] + offsets, col_c[:, None] + offsets
        cell_x, cell_y = cell_centre_xy(rows.double(), cols.double(), map_cfg)  # x varies by column, y by row
        dx = (cell_x - x[:, None])[:, None, :]  # columns vary x
        dy = (cell_y - y[:, None])[:, :, None]  # rows vary y
        cos, sin = torch.cos(yaw)[:, None, None], torch.sin(yaw)[:, None, None]
        forward, left = cos * dx + sin * dy, cos * dy - sin * dx
        i, j = forward / self.cell_m, left / self.cell_m + self.half
        grid = torch.stack((j / (self.cols - 1) * 2 - 1, i / (self.rows - 1) * 2 - 1), dim=-1).to(patch.dtype)
        sampled = grid_sample(patch[:, None], grid, mode="bilinear", padding_mode="zeros", align_corners=True)[:, 0]
        observed = (i >= 0) & (i <= self.rows - 1) & (forward.square() + left.square() <= self.range_m**2)
        observed &= (j >= 0) & (j <= self.cols - 1)
        return ProjectedFrame(sampled * observed, observed, row_c - half, col_c - half)


class ProjectionCNN(nn.Module):
    """Floor-confidence image [B, 1, H, W] -> bird-view logits [B, rows, cols]: stride-2 convs down to at most 4x4,
    a linear layer to a coarse 16-channel grid, three x2 transposed convs up, cropped to the patch."""

    def __init__(self, image_size: tuple[int, int], patch: tuple[int, int], width: int,
                 generator: torch.Generator | None = None) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        channels, size = 1, max(image_size)
        height, breadth = image_size
        while size > 4:
            out = min(4 * width, width * 2 ** (len(layers) // 2))
            conv = nn.Conv2d(channels, out, 3, stride=2, padding=1)
            _orthogonal(conv, math.sqrt(2.0), generator)
            layers += [conv, nn.ReLU(inplace=True)]
            channels, size = out, (size + 1) // 2
            height, breadth = (height + 1) // 2, (breadth + 1) // 2
        self.encoder = nn.Sequential(*layers, nn.Flatten())
        self.patch = patch
        self.coarse = (math.ceil(patch[0] / 8), math.ceil(patch[1] / 8))
        self.fc = nn.Linear(channels * height * breadth, 16 * self.coarse[0] * self.coarse[1])
        _orthogonal(self.fc, math.sqrt(2.0), generator)
        self.decoder = nn.Sequential(
            nn.ReLU(inplace=True),
            nn.ConvTranspose2d(16, 16, 4, stride=2, padding=1), nn.ReLU(inplace=True),
            nn.ConvTranspose2d(16, 16, 4, stride=2, padding=1), nn.ReLU(inplace=True),
            nn.ConvTranspose2d(16, 1, 4, stride=2, padding=1),
        )

    def forward(self, confidence: torch.Tensor) -> torch.Tensor:
        coarse = self.fc(self.encoder(confidence)).view(-1, 16, *self.coarse)
        return self.decoder(coarse)[:, 0, : self.patch[0], : self.patch[1]]


class CNNProjectionAgent(ExplorationAgent):
    """Ours with a CNN in place of the calibrated floor projection."""

    def __init__(self, preset: Preset, generator: torch.Generator | None = None) -> None:
        super().__init__(preset, generator)
        self.patch = BirdViewPatch(preset.camera, preset.map)
        camera = preset.camera
        self.projection_net = ProjectionCNN(
            (camera.height, camera.width), (self.patch.rows, self.patch.cols), preset.network.policy_width, generator
        )

    def observe(
        self, obs: dict[str, torch.Tensor], move: MoveReport, maps: MapState, bfloat16: bool = False,
        labels: torch.Tensor | None = None,
    ) -> Observed:
        """Segment, let the CNN draw the bird-view patch, place it with the odometry and fold it into the maps."""
        device = maps.aem.device
        seg_logits, confidence = self.perceive(obs["rgb"].to(device), bfloat16)
        patch_logits = self.projection_net(confidence[:, None])
        odom = obs["odom"].to(device).to(torch.float32)
        frame = self.patch.place(torch.sigmoid(patch_logits), odom, self.preset.map)
        maps, newly_free, crops = self.mapper.step_frame(maps, frame, odom, move)
        aux = None
        if labels is not None:
            labels = labels.to(device)
            target = self.patch.target(labels)
            bird_view = binary_cross_entropy_with_logits(patch_logits, target, reduction="none").mean(dim=(1, 2))
            aux = per_frame_cross_entropy(seg_logits, labels) + bird_view
        return Observed(maps, newly_free, crops, seg_logits, aux, predicted_floor(seg_logits))


LearningAgent = ExplorationAgent | CameraLSTMAgent
"""Any agent the trainer and the evaluation run (ours or a learned baseline)."""

AGENT_BUILDERS: dict[str, Callable[[Preset, torch.Generator], LearningAgent]] = {
    "ours": ExplorationAgent,
    "rgb-lstm": lambda preset, generator: CameraLSTMAgent(preset, "rgb", generator=generator),
    "depth-lstm": lambda preset, generator: CameraLSTMAgent(preset, "depth", generator=generator),
    "depth-lstm-8m": lambda preset, generator: CameraLSTMAgent(preset, "depth", DEPTH_8M, generator),
    "projecting-features": ProjectingFeaturesAgent,
    "cnn-projection": CNNProjectionAgent,
}
"""Every trainable method, by the name ``explore-train --method`` and ``explore-evaluate --methods`` take."""

CHECKPOINT_KIND_FIELD = "method"
"""Checkpoint entry naming the method whose weights it holds (absent in ours' older checkpoints: 'ours')."""


def checkpoint_method(payload: dict) -> str:
    """The method a checkpoint was trained for."""
    return str(payload.get(CHECKPOINT_KIND_FIELD, "ours"))


def build_method_agent(
    method: str, preset: Preset, seed: int = 0, checkpoint: str | None = None, device: torch.device | str = "cpu"
) -> LearningAgent:
    """The agent of ``method`` with weights from ``seed`` or ``checkpoint`` (which must hold that method's
    weights for this preset), in eval mode on ``device``."""
    if method not in AGENT_BUILDERS:
        raise ValueError(f"unknown method {method!r}; trainable methods: {', '.join(AGENT_BUILDERS)}")
    payload = load_checkpoint(checkpoint) if checkpoint else None
    if payload is not None and checkpoint_method(payload) != method:
        raise CheckpointError(
            f"checkpoint {checkpoint} holds a {checkpoint_method(payload)!r} agent, not a {method!r} one"
        )
    if method == "ours":
        return build_agent(preset, seed, checkpoint, device)
    if checkpoint and payload is not None:
        preset = with_agent_input_fields(payload, preset)  # its own AEM as it was trained, beside any ours
    agent = AGENT_BUILDERS[method](preset, torch.Generator().manual_seed(seed))
    if checkpoint and payload is not None:
        check_preset(payload, preset, checkpoint, NETWORK_SECTIONS)
        try:
            agent.load_state_dict(payload["model"])
        except (KeyError, RuntimeError) as error:
            raise CheckpointError(f"checkpoint {checkpoint} does not match the {method} agent: {error}") from error
    return agent.to(torch.device(device)).eval()


__all__ = [
    "AGENT_BUILDERS", "BirdViewPatch", "CNNProjectionAgent", "CameraLSTMAgent", "LearningAgent",
    "ProjectingFeaturesAgent", "ProjectionCNN", "build_method_agent", "checkpoint_method",
]
