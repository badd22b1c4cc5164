"""Build a demonstration dataset from ROS 1 or ROS 2 bags (``navstudy dataset build BAG...``).

Reads bags with rosbags (no ROS install). SCAND's topic names are the default (``--profile
scand-spot``, or ``scand-jackal``); any topic can be given by option. Each LiDAR scan is paired with
the nearest camera frame within ``--max-dt``; the labels are 5 waypoints 0.5 m apart along the
driven path and the local goal 2.5 m ahead (robot frame), and (v, omega) from the joystick
(SCAND's mapping) or from a cmd_vel topic. Bags that cannot be read are reported and skipped.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from policy_runtime.training.profiles import PROFILES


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
    build.add_argument(
        "--lidar-offset",
        type=float,
        nargs=3,
        metavar=("X", "Y", "Z"),
        help="LiDAR origin in the robot base frame, metres (no rotation); default: identity",
    )
    build.add_argument(
        "--every",
        type=int,
        default=None,
        help="keep every k-th labelled scan (default: every second, about 5 Hz from a 10 Hz "
        "LiDAR, as the paper did; 1 keeps all)",
    )
    build.add_argument("--no-progress", action="store_true", help="no progress bars")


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
        extrinsics=None if args.lidar_offset is None else translation(args.lidar_offset),
        every=every,
    )
    try:
        manifest = build_dataset(
            args.bags, args.out, profile, spec, command_line=sys.argv, progress=not args.no_progress
        )
    except FileExistsError as exc:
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


def translation(offset: list[float]) -> tuple[tuple[float, ...], ...]:
    """The 4x4 rigid transform of a pure translation, as the extraction spec stores it."""
    x, y, z = offset
    return ((1.0, 0.0, 0.0, x), (0.0, 1.0, 0.0, y), (0.0, 0.0, 1.0, z), (0.0, 0.0, 0.0, 1.0))
