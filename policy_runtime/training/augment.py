"""Training-time augmentation of demonstration samples: a left-right mirror, colour jitter and
LiDAR point dropout, each off by default.

The mirror is the one augmentation that changes labels: the world reflected in the robot's x axis
(y -> -y) turns the voxel grid's y axis and the image's columns around, and the plan, the goal and
the turn rate change sign; v does not. It needs a crop symmetric in y, where cell j of the grid
is cell ``Y - 1 - j`` of its mirror image.

Every draw comes from a generator seeded by (seed, epoch, sample) alone, so a sample is augmented
the same way whichever loader worker reads it, and a resumed run repeats the uninterrupted one.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import torch

from policy_runtime.perception import VoxelSpec


@dataclass(frozen=True)
class Augmentation:
    """Probabilities and strengths; all 0 means no augmentation at all."""

    mirror: float = 0.0
    """Probability that a sample is mirrored left-right."""
    color_jitter: float = 0.0
    """Largest relative change of the image's contrast, and shift of its brightness (normalized
    units), drawn uniformly per sample."""
    point_dropout: float = 0.0
    """Share of the occupied voxels removed, each independently."""
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("mirror", "color_jitter", "point_dropout"):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise ValueError(f"augmentation {name}: must lie in [0, 1], got {value}")

    @property
    def active(self) -> bool:
        return self.mirror > 0 or self.color_jitter > 0 or self.point_dropout > 0

    def checks(self, voxel_spec: VoxelSpec) -> None:
        if self.mirror > 0 and voxel_spec.lower[1] != -voxel_spec.upper[1]:
            raise ValueError(
                f"augmentation mirror: needs a voxel crop symmetric in y, got "
                f"[{voxel_spec.lower[1]}, {voxel_spec.upper[1]})"
            )

    def generator(self, epoch: int, item: int) -> torch.Generator:
        return torch.Generator().manual_seed((self.seed * 1_000_003 + epoch) * 1_000_003 + item)


def mirrored(entry: dict[str, Any]) -> dict[str, Any]:
    """The sample reflected in the robot's x axis (its own inverse)."""
    out = dict(entry)
    flip_y = torch.tensor([1.0, -1.0])
    out["goal"] = entry["goal"] * flip_y
    out["waypoints"] = entry["waypoints"] * flip_y
    out["action"] = entry["action"] * flip_y  # (v, omega): the turn changes sign
    if "voxels" in entry:
        out["voxels"] = torch.flip(entry["voxels"], dims=[2])  # (N, X, Y, Z)
    if "image" in entry:
        out["image"] = torch.flip(entry["image"], dims=[-1])  # (N, 3, H, W): columns
    return out


def augmented(
    entry: dict[str, Any], augmentation: Augmentation, generator: torch.Generator
) -> dict[str, Any]:
    """``entry`` with the augmentation's draws applied (a new dict; the input is unchanged)."""
    out = dict(entry)
    draws = torch.rand(3, generator=generator)
    if draws[0] < augmentation.mirror:
        out = mirrored(out)
    if augmentation.point_dropout > 0 and "voxels" in out:
        keep = torch.rand(out["voxels"].shape, generator=generator) >= augmentation.point_dropout
        out["voxels"] = out["voxels"] & keep
    if augmentation.color_jitter > 0 and "image" in out:
        contrast = 1.0 + augmentation.color_jitter * (2 * draws[1] - 1)
        brightness = augmentation.color_jitter * (2 * draws[2] - 1)
        out["image"] = out["image"] * contrast + brightness
    return out
