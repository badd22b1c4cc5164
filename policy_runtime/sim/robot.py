"""A Jackal-like unicycle: commanded (v, omega) clamped to velocity and acceleration limits.

The runtime's planners send velocity commands at about 10 Hz; a real base does not jump to them,
it ramps at its acceleration limit. Modelling that ramp is what makes jerky planners measurably
jerky in the simulator's metrics.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class UnicycleLimits:
    """Velocity and acceleration bounds (SI units) and the footprint radius of the base."""

    v_min: float = -0.5
    v_max: float = 1.5
    omega_max: float = 2.0
    accel_max: float = 2.0
    alpha_max: float = 6.0
    radius: float = 0.3


JACKAL = UnicycleLimits()


@dataclass(frozen=True)
class RobotState:
    """Planar pose in the world (= odom) frame and body velocities."""

    x: float = 0.0
    y: float = 0.0
    yaw: float = 0.0
    v: float = 0.0
    omega: float = 0.0


def _approach(current: float, target: float, max_step: float) -> float:
    return current + min(max(target - current, -max_step), max_step)


def step_unicycle(
    state: RobotState, v_cmd: float, omega_cmd: float, dt: float, limits: UnicycleLimits = JACKAL
) -> RobotState:
    """Advance ``dt`` seconds towards the command, then integrate the pose along the exact arc."""
    v_target = min(max(v_cmd, limits.v_min), limits.v_max)
    omega_target = min(max(omega_cmd, -limits.omega_max), limits.omega_max)
    v = _approach(state.v, v_target, limits.accel_max * dt)
    omega = _approach(state.omega, omega_target, limits.alpha_max * dt)
    yaw = state.yaw + omega * dt
    if abs(omega) > 1e-9:
        x = state.x + v / omega * (math.sin(yaw) - math.sin(state.yaw))
        y = state.y - v / omega * (math.cos(yaw) - math.cos(state.yaw))
    else:
        x = state.x + v * dt * math.cos(state.yaw)
        y = state.y + v * dt * math.sin(state.yaw)
    yaw = math.atan2(math.sin(yaw), math.cos(yaw))
    return RobotState(x=x, y=y, yaw=yaw, v=v, omega=omega)
