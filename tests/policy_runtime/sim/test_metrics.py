"""Trial metrics on trajectories whose values are worked out by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from policy_runtime.sim.metrics import (
    TrialRecorder,
    contact_onsets,
    mean_abs_jerk,
    measure,
    path_irregularity,
)


def straight(t: np.ndarray, speed: float = 1.0) -> dict[str, np.ndarray]:
    """A robot driving along +x at constant speed, far from walls, with no people."""
    return {
        "t": t,
        "xy": np.stack([speed * t, np.zeros_like(t)], axis=1),
        "yaw": np.zeros_like(t),
        "v": np.full_like(t, speed),
        "person_clearance": np.zeros((t.size, 0)),
        "wall_clearance": np.full_like(t, 2.0),
    }


def test_straight_run_to_the_goal():
    metrics = measure("t1", **straight(np.arange(9) * 0.5), goal=(3.0, 0.0), scenario="x")
    assert metrics.trial_id == "t1" and metrics.scenario == "x"
    assert metrics.goal_reached and metrics.time_to_goal_s == pytest.approx(3.0)
    assert metrics.path_length_m == pytest.approx(4.0)
    assert metrics.path_irregularity_rad == pytest.approx(0.0)
    assert metrics.mean_abs_jerk == pytest.approx(0.0)
    assert metrics.collisions == 0
    assert metrics.min_person_distance_m is None
    assert metrics.time_intimate_s == 0.0 and metrics.time_personal_s == 0.0


def test_goal_tolerance_is_0_3_m():
    run = straight(np.arange(6) * 0.5)  # x reaches 2.5
    assert measure("t", **run, goal=(2.79, 0.0)).goal_reached
    missed = measure("t", **run, goal=(2.81, 0.0))
    assert not missed.goal_reached and missed.time_to_goal_s is None


def test_zones_hold_each_sample_until_the_next():
    run = straight(np.arange(6, dtype=float))
    run["person_clearance"] = np.array(
        [[2.0, 5.0], [1.0, 5.0], [0.4, 5.0], [5.0, 0.3], [1.0, 5.0], [0.1, 5.0]]
    )
    metrics = measure("t", **run, goal=(50.0, 0.0))
    # intervals from t=2 and t=3 are intimate; from t=1 and t=4 personal; the last has no length.
    assert metrics.time_intimate_s == pytest.approx(2.0)
    assert metrics.time_personal_s == pytest.approx(2.0)
    assert metrics.min_person_distance_m == pytest.approx(0.1)


def test_collisions_are_contact_onsets_with_people_and_walls():
    assert contact_onsets(np.array([1.0, 0.0, -0.1, 0.5, 0.0, 1.0])) == 2
    assert contact_onsets(np.array([-0.2, -0.1, 0.3])) == 1
    assert contact_onsets(np.array([0.5, 0.2])) == 0
    run = straight(np.arange(6, dtype=float))
    run["person_clearance"] = np.array([[1.0], [0.0], [-0.1], [0.5], [0.0], [1.0]])
    run["wall_clearance"] = np.array([0.5, 0.5, 0.0, 0.0, 0.5, 0.5])
    metrics = measure("t", **run, goal=(50.0, 0.0))
    assert metrics.collisions == 3
    assert metrics.min_person_distance_m == 0.0  # overlap reports as contact, not negative


def test_irregularity_counts_only_avoidable_turning():
    xy = np.zeros((5, 2))
    weave = np.array([0.0, 0.5, 0.0, -0.5, 0.0])
    assert path_irregularity(xy, weave, goal=(10.0, 0.0)) == pytest.approx(2.0)
    turn_to_goal = np.linspace(0.0, math.pi / 2, 5)
    assert path_irregularity(xy, turn_to_goal, goal=(0.0, 10.0)) == pytest.approx(0.0)
    across_pi = np.array([3.1, -3.1])  # 0.083 rad through +-pi, not 6.2 rad
    ahead = (10.0 * math.cos(3.1), 10.0 * math.sin(3.1))
    assert path_irregularity(xy[:2], across_pi, goal=ahead) == pytest.approx(
        2 * math.pi - 6.2, abs=1e-9
    )


def test_jerk_of_a_quadratic_velocity_profile():
    # v = t^2 / 2  =>  jerk = d^2 v / dt^2 = 1 everywhere, at any sampling that hits the grid.
    for dt in (0.1, 0.02):
        t = np.arange(0.0, 2.0 + 1e-9, dt)
        assert mean_abs_jerk(t, 0.5 * t**2) == pytest.approx(1.0, rel=1e-6)
    t = np.arange(0.0, 2.0, 0.02)
    assert mean_abs_jerk(t, 3.0 * t) == pytest.approx(0.0, abs=1e-9)
    assert mean_abs_jerk(np.array([0.0, 0.1]), np.array([0.0, 1.0])) == 0.0


def test_recorder_measures_what_it_collected():
    recorder = TrialRecorder("t9", goal=(1.0, 0.0), scenario="one_person", approach="frontal")
    for k, clearance in enumerate([2.0, 1.0, 0.4, 1.0, 2.0]):
        recorder.add(10.0 + 0.5 * k, 0.5 * k, 0.0, 0.0, 1.0, [clearance], 1.0)
    metrics = recorder.finish()
    assert len(recorder) == 5
    assert metrics.approach == "frontal" and metrics.time_to_goal_s == pytest.approx(1.0)
    assert metrics.min_person_distance_m == pytest.approx(0.4)
    assert metrics.time_intimate_s == pytest.approx(0.5)
    assert metrics.time_personal_s == pytest.approx(1.0)
    assert metrics.path_length_m == pytest.approx(2.0)


def test_a_trial_without_samples_is_refused():
    with pytest.raises(ValueError, match="t: a trial needs at least one sample"):
        measure("t", **straight(np.zeros(0)), goal=(1.0, 0.0))
