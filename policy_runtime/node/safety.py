"""The safety layer: the rules between any planner's command and ``cmd_vel``.

Rules, in the order they apply (the first that changes the command names it):

1. ``estop`` -- a latched e-stop gives zero;
2. ``watchdog`` -- LiDAR or odometry older than ``watchdog_s`` (or never received) gives zero:
   the runtime does not drive blind or without knowing its own motion;
3. speed limits -- ``|v|`` and ``|omega|`` are clamped (not a stop);
4. ``obstacle`` -- a point in the corridor the robot would sweep over the next
   ``stop_distance_m`` of its commanded arc stops the linear motion; rotation stays allowed, so a
   planner can turn away from what blocks it;
5. acceleration limits -- a speed-up is bounded by the acceleration limits per tick; slowing
   down is never delayed, so that every stop above is immediate.

The layer is pure (no clock, no zenoh), so that each rule is tested on its own; the control loop
supplies sensor ages and the previous command. :class:`StopMonitor` turns per-tick verdicts into
counted stops and rate-limited events.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from policy_runtime.node.config import SafetyConfig
from policy_runtime.protocol import SafetyRule

_CORRIDOR_STEP_M = 0.05


@dataclass(frozen=True)
class Verdict:
    """The command that may be sent, and which rule (if any) stopped the planner's one."""

    v: float
    omega: float
    rule: SafetyRule | None = None
    detail: str = ""


def _stale(age: float | None, limit: float) -> bool:
    return age is None or age > limit


def _limit_speed_up(target: float, previous: float, max_step: float) -> float:
    """Bound a speed-up to ``max_step``; a slow-down (or a stop) passes unchanged."""
    base = previous if target * previous > 0.0 else 0.0
    if abs(target) <= abs(base):
        return target
    return base + math.copysign(min(abs(target) - abs(base), max_step), target)


def corridor_blocked(
    obstacles: np.ndarray, v: float, omega: float, config: SafetyConfig
) -> float | None:
    """Distance (m) to the nearest obstacle point inside the swept corridor, or None if clear.

    The corridor is what the robot's front edge (``robot_front_m`` ahead of ``base_link``, as wide
    as the robot) sweeps along the arc of the command over ``stop_distance_m``: discs of radius
    ``robot_half_width_m`` centred on the front edge's midpoint, every 5 cm of arc length.
    Reversing uses the same geometry mirrored (a VLP-16 sees all around).
    """
    if v == 0.0 or obstacles.shape[0] == 0:
        return None
    points = obstacles.astype(np.float64, copy=False)
    curvature = omega / abs(v)
    if v < 0.0:
        points = points * np.array([-1.0, 1.0])
        curvature = -curvature
    half_width, front = config.robot_half_width_m, config.robot_front_m
    reach = config.stop_distance_m + front + half_width
    near = points[np.einsum("ij,ij->i", points, points) <= reach * reach]
    if near.shape[0] == 0:
        return None
    s = np.linspace(0.0, config.stop_distance_m, int(config.stop_distance_m / _CORRIDOR_STEP_M) + 2)
    heading = curvature * s
    if abs(curvature) > 1e-6:
        base_x = np.sin(heading) / curvature
        base_y = (1.0 - np.cos(heading)) / curvature
    else:
        base_x, base_y = s, np.zeros_like(s)
    centres = np.stack((base_x + front * np.cos(heading), base_y + front * np.sin(heading)), axis=1)
    gaps = np.linalg.norm(near[:, None, :] - centres[None, :, :], axis=2).min(axis=1)
    hits = near[gaps <= half_width]
    if hits.shape[0] == 0:
        return None
    return float(np.sqrt(np.einsum("ij,ij->i", hits, hits).min()))


class SafetyLayer:
    """Applies the rules of the module docstring to one command per control tick."""

    def __init__(self, config: SafetyConfig, period_s: float) -> None:
        self.config = config
        self.period_s = period_s

    def apply(
        self,
        v: float,
        omega: float,
        *,
        previous: tuple[float, float],
        lidar_age_s: float | None,
        odom_age_s: float | None,
        obstacles: np.ndarray,
        estop: bool,
    ) -> Verdict:
        cfg = self.config
        moving = v != 0.0 or omega != 0.0
        if estop:
            return Verdict(0.0, 0.0, "estop" if moving else None, "e-stop engaged")
        if _stale(lidar_age_s, cfg.watchdog_s) or _stale(odom_age_s, cfg.watchdog_s):
            detail = f"lidar age {_age(lidar_age_s)}, odometry age {_age(odom_age_s)}"
            return Verdict(0.0, 0.0, "watchdog" if moving else None, detail)
        v = min(max(v, -cfg.max_speed_mps), cfg.max_speed_mps)
        omega = min(max(omega, -cfg.max_angular_speed_radps), cfg.max_angular_speed_radps)
        rule: SafetyRule | None = None
        detail = ""
        distance = corridor_blocked(obstacles, v, omega, cfg)
        if distance is not None:
            rule, detail = "obstacle", f"obstacle {distance:.2f} m away in the path"
            v = 0.0
        v = _limit_speed_up(v, previous[0], cfg.max_accel_mps2 * self.period_s)
        omega = _limit_speed_up(omega, previous[1], cfg.max_angular_accel_radps2 * self.period_s)
        return Verdict(v, omega, rule, detail)


def _age(age: float | None) -> str:
    return "never received" if age is None else f"{age:.2f} s"


@dataclass
class StopMonitor:
    """Counts safety stops (one per episode of consecutive stopped ticks, per rule) and decides
    when a stop deserves an event, at most one per rule every ``interval_s``."""

    interval_s: float
    count: int = 0
    _active: SafetyRule | None = None
    _last_event: dict[SafetyRule, float] | None = None

    def observe(self, rule: SafetyRule | None, now: float) -> bool:
        """Record one tick's rule (None when no rule stopped it); True when to send an event."""
        started = rule != self._active
        self._active = rule
        if rule is None or not started:
            return False
        self.count += 1
        last = self._last_event or {}
        if now - last.get(rule, -math.inf) < self.interval_s:
            return False
        self._last_event = {**last, rule: now}
        return True
