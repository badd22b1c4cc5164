"""The simulated base: velocity and acceleration limits, unicycle kinematics, walls, determinism."""

from __future__ import annotations

import math

import numpy as np
import pytest

from policy_runtime.sim.robot import JACKAL, RobotState, step_unicycle
from policy_runtime.sim.simulation import Simulation
from policy_runtime.sim.world import Walkway


def drive(state: RobotState, v: float, omega: float, seconds: float, dt: float = 0.02):
    for _ in range(round(seconds / dt)):
        state = step_unicycle(state, v, omega, dt)
    return state


@pytest.mark.parametrize(
    ("v_cmd", "omega_cmd", "v", "omega"),
    [(5.0, 10.0, 1.5, 2.0), (-5.0, -10.0, -0.5, -2.0), (0.7, -1.2, 0.7, -1.2)],
)
def test_velocity_is_clamped_to_the_limits(v_cmd, omega_cmd, v, omega):
    state = drive(RobotState(), v_cmd, omega_cmd, 3.0)
    assert state.v == pytest.approx(v)
    assert state.omega == pytest.approx(omega)


def test_acceleration_ramps_at_the_limit():
    state = step_unicycle(RobotState(), 1.5, 2.0, 0.02)
    assert state.v == pytest.approx(JACKAL.accel_max * 0.02)
    assert state.omega == pytest.approx(JACKAL.alpha_max * 0.02)
    state = drive(RobotState(), 1.5, 0.0, 0.5)
    assert state.v == pytest.approx(1.0)
    braking = step_unicycle(RobotState(v=1.5), 0.0, 0.0, 0.02)
    assert braking.v == pytest.approx(1.5 - JACKAL.accel_max * 0.02)


def test_straight_line_at_constant_speed():
    state = drive(RobotState(yaw=math.pi / 4, v=1.0), 1.0, 0.0, 2.0)
    assert (state.x, state.y) == pytest.approx((math.sqrt(2.0), math.sqrt(2.0)))
    assert state.yaw == pytest.approx(math.pi / 4)


def test_constant_turn_follows_the_exact_arc():
    # v = 1 m/s, omega = 1 rad/s: a circle of radius 1 around (0, 1); half of it takes pi seconds.
    dt = math.pi / 100
    state = RobotState(v=1.0, omega=1.0)
    for _ in range(100):
        state = step_unicycle(state, 1.0, 1.0, dt)
    assert (state.x, state.y) == pytest.approx((0.0, 2.0), abs=1e-9)
    assert abs(state.yaw) == pytest.approx(math.pi)


def test_walls_stop_the_robot_at_its_radius():
    sim = Simulation()
    sim.robot = RobotState(yaw=math.pi / 2)
    for _ in range(250):
        sim.step(1.5, 0.0)
    assert sim.robot.y == pytest.approx(sim.walkway.half_width - JACKAL.radius)
    assert sim.wall_clearance() == pytest.approx(0.0, abs=1e-9)


def test_wall_distance_of_rays_from_inside():
    walkway = Walkway(x_min=-5.0, x_max=25.0, half_width=3.0)
    directions = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [1.0, 1.0], [0.0, -2.0]])
    s = walkway.wall_distance(np.array([1.0, 1.0]), directions)
    assert s == pytest.approx([24.0, 2.0, 6.0, 2.0, 2.0])


def test_stepping_is_deterministic_given_seed_and_commands():
    def run() -> tuple[float, ...]:
        sim = Simulation()
        sim.load("two_person", "direct", seed=5)
        for k in range(300):
            sim.step(0.8, 0.5 * math.sin(k / 20.0))
        return (sim.robot.x, sim.robot.y, *sim.people[0].position, *sim.people[1].position)

    assert run() == run()
