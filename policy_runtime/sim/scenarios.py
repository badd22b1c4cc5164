"""The human study's approaches as starting positions and routes for the simulated people.

As in the paper (after Pirk et al.'s protocol): one person takes a natural path towards the robot
(``frontal``); two people walk directly at it (``direct``), walk forward then diverge sideways
(``diverge``), or walk towards one side of it (``one_side``). People start 8-10 m ahead of the
robot, which stands at the origin facing +x, and walk at 1.0-1.5 m/s; a seed draws the exact
starts, speeds, offsets and shirt colours, so every repetition differs a little but reproducibly.
"""

from __future__ import annotations

import numpy as np

from policy_runtime.protocol import SCENARIO_APPROACHES, SCENARIOS, Approach, Scenario
from policy_runtime.sim.people import Person, Waypoint

START_AHEAD_M = (8.0, 10.0)
SPEED_M_S = (1.0, 1.5)
EXIT_X_M = -4.0
"""People leave towards the back of the walkway, behind the robot's start."""

SHIRTS = (
    (200, 30, 30),
    (30, 60, 200),
    (30, 160, 60),
    (230, 130, 20),
    (140, 40, 170),
    (220, 200, 30),
)


def check_approach(scenario: str, approach: str) -> tuple[Scenario, Approach]:
    """The pair in the study's vocabulary, or ValueError naming the field at fault when the study
    has no such scenario or the scenario no such approach."""
    known = next((name for name in SCENARIOS if name == scenario), None)
    if known is None:
        raise ValueError(f"scenario: must be one of {', '.join(SCENARIOS)}, got {scenario!r}")
    allowed = SCENARIO_APPROACHES[known]
    fitting = next((name for name in allowed if name == approach), None)
    if fitting is None:
        raise ValueError(f"approach: {scenario} allows only {', '.join(allowed)}, got {approach!r}")
    return known, fitting


def _rng(seed: int, base_seed: int) -> np.random.Generator:
    mask = (1 << 64) - 1
    return np.random.default_rng(np.random.SeedSequence([base_seed & mask, seed & mask]))


def _person(
    rng: np.random.Generator, x: float, y: float, route: list[Waypoint], shirt: tuple[int, int, int]
) -> Person:
    return Person(
        position=np.array([x, y]),
        desired_speed=float(rng.uniform(*SPEED_M_S)),
        route=route,
        shirt=shirt,
    )


def build_people(scenario: str, approach: str, seed: int, base_seed: int = 0) -> list[Person]:
    """The people of one scenario at their starting positions, standing still."""
    check_approach(scenario, approach)
    rng = _rng(seed, base_seed)
    shirts = [SHIRTS[i] for i in rng.choice(len(SHIRTS), size=2, replace=False)]
    if approach == "frontal":
        y0 = float(rng.uniform(-0.4, 0.4))
        exit_y = 0.5 * y0 + float(rng.uniform(-0.3, 0.3))
        x0 = float(rng.uniform(*START_AHEAD_M))
        return [_person(rng, x0, y0, [Waypoint(EXIT_X_M, exit_y)], shirts[0])]
    x0 = float(rng.uniform(*START_AHEAD_M))
    side = float(rng.choice((-1.0, 1.0)))
    people = []
    for k, sign in enumerate((1.0, -1.0)):
        x = x0 + float(rng.uniform(-0.3, 0.3))
        y = sign * float(rng.uniform(0.4, 0.6))
        if approach == "direct":
            route = [Waypoint(0.0, sign * 0.35, track_robot=True), Waypoint(EXIT_X_M, sign * 0.6)]
        elif approach == "diverge":
            turn_x = float(rng.uniform(3.0, 4.5))
            out_y = sign * float(rng.uniform(1.8, 2.3))
            route = [Waypoint(turn_x, sign * 0.5), Waypoint(0.0, out_y), Waypoint(EXIT_X_M, out_y)]
        else:  # one_side: both pass the robot on the same side, the second one further out
            beside_y = side * (float(rng.uniform(0.9, 1.1)) + 0.6 * k)
            route = [Waypoint(0.0, beside_y), Waypoint(EXIT_X_M, beside_y)]
        people.append(_person(rng, x, y, route, shirts[k]))
    return people
