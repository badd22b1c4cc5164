"""Ground-truth metrics of one trial, from the simulator's sampled trajectory.

Pure functions of arrays (no simulator, no zenoh), so they can be checked against trajectories
worked out by hand. Definitions, as reported on ``sim/metrics``:

- distances to people are clearances, edge to edge: centre distance minus the robot's and the
  person's radii (0 at contact); ``min_person_distance_m`` is the smallest, floored at 0;
- each sample holds until the next one: the interval ``[t_k, t_k+1)`` counts towards the intimate
  zone when the nearest clearance at ``t_k`` is below 0.45 m, towards the personal zone when it is
  in [0.45, 1.2) m;
- a collision is the onset of a contact (clearance <= 0) with one person or with a wall; staying in
  contact is one collision, touching twice is two;
- the goal is reached at the first sample within 0.3 m (centre) of it; time to goal is counted from
  the first sample;
- path irregularity: the total absolute heading change along the trial minus the unavoidable one
  (turning from the start heading to the straight line towards the goal), floored at 0;
- mean absolute jerk of the forward velocity, from the velocity resampled every 0.1 s (the command
  period): differences at the 50 Hz physics rate would measure the acceleration limiter's steps,
  not the motion.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from policy_runtime.protocol import TrialMetrics

INTIMATE_M = 0.45
PERSONAL_M = 1.2
GOAL_TOLERANCE_M = 0.3
JERK_PERIOD_S = 0.1
CONTACT_M = 1e-6
"""Clearance at or below which two bodies touch (the walls clamp the robot to exactly 0)."""


def _wrap(angle: np.ndarray | float) -> np.ndarray:
    return (np.asarray(angle) + np.pi) % (2.0 * np.pi) - np.pi


def contact_onsets(clearance: np.ndarray) -> int:
    """How often a clearance series goes from apart to touching (starting in contact counts)."""
    touching = np.asarray(clearance) <= CONTACT_M
    if touching.size == 0:
        return 0
    return int(touching[0]) + int(np.count_nonzero(touching[1:] & ~touching[:-1]))


def mean_abs_jerk(t: np.ndarray, v: np.ndarray, period: float = JERK_PERIOD_S) -> float:
    """Mean |d^2 v / dt^2| of ``v`` linearly resampled every ``period`` s; 0 below three points."""
    if t.size < 2:
        return 0.0
    grid = np.arange(t[0], t[-1] + 1e-9, period)
    if grid.size < 3:
        return 0.0
    resampled = np.interp(grid, t, v)
    return float(np.mean(np.abs(np.diff(resampled, 2))) / period**2)


def path_irregularity(xy: np.ndarray, yaw: np.ndarray, goal: tuple[float, float]) -> float:
    """Total absolute heading change minus the turn towards the goal that any path needs."""
    if yaw.size < 2:
        return 0.0
    turned = float(np.sum(np.abs(_wrap(np.diff(yaw)))))
    towards = np.arctan2(goal[1] - xy[0, 1], goal[0] - xy[0, 0])
    needed = float(np.abs(_wrap(towards - yaw[0])))
    return max(turned - needed, 0.0)


def measure(
    trial_id: str,
    t: np.ndarray,
    xy: np.ndarray,
    yaw: np.ndarray,
    v: np.ndarray,
    person_clearance: np.ndarray,
    wall_clearance: np.ndarray,
    goal: tuple[float, float],
    *,
    scenario: str | None = None,
    approach: str | None = None,
) -> TrialMetrics:
    """The metrics of one trial from its ``T`` samples.

    ``t`` (T,) s, ``xy`` (T, 2) m, ``yaw`` (T,) rad, ``v`` (T,) m/s forward velocity,
    ``person_clearance`` (T, P) m (P may be 0), ``wall_clearance`` (T,) m.
    """
    t = np.asarray(t, dtype=np.float64)
    if t.size == 0:
        raise ValueError("t: a trial needs at least one sample")
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    people = np.asarray(person_clearance, dtype=np.float64).reshape(t.size, -1)
    durations = np.diff(t, append=t[-1])
    if people.shape[1]:
        nearest = people.min(axis=1)
        min_distance: float | None = max(float(nearest.min()), 0.0)
        intimate = float(durations[nearest < INTIMATE_M].sum())
        personal = float(durations[(nearest >= INTIMATE_M) & (nearest < PERSONAL_M)].sum())
    else:
        min_distance, intimate, personal = None, 0.0, 0.0
    collisions = sum(contact_onsets(people[:, k]) for k in range(people.shape[1]))
    collisions += contact_onsets(np.asarray(wall_clearance, dtype=np.float64))
    at_goal = np.nonzero(np.hypot(xy[:, 0] - goal[0], xy[:, 1] - goal[1]) <= GOAL_TOLERANCE_M)[0]
    time_to_goal = float(t[at_goal[0]] - t[0]) if at_goal.size else None
    return TrialMetrics(
        trial_id=trial_id,
        scenario=scenario,
        approach=approach,
        min_person_distance_m=min_distance,
        time_intimate_s=intimate,
        time_personal_s=personal,
        collisions=collisions,
        time_to_goal_s=time_to_goal,
        path_length_m=float(np.sum(np.hypot(*np.diff(xy, axis=0).T))),
        path_irregularity_rad=path_irregularity(xy, np.asarray(yaw, dtype=np.float64), goal),
        mean_abs_jerk=mean_abs_jerk(t, np.asarray(v, dtype=np.float64)),
        goal_reached=bool(at_goal.size),
    )


class TrialRecorder:
    """Collects one sample per physics step of a running trial and measures it at the end.

    Every sample must list the same people: a world reset during a trial needs a new recorder.
    """

    def __init__(
        self,
        trial_id: str,
        goal: tuple[float, float],
        scenario: str | None = None,
        approach: str | None = None,
    ) -> None:
        self.trial_id = trial_id
        self.goal = goal
        self.scenario = scenario
        self.approach = approach
        self._rows: list[tuple[float, ...]] = []
        self._people: list[Sequence[float]] = []

    def add(
        self,
        t: float,
        x: float,
        y: float,
        yaw: float,
        v: float,
        person_clearance: Sequence[float],
        wall_clearance: float,
    ) -> None:
        self._rows.append((t, x, y, yaw, v, wall_clearance))
        self._people.append(tuple(person_clearance))

    def __len__(self) -> int:
        return len(self._rows)

    def finish(self) -> TrialMetrics:
        rows = np.asarray(self._rows, dtype=np.float64).reshape(-1, 6)
        people = np.asarray(self._people, dtype=np.float64)
        return measure(
            self.trial_id,
            rows[:, 0],
            rows[:, 1:3],
            rows[:, 3],
            rows[:, 4],
            people,
            rows[:, 5],
            self.goal,
            scenario=self.scenario,
            approach=self.approach,
        )
