"""The simulated VLP-16 and camera: point count, geometry, frames, JPEG content."""

from __future__ import annotations

import io
import math

import numpy as np
import pytest
from PIL import Image

from policy_runtime import rosmsg
from policy_runtime.sim.lidar import MOUNT_HEIGHT_M, Vlp16
from policy_runtime.sim.people import Person
from policy_runtime.sim.robot import RobotState
from policy_runtime.sim.simulation import Simulation
from policy_runtime.sim.world import Walkway

RED = (200, 30, 30)


def person_at(x: float, y: float, shirt: tuple[int, int, int] = RED) -> Person:
    return Person(position=np.array([x, y]), desired_speed=1.2, route=[], shirt=shirt)


def horizontal(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(range, bearing) of points in the sensor's horizontal plane."""
    return np.hypot(points[:, 0], points[:, 1]), np.arctan2(points[:, 1], points[:, 0])


def test_a_scan_has_28800_rays_and_drops_only_misses():
    lidar = Vlp16(Walkway())
    assert lidar.rays == 28_800
    points = lidar.scan(RobotState(), [])
    assert points.dtype == np.float32 and points.shape[1] == 4
    assert 0.8 * 28_800 < len(points) < 28_800  # upward beams pass over the walls far ahead
    every_ray_hits = Vlp16(Walkway(wall_height=100.0)).scan(RobotState(), [])
    assert len(every_ray_hits) == 28_800


def test_wall_points_lie_at_the_wall_and_ground_points_on_the_floor():
    # The left wall (y = 3) is 2 m to the robot's left when it stands at (2, 1) facing +x.
    points = Vlp16(Walkway()).scan(RobotState(x=2.0, y=1.0), [])
    ground = np.isclose(points[:, 2], -MOUNT_HEIGHT_M, atol=1e-5)
    assert ground.sum() > 8_000
    rng, bearing = horizontal(points)
    left = np.isclose(bearing, math.pi / 2, atol=1e-4) & ~ground
    assert left.sum() == 16 - np.count_nonzero(  # beams that reach the floor before the wall
        MOUNT_HEIGHT_M / np.tan(np.radians(np.linspace(15, 1, 8))) < 2.0
    )
    assert rng[left] == pytest.approx(2.0, abs=1e-5)
    # The steepest beam (-15 degrees) meets the floor at 0.35 / tan(15 deg) = 1.306 m.
    assert rng[ground].min() == pytest.approx(MOUNT_HEIGHT_M / math.tan(math.radians(15)), abs=1e-4)


def test_a_person_appears_at_its_bearing_in_the_sensor_frame():
    robot = RobotState(x=1.0, y=0.0, yaw=-0.3)
    c, s = math.cos(robot.yaw), math.sin(robot.yaw)
    local = np.array([4.0, 1.0])  # 14.04 degrees to the left of the robot's heading, 4.12 m
    world = np.array([robot.x, robot.y]) + np.array([[c, -s], [s, c]]) @ local
    lidar = Vlp16(Walkway())

    def sector(points: np.ndarray) -> np.ndarray:
        rng, bearing = horizontal(points)
        above_floor = points[:, 2] > -MOUNT_HEIGHT_M + 0.05
        return above_floor & (np.abs(np.degrees(bearing) - 14.04) < 10.0) & (rng < 10.0)

    assert not sector(lidar.scan(robot, [])).any()
    points = lidar.scan(robot, [person_at(*world)])
    near = sector(points)
    rng, bearing = horizontal(points[near])
    assert near.sum() > 50
    assert np.degrees(np.mean(bearing)) == pytest.approx(14.04, abs=0.5)
    assert rng.min() == pytest.approx(np.hypot(*local) - 0.25, abs=0.02)
    assert points[near, 2].max() <= 1.75 - MOUNT_HEIGHT_M + 1e-5


def test_scan_survives_the_pointcloud2_round_trip():
    sim = Simulation()
    sim.load("two_person", "direct", seed=1)
    points = sim.lidar_points()
    msg = rosmsg.decode_pointcloud2(rosmsg.encode_pointcloud2(points, 12.5, "velodyne"))
    assert msg.header.frame_id == "velodyne" and msg.width == len(points)
    assert [f.name for f in msg.fields] == ["x", "y", "z", "intensity"]
    decoded = np.frombuffer(msg.data, dtype="<f4").reshape(-1, 4)
    assert np.array_equal(decoded, points)


def decoded_frame(sim: Simulation) -> np.ndarray:
    image = Image.open(io.BytesIO(sim.camera_jpeg()))
    assert image.format == "JPEG" and image.mode == "RGB"
    return np.asarray(image).astype(int)


def red_columns(frame: np.ndarray) -> np.ndarray:
    red = (frame[:, :, 0] > 130) & (frame[:, :, 1] < 90) & (frame[:, :, 2] < 90)
    return np.nonzero(red)[1]


@pytest.mark.parametrize(("y", "half"), [(1.2, "left"), (-1.2, "right")])
def test_camera_shows_a_person_as_a_coloured_blob_on_its_side(y, half):
    sim = Simulation()
    sim.people = [person_at(4.0, y)]
    frame = decoded_frame(sim)
    assert frame.shape == (240, 320, 3)
    columns = red_columns(frame)
    assert columns.size > 200
    assert (columns.mean() < 160) == (half == "left")


def test_camera_shows_sky_above_and_floor_below_and_no_red_without_people():
    frame = decoded_frame(Simulation())
    assert red_columns(frame).size == 0
    sky, floor = frame[5, 160], frame[235, 160]
    assert sky[2] > sky[0] + 40  # blue sky
    assert abs(floor[0] - floor[2]) < 25 and floor[0] < 170  # grey floor
