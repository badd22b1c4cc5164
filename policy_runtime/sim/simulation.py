"""The simulated world stepped at a fixed dt: robot, people, scenario and sensor rendering.

This is the library entry point that needs no zenoh: tests and the training data recorder create
a :class:`Simulation`, ``load`` a scenario, and call ``step(v, omega)`` with their own commands.
Given the seeds and the command sequence, every run is identical (fixed dt, no wall clock).
"""

from __future__ import annotations

import math

import numpy as np

from policy_runtime.protocol import Approach, Scenario
from policy_runtime.sim.camera import CameraMount, PinholeCamera, encode_jpeg
from policy_runtime.sim.lidar import Vlp16
from policy_runtime.sim.metrics import TrialRecorder
from policy_runtime.sim.people import Person, SocialForceParams, step_people
from policy_runtime.sim.robot import JACKAL, RobotState, UnicycleLimits, step_unicycle
from policy_runtime.sim.scenarios import build_people, check_approach
from policy_runtime.sim.world import Walkway

DT_S = 0.02


class Simulation:
    """One robot in one walkway with the people of the loaded scenario (none before a load)."""

    def __init__(
        self,
        *,
        dt: float = DT_S,
        walkway: Walkway | None = None,
        limits: UnicycleLimits = JACKAL,
        social: SocialForceParams | None = None,
        camera: CameraMount | None = None,
        base_seed: int = 0,
    ) -> None:
        self.dt = dt
        self.walkway = walkway or Walkway()
        self.limits = limits
        self.social = social or SocialForceParams()
        self.base_seed = base_seed
        self.lidar = Vlp16(self.walkway)
        self.camera = PinholeCamera(self.walkway, camera)
        self.time = 0.0
        self.steps = 0
        self.robot = RobotState()
        self.people: list[Person] = []
        self.scenario: tuple[Scenario, Approach, int] | None = None
        self.walking = False

    def load(self, scenario: str, approach: str, seed: int = 0, *, walking: bool = True) -> None:
        """Reset the world to a scenario's start: robot at the origin, people ahead of it.

        With ``walking=False`` the people wait at their starts until :meth:`start_walking` (the
        node starts them when a trial starts, so that the approach begins with the trial).
        """
        self.scenario = (*check_approach(scenario, approach), seed)
        self.reset(walking=walking)

    def reset(self, *, walking: bool = True) -> None:
        """Back to the start of the loaded scenario (an empty walkway when none was loaded)."""
        self.robot = RobotState()
        self.people = build_people(*self.scenario, self.base_seed) if self.scenario else []
        self.walking = walking

    def start_walking(self) -> None:
        self.walking = True

    def step(self, v_cmd: float, omega_cmd: float) -> None:
        """Advance one ``dt``: people react to the robot's current state, then the robot moves."""
        if self.walking:
            step_people(
                self.people, self.robot, self.limits.radius, self.walkway, self.dt, self.social
            )
        robot = step_unicycle(self.robot, v_cmd, omega_cmd, self.dt, self.limits)
        x, y = self.walkway.clamp_inside(robot.x, robot.y, self.limits.radius)
        self.robot = RobotState(x=x, y=y, yaw=robot.yaw, v=robot.v, omega=robot.omega)
        self.steps += 1
        self.time = self.steps * self.dt

    def person_clearances(self) -> list[float]:
        """Edge-to-edge distance from the robot to each person (negative while overlapping)."""
        return [
            math.hypot(p.position[0] - self.robot.x, p.position[1] - self.robot.y)
            - p.radius
            - self.limits.radius
            for p in self.people
        ]

    def wall_clearance(self) -> float:
        return self.walkway.wall_clearance(self.robot.x, self.robot.y, self.limits.radius)

    def record(self, recorder: TrialRecorder) -> None:
        """Add the current state to a trial's samples."""
        r = self.robot
        recorder.add(
            self.time, r.x, r.y, r.yaw, r.v, self.person_clearances(), self.wall_clearance()
        )

    def lidar_points(self) -> np.ndarray:
        """``(N, 4)`` float32 x, y, z, intensity in the ``velodyne`` frame."""
        return self.lidar.scan(self.robot, self.people)

    def camera_image(self) -> np.ndarray:
        return self.camera.render(self.robot, self.people)

    def camera_jpeg(self, quality: int = 80) -> bytes:
        return encode_jpeg(self.camera_image(), quality)
