"""Sensor data to model input: one tested path shared by the runtime, training and the tests.

Public API::

    VoxelSpec(lower=(0.0, -3.0, 0.0), upper=(8.0, 3.0, 2.5), cell=0.05)   # .shape == (160, 120, 50)
    voxelize(points, spec=VoxelSpec(), extrinsics=None, *, as_torch=False)
        -> np.ndarray bool spec.shape  (or torch.BoolTensor sharing memory when as_torch)
    voxel_indices(points, spec=VoxelSpec(), extrinsics=None) -> np.ndarray (M, 3) int16, unique
    dense_from_indices(indices, spec=VoxelSpec(), *, as_torch=False) -> bool grid, == voxelize
    flat_cell_indices(points, spec=VoxelSpec(), extrinsics=None) -> np.ndarray (K,) int64
    points_from_pointcloud2(msg_or_cdr_bytes) -> np.ndarray (height*width, 3) float32
    ImageSpec(size=224, mean=IMAGENET_MEAN, std=IMAGENET_STD)
    preprocess_image(data: bytes | np.ndarray, *, encoding="rgb" | "bgr", spec=ImageSpec())
        -> torch.FloatTensor (3, 224, 224), ImageNet-normalized

``points`` are ``(N, >=3)`` floats in metres in the robot base frame (or the LiDAR frame with a
4x4 LiDAR-to-base ``extrinsics``); extra columns are ignored, NaN/inf rows dropped. Grid index
``[x, y, z]`` = ``floor((p - lower) / cell)`` for ``lower <= p < upper``. Images: shorter side
resized to 224, centre square cropped (see :mod:`.images`). Bad input raises ``ValueError``
(``MessageDecodeError``, a ``ValueError``, for malformed PointCloud2 messages).

Torch: :mod:`.voxels` and :mod:`.images` import torch, :mod:`.pointcloud` does not. The names
above are loaded on first use (PEP 562 ``__getattr__``), so that importing this package, or
``policy_runtime.perception.pointcloud`` (as the runtime's zenoh sensor threads do), loads only
the submodule asked for and never torch by the way.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # the names, for type checkers; at run time __getattr__ imports them
    from policy_runtime.perception.images import IMAGENET_MEAN as IMAGENET_MEAN
    from policy_runtime.perception.images import IMAGENET_STD as IMAGENET_STD
    from policy_runtime.perception.images import ImageSpec as ImageSpec
    from policy_runtime.perception.images import preprocess_image as preprocess_image
    from policy_runtime.perception.pointcloud import (
        points_from_pointcloud2 as points_from_pointcloud2,
    )
    from policy_runtime.perception.voxels import VoxelSpec as VoxelSpec
    from policy_runtime.perception.voxels import dense_from_indices as dense_from_indices
    from policy_runtime.perception.voxels import flat_cell_indices as flat_cell_indices
    from policy_runtime.perception.voxels import voxel_indices as voxel_indices
    from policy_runtime.perception.voxels import voxelize as voxelize

_SUBMODULE = {
    "IMAGENET_MEAN": "images",
    "IMAGENET_STD": "images",
    "ImageSpec": "images",
    "preprocess_image": "images",
    "points_from_pointcloud2": "pointcloud",
    "VoxelSpec": "voxels",
    "dense_from_indices": "voxels",
    "flat_cell_indices": "voxels",
    "voxel_indices": "voxels",
    "voxelize": "voxels",
}
"""Which submodule defines each public name."""

__all__ = sorted(_SUBMODULE)


def __getattr__(name: str) -> Any:
    """Import the submodule that defines ``name`` on first use (PEP 562)."""
    submodule = _SUBMODULE.get(name)
    if submodule is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{submodule}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted([*globals(), *__all__])
