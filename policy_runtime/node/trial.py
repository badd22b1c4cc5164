"""One trial: its goal in the odometry frame and the telemetry accumulated while it runs."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from policy_runtime import rosmsg
from policy_runtime.protocol import Point2, Telemetry


def goal_ahead(odom: rosmsg.Odom, distance_m: float) -> Point2:
    """The point ``distance_m`` ahead of the robot along its current heading (odometry frame)."""
    return Point2(
        x=odom.x + distance_m * math.cos(odom.yaw), y=odom.y + distance_m * math.sin(odom.yaw)
    )


def to_robot_frame(goal: Point2, odom: rosmsg.Odom) -> tuple[float, float]:
    """A point of the odometry frame in the robot's frame (x ahead, y left)."""
    dx, dy = goal.x - odom.x, goal.y - odom.y
    c, s = math.cos(odom.yaw), math.sin(odom.yaw)
    return (c * dx + s * dy, -s * dx + c * dy)


@dataclass
class Trial:
    """A running trial. Times are monotonic seconds; ``stops_at_start`` is the runtime's safety
    stop count when it began, so the telemetry counts only this trial's stops."""

    trial_id: str
    goal: Point2
    planner: str
    checkpoint_sha256: str | None
    started_at: float
    timeout_s: float
    stops_at_start: int
    path_length_m: float = 0.0
    nearest_obstacle_m: float | None = None
    _last_xy: tuple[float, float] | None = field(default=None, repr=False)

    def observe(self, odom: rosmsg.Odom | None, nearest_obstacle_m: float | None) -> None:
        """Accumulate one tick: path length from odometry, nearest obstacle seen."""
        if odom is not None:
            if self._last_xy is not None:
                self.path_length_m += math.hypot(
                    odom.x - self._last_xy[0], odom.y - self._last_xy[1]
                )
            self._last_xy = (odom.x, odom.y)
        if nearest_obstacle_m is not None and (
            self.nearest_obstacle_m is None or nearest_obstacle_m < self.nearest_obstacle_m
        ):
            self.nearest_obstacle_m = nearest_obstacle_m

    def goal_distance(self, odom: rosmsg.Odom) -> float:
        return math.hypot(self.goal.x - odom.x, self.goal.y - odom.y)

    def timed_out(self, now: float) -> bool:
        return now - self.started_at > self.timeout_s

    def telemetry(self, now: float, safety_stops: int) -> Telemetry:
        return Telemetry(
            duration_s=now - self.started_at,
            path_length_m=self.path_length_m,
            nearest_obstacle_m=self.nearest_obstacle_m,
            safety_stops=safety_stops - self.stops_at_start,
            planner=self.planner,
            checkpoint_sha256=self.checkpoint_sha256,
        )
