"""Checkpoints: atomic writes, ``weights_only`` loads, and errors that name what does not match.

A checkpoint is a plain dict of tensors and primitives (no pickled code), so
``torch.load(path, weights_only=True)`` opens it:
``{"format", "preset", "model", "optimizer", "step", "rng", "extra"}``.
"""

from __future__ import annotations

import dataclasses
import os
import tempfile
from pathlib import Path
from typing import Any

import torch
from torch import nn

from semantic_exploration.config import Preset, with_overrides

FORMAT = "semantic_exploration/checkpoint-v1"


class CheckpointError(RuntimeError):
    """A checkpoint that cannot be used; the text says which file and what is wrong."""


def preset_fingerprint(preset: Preset) -> dict[str, Any]:
    """The preset as plain data, stored so a mismatched load is caught."""
    return dataclasses.asdict(preset)


def save_checkpoint(path: str | Path, payload: dict[str, Any]) -> None:
    """Write ``payload`` to ``path`` atomically: a kill mid-write never leaves a broken file there."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as handle:
            torch.save({"format": FORMAT, **payload}, handle)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def load_checkpoint(path: str | Path, map_location: str | torch.device = "cpu") -> dict[str, Any]:
    """Read a checkpoint with ``weights_only=True``; CheckpointError if unreadable or foreign."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"checkpoint {path} does not exist")
    try:
        payload = torch.load(path, map_location=map_location, weights_only=True)
    except Exception as error:  # torch raises many kinds for a corrupt file
        raise CheckpointError(f"checkpoint {path} is corrupt or not a torch file: {error}") from error
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        found = payload.get("format") if isinstance(payload, dict) else type(payload).__name__
        raise CheckpointError(f"checkpoint {path} has format {found!r}, expected {FORMAT!r}")
    return payload


def preset_field_default(section: str, key: str) -> object:
    """The default of field ``key`` of the preset section ``section`` (a MISSING sentinel where it has none)."""
    fields = {f.name: f for f in dataclasses.fields(type(getattr(Preset(name=""), section)))}
    return fields[key].default if key in fields else dataclasses.MISSING


AGENT_INPUT_FIELDS: tuple[tuple[str, str], ...] = (("map", "non_floor_evidence"),)
"""Preset fields that shape only the AEM a learned agent computes as its own policy's input, never the scored BEM
(it thresholds the floor confidence itself) nor the simulator: see :func:`with_agent_input_fields`."""


def with_agent_input_fields(payload: dict[str, Any], preset: Preset) -> Preset:
    """``preset`` with the checkpoint's values of :data:`AGENT_INPUT_FIELDS` (absent: the field's default, what a
    checkpoint written before the field existed was trained with). The suite builds each learned baseline so, as
    it was trained, beside an ours of other settings; ours' own checkpoint is still checked against the preset,
    because in the node graph mapper_node makes its input from the configured preset."""
    stored = payload.get("preset", {})
    return with_overrides(preset, {f"{section}.{key}": _trained_value(stored, section, key)
                                   for section, key in AGENT_INPUT_FIELDS})


def _trained_value(stored: dict[str, Any], section: str, key: str) -> object:
    """A field of a checkpoint's stored preset; for a field added after the checkpoint was written, its default
    (what the checkpoint behaved as)."""
    stored_section = stored.get(section, {})
    return stored_section[key] if key in stored_section else preset_field_default(section, key)


def check_preset(payload: dict[str, Any], preset: Preset, path: str | Path, sections: tuple[str, ...]) -> None:
    """Raise CheckpointError naming every field of ``sections`` where the checkpoint's preset differs."""
    stored = payload.get("preset", {})
    wanted = preset_fingerprint(preset)
    mismatches = []
    for section in sections:
        for key, value in wanted[section].items():
            have = _trained_value(stored, section, key)
            if isinstance(value, tuple):
                have = tuple(have) if isinstance(have, (list, tuple)) else have
            if have != value:
                mismatches.append(f"{section}.{key}: checkpoint {have!r}, configured {value!r}")
    if mismatches:
        raise CheckpointError(f"checkpoint {path} was trained with another configuration: " + "; ".join(mismatches))


def load_module_weights(module: nn.Module, payload: dict[str, Any], prefix: str, path: str | Path) -> None:
    """Load the ``prefix.*`` entries of the checkpoint's model into ``module``, strictly."""
    model = payload.get("model")
    if not isinstance(model, dict):
        raise CheckpointError(f"checkpoint {path} holds no model weights")
    state = {key[len(prefix) + 1 :]: value for key, value in model.items() if key.startswith(prefix + ".")}
    result = module.load_state_dict(state, strict=False)
    problems = []
    if result.missing_keys:
        problems.append(f"missing {', '.join(result.missing_keys[:5])}")
    if result.unexpected_keys:
        problems.append(f"unexpected {', '.join(result.unexpected_keys[:5])}")
    if problems:
        raise CheckpointError(f"checkpoint {path} does not match the {prefix} network: " + "; ".join(problems))


def average_checkpoints(paths: list[str | Path]) -> dict[str, Any]:
    """The uniform average of the model weights of several checkpoints of one run (Polyak / SWA-style
    averaging: late checkpoints of an A2C run swing by several m^2 on validation, their mean swings less).

    Floating-point tensors are averaged; integer ones (BatchNorm's ``num_batches_tracked``) come from the last
    checkpoint, as do the preset, method, step and update. The optimizer and RNG states are dropped, so the
    result evaluates and ships like any checkpoint but cannot be resumed (``--resume`` says so). CheckpointError
    if the checkpoints differ in method, preset or weight names and shapes."""
    if not paths:
        raise CheckpointError("no checkpoints to average")
    payloads = [load_checkpoint(path) for path in paths]
    last, last_path = payloads[-1], paths[-1]

    def shapes(payload: dict[str, Any]) -> dict[str, tuple[int, ...]] | None:
        model = payload.get("model")
        return {k: tuple(v.shape) for k, v in model.items()} if isinstance(model, dict) else None

    last_shapes = shapes(last)
    for path, payload in zip(paths, payloads, strict=True):
        for key in ("method", "preset"):
            if payload.get(key) != last.get(key):
                raise CheckpointError(f"checkpoint {path} has another {key} than {last_path}: cannot average them")
        if last_shapes is None or shapes(payload) != last_shapes:
            raise CheckpointError(f"checkpoint {path} has other weights than {last_path}: cannot average them")
    averaged = {}
    for key, value in last["model"].items():
        if value.is_floating_point():
            stacked = torch.stack([payload["model"][key].double() for payload in payloads])
            averaged[key] = stacked.mean(dim=0).to(value.dtype)
        else:
            averaged[key] = value.clone()
    result = {k: v for k, v in last.items() if k not in ("format", "optimizer", "rng", "model")}
    result["model"] = averaged
    result["averaged_from"] = [
        {"path": str(path), "update": int(payload.get("update", -1)), "step": int(payload.get("step", -1))}
        for path, payload in zip(paths, payloads, strict=True)
    ]
    return result


NETWORK_SECTIONS = ("camera", "map", "network")
"""Preset sections a network's weights depend on; checked on every load."""


def load_agent_part(module: nn.Module, path: str | Path, preset: Preset, prefix: str) -> dict[str, Any]:
    """Load one part (``segmenter`` or ``policy``) of a trained agent from ``path`` into ``module``."""
    payload = load_checkpoint(path)
    check_preset(payload, preset, path, ("network",) if prefix == "segmenter" else NETWORK_SECTIONS)
    try:
        load_module_weights(module, payload, prefix, path)
    except RuntimeError as error:
        if isinstance(error, CheckpointError):
            raise
        raise CheckpointError(f"checkpoint {path}: {prefix} weights have the wrong shapes: {error}") from error
    return payload


SHIPPED = "shipped"
"""Checkpoint setting that names the model shipped with the package for the preset (the default)."""
UNTRAINED = "none"
"""Checkpoint setting for networks initialised from the seed instead of trained weights."""


def shipped_checkpoint(preset_name: str) -> Path | None:
    """The trained checkpoint committed with the package for ``preset_name`` (``models/<name>.pt``), if any."""
    from importlib import resources

    path = Path(str(resources.files("semantic_exploration") / "models" / f"{preset_name}.pt"))
    return path if path.is_file() else None


def resolve_checkpoint(setting: str, preset_name: str) -> Path | None:
    """The checkpoint file a ``checkpoint`` setting names: ``"shipped"`` (or empty) the shipped model of the
    preset, ``"none"`` no file (untrained networks), anything else a path. CheckpointError if the preset ships
    no model or the path is not a file."""
    setting = setting.strip()
    if setting.lower() == UNTRAINED:
        return None
    if setting in ("", SHIPPED):
        path = shipped_checkpoint(preset_name)
        if path is None:
            raise CheckpointError(
                f"no trained model is shipped for preset {preset_name!r}: set checkpoint to a file, "
                f"or to {UNTRAINED!r} for untrained networks"
            )
        return path
    path = Path(setting).expanduser()
    if not path.is_file():
        raise CheckpointError(f"checkpoint {path} does not exist")
    return path
