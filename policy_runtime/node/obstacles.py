"""A LiDAR cloud to the 2D obstacle points that the safety layer and the classical planner read.

Pure geometry (numpy, no zenoh, no torch): the runtime's sensor thread (:mod:`.sensors`) calls it
once per LiDAR frame, and training and the simulator's trials call the same function, so that a
planner evaluated offline sees exactly the obstacles it would see on the robot.
"""

from __future__ import annotations

import numpy as np

from policy_runtime.node.config import SafetyConfig

OBSTACLE_CELL_M = 0.05
"""Obstacle points are deduplicated to one per cell of this size (metres)."""


def obstacle_points(points: np.ndarray, lidar_to_base: np.ndarray, cfg: SafetyConfig) -> np.ndarray:
    """``(M, 2)`` float32 x, y (base frame) of the points that can block the robot, deduplicated to
    one per 5 cm cell so that a tick's cost does not grow with the LiDAR's resolution.

    ``points`` are ``(N, 3)`` in the LiDAR frame, ``lidar_to_base`` its 4x4 mount transform; a
    point is kept inside the height band and the range of ``cfg``.
    """
    base = points @ lidar_to_base[:3, :3].T.astype(np.float32) + lidar_to_base[:3, 3].astype(
        np.float32
    )
    z = base[:, 2]
    planar = base[:, :2]
    keep = (
        (z > cfg.obstacle_min_height_m)
        & (z < cfg.obstacle_max_height_m)
        & (np.einsum("ij,ij->i", planar, planar) < cfg.obstacle_range_m**2)
    )
    planar = planar[keep]
    if planar.shape[0] == 0:
        return np.empty((0, 2), dtype=np.float32)
    cells = np.floor(planar / OBSTACLE_CELL_M).astype(np.int64)
    span = int(2 * cfg.obstacle_range_m / OBSTACLE_CELL_M) + 2
    keys = (cells[:, 0] + span) * (2 * span) + (cells[:, 1] + span)
    _, first = np.unique(keys, return_index=True)
    return np.ascontiguousarray(planar[first])
