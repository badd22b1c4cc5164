"""The static world: a straight walkway along +x, closed by four walls, on a flat floor.

One axis-aligned box is all the human study needs (an outdoor walkway between two buildings) and
keeps ray casting exact and vectorized: every ray from inside the box leaves it through exactly one
wall, found with two divisions.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Walkway:
    """The box ``x_min <= x <= x_max``, ``|y| <= half_width``, walls ``wall_height`` tall.

    The robot starts at the origin facing +x, so most of the walkway lies ahead of it.
    """

    x_min: float = -5.0
    x_max: float = 25.0
    half_width: float = 3.0
    wall_height: float = 3.0

    def wall_distance(self, origins: np.ndarray, directions: np.ndarray) -> np.ndarray:
        """Ray parameter ``s`` at which ``origin + s * direction`` meets a wall (origins inside).

        ``origins`` ``(2,)`` or ``(N, 2)``, ``directions`` ``(N, 2)`` (not necessarily unit); the
        result is in units of ``|direction|``. Rays parallel to an axis never meet its walls.
        """
        o = np.broadcast_to(np.asarray(origins, dtype=np.float64), directions.shape)
        d = directions
        with np.errstate(divide="ignore", invalid="ignore"):
            bound_x = np.where(d[:, 0] > 0.0, self.x_max, self.x_min)
            bound_y = np.where(d[:, 1] > 0.0, self.half_width, -self.half_width)
            sx = np.where(d[:, 0] != 0.0, (bound_x - o[:, 0]) / d[:, 0], np.inf)
            sy = np.where(d[:, 1] != 0.0, (bound_y - o[:, 1]) / d[:, 1], np.inf)
        return np.maximum(np.minimum(sx, sy), 0.0)

    def wall_clearance(self, x: float, y: float, radius: float) -> float:
        """Distance from a disc's edge to the nearest wall (negative when it overlaps one)."""
        return (
            min(x - self.x_min, self.x_max - x, y + self.half_width, self.half_width - y) - radius
        )

    def clamp_inside(self, x: float, y: float, radius: float) -> tuple[float, float]:
        """The nearest position at which a disc of ``radius`` does not overlap a wall."""
        return (
            min(max(x, self.x_min + radius), self.x_max - radius),
            min(max(y, -self.half_width + radius), self.half_width - radius),
        )
