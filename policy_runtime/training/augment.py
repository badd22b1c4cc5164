"""Training-time augmentation of demonstration samples: a left-right mirror, colour jitter, LiDAR
point dropout and extrinsic noise, each off by default.

The mirror is the one augmentation that changes labels: the world reflected in the robot's x axis
(y -> -y) turns the voxel grid's y axis and the image's columns around, and the plan, the goal and
the turn rate change sign; v does not. It needs a crop symmetric in y, where cell j of the grid
is cell ``Y - 1 - j`` of its mirror image.

Extrinsic noise stands for a LiDAR mount that is not quite where the build's extrinsics say: the
sample's occupied cells are moved, as points at their centres, by one small random rigid transform
(a translation and roll, pitch, yaw, each normal with the given standard deviation, the same for
every frame of the sample's history, as a mount error is) and voxelised again with the same spec,
so that a policy does not learn to depend on a mount exact to the centimetre.

Every draw comes from a generator seeded by (seed, epoch, sample) alone, so a sample is augmented
the same way whichever loader worker reads it, and a resumed run repeats the uninterrupted one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from policy_runtime.perception import VoxelSpec, voxelize
from policy_runtime.perception.voxels import voxel_centres
from policy_runtime.transforms import pose_matrix

MAX_EXTRINSIC_NOISE_M = 0.5
MAX_EXTRINSIC_NOISE_RAD = 0.5
"""Above these a "noise" is another robot, not an error of this one's mount."""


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
    extrinsic_noise_m: float = 0.0
    """Standard deviation of the mount error's translation along each axis, metres."""
    extrinsic_noise_rad: float = 0.0
    """Standard deviation of its roll, pitch and yaw, radians."""

    def __post_init__(self) -> None:
        for name in ("mirror", "color_jitter", "point_dropout"):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise ValueError(f"augmentation {name}: must lie in [0, 1], got {value}")
        for name, largest in (
            ("extrinsic_noise_m", MAX_EXTRINSIC_NOISE_M),
            ("extrinsic_noise_rad", MAX_EXTRINSIC_NOISE_RAD),
        ):
            value = getattr(self, name)
            if not (math.isfinite(value) and 0.0 <= value <= largest):
                raise ValueError(f"augmentation {name}: must lie in [0, {largest}], got {value}")

    @property
    def extrinsic_noise(self) -> bool:
        return self.extrinsic_noise_m > 0 or self.extrinsic_noise_rad > 0

    @property
    def active(self) -> bool:
        return (
            self.mirror > 0
            or self.color_jitter > 0
            or self.point_dropout > 0
            or self.extrinsic_noise
        )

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


def mount_error(augmentation: Augmentation, generator: torch.Generator) -> np.ndarray:
    """One draw of the 4x4 mount error: translation and roll, pitch, yaw, each normal."""
    draws = torch.randn(6, generator=generator, dtype=torch.float64).numpy()
    translation = draws[:3] * augmentation.extrinsic_noise_m
    return pose_matrix(translation, draws[3:] * augmentation.extrinsic_noise_rad)


def moved_voxels(voxels: torch.Tensor, spec: VoxelSpec, error: np.ndarray) -> torch.Tensor:
    """``(N, X, Y, Z)`` occupancy with every frame's occupied cell centres moved by ``error``
    and voxelised again (cells moved out of the crop are gone)."""
    frames = [
        torch.as_tensor(voxelize(voxel_centres(np.argwhere(grid.numpy()), spec), spec, error))
        for grid in voxels
    ]
    return torch.stack(frames)


def augmented(
    entry: dict[str, Any],
    augmentation: Augmentation,
    generator: torch.Generator,
    *,
    voxel_spec: VoxelSpec | None = None,
) -> dict[str, Any]:
    """``entry`` with the augmentation's draws applied (a new dict; the input is unchanged).

    ``voxel_spec`` is the samples' grid, which extrinsic noise needs to place the cells in metres.
    """
    out = dict(entry)
    draws = torch.rand(3, generator=generator)
    if draws[0] < augmentation.mirror:
        out = mirrored(out)
    if augmentation.extrinsic_noise and "voxels" in out:
        if voxel_spec is None:
            raise ValueError("augmentation extrinsic noise: needs the samples' voxel_spec")
        out["voxels"] = moved_voxels(
            out["voxels"], voxel_spec, mount_error(augmentation, generator)
        )
    if augmentation.point_dropout > 0 and "voxels" in out:
        keep = torch.rand(out["voxels"].shape, generator=generator) >= augmentation.point_dropout
        out["voxels"] = out["voxels"] & keep
    if augmentation.color_jitter > 0 and "image" in out:
        contrast = 1.0 + augmentation.color_jitter * (2 * draws[1] - 1)
        brightness = augmentation.color_jitter * (2 * draws[2] - 1)
        out["image"] = out["image"] * contrast + brightness
    return out
