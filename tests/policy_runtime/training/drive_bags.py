"""Bags the training tests write: a robot driving a straight line or a circle at a known speed,
so that the waypoints, the goal and the labels have closed forms; and the dataset build command
run on them."""

from __future__ import annotations

import argparse
import io
import math
from collections.abc import Mapping
from pathlib import Path

import numpy as np
from PIL import Image

from policy_runtime.training import dataset_command
from policy_runtime.training.bag_writer import DemonstrationBagWriter, Storage, Stream

START = 1000.0  # bag clock, seconds


SCAN_POINTS = np.array([[1.02, 0.51, 0.33], [3.0, -1.0, 1.0], [9.0, 0.0, 1.0]])  # last: outside


def frame_jpeg(index: int) -> bytes:
    """A tiny frame whose width encodes its index, so a test can tell which frame was paired."""
    buffer = io.BytesIO()
    Image.new("RGB", (32 + index, 24), (90, 120, 30)).save(buffer, "JPEG")
    return buffer.getvalue()


def frame_index(jpeg: bytes) -> int:
    """The index :func:`frame_jpeg` wrote into a frame."""
    return Image.open(io.BytesIO(jpeg)).size[0] - 32


def write_drive_bag(
    path: Path,
    *,
    storage: Storage = "ros1",
    v: float = 1.0,
    omega: float = 0.0,
    yaw0: float = 0.0,
    duration: float = 4.04,
    streams: tuple[Stream, ...] = ("lidar", "image", "odom", "joy"),
    frame_gap: tuple[float, float] | None = None,
    tf_static: Mapping[str, np.ndarray] | None = None,
    tf_parent: str = "base_link",
) -> None:
    """A robot starting at (1, 2) heading ``yaw0`` and driving (v, omega) for ``duration``.

    Odometry at 50 Hz, scans at 10 Hz, frames at 30 Hz 10 ms after the scan clock (none inside
    ``frame_gap``, seconds after the start), joystick or cmd_vel at 20 Hz giving (v, omega);
    with ``tf_static`` (frame -> its 4x4 in ``tf_parent``), one ``/tf_static`` message first.
    """
    if tf_static is not None:
        streams = (*streams, "tf_static")
    with DemonstrationBagWriter(path, storage, streams=streams) as bag:
        if tf_static is not None:
            bag.write_static_transforms(START, tf_static, tf_parent)
        for i in range(round(duration * 50) + 1):
            t = i / 50
            x, y, yaw = circle_pose(t, v, omega, yaw0)
            bag.write_odom(START + t, x, y, yaw, v, omega)
            if i % 5 == 0:
                bag.write_scan(START + t, SCAN_POINTS)
            if i % 10 == 0:
                bag.write_joystick(START + t, v, omega)
                bag.write_cmd_vel(START + t, v, omega)
        for k in range(round(duration * 30)):
            t = k / 30 + 0.01
            if frame_gap is None or not frame_gap[0] <= t <= frame_gap[1]:
                bag.write_frame(START + t, frame_jpeg(k))


def circle_pose(t: float, v: float, omega: float, yaw0: float) -> tuple[float, float, float]:
    """(x, y, yaw) at ``t`` of a robot that started at (1, 2) heading ``yaw0``."""
    yaw = yaw0 + omega * t
    if omega == 0.0:
        return 1.0 + v * t * math.cos(yaw0), 2.0 + v * t * math.sin(yaw0), yaw
    radius = v / omega
    return (
        1.0 + radius * (math.sin(yaw) - math.sin(yaw0)),
        2.0 - radius * (math.cos(yaw) - math.cos(yaw0)),
        yaw,
    )


IDENTITY_MOUNT = ("--lidar-offset", "0", "0", "0")
"""The scans' points are the base frame's (the closed forms above assume it)."""


def build(bags: list[Path], out: Path, *options: str, identity_mount: bool = True) -> int:
    """``navstudy dataset build BAGS --out OUT --every 1 OPTIONS`` (every scan, so that the tests
    count the closed forms' samples; an ``--every`` in ``options`` wins); its exit status.

    The bags have no ``/tf_static`` unless written with one, so the LiDAR mount is given as
    identity unless ``options`` name one or ``identity_mount`` is False."""
    parser = argparse.ArgumentParser()
    dataset_command.configure(parser)
    named = {"--lidar-offset", "--lidar-extrinsics"} & set(options)
    mount = IDENTITY_MOUNT if identity_mount and not named else ()
    args = parser.parse_args(
        [
            "build",
            *map(str, bags),
            "--out",
            str(out),
            "--no-progress",
            "--every",
            "1",
            *mount,
            *options,
        ]
    )
    return dataset_command.run(args)
