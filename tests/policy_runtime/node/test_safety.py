"""The safety layer's rules, one at a time, without zenoh: they must hold for every planner."""

from __future__ import annotations

import math

import numpy as np
import pytest

from policy_runtime.node.config import SafetyConfig
from policy_runtime.node.safety import SafetyLayer, StopMonitor, corridor_blocked

CONFIG = SafetyConfig()
CLEAR = np.empty((0, 2), dtype=np.float32)
FRESH = {"lidar_age_s": 0.05, "odom_age_s": 0.02}


def apply(v: float, omega: float, previous=(0.0, 0.0), obstacles=CLEAR, estop=False, **ages):
    layer = SafetyLayer(CONFIG, period_s=0.1)
    return layer.apply(
        v, omega, previous=previous, obstacles=obstacles, estop=estop, **{**FRESH, **ages}
    )


def test_free_command_within_limits_passes_unchanged() -> None:
    verdict = apply(0.5, 0.3, previous=(0.5, 0.3))
    assert (verdict.v, verdict.omega, verdict.rule) == (0.5, 0.3, None)


def test_speed_is_clamped_and_speed_ups_are_rate_limited() -> None:
    ramp = apply(3.0, -5.0, previous=(0.0, 0.0))
    assert ramp.v == pytest.approx(CONFIG.max_accel_mps2 * 0.1)
    assert ramp.omega == pytest.approx(-CONFIG.max_angular_accel_radps2 * 0.1)
    top = apply(3.0, -5.0, previous=(1.0, -1.5))
    assert (top.v, top.omega) == (CONFIG.max_speed_mps, -CONFIG.max_angular_speed_radps)
    assert top.rule is None


def test_slowing_down_and_reversing_direction() -> None:
    assert apply(0.0, 0.0, previous=(1.0, 1.5)).v == 0.0  # braking is never delayed
    reverse = apply(-1.0, 0.0, previous=(0.8, 0.0))
    assert reverse.v == pytest.approx(-0.1)  # through zero, then speeding up from it


def test_estop_gives_zero_and_names_the_rule_only_when_it_stopped_something() -> None:
    assert apply(0.5, 0.2, estop=True).rule == "estop"
    stopped = apply(0.5, 0.2, estop=True)
    assert (stopped.v, stopped.omega) == (0.0, 0.0)
    assert apply(0.0, 0.0, estop=True).rule is None


@pytest.mark.parametrize(
    "ages",
    [
        {"lidar_age_s": 0.31},
        {"odom_age_s": 0.5},
        {"lidar_age_s": None},
        {"odom_age_s": None},
    ],
)
def test_watchdog_stops_on_stale_or_missing_lidar_or_odometry(ages: dict) -> None:
    verdict = apply(0.5, 0.5, previous=(0.5, 0.5), **ages)
    assert (verdict.v, verdict.omega, verdict.rule) == (0.0, 0.0, "watchdog")


def wall_ahead(distance: float, half_width: float = 1.0) -> np.ndarray:
    ys = np.arange(-half_width, half_width, 0.05)
    return np.stack((np.full_like(ys, distance), ys), axis=1).astype(np.float32)


def test_obstacle_in_the_path_stops_forward_motion_but_not_rotation() -> None:
    near = wall_ahead(CONFIG.robot_front_m + 0.4)
    verdict = apply(0.5, 0.8, previous=(0.5, 0.8), obstacles=near)
    assert verdict.v == 0.0 and verdict.omega == pytest.approx(0.8)
    assert verdict.rule == "obstacle" and "0.65 m" in verdict.detail
    spin = apply(0.0, 1.0, previous=(0.0, 1.0), obstacles=near)
    assert (spin.v, spin.omega, spin.rule) == (0.0, 1.0, None)
    far = wall_ahead(
        CONFIG.robot_front_m + CONFIG.stop_distance_m + CONFIG.robot_half_width_m + 0.1
    )
    assert apply(0.5, 0.0, previous=(0.5, 0.0), obstacles=far).rule is None


def test_corridor_follows_the_arc_and_the_direction_of_motion() -> None:
    beside = np.array([[0.2, 0.7]], dtype=np.float32)  # left of the robot, not ahead
    assert corridor_blocked(beside, 0.5, 0.0, CONFIG) is None
    assert corridor_blocked(beside, 0.5, 2.0, CONFIG) is not None  # a hard left turn sweeps it
    behind = np.array([[-0.6, 0.0]], dtype=np.float32)
    assert corridor_blocked(behind, 0.5, 0.0, CONFIG) is None
    assert corridor_blocked(behind, -0.5, 0.0, CONFIG) == pytest.approx(0.6)
    person_side = np.array([[0.6, 0.45]], dtype=np.float32)  # just outside the straight corridor
    assert corridor_blocked(person_side, 0.5, 0.0, CONFIG) is None
    assert corridor_blocked(person_side, 0.5, 1.0, CONFIG) == pytest.approx(math.hypot(0.6, 0.45))


def test_stop_monitor_counts_episodes_and_rate_limits_events() -> None:
    monitor = StopMonitor(interval_s=1.0)
    assert monitor.observe("obstacle", 0.0) is True
    assert monitor.observe("obstacle", 0.1) is False  # the same stop, still going on
    assert monitor.observe(None, 0.2) is False
    assert monitor.observe("obstacle", 0.3) is False  # a new stop, but too soon for an event
    assert monitor.observe("watchdog", 0.4) is True  # another rule has its own limit
    assert monitor.observe(None, 0.5) is False
    assert monitor.observe("obstacle", 1.5) is True
    assert monitor.count == 4
