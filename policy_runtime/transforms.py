"""Rigid transforms as 4x4 numpy matrices: from roll/pitch/yaw, to and from a quaternion, and the
size of the difference between two of them.

One module, numpy only (no torch, no zenoh), because the runtime's LiDAR mount
(:class:`~policy_runtime.node.config.LidarMount`) and the dataset build's extrinsics
(:mod:`policy_runtime.training.extrinsics`) must mean the same rotation by the same three angles:
a training set and a robot that disagree on the convention would disagree on every voxel.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np


def rpy_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """The 3x3 rotation R = Rz(yaw) Ry(pitch) Rx(roll) (ROS's fixed-axis RPY, as URDF and tf)."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def quaternion_matrix(x: float, y: float, z: float, w: float) -> np.ndarray:
    """The 3x3 rotation of a quaternion (x, y, z, w), normalized first: recorded tf quaternions
    are often a little off unit length, and an unnormalized one would scale the points too."""
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    if not math.isfinite(norm) or norm < 1e-9:
        raise ValueError(f"quaternion ({x}, {y}, {z}, {w}) has no direction (norm {norm})")
    x, y, z, w = x / norm, y / norm, z / norm, w / norm
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def matrix_quaternion(rotation: np.ndarray) -> tuple[float, float, float, float]:
    """The unit quaternion (x, y, z, w), w >= 0, of a 3x3 rotation: the inverse of
    :func:`quaternion_matrix` (Shepperd's method: from the largest diagonal term, so that no
    division is by a small number)."""
    r = np.asarray(rotation, dtype=np.float64)
    trace = float(np.trace(r))
    if trace > 0.0:
        s = 2.0 * math.sqrt(1.0 + trace)
        q = ((r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s, s / 4)
    else:
        i = int(np.argmax(np.diag(r)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(1.0 + r[i, i] - r[j, j] - r[k, k])
        v = [0.0, 0.0, 0.0]
        v[i], v[j], v[k] = s / 4, (r[j, i] + r[i, j]) / s, (r[k, i] + r[i, k]) / s
        q = (v[0], v[1], v[2], (r[k, j] - r[j, k]) / s)
    x, y, z, w = (float(c) for c in q)
    return (x, y, z, w) if w >= 0.0 else (-x, -y, -z, -w)


def rigid_transform(rotation: np.ndarray, translation: Sequence[float]) -> np.ndarray:
    """The 4x4 homogeneous transform ``p -> rotation @ p + translation``."""
    matrix = np.eye(4)
    matrix[:3, :3] = rotation
    matrix[:3, 3] = translation
    return matrix


def pose_matrix(translation: Sequence[float], rpy: Sequence[float] = (0.0, 0.0, 0.0)) -> np.ndarray:
    """The 4x4 transform of a translation (m) and roll, pitch, yaw (rad), as mounts are given."""
    roll, pitch, yaw = rpy
    return rigid_transform(rpy_matrix(roll, pitch, yaw), translation)


def inverse(matrix: np.ndarray) -> np.ndarray:
    """The inverse of a rigid transform (transpose the rotation; no general matrix inverse)."""
    rotation = matrix[:3, :3].T
    return rigid_transform(rotation, -rotation @ matrix[:3, 3])


def difference(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    """How far apart two rigid transforms are: the distance of their translations (m) and the
    angle of the rotation taking one to the other (rad, in [0, pi])."""
    translation = float(np.linalg.norm(np.asarray(a)[:3, 3] - np.asarray(b)[:3, 3]))
    relative = np.asarray(a)[:3, :3].T @ np.asarray(b)[:3, :3]
    # atan2 of sine and cosine: acos of the cosine alone is flat near 0 rad and loses the small
    # angles that tolerances are about.
    skew = relative - relative.T
    sine = math.sqrt(skew[2, 1] ** 2 + skew[0, 2] ** 2 + skew[1, 0] ** 2) / 2.0
    cosine = (float(np.trace(relative)) - 1.0) / 2.0
    return translation, math.atan2(sine, cosine)
