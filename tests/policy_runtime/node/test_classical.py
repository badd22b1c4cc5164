"""The dynamic-window planner, stepped against an ideal unicycle without zenoh."""

from __future__ import annotations

import math

import numpy as np

from policy_runtime.node.clearance import EMPTY, clearance_field
from policy_runtime.node.config import ClassicalPlannerConfig, RuntimeConfig
from policy_runtime.node.obstacles import obstacle_points
from policy_runtime.node.planners.base import Observation
from policy_runtime.node.planners.classical import DynamicWindowPlanner
from policy_runtime.node.safety import SafetyLayer, corridor_blocked
from testkit.robot_peer import LIDAR_HEIGHT_M, person_points, wall_points

CONFIG = RuntimeConfig()
PERIOD = 0.1


def drive(world: np.ndarray, goal: tuple[float, float], ticks: int = 250) -> dict:
    """Run planner + safety layer at 10 Hz on a unicycle that follows its commands exactly."""
    planner = DynamicWindowPlanner(ClassicalPlannerConfig(kind="classical"), CONFIG.safety)
    safety = SafetyLayer(CONFIG.safety, PERIOD)
    mount = CONFIG.lidar.matrix()
    x = y = yaw = 0.0
    command = (0.0, 0.0)
    track, stops = [], 0
    for _ in range(ticks):
        c, s = math.cos(yaw), math.sin(yaw)
        dx, dy = world[:, 0] - x, world[:, 1] - y
        base = np.stack((c * dx + s * dy, -s * dx + c * dy, world[:, 2] - LIDAR_HEIGHT_M), 1)
        obstacles = obstacle_points(base.astype(np.float32), mount, CONFIG.safety)
        gx, gy = goal[0] - x, goal[1] - y
        goal_here = (c * gx + s * gy, -s * gx + c * gy)
        plan = planner.plan(
            Observation(0.0, goal_here, obstacles, clearance_field(obstacles), command)
        )
        assert plan.waypoints is not None and plan.waypoints.shape == (5, 2)
        verdict = safety.apply(
            plan.v,
            plan.omega,
            previous=command,
            lidar_age_s=0.0,
            odom_age_s=0.0,
            obstacles=obstacles,
            estop=False,
        )
        stops += verdict.rule is not None
        command = (verdict.v, verdict.omega)
        yaw += command[1] * PERIOD
        x += command[0] * PERIOD * math.cos(yaw)
        y += command[0] * PERIOD * math.sin(yaw)
        track.append((x, y))
        if math.hypot(goal[0] - x, goal[1] - y) <= CONFIG.safety.goal_tolerance_m:
            return {"reached": True, "track": np.array(track), "stops": stops}
    return {"reached": False, "track": np.array(track), "stops": stops}


def test_goes_around_a_standing_person_in_a_6_m_walkway() -> None:
    world = np.concatenate((wall_points(half_width=3.0), person_points(3.0, 0.0)))
    result = drive(world, goal=(6.0, 0.0))
    assert result["reached"]
    track = result["track"]
    person_gap = np.hypot(track[:, 0] - 3.0, track[:, 1]).min() - 0.25
    assert person_gap > CONFIG.safety.robot_half_width_m + 0.2  # passes with room, not brushing
    assert np.abs(track[:, 1]).max() < 3.0 - CONFIG.safety.robot_half_width_m
    assert result["stops"] == 0  # it never asked for what the safety layer would refuse


def test_never_commands_into_a_blocked_corridor_and_turns_to_the_open_side() -> None:
    planner = DynamicWindowPlanner(ClassicalPlannerConfig(kind="classical"), CONFIG.safety)
    ys = np.arange(-2.0, 0.4, 0.05)  # a wall ahead, open on the left
    wall = np.stack((np.full_like(ys, 0.9), ys), axis=1).astype(np.float32)
    command = (0.0, 0.0)
    for _ in range(10):
        plan = planner.plan(Observation(0.0, (5.0, 0.0), wall, clearance_field(wall), command))
        assert corridor_blocked(wall, plan.v, plan.omega, CONFIG.safety) is None
        command = (plan.v, plan.omega)
    assert command[1] > 0.0


def test_no_goal_no_motion() -> None:
    planner = DynamicWindowPlanner(ClassicalPlannerConfig(kind="classical"), CONFIG.safety)
    plan = planner.plan(Observation(0.0, None, np.empty((0, 2), np.float32), EMPTY, (0.0, 0.0)))
    assert (plan.v, plan.omega, plan.waypoints) == (0.0, 0.0, None)
