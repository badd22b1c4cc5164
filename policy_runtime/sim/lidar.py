"""A Velodyne VLP-16 cast against the walkway's walls, its floor and the people.

16 beams from -15 to +15 degrees in 2-degree steps, 1800 azimuth steps (0.2 degrees, 10 Hz):
28,800 rays a scan, returned as ``(N, 4)`` float32 x, y, z, intensity in the sensor frame, which
sits ``MOUNT_HEIGHT_M`` above base_link (the runtime assumes this mount). Rays that hit nothing
(upwards beams passing over the walls) are dropped, as the real driver drops missing returns.

Every obstacle is vertical (walls, cylinders) or horizontal (floor), so a ray's horizontal range to
it depends only on the azimuth: the walls and people are intersected once per azimuth (1800 2D
rays) and the 16 elevations only decide whether the hit lies within the obstacle's height.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from policy_runtime.sim.people import Person
from policy_runtime.sim.robot import RobotState
from policy_runtime.sim.world import Walkway

BEAMS = 16
AZIMUTH_STEPS = 1800
MOUNT_HEIGHT_M = 0.35
MAX_RANGE_M = 100.0
INTENSITY = {"floor": 15.0, "wall": 60.0, "person": 110.0}


def circle_entry(
    origin: np.ndarray, directions: np.ndarray, centre: np.ndarray, radius: float
) -> np.ndarray:
    """Smallest positive ``s`` with ``|origin + s * d - centre| = radius`` per direction, or inf.

    Shared by the LiDAR and the camera: people are vertical cylinders, circles seen from above.
    """
    offset = np.asarray(origin, dtype=np.float64) - centre
    a = np.einsum("ij,ij->i", directions, directions)
    b = directions @ offset
    c = float(offset @ offset) - radius * radius
    disc = b * b - a * c
    hit = disc >= 0.0
    root = np.sqrt(np.where(hit, disc, 0.0))
    near = (-b - root) / a
    far = (-b + root) / a
    s = np.where(near > 0.0, near, np.where(c < 0.0, far, np.inf))
    return np.where(hit & (s > 0.0), s, np.inf)


class Vlp16:
    """Ray caster with the beam directions precomputed once."""

    def __init__(self, walkway: Walkway, mount_height: float = MOUNT_HEIGHT_M) -> None:
        self.walkway = walkway
        self.mount_height = mount_height
        self.elevations = np.radians(np.linspace(-15.0, 15.0, BEAMS))
        self.azimuths = np.arange(AZIMUTH_STEPS) * (2.0 * math.pi / AZIMUTH_STEPS)
        self._tan_el = np.tan(self.elevations)[None, :]
        self._cos_az = np.cos(self.azimuths)
        self._sin_az = np.sin(self.azimuths)

    @property
    def rays(self) -> int:
        return BEAMS * AZIMUTH_STEPS

    def scan(self, robot: RobotState, people: Sequence[Person]) -> np.ndarray:
        """One full revolution from the robot's pose, azimuth-major (16 beams per azimuth)."""
        origin = np.array([robot.x, robot.y])
        world_az = self.azimuths + robot.yaw
        directions = np.stack([np.cos(world_az), np.sin(world_az)], axis=1)
        h = self.mount_height
        # Horizontal range to each candidate per (azimuth, beam); inf where there is no hit.
        wall = self.walkway.wall_distance(origin, directions)[:, None]
        wall_z = h + wall * self._tan_el
        ranges = np.where((wall_z >= 0.0) & (wall_z <= self.walkway.wall_height), wall, np.inf)
        kind = np.where(np.isfinite(ranges), 1, 0).astype(np.int8)
        with np.errstate(divide="ignore"):
            floor = np.where(self._tan_el < 0.0, -h / self._tan_el, np.inf)
        closer = floor < ranges
        ranges = np.where(closer, floor, ranges)
        kind = np.where(closer, 0, kind)
        for person in people:
            entry = circle_entry(origin, directions, person.position, person.radius)[:, None]
            z = h + entry * self._tan_el
            closer = (z >= 0.0) & (z <= person.height) & (entry < ranges)
            ranges = np.where(closer, entry, ranges)
            kind = np.where(closer, 2, kind)
        hit = ranges * np.sqrt(1.0 + self._tan_el**2) <= MAX_RANGE_M
        r = ranges[hit]
        az_index = np.nonzero(hit)[0]
        intensity = np.array([INTENSITY["floor"], INTENSITY["wall"], INTENSITY["person"]])
        points = np.empty((r.size, 4), dtype=np.float32)
        points[:, 0] = r * self._cos_az[az_index]
        points[:, 1] = r * self._sin_az[az_index]
        points[:, 2] = r * np.broadcast_to(self._tan_el, hit.shape)[hit]
        points[:, 3] = intensity[kind[hit]]
        return points
