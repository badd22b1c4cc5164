"""Pedestrians that walk a route of waypoints and react to the robot with a social-force model.

Each person is pulled towards the next waypoint at their own preferred speed and pushed away from
the robot, from the other people and from the walls (Helbing & Molnár's social forces, with the
separation taken at the predicted closest approach over a short horizon, as in Zanlungo et al.,
so that people start to step aside before they are close). A person who meets someone ahead also
gets a small sideways push to one side, which breaks the head-on symmetry in which pure radial
forces make two agents stop nose to nose. Because the robot is one of the sources, whatever the
planner does changes where the people walk.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from policy_runtime.sim.robot import RobotState
from policy_runtime.sim.world import Walkway

TRACK_HANDOVER_M = 1.5
"""A robot-tracking waypoint is passed once the person is less than this far ahead of the robot."""

WAYPOINT_REACHED_M = 0.5


@dataclass(frozen=True)
class SocialForceParams:
    """Strengths (m/s^2) and ranges (m) of the forces; the defaults give natural-looking passing."""

    relaxation_s: float = 0.5
    person_strength: float = 2.1
    person_range: float = 0.3
    robot_strength: float = 3.0
    robot_range: float = 0.6
    wall_strength: float = 2.0
    wall_range: float = 0.2
    anisotropy: float = 0.35
    sidestep_gain: float = 0.6
    horizon_s: float = 1.0
    accel_max: float = 5.0
    speed_factor_max: float = 1.3


@dataclass(frozen=True)
class Waypoint:
    """A point to walk to; with ``track_robot``, the robot's position shifted sideways by ``y``."""

    x: float
    y: float
    track_robot: bool = False


@dataclass(eq=False)
class Person:
    """A walking cylinder. ``route`` is consumed from the front; an empty route means standing.

    Compared by identity: a person is an agent, and its numpy state has no single truth value.
    """

    position: np.ndarray
    desired_speed: float
    route: list[Waypoint]
    shirt: tuple[int, int, int]
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(2))
    radius: float = 0.25
    height: float = 1.75
    keep_side: float = -1.0
    """Side to step to when someone is exactly ahead: -1 right, +1 left of the walking direction."""


def _target(person: Person, robot: RobotState) -> np.ndarray | None:
    """The point the person walks to now, after dropping the waypoints already passed."""
    while person.route:
        waypoint = person.route[0]
        if waypoint.track_robot:
            if person.position[0] - robot.x >= TRACK_HANDOVER_M:
                return np.array([robot.x, robot.y + waypoint.y])
        else:
            target = np.array([waypoint.x, waypoint.y])
            passed = person.position[0] < waypoint.x
            if np.linalg.norm(target - person.position) >= WAYPOINT_REACHED_M and not passed:
                return target
        person.route.pop(0)
    return None


def _repulsion(
    position: np.ndarray,
    velocity: np.ndarray,
    heading: np.ndarray,
    other_position: np.ndarray,
    other_velocity: np.ndarray,
    radii: float,
    strength: float,
    reach: float,
    keep_side: float,
    params: SocialForceParams,
) -> np.ndarray:
    """Push away from one other agent, at their predicted closest approach within the horizon."""
    rel = position - other_position
    rel_v = velocity - other_velocity
    speed2 = float(rel_v @ rel_v)
    t = 0.0 if speed2 < 1e-9 else min(max(-float(rel @ rel_v) / speed2, 0.0), params.horizon_s)
    sep = rel + rel_v * t
    dist = max(float(np.hypot(sep[0], sep[1])), 1e-6)
    normal = sep / dist
    cos_ahead = -float(normal @ heading)
    weight = params.anisotropy + (1.0 - params.anisotropy) * (1.0 + cos_ahead) / 2.0
    magnitude = strength * math.exp((radii - dist) / reach) * weight
    force = magnitude * normal
    if cos_ahead > 0.0:
        left = np.array([-heading[1], heading[0]])
        lateral = float((other_position - position) @ left)
        side = -math.copysign(1.0, lateral) if abs(lateral) > 0.05 else keep_side
        force = force + params.sidestep_gain * magnitude * cos_ahead * side * left
    return force


def _wall_force(person: Person, walkway: Walkway, params: SocialForceParams) -> np.ndarray:
    x, y = person.position
    gaps = (
        (x - walkway.x_min, (1.0, 0.0)),
        (walkway.x_max - x, (-1.0, 0.0)),
        (y + walkway.half_width, (0.0, 1.0)),
        (walkway.half_width - y, (0.0, -1.0)),
    )
    force = np.zeros(2)
    for gap, normal in gaps:
        force += (
            params.wall_strength
            * math.exp((person.radius - gap) / params.wall_range)
            * np.array(normal)
        )
    return force


def step_people(
    people: Sequence[Person],
    robot: RobotState,
    robot_radius: float,
    walkway: Walkway,
    dt: float,
    params: SocialForceParams,
) -> None:
    """Advance every person by ``dt`` in place; forces use everyone's state at the step's start."""
    robot_agent = _Agent(
        np.array([robot.x, robot.y]),
        robot.v * np.array([math.cos(robot.yaw), math.sin(robot.yaw)]),
        robot_radius,
    )
    accelerations = [
        _acceleration(person, people, robot, robot_agent, walkway, params) for person in people
    ]
    for person, acceleration in zip(people, accelerations, strict=True):
        velocity = person.velocity + acceleration * dt
        speed = float(np.hypot(*velocity))
        cap = params.speed_factor_max * person.desired_speed
        if speed > cap:
            velocity *= cap / speed
        person.velocity = velocity
        x, y = person.position + velocity * dt
        person.position = np.array(walkway.clamp_inside(x, y, person.radius))


@dataclass(frozen=True)
class _Agent:
    """The robot as a source of repulsion: where it is, how it moves, how wide it is."""

    position: np.ndarray
    velocity: np.ndarray
    radius: float


def _heading(person: Person, robot: RobotState) -> tuple[np.ndarray, np.ndarray]:
    """The person's walking direction and desired velocity towards their next target (standing
    still, facing the way they last walked, once the route is done)."""
    target = _target(person, robot)
    to_target = None if target is None else target - person.position
    distance = 0.0 if to_target is None else float(np.hypot(*to_target))
    if to_target is not None and distance > 1e-6:
        heading = to_target / distance
        return heading, person.desired_speed * heading
    speed = float(np.hypot(*person.velocity))
    heading = person.velocity / speed if speed > 1e-6 else np.array([-1.0, 0.0])
    return heading, np.zeros(2)


def _acceleration(
    person: Person,
    people: Sequence[Person],
    robot: RobotState,
    robot_agent: _Agent,
    walkway: Walkway,
    params: SocialForceParams,
) -> np.ndarray:
    """The social force on ``person`` (capped at ``accel_max``): the pull to the target, the
    pushes from the robot, the other people and the walls."""
    heading, desired = _heading(person, robot)
    force = (desired - person.velocity) / params.relaxation_s
    sources = [(robot_agent, params.robot_strength, params.robot_range)]
    sources += [
        (
            _Agent(other.position, other.velocity, other.radius),
            params.person_strength,
            params.person_range,
        )
        for other in people
        if other is not person
    ]
    for source, strength, reach in sources:
        force += _repulsion(
            person.position,
            person.velocity,
            heading,
            source.position,
            source.velocity,
            person.radius + source.radius,
            strength,
            reach,
            person.keep_side,
            params,
        )
    force += _wall_force(person, walkway, params)
    norm = float(np.hypot(*force))
    if norm > params.accel_max:
        force *= params.accel_max / norm
    return force
