"""Demonstration labels from odometry: the global plan (waypoints) and local goal at a scan time.

The paper's global plan is five waypoints 0.5 m apart on the future robot odometry and its goal
the point 2.5 m ahead on it. "Apart" is taken along the driven path (arc length), so a robot that
stands still or turns on the spot does not produce a plan of coincident points. Everything is
expressed in the robot frame at the scan time (x forward, y left), as the model sees it.

Near the end of a bag less than 2.5 m of path is left. Those samples are kept, with the goal at
the path's end and every waypoint past it padded at the goal, because at run time the goal
shrinks the same way as the robot nears it: a model that never saw a goal closer than 2.5 m
would meet such inputs only when it matters most. A sample with less than ``min_goal_distance``
of path left is dropped: there the runtime has already ended the trial (its goal tolerance is
0.3 m), and the demonstrator is standing still at the end of the recording.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np


@dataclass(frozen=True)
class PlanSpec:
    """Where the waypoints and the goal lie along the future path, in metres of arc length."""

    waypoint_count: int = 5
    waypoint_spacing: float = 0.5
    goal_distance: float = 2.5
    min_goal_distance: float = 0.3

    @property
    def waypoint_distances(self) -> np.ndarray:
        return self.waypoint_spacing * np.arange(1, self.waypoint_count + 1, dtype=np.float64)

    @property
    def scored_waypoints(self) -> int:
        """How many leading waypoints lie before the goal distance; the rest are the goal itself
        on a full plan (the paper's fifth waypoint, 2.5 m along, is its goal), so the model
        appends the goal there and neither the loss nor the metrics spend anything on them."""
        return int(np.count_nonzero(self.waypoint_distances < self.goal_distance - 1e-9))

    def to_json(self) -> dict[str, float]:
        return asdict(self)


class Trajectory:
    """A planar odometry track (time-sorted), queried for the pose and the path ahead at a time."""

    def __init__(self, stamps: np.ndarray, x: np.ndarray, y: np.ndarray, yaw: np.ndarray) -> None:
        order = np.argsort(stamps, kind="stable")
        self.stamps = np.asarray(stamps, dtype=np.float64)[order]
        self.xy = np.stack([np.asarray(x)[order], np.asarray(y)[order]], axis=1).astype(np.float64)
        # Unwrapped so that interpolating across +-pi does not swing the heading the long way.
        self.yaw = np.unwrap(np.asarray(yaw, dtype=np.float64)[order])
        steps = np.linalg.norm(np.diff(self.xy, axis=0), axis=1)
        self.arc = np.concatenate([[0.0], np.cumsum(steps)])

    def __len__(self) -> int:
        return len(self.stamps)

    def covers(self, stamp: float) -> bool:
        return len(self) >= 2 and self.stamps[0] <= stamp <= self.stamps[-1]

    def pose_at(self, stamp: float) -> tuple[np.ndarray, float, float]:
        """(xy, yaw, arc length) linearly interpolated at ``stamp``, which must be covered."""
        xy = np.array(
            [
                np.interp(stamp, self.stamps, self.xy[:, 0]),
                np.interp(stamp, self.stamps, self.xy[:, 1]),
            ]
        )
        return (
            xy,
            float(np.interp(stamp, self.stamps, self.yaw)),
            float(np.interp(stamp, self.stamps, self.arc)),
        )

    def plan_at(self, stamp: float, spec: PlanSpec) -> tuple[np.ndarray, np.ndarray] | None:
        """(waypoints (K, 2), goal (2,)) in the robot frame at ``stamp``; None when less than
        ``spec.min_goal_distance`` of path is left.

        The points are interpolated on the odometry polyline at the spec's arc lengths past the
        robot's position at ``stamp``, each capped at the path's end (the padding at the goal).
        """
        if not self.covers(stamp):
            return None
        origin, yaw, arc_now = self.pose_at(stamp)
        left = self.arc[-1] - arc_now
        if left < spec.min_goal_distance:
            return None
        ahead = np.append(spec.waypoint_distances, spec.goal_distance)
        distances = arc_now + np.minimum(ahead, min(left, spec.goal_distance))
        # Where the robot stood still, arc length repeats; np.interp takes the first such point,
        # which is the same position, so the result is well defined.
        points = np.stack(
            [
                np.interp(distances, self.arc, self.xy[:, 0]),
                np.interp(distances, self.arc, self.xy[:, 1]),
            ],
            axis=1,
        )
        local = to_robot_frame(points, origin, yaw)
        return local[:-1], local[-1]


def to_robot_frame(points: np.ndarray, origin: np.ndarray, yaw: float) -> np.ndarray:
    """World-frame points ``(K, 2)`` into the frame of a robot at ``origin`` heading ``yaw``."""
    cos, sin = np.cos(yaw), np.sin(yaw)
    delta = np.asarray(points, dtype=np.float64) - origin
    return np.stack(
        [cos * delta[:, 0] + sin * delta[:, 1], -sin * delta[:, 0] + cos * delta[:, 1]], 1
    )


def nearest_within(stamps: np.ndarray, query: float, max_dt: float) -> int | None:
    """Index of the sorted ``stamps`` entry nearest ``query``, or None when farther than max_dt."""
    if len(stamps) == 0:
        return None
    right = int(np.searchsorted(stamps, query))
    candidates = [i for i in (right - 1, right) if 0 <= i < len(stamps)]
    best = min(candidates, key=lambda i: abs(stamps[i] - query))
    return best if abs(stamps[best] - query) <= max_dt else None


SAME_INSTANT_S = 1e-3
"""Stamps closer than this are one instant: a header stamp and a bag record time of the same
moment differ by float rounding (about 2e-7 s at today's epoch seconds)."""


def latest_before(stamps: np.ndarray, query: float, max_age: float) -> int | None:
    """Index of the last sorted ``stamps`` entry at or before ``query`` and at most max_age old:
    the command that was in force at that moment (a joystick holds its last value)."""
    index = int(np.searchsorted(stamps, query + SAME_INSTANT_S, side="right")) - 1
    if index < 0 or query - stamps[index] > max_age:
        return None
    return index
