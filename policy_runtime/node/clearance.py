"""Distance to the nearest obstacle around the robot, precomputed once per LiDAR frame.

The classical planner asks "how far is this point from any obstacle?" for a few thousand
points per tick. A Euclidean distance transform of a 5 cm occupancy grid answers that with one
array lookup per point; the transform runs on the sensor thread when the frame arrives, so the
control tick pays only for the lookups.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import distance_transform_edt

EXTENT_M = 4.0  # the grid covers |x|, |y| < 4 m around base_link
CELL_M = 0.05
CAP_M = 1.5  # farther than this counts as free; it is also the planner's clearance cap
_CELLS = round(2 * EXTENT_M / CELL_M)
# A point anywhere in an occupied cell is at most half a cell diagonal from the cell's centre.
_CELL_SLACK_M = CELL_M * 0.5 * 2**0.5


@dataclass(frozen=True)
class ClearanceField:
    """``distances[i, j]``: metres from cell (i, j) to the nearest obstacle point, capped."""

    distances: np.ndarray

    def at(self, xy: np.ndarray) -> np.ndarray:
        """Clearance at points ``(..., 2)`` in the base frame; outside the grid counts as free."""
        cells = np.floor((xy + EXTENT_M) / CELL_M).astype(np.int64)
        inside = ((cells >= 0) & (cells < _CELLS)).all(axis=-1)
        clipped = np.clip(cells, 0, _CELLS - 1)
        values = self.distances[clipped[..., 0], clipped[..., 1]]
        return np.where(inside, values, CAP_M)


def clearance_field(obstacles: np.ndarray) -> ClearanceField:
    """The field of ``(M, 2)`` obstacle points (base frame); points outside the grid ignored."""
    free = np.ones((_CELLS, _CELLS), dtype=bool)
    cells = np.floor((obstacles + EXTENT_M) / CELL_M).astype(np.int64)
    cells = cells[((cells >= 0) & (cells < _CELLS)).all(axis=1)]
    if cells.shape[0] == 0:
        return ClearanceField(np.full((_CELLS, _CELLS), CAP_M, dtype=np.float32))
    free[cells[:, 0], cells[:, 1]] = False
    distances = distance_transform_edt(free, sampling=CELL_M) - _CELL_SLACK_M
    return ClearanceField(np.clip(distances, 0.0, CAP_M).astype(np.float32))


EMPTY = ClearanceField(np.full((_CELLS, _CELLS), CAP_M, dtype=np.float32))
