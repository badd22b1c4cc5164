"""Build a demonstration dataset from ROS 1 or ROS 2 bags (``navstudy dataset build BAG...``).

Reads bags with rosbags (no ROS install). SCAND's topic names are the default (``--profile
scand-spot``, or ``scand-jackal``); any topic can be given by option. Each LiDAR scan is paired with
the nearest camera frame within ``--max-dt``; the labels are 5 waypoints 0.5 m apart along the
driven path and the local goal 2.5 m ahead (robot frame), and (v, omega) from the joystick
(SCAND's mapping) or from a cmd_vel topic. Bags that cannot be read are reported and skipped.

The voxels are in the robot's base frame: each bag's LiDAR-to-base transform is
``--lidar-extrinsics`` (or the translation-only ``--lidar-offset``) when given, else the bag's
``/tf_static`` chained from ``--base-frame`` to the scans' frame; a bag with neither is skipped.
The options win over ``/tf_static``, and the manifest records both and whether they differ.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from policy_runtime.training.extrinsics import DEFAULT_BASE_FRAME
from policy_runtime.training.profiles import PROFILES
from policy_runtime.transforms import pose_matrix


def configure(parser: argparse.ArgumentParser) -> None:
    actions = parser.add_subparsers(dest="dataset_action", required=True)
    build = actions.add_parser("build", help="bags to a dataset folder", description=__doc__)
    build.add_argument(
        "bags", nargs="+", type=Path, metavar="BAG", help="ROS 1 .bag or ROS 2 folder"
    )
    build.add_argument("--out", required=True, type=Path, help="dataset folder to create")
    build.add_argument("--profile", choices=sorted(PROFILES), default="scand-spot")
    build.add_argument("--lidar-topic", help="PointCloud2 topic (default: the profile's)")
    build.add_argument("--image-topic", help="CompressedImage topic")
    build.add_argument("--odom-topic", help="Odometry topic")
    label = build.add_mutually_exclusive_group()
    label.add_argument("--joy-topic", help="sensor_msgs/Joy topic, mapped as SCAND's joystick")
    label.add_argument("--cmd-vel-topic", help="Twist or TwistStamped topic giving (v, omega)")
    build.add_argument("--max-dt", type=float, default=0.05, help="scan-to-frame bound, seconds")
    build.add_argument(
        "--max-action-age", type=float, default=1.0, help="oldest command still in force, seconds"
    )
    build.add_argument(
        "--time-source",
        choices=("header", "bag"),
        default="header",
        help="time messages by their header stamp (bag time where absent) or by bag record time",
    )
    _extrinsics_options(build)
    build.add_argument(
        "--every",
        type=int,
        default=None,
        help="keep every k-th labelled scan (default: every second, about 5 Hz from a 10 Hz "
        "LiDAR, as the paper did; 1 keeps all)",
    )
    build.add_argument("--no-progress", action="store_true", help="no progress bars")


_POSE = ("X", "Y", "Z", "ROLL", "PITCH", "YAW")


def _extrinsics_options(build: argparse.ArgumentParser) -> None:
    mount = build.add_argument_group(
        "extrinsics (sensor-to-base; given, they win over the bag's /tf_static)"
    )
    lidar = mount.add_mutually_exclusive_group()
    lidar.add_argument(
        "--lidar-extrinsics",
        type=float,
        nargs=6,
        metavar=_POSE,
        help="LiDAR pose in the base frame: metres, then roll, pitch, yaw in radians",
    )
    lidar.add_argument(
        "--lidar-offset",
        type=float,
        nargs=3,
        metavar=("X", "Y", "Z"),
        help="LiDAR origin in the base frame, metres, no rotation (--lidar-extrinsics X Y Z 0 0 0)",
    )
    mount.add_argument(
        "--camera-extrinsics", type=float, nargs=6, metavar=_POSE, help="camera pose, as above"
    )
    mount.add_argument(
        "--base-frame",
        default=DEFAULT_BASE_FRAME,
        help="tf frame of the robot base, for /tf_static (default: %(default)s)",
    )
    build.add_argument(
        "--ground-height",
        type=float,
        metavar="H",
        help="drop points below this base-frame height, metres, as ground (default: keep them)",
    )


def run(args: argparse.Namespace) -> int:
    from policy_runtime.training.dataset_build import build_dataset
    from policy_runtime.training.demonstrations import ExtractionSpec

    every = ExtractionSpec.every if args.every is None else args.every
    if args.max_dt < 0 or args.max_action_age < 0 or every < 1:
        print("--max-dt and --max-action-age must be >= 0, --every >= 1", file=sys.stderr)
        return 2
    profile = PROFILES[args.profile].with_overrides(
        lidar_topic=args.lidar_topic,
        image_topic=args.image_topic,
        odom_topic=args.odom_topic,
        joy_topic=args.joy_topic,
        cmd_vel_topic=args.cmd_vel_topic,
    )
    spec = ExtractionSpec(
        max_dt=args.max_dt,
        max_action_age=args.max_action_age,
        time_source=args.time_source,
        extrinsics=_lidar_option(args),
        every=every,
        camera_extrinsics=None if args.camera_extrinsics is None else pose(args.camera_extrinsics),
        base_frame=args.base_frame,
        ground_height=args.ground_height,
    )
    try:
        manifest = build_dataset(
            args.bags, args.out, profile, spec, command_line=sys.argv, progress=not args.no_progress
        )
    except (FileExistsError, ValueError) as exc:  # ValueError: a --ground-height VoxelSpec refuses
        print(exc, file=sys.stderr)
        return 2
    totals = manifest["totals"]
    print(
        f"{args.out}: {totals['samples']} samples from {totals['bags_used']} bag(s), "
        f"{totals['bags_skipped']} skipped; manifest sha256 {manifest['sha256']}"
    )
    for entry in manifest["bags"]:
        detail = (
            entry.get("error")
            or f"{entry['summary']['kept']} kept, dropped {entry['summary']['dropped']}"
        )
        print(f"  {entry['name']}: {entry['status']}: {detail}")
    return 0 if totals["bags_used"] else 1


def _lidar_option(args: argparse.Namespace) -> tuple[tuple[float, ...], ...] | None:
    if args.lidar_extrinsics is not None:
        return pose(args.lidar_extrinsics)
    return None if args.lidar_offset is None else translation(args.lidar_offset)


def pose(values: list[float]) -> tuple[tuple[float, ...], ...]:
    """The 4x4 rigid transform of ``X Y Z ROLL PITCH YAW``, as the extraction spec stores it."""
    matrix = pose_matrix(values[:3], values[3:])
    return tuple(tuple(float(v) for v in row) for row in matrix)


def translation(offset: list[float]) -> tuple[tuple[float, ...], ...]:
    """The 4x4 rigid transform of a pure translation, as the extraction spec stores it."""
    return pose([*offset, 0.0, 0.0, 0.0])
