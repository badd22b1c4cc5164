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
        -> torch.FloatTensor (3, 224, 224), ImageNet-normalised

``points`` are ``(N, >=3)`` floats in metres in the robot base frame (or the LiDAR frame with a
4x4 LiDAR-to-base ``extrinsics``); extra columns are ignored, NaN/inf rows dropped. Grid index
``[x, y, z]`` = ``floor((p - lower) / cell)`` for ``lower <= p < upper``. Images: shorter side
resized to 224, centre square cropped (see :mod:`.images`). Bad input raises ``ValueError``
(``MessageDecodeError``, a ``ValueError``, for malformed PointCloud2 messages).
"""

from policy_runtime.perception.images import (
    IMAGENET_MEAN,
    IMAGENET_STD,
    ImageSpec,
    preprocess_image,
)
from policy_runtime.perception.pointcloud import points_from_pointcloud2
from policy_runtime.perception.voxels import (
    VoxelSpec,
    dense_from_indices,
    flat_cell_indices,
    voxel_indices,
    voxelize,
)

__all__ = [
    "IMAGENET_MEAN",
    "IMAGENET_STD",
    "ImageSpec",
    "VoxelSpec",
    "dense_from_indices",
    "flat_cell_indices",
    "points_from_pointcloud2",
    "preprocess_image",
    "voxel_indices",
    "voxelize",
]
