"""A forward pinhole camera: floor, walls and people in colour, encoded as JPEG.

The picture is a vectorized per-column ray cast with a depth buffer: each image column is one
horizontal ray, intersected once with the walls and once with each person's circle; each row
then only decides, by height, whether a pixel shows floor, wall, person or sky: no per-pixel
Python, which matters because the runtime's model shares the CPU. Textures (a
1 m floor checker, wall panels every metre, a darker head on each person) give a learned policy
motion and depth cues; shirts have saturated colours so people stand out as in a real image.
"""

from __future__ import annotations

import io
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from PIL import Image

from policy_runtime.sim.lidar import circle_entry
from policy_runtime.sim.people import Person
from policy_runtime.sim.robot import RobotState
from policy_runtime.sim.world import Walkway

SKY = np.array([150.0, 190.0, 230.0])
FLOOR_TILES = (np.array([118.0, 118.0, 112.0]), np.array([148.0, 146.0, 138.0]))
SIDE_WALL = np.array([196.0, 186.0, 166.0])
END_WALL = np.array([166.0, 178.0, 198.0])
TROUSERS = np.array([45.0, 45.0, 65.0])
SKIN = np.array([225.0, 180.0, 150.0])
LEG_TOP_M = 0.85
HEAD_BOTTOM_M = 1.5
HEAD_RADIUS_M = 0.11
FOG_PER_M = 0.02


@dataclass(frozen=True)
class CameraMount:
    """Pose of the camera on base_link (looking along +x, no pitch) and its optics."""

    x: float = 0.1
    y: float = 0.0
    z: float = 0.4
    width: int = 320
    height: int = 240
    hfov_deg: float = 90.0


def _fogged(colour: np.ndarray, depth: np.ndarray) -> np.ndarray:
    """Blend towards the sky with distance, a cheap depth cue; ``colour`` is ``(..., 3)``."""
    near = 1.0 / (1.0 + FOG_PER_M * np.minimum(depth, 60.0))[..., None]
    return colour * (0.35 + 0.65 * near) + SKY * (0.65 * (1.0 - near))


class PinholeCamera:
    """Renders ``(height, width, 3)`` uint8 RGB frames of the walkway from the robot's pose.

    Everything that depends only on a row (floor distance, its fog) is computed once here; per
    frame, walls cost one pass over the columns and the floor one pass over the lower half.
    """

    def __init__(self, walkway: Walkway, mount: CameraMount | None = None) -> None:
        self.walkway = walkway
        self.mount = mount or CameraMount()
        m = self.mount
        self.focal = (m.width / 2.0) / math.tan(math.radians(m.hfov_deg) / 2.0)
        cx, cy = (m.width - 1) / 2.0, (m.height - 1) / 2.0
        self._lateral = (cx - np.arange(m.width)) / self.focal
        self._up = (cy - np.arange(m.height)) / self.focal
        self._floor_first = int(np.nonzero(self._up < 0.0)[0][0])
        floor_depth = -m.z / self._up[self._floor_first :]
        self._floor_depth = floor_depth[:, None]
        self._floor_tiles = [
            _fogged(np.broadcast_to(tile, (floor_depth.size, 3)), floor_depth).astype(np.uint8)
            for tile in FLOOR_TILES
        ]
        self._sky = np.broadcast_to(SKY.astype(np.uint8), (m.height, m.width, 3))

    def render(self, robot: RobotState, people: Sequence[Person]) -> np.ndarray:
        m = self.mount
        c, s = math.cos(robot.yaw), math.sin(robot.yaw)
        origin = np.array([robot.x + c * m.x - s * m.y, robot.y + s * m.x + c * m.y])
        # One unnormalized ray per column with unit forward component: ray parameter = depth.
        directions = np.stack([c - s * self._lateral, s + c * self._lateral], axis=1)
        wall_depth = self.walkway.wall_distance(origin, directions)
        wall_hit = origin + directions * wall_depth[:, None]
        on_side = np.abs(np.abs(wall_hit[:, 1]) - self.walkway.half_width) < 1e-6
        along = np.where(on_side, wall_hit[:, 0], wall_hit[:, 1])
        seam = np.abs(along - np.round(along)) < 0.04
        wall_colour = np.where(on_side[:, None], SIDE_WALL, END_WALL)
        wall_colour = _fogged(wall_colour * np.where(seam, 0.8, 1.0)[:, None], wall_depth)
        wall_z = m.z + self._up[:, None] * wall_depth[None, :]
        is_wall = (wall_z >= 0.0) & (wall_z <= self.walkway.wall_height)
        image = np.where(is_wall[:, :, None], wall_colour.astype(np.uint8)[None, :, :], self._sky)
        depth = np.where(is_wall, wall_depth[None, :], np.inf)

        below = slice(self._floor_first, None)
        fx = origin[0] + directions[None, :, 0] * self._floor_depth
        fy = origin[1] + directions[None, :, 1] * self._floor_depth
        odd = ((np.floor(fx).astype(np.int32) + np.floor(fy).astype(np.int32)) & 1).astype(bool)
        floor_colour = np.where(
            odd[:, :, None], self._floor_tiles[1][:, None, :], self._floor_tiles[0][:, None, :]
        )
        is_floor = wall_z[below] < 0.0
        image[below] = np.where(is_floor[:, :, None], floor_colour, image[below])
        depth[below] = np.where(is_floor, self._floor_depth, depth[below])

        for person in people:
            self._draw_person(image, depth, origin, directions, person)
        return image

    def _draw_person(
        self,
        image: np.ndarray,
        depth: np.ndarray,
        origin: np.ndarray,
        directions: np.ndarray,
        person: Person,
    ) -> None:
        """Paint one cylinder where it is nearer than what the depth buffer holds."""
        entry = circle_entry(origin, directions, person.position, person.radius)
        cols = np.nonzero(np.isfinite(entry) & (entry > 0.05))[0]
        if cols.size == 0:
            return
        d = entry[cols]
        z = self.mount.z + self._up[:, None] * d[None, :]
        ray = directions[cols]
        unit = ray / np.linalg.norm(ray, axis=1, keepdims=True)
        offset = origin - person.position
        miss = np.abs(offset[0] * unit[:, 1] - offset[1] * unit[:, 0])
        visible = (z >= 0.0) & (z <= person.height) & (d[None, :] < depth[:, cols])
        visible &= (z < HEAD_BOTTOM_M) | (miss[None, :] < HEAD_RADIUS_M)
        rows, k = np.nonzero(visible)
        if rows.size == 0:
            return
        normal = (origin + ray * d[:, None] - person.position) / person.radius
        shade = 0.55 + 0.45 * np.clip(-np.einsum("ij,ij->i", normal, unit), 0.0, 1.0)
        part = np.digitize(z[rows, k], (LEG_TOP_M, HEAD_BOTTOM_M))
        palette = np.stack([TROUSERS, np.array(person.shirt, dtype=float), SKIN])
        colour = palette[part] * shade[k, None]
        image[rows, cols[k]] = _fogged(colour, d[k]).astype(np.uint8)
        depth[rows, cols[k]] = d[k]


def encode_jpeg(image: np.ndarray, quality: int = 80) -> bytes:
    """JPEG bytes of an RGB frame, as a camera driver's compressed topic carries them."""
    buffer = io.BytesIO()
    Image.fromarray(image, mode="RGB").save(buffer, format="JPEG", quality=quality)
    return buffer.getvalue()
