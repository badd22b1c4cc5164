"""One file per trained policy: weights, modality, architecture, input specs, training metadata.

The file is a ``torch.save`` of plain dicts, lists, strings, numbers and tensors only, so it
loads with ``torch.load(weights_only=True)``: opening a checkpoint never runs pickled code. Its
sha256 (of the file's bytes) is the checkpoint's identity, reported in planner
acknowledgements and stored with every trial.

Every refusal raises :class:`CheckpointError` with ``reason`` one of :data:`REASONS`, so the
runtime and the service can tell a wrong file from a broken one.
"""

from __future__ import annotations

import hashlib
import io
import math
import os
import pickle
import tempfile
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch

from policy_runtime.model.config import MODALITIES, Modality, PolicyConfig, check_modality
from policy_runtime.model.policy import FusionPolicy
from policy_runtime.perception.images import ImageSpec
from policy_runtime.perception.voxels import VoxelSpec

FORMAT = "navstudy.fusion_policy"
FORMAT_VERSION = 1
REASONS = ("missing", "truncated", "foreign", "version", "modality", "config", "spec")
_ZIP_MAGIC = b"PK\x03\x04"


class CheckpointError(ValueError):
    """A file that cannot be used as the policy asked for; ``reason`` says why (see REASONS)."""

    def __init__(self, reason: str, message: str) -> None:
        super().__init__(f"checkpoint {reason}: {message}")
        self.reason = reason


@dataclass(frozen=True)
class CheckpointInfo:
    """What a loaded checkpoint says about itself, with the sha256 of the bytes loaded."""

    path: str
    sha256: str
    format_version: int
    modality: str
    config: PolicyConfig
    voxel_spec: VoxelSpec
    image_spec: ImageSpec
    metadata: dict[str, Any] = field(default_factory=dict)


def checkpoint_sha256(path: str | Path) -> str:
    """Hex sha256 of the file: the checkpoint's identity."""
    with open(path, "rb") as handle:
        return hashlib.file_digest(handle, "sha256").hexdigest()


def _check_plain(value: Any, where: str) -> None:
    """Metadata must stay loadable with weights_only=True and readable as JSON."""
    if value is None or isinstance(value, str | bool | int):
        return
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ValueError(f"metadata{where}: {value} is not a finite number")
        return
    if isinstance(value, list | tuple):
        for i, item in enumerate(value):
            _check_plain(item, f"{where}[{i}]")
        return
    if isinstance(value, Mapping):
        for key, item in value.items():
            if not isinstance(key, str):
                raise ValueError(f"metadata{where}: key {key!r} is not a string")
            _check_plain(item, f"{where}[{key!r}]")
        return
    raise ValueError(
        f"metadata{where}: {type(value).__name__} is not a str, int, float, bool, None, list "
        "or dict"
    )


def save_checkpoint(
    path: str | Path, policy: FusionPolicy, metadata: Mapping[str, Any] | None = None
) -> str:
    """Write ``policy`` and its training ``metadata`` to ``path`` atomically; return the sha256.

    The file appears complete or not at all (written beside it, then renamed), so a runtime
    never loads a half-written checkpoint.
    """
    meta = dict(metadata or {})
    _check_plain(meta, "")
    content = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "modality": policy.modality,
        "config": policy.config.to_dict(),
        "voxel_spec": policy.voxel_spec.to_dict(),
        "image_spec": policy.image_spec.to_dict(),
        "metadata": meta,
        "state_dict": {
            key: value.detach().cpu().contiguous() for key, value in policy.state_dict().items()
        },
    }
    target = Path(path)
    atomic_torch_save(content, target)
    return checkpoint_sha256(target)


def atomic_torch_save(content: dict[str, Any], path: Path) -> None:
    """``torch.save`` through a temporary file and a rename: a crash never leaves half a file."""
    handle, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
    try:
        with os.fdopen(handle, "wb") as out:
            torch.save(content, out)
        os.replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise


def _read(path: Path) -> tuple[dict[str, Any], str]:
    try:
        data = path.read_bytes()
    except FileNotFoundError as exc:
        raise CheckpointError("missing", f"{path} does not exist") from exc
    sha256 = hashlib.sha256(data).hexdigest()
    try:
        content = torch.load(io.BytesIO(data), map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as exc:
        raise CheckpointError(
            "foreign", f"{path} holds pickled objects beyond plain data and tensors ({exc})"
        ) from exc
    except (RuntimeError, EOFError, ValueError, OSError) as exc:
        if data.startswith(_ZIP_MAGIC):
            raise CheckpointError(
                "truncated", f"{path} is a damaged or incomplete torch file ({exc})"
            ) from exc
        raise CheckpointError("foreign", f"{path} is not a torch checkpoint file") from exc
    if not isinstance(content, dict) or content.get("format") != FORMAT:
        looks_like = (
            "a bare state dict"
            if isinstance(content, dict)
            and all(isinstance(v, torch.Tensor) for v in content.values())
            else f"a {type(content).__name__}"
        )
        raise CheckpointError(
            "foreign", f"{path} holds {looks_like}, not a navstudy policy checkpoint ({FORMAT})"
        )
    return content, sha256


def load_checkpoint(
    path: str | Path,
    map_location: str | torch.device | None = None,
    expect_modality: str | None = None,
    *,
    expect_voxel_spec: VoxelSpec | None = None,
    expect_image_spec: ImageSpec | None = None,
) -> tuple[FusionPolicy, CheckpointInfo]:
    """The ready policy (eval mode, on ``map_location`` or the CPU) and what the file says.

    ``expect_*`` make the load fail instead of handing back a policy the caller would feed
    wrongly: another modality than the planner slot needs, or other voxel/image specs than the
    caller's sensors pipeline produces.
    """
    if expect_modality is not None:
        check_modality(expect_modality)
    path = Path(path)
    content, sha256 = _read(path)
    version = _format_version(content, path)
    modality = _modality(content, path, expect_modality)
    config = _config(content, path)
    voxel_spec, image_spec = _specs(content, path, expect_voxel_spec, expect_image_spec)
    policy = FusionPolicy(modality, config, voxel_spec=voxel_spec, image_spec=image_spec)
    _load_weights(policy, content, path)
    if map_location is not None:
        policy.to(map_location)
    policy.eval()
    metadata = content.get("metadata")
    info = CheckpointInfo(
        path=str(path),
        sha256=sha256,
        format_version=version,
        modality=modality,
        config=config,
        voxel_spec=voxel_spec,
        image_spec=image_spec,
        metadata=dict(metadata) if isinstance(metadata, dict) else {},
    )
    return policy, info


def _format_version(content: dict[str, Any], path: Path) -> int:
    version = content.get("format_version")
    if not isinstance(version, int) or version > FORMAT_VERSION:
        raise CheckpointError(
            "version", f"{path}: format version {version!r}; this code reads up to {FORMAT_VERSION}"
        )
    return version


def _modality(content: dict[str, Any], path: Path, expected: str | None) -> Modality:
    stored = content.get("modality")
    if stored not in MODALITIES:
        raise CheckpointError("config", f"{path}: unknown modality {stored!r}")
    if expected is not None and stored != expected:
        raise CheckpointError("modality", f"{path} is a {stored!r} policy, expected {expected!r}")
    return check_modality(stored)


def _config(content: dict[str, Any], path: Path) -> PolicyConfig:
    try:
        return PolicyConfig.from_dict(content["config"])
    except (KeyError, TypeError, ValueError) as exc:
        raise CheckpointError("config", f"{path}: architecture config unreadable ({exc})") from exc


def _specs(
    content: dict[str, Any],
    path: Path,
    expect_voxel_spec: VoxelSpec | None,
    expect_image_spec: ImageSpec | None,
) -> tuple[VoxelSpec, ImageSpec]:
    """The stored voxel and image specs, each equal to the expected one where one is given."""
    try:
        voxel_spec = VoxelSpec.from_dict(content["voxel_spec"])
        image_spec = ImageSpec.from_dict(content["image_spec"])
    except (KeyError, TypeError, ValueError) as exc:
        raise CheckpointError("spec", f"{path}: voxel or image spec unreadable ({exc})") from exc
    for name, stored, expected in (
        ("voxel", voxel_spec, expect_voxel_spec),
        ("image", image_spec, expect_image_spec),
    ):
        if expected is not None and stored != expected:
            raise CheckpointError(
                "spec", f"{path}: {name} spec {stored} differs from the expected {expected}"
            )
    return voxel_spec, image_spec


def _load_weights(policy: FusionPolicy, content: dict[str, Any], path: Path) -> None:
    """The stored weights into ``policy``, strictly: every key, every shape."""
    state = content.get("state_dict")
    if not isinstance(state, dict):
        raise CheckpointError("config", f"{path}: no weights (state_dict) in the file")
    try:
        policy.load_state_dict(state, strict=True)
    except RuntimeError as exc:
        raise CheckpointError(
            "config", f"{path}: weights do not match the stored architecture config ({exc})"
        ) from exc
