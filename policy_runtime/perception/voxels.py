"""Point clouds to the paper's binary occupancy grid, and the compact form datasets store.

The grid is indexed ``[x, y, z]`` in the robot's base frame. A cell index is
``floor((p - lower) / cell)`` and a point is kept when ``lower <= p < upper`` on every axis
(half-open, so a point at exactly 8 m ahead, 3 m to the left or 2.5 m up is outside).

Ground removal (``VoxelSpec.ground_height``, off by default): a point whose base-frame z is below
the threshold is dropped before the crop, so that the floor (in a typical scan some 70 % of the
occupied cells, all in the layer z = 0) no longer fills the grid. It only raises the z test's lower
bound, ``max(lower_z, ground_height) <= z``, with the same exact comparison as the crop; the cell
indices are still counted from ``lower``, so the grid's shape and every kept cell are unchanged.

Why float64 arithmetic: the rule is meant exactly. For float32 input (what a LiDAR sends) the
computation ``(p - lower) * (1 / cell)`` in float64 is exact whenever ``lower`` is a multiple of
``cell`` and ``1 / cell`` is a small integer (5 cm -> 20), so a point on a cell edge lands in the
upper cell and ``nextafter(edge, -inf)`` in the lower one, with no float32 rounding moving points
between cells. float64 input is exact up to its last bit (1e-15 m). A point that passes the
coordinate test is clamped into the last cell, should rounding ever put it on the upper edge.

:func:`voxelize` (dense, for the model), :func:`voxel_indices` (sparse, for datasets) and
:func:`dense_from_indices` share :func:`flat_cell_indices`, so that a dataset stored as indices
expands to exactly the grid the runtime computes from the same points.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from policy_runtime.perception.triples import float_triple


@dataclass(frozen=True)
class VoxelSpec:
    """Crop box (metres, base frame) and cell size of the occupancy grid; the paper's by default."""

    lower: tuple[float, float, float] = (0.0, -3.0, 0.0)
    upper: tuple[float, float, float] = (8.0, 3.0, 2.5)
    cell: float = 0.05
    ground_height: float | None = None
    """Base-frame z (m) below which points are dropped as ground; None keeps them (the paper)."""

    def __post_init__(self) -> None:
        if self.ground_height is not None and not (
            math.isfinite(self.ground_height) and self.ground_height < self.upper[2]
        ):
            raise ValueError(
                f"VoxelSpec.ground_height must be a finite height below the crop's top "
                f"{self.upper[2]} m, got {self.ground_height}"
            )
        if len(self.lower) != 3 or len(self.upper) != 3:
            raise ValueError("VoxelSpec: lower and upper must have three values (x, y, z)")
        if not (math.isfinite(self.cell) and self.cell > 0):
            raise ValueError(f"VoxelSpec.cell must be a positive finite size, got {self.cell}")
        for axis, lo, hi in zip("xyz", self.lower, self.upper, strict=True):
            cells = (hi - lo) / self.cell
            if not (hi > lo) or abs(cells - round(cells)) > 1e-6:
                raise ValueError(
                    f"VoxelSpec: {axis} range [{lo}, {hi}) must be a positive whole number of "
                    f"{self.cell} m cells"
                )

    @property
    def shape(self) -> tuple[int, int, int]:
        """Cells along x, y, z: (160, 120, 50) for the paper's grid."""
        x, y, z = (
            round((hi - lo) / self.cell) for lo, hi in zip(self.lower, self.upper, strict=True)
        )
        return x, y, z

    @property
    def cells_per_metre(self) -> float:
        """``1 / cell``, snapped to a whole number when it is one (20 for 5 cm), so that scaling
        by it is exact, unlike dividing by the inexact binary value of 0.05."""
        inverse = 1.0 / self.cell
        return float(round(inverse)) if abs(inverse - round(inverse)) < 1e-9 else inverse

    @property
    def z_floor(self) -> float:
        """The z test's lower bound: the crop's, raised to ``ground_height`` when that is set."""
        lower = self.lower[2]
        return lower if self.ground_height is None else max(lower, self.ground_height)

    def to_dict(self) -> dict[str, Any]:
        """The spec as JSON; ``ground_height`` only when set, so that a spec without it writes
        exactly what checkpoints and manifests from before the option hold."""
        data: dict[str, Any] = {
            "lower": list(self.lower),
            "upper": list(self.upper),
            "cell": self.cell,
        }
        if self.ground_height is not None:
            data["ground_height"] = self.ground_height
        return data

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> VoxelSpec:
        ground = data.get("ground_height")
        return cls(
            lower=float_triple(data["lower"], "VoxelSpec.lower"),
            upper=float_triple(data["upper"], "VoxelSpec.upper"),
            cell=float(data["cell"]),
            ground_height=None if ground is None else float(ground),
        )


def _as_points(points: np.ndarray | torch.Tensor) -> np.ndarray:
    if isinstance(points, torch.Tensor):
        points = points.detach().cpu().numpy()
    array = np.asarray(points)
    if array.ndim != 2 or array.shape[1] < 3:
        raise ValueError(f"points must have shape (N, >=3), got {array.shape}")
    if not np.issubdtype(array.dtype, np.floating):
        raise ValueError(f"points must be floating point, got dtype {array.dtype}")
    return array


def _as_extrinsics(extrinsics: np.ndarray | torch.Tensor) -> np.ndarray:
    if isinstance(extrinsics, torch.Tensor):
        extrinsics = extrinsics.detach().cpu().numpy()
    matrix = np.asarray(extrinsics, dtype=np.float64)
    if matrix.shape != (4, 4) or not np.all(np.isfinite(matrix)):
        raise ValueError(f"extrinsics must be a finite 4x4 matrix, got shape {matrix.shape}")
    if not np.allclose(matrix[3], (0.0, 0.0, 0.0, 1.0)):
        raise ValueError("extrinsics: the last row of a rigid transform must be (0, 0, 0, 1)")
    return matrix


def flat_cell_indices(
    points: np.ndarray | torch.Tensor,
    spec: VoxelSpec = VoxelSpec(),
    extrinsics: np.ndarray | torch.Tensor | None = None,
) -> np.ndarray:
    """Flat (C-order) cell index of every point inside the grid, duplicates kept, int64.

    ``points`` is ``(N, >=3)``; columns after x, y, z are ignored; rows with NaN or inf are
    dropped by the range test (NaN compares false). ``extrinsics`` is the 4x4 LiDAR-to-base
    transform, applied before the crop.
    """
    array = _as_points(points)
    columns = [array[:, axis] for axis in range(3)]
    if extrinsics is not None:
        columns = _transformed(columns, _as_extrinsics(extrinsics))
    # One boolean pass per axis, then gather the survivors per axis: 1-D numpy passes over the
    # strided columns, with no (N, 3) mask or BLAS matmul (bench/bench_policy.py times it).
    floors = (spec.lower[0], spec.lower[1], spec.z_floor)
    bounds = list(zip(columns, floors, spec.upper, strict=True))
    keep = _inside(*bounds[0])
    for column, lo, hi in bounds[1:]:
        keep &= _inside(column, lo, hi)
    rows = np.flatnonzero(keep)
    flat = np.zeros(len(rows), dtype=np.int64)
    for column, lo, size in zip(columns, spec.lower, spec.shape, strict=True):
        scaled = column[rows].astype(np.float64)
        scaled -= lo
        scaled *= spec.cells_per_metre
        cells = scaled.astype(np.int64)  # non-negative, so truncation is floor
        np.minimum(cells, size - 1, out=cells)
        flat *= size
        flat += cells
    return flat


def _inside(column: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """The half-open range test ``lo <= column < hi`` (False for NaN) of one axis."""
    return (column >= np.float64(lo)) & (column < np.float64(hi))


def _transformed(columns: list[np.ndarray], matrix: np.ndarray) -> list[np.ndarray]:
    """``R @ p + t`` column by column, in the points' own precision.

    A rotation rounds anyway, so float32 points stay float32 here (errors near 1e-6 m); the
    crop and the cell computation that follow are exact on whatever values this produces.
    """
    dtype = columns[0].dtype
    rotation, translation = matrix[:3, :3].astype(dtype), matrix[:3, 3].astype(dtype)
    x, y, z = columns
    return [
        x * rotation[i, 0] + y * rotation[i, 1] + z * rotation[i, 2] + translation[i]
        for i in range(3)
    ]


def _grid(flat: np.ndarray, spec: VoxelSpec, as_torch: bool) -> np.ndarray | torch.Tensor:
    grid = np.zeros(spec.shape, dtype=bool)
    grid.reshape(-1)[flat] = True
    return torch.from_numpy(grid) if as_torch else grid


def voxelize(
    points: np.ndarray | torch.Tensor,
    spec: VoxelSpec = VoxelSpec(),
    extrinsics: np.ndarray | torch.Tensor | None = None,
    *,
    as_torch: bool = False,
) -> np.ndarray | torch.Tensor:
    """Binary occupancy grid ``spec.shape`` (bool) of ``points`` ``(N, >=3)`` in metres.

    Returns a numpy array, or a torch bool tensor sharing its memory when ``as_torch``.
    """
    return _grid(flat_cell_indices(points, spec, extrinsics), spec, as_torch)


def voxel_indices(
    points: np.ndarray | torch.Tensor,
    spec: VoxelSpec = VoxelSpec(),
    extrinsics: np.ndarray | torch.Tensor | None = None,
) -> np.ndarray:
    """Occupied cells as ``(M, 3)`` int16 ``[x, y, z]`` indices, unique and sorted (C order).

    A dataset stores these (a few thousand rows instead of 960,000 cells) and expands them with
    :func:`dense_from_indices`, which gives exactly :func:`voxelize` of the same points.
    """
    flat = np.unique(flat_cell_indices(points, spec, extrinsics))
    return np.stack(np.unravel_index(flat, spec.shape), axis=1).astype(np.int16)


def voxel_centres(indices: np.ndarray, spec: VoxelSpec = VoxelSpec()) -> np.ndarray:
    """``(M, 3)`` float32 centres (base frame, metres) of ``(M, 3)`` integer cell indices: points
    that :func:`flat_cell_indices` puts back into exactly those cells (mid-cell, far from any
    edge), so that moving them and voxelising again changes only the cells the motion moved."""
    lower = np.asarray(spec.lower, dtype=np.float32)
    return ((np.asarray(indices).astype(np.float32) + 0.5) * spec.cell + lower).astype(np.float32)


def dense_from_indices(
    indices: np.ndarray | torch.Tensor, spec: VoxelSpec = VoxelSpec(), *, as_torch: bool = False
) -> np.ndarray | torch.Tensor:
    """The occupancy grid of ``(M, 3)`` integer cell indices, checked against ``spec.shape``."""
    if isinstance(indices, torch.Tensor):
        indices = indices.detach().cpu().numpy()
    cells = np.asarray(indices)
    if cells.ndim != 2 or cells.shape[1] != 3 or not np.issubdtype(cells.dtype, np.integer):
        raise ValueError(
            f"indices must be integers of shape (M, 3), got {cells.dtype} {cells.shape}"
        )
    shape = np.asarray(spec.shape)
    if cells.size and (cells.min() < 0 or np.any(cells.max(axis=0) >= shape)):
        raise ValueError(f"indices must lie in [0, {spec.shape}) per axis")
    flat = np.ravel_multi_index((cells[:, 0], cells[:, 1], cells[:, 2]), spec.shape)
    return _grid(flat, spec, as_torch)
