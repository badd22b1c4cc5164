"""Scenarios and the social-force people: starts, routes, seeds, and reacting to the robot."""

from __future__ import annotations

import numpy as np
import pytest

from policy_runtime.sim.people import Person, Waypoint
from policy_runtime.sim.scenarios import build_people, check_approach
from policy_runtime.sim.simulation import Simulation

APPROACHES = [
    ("one_person", "frontal"),
    ("two_person", "direct"),
    ("two_person", "diverge"),
    ("two_person", "one_side"),
]


def run(sim: Simulation, seconds: float, v: float = 0.0) -> list[np.ndarray]:
    """Step with a constant command; returns each person's track as ``(T, 2)``."""
    tracks: list[list[np.ndarray]] = [[] for _ in sim.people]
    for _ in range(round(seconds / sim.dt)):
        sim.step(v, 0.0)
        for track, person in zip(tracks, sim.people, strict=True):
            track.append(person.position.copy())
    return [np.array(track) for track in tracks]


@pytest.mark.parametrize(("scenario", "approach"), APPROACHES)
def test_people_start_ahead_and_walk_towards_the_robot(scenario, approach):
    sim = Simulation()
    sim.load(scenario, approach, seed=2)
    assert sim.robot.x == 0.0 and sim.robot.y == 0.0 and sim.robot.yaw == 0.0
    assert len(sim.people) == (1 if scenario == "one_person" else 2)
    for person in sim.people:
        assert 7.7 <= person.position[0] <= 10.3 and abs(person.position[1]) < 1.0
        assert 1.0 <= person.desired_speed <= 1.5
    starts = [p.position[0] for p in sim.people]
    run(sim, 3.0)
    for start, person in zip(starts, sim.people, strict=True):
        assert start - person.position[0] > 2.0
        assert 0.8 < np.hypot(*person.velocity) < 1.6


def test_seeds_are_reproducible_and_vary_the_people():
    def layout(seed: int, base_seed: int = 0) -> list[tuple[object, ...]]:
        return [
            (*p.position, p.desired_speed, *p.shirt, *p.route)
            for p in build_people("two_person", "diverge", seed, base_seed)
        ]

    assert layout(3) == layout(3)
    assert layout(3) != layout(4)
    assert layout(3, base_seed=1) != layout(3)


def side_at_crossing(track: np.ndarray) -> float:
    """The person's y where they pass the robot's start (x = 0)."""
    return float(track[np.argmin(np.abs(track[:, 0])), 1])


def test_the_three_two_person_approaches_differ():
    crossings = {}
    for approach in ("direct", "diverge", "one_side"):
        sim = Simulation()
        sim.load("two_person", approach, seed=7)
        crossings[approach] = [side_at_crossing(t) for t in run(sim, 12.0)]
    direct, diverge, one_side = crossings["direct"], crossings["diverge"], crossings["one_side"]
    assert np.sign(direct[0]) != np.sign(direct[1])  # one passes on each side, close by
    assert max(abs(y) for y in direct) < 1.5
    assert np.sign(diverge[0]) != np.sign(diverge[1]) and min(abs(y) for y in diverge) > 1.5
    assert np.sign(one_side[0]) == np.sign(one_side[1])  # both pass on the same side


def test_the_study_approaches_belong_to_their_scenarios():
    with pytest.raises(ValueError, match="approach: one_person allows only frontal"):
        check_approach("one_person", "direct")
    with pytest.raises(ValueError, match="approach: two_person"):
        check_approach("two_person", "frontal")
    with pytest.raises(ValueError, match="scenario"):
        Simulation().load("crowd", "direct")


def test_a_person_steps_aside_for_a_robot_standing_in_the_way():
    sim = Simulation()
    sim.people = [Person(np.array([8.0, 0.0]), 1.4, [Waypoint(-4.0, 0.0)], shirt=(200, 30, 30))]
    sim.walking = True
    clearances = []
    for _ in range(600):
        sim.step(0.0, 0.0)
        clearances.append(sim.person_clearances()[0])
    assert min(clearances) > 0.4
    assert sim.people[0].position[0] < -3.0  # walked past, did not stop in front of the robot


def test_people_keep_apart_from_each_other():
    sim = Simulation()
    sim.load("two_person", "direct", seed=1)
    tracks = run(sim, 10.0)
    gaps = np.hypot(*(tracks[0] - tracks[1]).T) - 0.5
    assert gaps.min() > 0.1


def test_what_the_robot_does_changes_what_the_people_do():
    idle, driving = Simulation(), Simulation()
    for sim in (idle, driving):
        sim.load("one_person", "frontal", seed=4)
    idle_track = run(idle, 6.0, v=0.0)[0]
    driving_track = run(driving, 6.0, v=1.0)[0]
    assert np.abs(idle_track - driving_track).max() > 0.2


def test_people_wait_until_told_to_walk():
    sim = Simulation()
    sim.load("one_person", "frontal", seed=0, walking=False)
    start = sim.people[0].position.copy()
    run(sim, 1.0)
    assert np.array_equal(sim.people[0].position, start)
    sim.start_walking()
    run(sim, 1.0)
    assert sim.people[0].position[0] < start[0] - 0.5
