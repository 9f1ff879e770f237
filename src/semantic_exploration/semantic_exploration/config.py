"""Presets: every number of the method in one place.

``paper`` holds the paper's sizes (257x257 RGB, 5 cm cells, two 257x257 AEM crops at scales 1 and 3,
threshold 0.8, +-20, 40 cm / 90 deg actions, 200-step episodes, n = 20, gamma = 0.99, Adam 2e-5).
``lite`` is the same method with sizes that train on a 2-core CPU. Same code, different numbers.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np


def _check(section: str, config: object, positive: tuple[str, ...] = (), at_least_zero: tuple[str, ...] = (),
           odd: tuple[str, ...] = (), fraction: tuple[str, ...] = ()) -> None:
    """ValueError naming the first field of ``config`` outside its range (NaN is outside every range): > 0,
    >= 0, a positive odd integer, or within [0, 1]."""
    def fail(name: str, wanted: str) -> ValueError:
        return ValueError(f"{section}.{name} must be {wanted}, got {getattr(config, name)!r}")

    for name in positive:
        if not getattr(config, name) > 0:
            raise fail(name, "> 0")
    for name in at_least_zero:
        if not getattr(config, name) >= 0:
            raise fail(name, ">= 0")
    for name in odd:
        if not (getattr(config, name) > 0 and getattr(config, name) % 2 == 1):
            raise fail(name, "a positive odd number")
    for name in fraction:
        if not 0 <= getattr(config, name) <= 1:
            raise fail(name, "within [0, 1]")


@dataclass(frozen=True)
class CameraConfig:
    """A calibrated pinhole camera rigidly mounted on the robot, looking along the robot's heading."""

    width: int = 257
    """Image width in pixels."""
    height: int = 257
    """Image height in pixels."""
    hfov_deg: float = 90.0
    """Horizontal field of view in degrees; square pixels, so the vertical FOV follows from the size."""
    mount_height_m: float = 0.5
    """Height of the optical centre above the floor (m)."""
    pitch_deg: float = 0.0
    """Downward tilt of the optical axis (deg); 0 is a level camera."""
    max_depth_m: float = 20.0
    """Rays stop here; pixels that hit nothing closer get this depth."""
    pixel_noise_std: float = 4.0
    """Std of additive Gaussian sensor noise on RGB, in 0-255 units."""

    def __post_init__(self) -> None:
        _check("camera", self, positive=("width", "height", "mount_height_m", "max_depth_m"),
               at_least_zero=("pixel_noise_std",))
        if not 0 < self.hfov_deg < 180:
            raise ValueError(f"camera.hfov_deg must be within (0, 180), got {self.hfov_deg!r}")

    @property
    def fx(self) -> float:
        """Focal length in pixels (fx = fy)."""
        return (self.width / 2.0) / math.tan(math.radians(self.hfov_deg) / 2.0)

    @property
    def fy(self) -> float:
        """Focal length in pixels along v."""
        return self.fx

    @property
    def cx(self) -> float:
        """Principal point u; pixel centres sit at integer coordinates."""
        return (self.width - 1) / 2.0

    @property
    def cy(self) -> float:
        """Principal point v."""
        return (self.height - 1) / 2.0

    def intrinsics(self) -> np.ndarray:
        """The 3x3 matrix K."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class RobotConfig:
    """The cylindrical omni-directional robot, its six actions and its odometry."""

    radius_m: float = 0.18
    """Footprint radius (m); a move is refused when the swept disk touches an obstacle."""
    step_m: float = 0.4
    """Length of the four translation actions (m)."""
    turn_rad: float = math.pi / 2
    """Angle of the two turn actions (rad)."""
    odom_trans_mean_m: float = 0.0
    """Mean of the per-move translation error of the reported odometry (m)."""
    odom_trans_std_m: float = 0.0
    """Std of the per-move translation error (m); errors accumulate like the paper's noise tables."""
    odom_rot_mean_deg: float = 0.0
    """Mean of the per-step heading error of the reported odometry (deg)."""
    odom_rot_std_deg: float = 0.0
    """Std of the per-step heading error (deg)."""

    def __post_init__(self) -> None:
        _check("robot", self, positive=("radius_m", "step_m", "turn_rad"),
               at_least_zero=("odom_trans_std_m", "odom_rot_std_deg"))


@dataclass(frozen=True)
class MapConfig:
    """Bird-view maps (AEM, BEM) and the policy's egocentric crops."""

    cell_m: float = 0.05
    """Grid cell edge (m)."""
    size_cells: int = 1025
    """Edge of the square allocentric map in cells (odd: the start pose sits on the centre cell).
    Evidence falling outside is dropped; crops read outside as 0 (unknown)."""
    projection_range_m: float = 5.0
    """Floor confidence is projected only onto cells closer than this to the camera (m)."""
    crop_cells: int = 257
    """Edge of each egocentric crop in cells (odd, so the robot sits on its centre cell)."""
    crop_scales: tuple[int, ...] = (1, 3)
    """Map cells per crop cell, one crop per scale (odd, so each crop cell is centred on a map cell)."""
    free_threshold: float = 0.8
    """BEM marks a cell free when the projected floor confidence exceeds this."""
    non_floor_evidence: float = 0.0
    """Subtracted from an observed cell's AEM evidence per unit of non-floor confidence: M = c - w (1 - c).
    0 is the paper's AEM, where cells seen as not floor stay 0 like unseen ones; w > 0 makes them negative, so
    the policy can tell a wall (looked at, not floor) from a frontier (never looked at)."""
    visit_bonus: float = 20.0
    """Added to the AEM cells under the robot at each new position."""
    bump_penalty: float = 20.0
    """Subtracted from the AEM cells of a move's target that the robot failed to reach."""
    aem_saturation: float = 40.0
    """AEM values are encoded as round(127 * tanh(a / aem_saturation)) for ROS and the policy."""

    def __post_init__(self) -> None:
        _check("map", self, positive=("cell_m", "projection_range_m", "aem_saturation"),
               odd=("size_cells", "crop_cells"), at_least_zero=("non_floor_evidence", "visit_bonus", "bump_penalty"),
               fraction=("free_threshold",))
        if not self.crop_scales or not all(scale > 0 for scale in self.crop_scales):
            raise ValueError(f"map.crop_scales must be one or more positive integers, got {self.crop_scales!r}")


@dataclass(frozen=True)
class NetworkConfig:
    """Sizes of the segmentation and policy networks."""

    seg_backbone: str = "resnet50"
    """'resnet50' (DeepLab-v3 style, output stride 8) or 'lite' (a small dilated residual net)."""
    seg_output_stride: int = 16
    """Input pixels per feature cell of the ResNet-50 backbone: 16 (DeepLab-v3's training setting) or 8."""
    seg_width: int = 64
    """Base channel count of the lite backbone."""
    aspp_channels: int = 256
    """Channels of each atrous spatial pyramid pooling branch."""
    aspp_rates: tuple[int, ...] = (6, 12, 18)
    """Dilation rates of the ASPP branches."""
    policy_trunk: str = "resnet18"
    """'resnet18' or 'lite' (a small CNN)."""
    policy_width: int = 64
    """Base channel count of the lite policy CNN."""
    num_classes: int = 4
    """Semantic super-classes: floor, structure, furniture, clutter."""

    def __post_init__(self) -> None:
        _check("network", self, positive=("seg_output_stride", "seg_width", "aspp_channels", "policy_width",
                                          "num_classes"))


@dataclass(frozen=True)
class RewardConfig:
    """Weights of the three reward terms."""

    new_free_cell: float = 1.0
    """Per BEM cell that turned free this step."""
    false_free_pixel: float = 0.0124
    """Per image pixel predicted floor that is not floor (0.2 per pixel of a 64x64 image, scaled to 257x257 by
    image area; lite keeps 0.2 per pixel of its 32x32 images)."""
    collision: float = 20.0
    """Per failed move."""
    scale: float = 0.02
    """Multiplies the sum of the terms, so returns stay O(1) for the critic."""


PRECISIONS = ("auto", "float32", "bfloat16")
"""Values of TrainConfig.precision."""


@dataclass(frozen=True)
class TrainConfig:
    """Advantage actor-critic hyper-parameters."""

    num_envs: int = 16
    """Parallel simulated robots."""
    episode_steps: int = 200
    """Steps per episode before the environment resets."""
    n_steps: int = 20
    """Rollout length of the n-step return."""
    gamma: float = 0.99
    """Discount factor."""
    gae_lambda: float = 1.0
    """GAE's lambda for the advantages (1: the plain n-step advantage R_t - V(s_t) of A2C)."""
    learning_rate: float = 2e-5
    """Adam learning rate."""
    value_coef: float = 0.5
    """Scale of the critic loss."""
    entropy_coef: float = 0.01
    """Scale of the entropy bonus."""
    entropy_final_fraction: float = 1.0
    """Fraction of entropy_coef left at the last update, reached linearly (1 keeps the bonus constant)."""
    lr_final_fraction: float = 1.0
    """Fraction of learning_rate left at the last update, reached linearly (1 keeps the rate constant)."""
    seg_coef: float = 1.0
    """Scale of the segmentation cross-entropy."""
    segmenter_policy_grad: float = 1.0
    """Scale of the actor-critic gradient that reaches the segmenter through the map (1 = plain end to end)."""
    max_grad_norm: float = 0.5
    """Gradient clipping norm."""
    precision: str = "float32"
    """Arithmetic of the convolutions in training: 'float32', 'bfloat16' (autocast over the segmenter and the
    policy trunk; weights, policy head and losses stay float32; fast only on CPUs with AMX or AVX-512 BF16 and on
    recent GPUs), or 'auto' (bfloat16 where it is native, see hardware.py). Evaluation and nodes use float32."""

    def __post_init__(self) -> None:
        _check("train", self, positive=("num_envs", "episode_steps", "n_steps", "learning_rate", "max_grad_norm"),
               at_least_zero=("value_coef", "entropy_coef", "seg_coef", "segmenter_policy_grad",
                              "entropy_final_fraction", "lr_final_fraction"), fraction=("gamma", "gae_lambda"))
        if self.precision not in PRECISIONS:
            raise ValueError(f"train.precision must be one of {', '.join(PRECISIONS)}, not {self.precision!r}")


@dataclass(frozen=True)
class Preset:
    """A complete configuration of the method."""

    name: str
    camera: CameraConfig = field(default_factory=CameraConfig)
    robot: RobotConfig = field(default_factory=RobotConfig)
    map: MapConfig = field(default_factory=MapConfig)
    network: NetworkConfig = field(default_factory=NetworkConfig)
    reward: RewardConfig = field(default_factory=RewardConfig)
    train: TrainConfig = field(default_factory=TrainConfig)

    def replace(self, **sections: Any) -> Preset:
        """A copy with whole sections replaced, e.g. ``preset.replace(robot=noisy_robot)``."""
        return dataclasses.replace(self, **sections)


PAPER = Preset(name="paper")

LITE = Preset(
    name="lite",
    camera=CameraConfig(width=32, height=32),
    map=MapConfig(cell_m=0.1, size_cells=321, crop_cells=65, crop_scales=(1, 3), non_floor_evidence=0.5),
    network=NetworkConfig(
        seg_backbone="lite", seg_width=16, aspp_channels=32, aspp_rates=(1, 2, 3), policy_trunk="lite", policy_width=16
    ),
    reward=RewardConfig(false_free_pixel=0.2),
    train=TrainConfig(
        num_envs=32, learning_rate=3e-4, entropy_coef=0.03, segmenter_policy_grad=0.1, precision="auto",
        lr_final_fraction=0.1, entropy_final_fraction=0.33, gae_lambda=0.95,
    ),
)

PRESETS: dict[str, Preset] = {"paper": PAPER, "lite": LITE}


def get_preset(name: str) -> Preset:
    """The preset called ``name``; a clear error lists the known ones."""
    try:
        return PRESETS[name]
    except KeyError:
        raise ValueError(f"unknown preset {name!r}; known presets: {', '.join(PRESETS)}") from None


def field_docs(section: type) -> dict[str, str]:
    """The one-line docstring under each field of a config dataclass (for ROS parameter descriptions)."""
    import ast
    import inspect

    tree = ast.parse(inspect.getsource(section))
    body = tree.body[0].body  # type: ignore[attr-defined]
    docs: dict[str, str] = {}
    for node, following in zip(body, body[1:], strict=False):
        if (
            isinstance(node, ast.AnnAssign)
            and isinstance(node.target, ast.Name)
            and isinstance(following, ast.Expr)
            and isinstance(following.value, ast.Constant)
        ):
            docs[node.target.id] = " ".join(str(following.value.value).split())
    return docs


SECTIONS = ("camera", "robot", "map", "network", "reward", "train")
"""The sections of a Preset, each a frozen dataclass of numbers."""


def with_overrides(preset: Preset, overrides: dict[str, object]) -> Preset:
    """A copy of ``preset`` with ``{'section.field': value}`` overrides applied (type-checked)."""
    changes: dict[str, dict[str, object]] = {}
    for key, value in overrides.items():
        section, _, name = key.partition(".")
        if section not in SECTIONS or not name:
            raise ValueError(f"unknown preset field {key!r}")
        current = getattr(getattr(preset, section), name, None)
        if current is None and name not in {f.name for f in dataclasses.fields(getattr(preset, section))}:
            raise ValueError(f"unknown preset field {key!r}")
        kind: type[Any] = type(current[0] if isinstance(current, tuple) and current else current)
        try:
            if isinstance(current, tuple):
                if not isinstance(value, list | tuple):
                    raise ValueError
                value = tuple(kind(v) for v in value)
            elif isinstance(current, bool):
                value = bool(value)
            elif isinstance(current, (int, float, str)):
                if not isinstance(value, int | float | str):
                    raise ValueError
                value = kind(value)
        except (TypeError, ValueError):
            wanted = f"a list of {kind.__name__}" if isinstance(current, tuple) else kind.__name__
            raise ValueError(f"preset field {key!r} must be {wanted}, got {value!r}") from None
        changes.setdefault(section, {})[name] = value
    return preset.replace(**{s: dataclasses.replace(getattr(preset, s), **c) for s, c in changes.items()})
