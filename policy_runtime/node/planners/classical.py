"""The built-in classical planner: a dynamic-window approach (Fox, Burgard and Thrun 1997).

Each tick it samples (v, omega) pairs reachable within ``window_s`` at the acceleration limits,
rolls each out as a constant-velocity arc over ``horizon_s``, rejects the arcs that pass closer
than the robot's half-width plus a margin to any obstacle point, and picks the best weighted sum
of heading to the goal at the arc's end, clearance and speed. Rotating in place is always
admissible, so a blocked robot turns instead of freezing. Clearance comes from the frame's
precomputed distance field (:mod:`..clearance`), so a tick is one vectorized numpy pass with
array lookups: it can run on the control tick.

It is the paper's move_base-like baseline when a study runs without ROS (in the simulator).
"""

from __future__ import annotations

import math

import numpy as np

from policy_runtime.node.clearance import CAP_M, ClearanceField
from policy_runtime.node.config import ClassicalPlannerConfig, SafetyConfig
from policy_runtime.node.planners.base import STOP, Observation, Plan
from policy_runtime.protocol import PlannerKind

_SIM_STEP_S = 0.1
_PLAN_POINTS = 5


def rollout(v: np.ndarray, omega: np.ndarray, times: np.ndarray) -> np.ndarray:
    """Poses ``(S, K, 3)`` (x, y, heading) of constant-velocity arcs from the origin;
    ``times`` is ``(K,)`` or per arc ``(S, K)``."""
    times = np.broadcast_to(times, (v.shape[0], times.shape[-1]))
    heading = omega[:, None] * times
    straight = np.abs(omega) < 1e-6
    safe_omega = np.where(straight, 1.0, omega)[:, None]
    x = np.where(straight[:, None], v[:, None] * times, v[:, None] * np.sin(heading) / safe_omega)
    y = np.where(straight[:, None], 0.0, v[:, None] * (1.0 - np.cos(heading)) / safe_omega)
    return np.stack((x, y, heading), axis=2)


class DynamicWindowPlanner:
    kind: PlannerKind = "classical"
    needs_goal = True
    checkpoint_sha256: str | None = None
    untrained = False

    def __init__(self, params: ClassicalPlannerConfig, safety: SafetyConfig) -> None:
        self.params = params
        self.safety = safety
        self.max_speed = min(params.max_speed_mps, safety.max_speed_mps)
        self.max_turn = safety.max_angular_speed_radps
        steps = max(2, round(params.horizon_s / _SIM_STEP_S))
        self.times = np.arange(1, steps + 1) * (params.horizon_s / steps)
        self.radius = safety.robot_half_width_m + params.clearance_margin_m
        self.reach = self.max_speed * params.horizon_s
        # Every arc is checked over at least the safety layer's stop corridor, so the planner
        # never picks a command that the obstacle rule would stop.
        self.checked_length = safety.stop_distance_m + params.clearance_margin_m

    def activate(self) -> None:
        """Stateless between ticks: nothing to reset."""

    def _window(self, velocity: tuple[float, float]) -> tuple[np.ndarray, np.ndarray]:
        p, s = self.params, self.safety
        v0, w0 = velocity
        dv, dw = s.max_accel_mps2 * p.window_s, s.max_angular_accel_radps2 * p.window_s
        top = min(self.max_speed, max(0.0, v0) + dv)
        speeds = np.linspace(max(0.0, min(v0 - dv, top)), top, p.speed_samples)
        turns = np.linspace(
            max(-self.max_turn, w0 - dw), min(self.max_turn, w0 + dw), p.turn_samples
        )
        v, w = np.meshgrid(np.append(speeds, 0.0), turns, indexing="ij")
        return v.ravel(), w.ravel()

    def plan(self, observation: Observation) -> Plan:
        if observation.goal is None:
            return STOP
        gx, gy = observation.goal
        v, omega = self._window(observation.velocity)
        in_place = v == 0.0
        poses = rollout(v, omega, self.times)
        stretch = np.maximum(1.0, self.checked_length / np.maximum(v * self.times[-1], 1e-9))
        checked = rollout(v, omega, stretch[:, None] * self.times[None, :])
        clearance = self._clearance(checked, observation.clearance)
        admissible = (clearance > self.radius) | in_place
        # Heading and progress are judged where each arc comes closest to the goal, so that an
        # arc passing through the goal is not penalized for what it would do after reaching it.
        gaps = np.hypot(gx - poses[:, :, 0], gy - poses[:, :, 1])
        nearest = gaps.argmin(axis=1)
        closest = gaps[np.arange(gaps.shape[0]), nearest]
        there = poses[np.arange(gaps.shape[0]), nearest]
        bearing = np.arctan2(gy - there[:, 1], gx - there[:, 0]) - there[:, 2]
        heading_error = np.abs(np.arctan2(np.sin(bearing), np.cos(bearing)))
        heading_error[closest <= self.safety.goal_tolerance_m] = 0.0
        progress = (math.hypot(gx, gy) - closest) / self.reach
        p = self.params
        score = (
            p.heading_weight * (1.0 - heading_error / math.pi)
            + p.clearance_weight * np.minimum(clearance, CAP_M) / CAP_M
            + p.progress_weight * progress
            - np.where(in_place, 1.0, 0.0)
        )
        best = int(np.argmax(np.where(admissible, score, -np.inf)))
        marks = np.linspace(0, len(self.times) - 1, _PLAN_POINTS).round().astype(int)
        return Plan(float(v[best]), float(omega[best]), poses[best, marks, :2].copy())

    def _clearance(self, poses: np.ndarray, field: ClearanceField) -> np.ndarray:
        """Per arc, the smallest clearance of the robot's centre or front-edge midpoint along it
        (capped: farther than the cap is equally good)."""
        heading = poses[:, :, 2]
        fronts = poses[:, :, :2] + self.safety.robot_front_m * np.stack(
            (np.cos(heading), np.sin(heading)), axis=2
        )
        return np.minimum(field.at(poses[:, :, :2]), field.at(fronts)).min(axis=1)
