"""A scripted, socially aware demonstrator for the simulator, with privileged knowledge of people.

Behaviour cloning needs an expert whose choices depend on what the sensors show. This one knows
every person's position and velocity (the simulator's ground truth) and drives like a polite
pedestrian: it keeps to the right of the person coming towards it and starts the side-step early,
passes with a comfortable lateral gap (more than the classical planner's bare clearance), slows
down as someone gets close, waits when someone is right in front of it, and otherwise heads for
the goal. Commands stay inside SCAND's joystick label range (v in [0, 1.6], |omega| <= 0.55), so
the inverse joystick mapping in the recorded bag is exact.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from policy_runtime.sim.people import Person
from policy_runtime.sim.robot import RobotState


@dataclass(frozen=True)
class ExpertParams:
    cruise_mps: float = 0.9
    max_turn_radps: float = 0.55
    lookahead_m: float = 2.0
    pass_gap_m: float = 1.6  # centre-to-centre lateral offset when passing a person
    react_m: float = 8.0  # people farther ahead than this are ignored
    slow_m: float = 2.5  # edge distance below which speed falls off
    wait_m: float = 0.45  # edge distance at which it waits for a person in front
    steer_gain: float = 1.6
    robot_radius: float = 0.3
    corridor_half_width: float = 3.0


class SocialExpert:
    """``command(robot, people, goal) -> (v, omega)``, called at the control rate."""

    def __init__(self, params: ExpertParams | None = None) -> None:
        self.params = params or ExpertParams()

    def command(
        self, robot: RobotState, people: Sequence[Person], goal: tuple[float, float]
    ) -> tuple[float, float]:
        p = self.params
        lane_y = goal[1]
        target_y = lane_y
        slow = 1.0
        for person in people:
            dx, dy = person.position[0] - robot.x, person.position[1] - robot.y
            edge = math.hypot(dx, dy) - person.radius - p.robot_radius
            ahead = dx > -0.3
            if not ahead or dx > p.react_m:
                continue
            weight = min(max((p.react_m - dx) / 3.0, 0.0), 1.0)
            if abs(person.position[1] - lane_y) < p.pass_gap_m + 0.2:
                target_y = self._passing_y(person, lane_y, target_y, weight)
            slow = min(slow, min(max((edge - p.wait_m) / (p.slow_m - p.wait_m), 0.25), 1.0))
            if edge < p.wait_m and abs(math.atan2(dy, dx) - robot.yaw) < math.pi / 4:
                slow = 0.0
        look_x = robot.x + p.lookahead_m
        if goal[0] - robot.x < p.lookahead_m:
            look_x, target_y = goal[0], goal[1] if target_y == lane_y else target_y
        heading = math.atan2(target_y - robot.y, look_x - robot.x)
        error = math.atan2(math.sin(heading - robot.yaw), math.cos(heading - robot.yaw))
        omega = min(max(p.steer_gain * error, -p.max_turn_radps), p.max_turn_radps)
        distance = math.hypot(goal[0] - robot.x, goal[1] - robot.y)
        v = p.cruise_mps * slow * min(max(1.0 - abs(error) / 1.2, 0.3), 1.0)
        v = min(v, 0.5 * distance + 0.15)
        return max(v, 0.0), omega

    def _passing_y(self, person: Person, lane_y: float, current: float, weight: float) -> float:
        """Keep right (pass with the person on the robot's left), unless the wall is in the way."""
        p = self.params
        room = p.corridor_half_width - p.robot_radius - 0.2
        right = person.position[1] - p.pass_gap_m
        side_y = right if right > -room else person.position[1] + p.pass_gap_m
        wanted = lane_y + weight * (float(np.clip(side_y, -room, room)) - lane_y)
        # Several people: the offset farthest from the lane wins, so every one of them is cleared.
        return wanted if abs(wanted - lane_y) > abs(current - lane_y) else current
