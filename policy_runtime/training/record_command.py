"""Record simulator demonstrations as SCAND-style ROS 1 bags (``navstudy sim-record``).

A scripted, socially aware expert (privileged: it knows where people are) drives seeded episodes
of the study's approaches; each episode becomes one bag with SCAND's topic names
(``/velodyne_points``, ``/image_raw/compressed``, ``/odom``, ``/joystick``, plus ``/cmd_vel``) and a
``/tf_static`` with the sensor mounts, so ``navstudy dataset build BAGS`` turns them into a dataset
exactly as it does real bags, with no extrinsics option (``--lidar-offset 0 0 0.35`` gives the same
mount). ``episodes.json`` lists every episode's scenario, seed and outcome.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from policy_runtime.protocol import APPROACHES
from policy_runtime.training.sim_record import DEFAULT_APPROACH


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", required=True, type=Path, help="folder for the bags")
    parser.add_argument("--episodes", required=True, type=int)
    parser.add_argument("--seed", type=int, default=0, help="episode k uses seed*10000 + k")
    parser.add_argument(
        "--approaches",
        nargs="+",
        default=[DEFAULT_APPROACH],
        choices=sorted(APPROACHES),
        help="cycled over the episodes",
    )
    parser.add_argument("--goal-distance", type=float, default=10.0, help="metres ahead")
    parser.add_argument("--timeout", type=float, default=30.0, help="seconds per episode")


def run(args: argparse.Namespace) -> int:
    from policy_runtime.training.sim_record import EpisodeSummary, RecordSettings, record

    if args.episodes < 1 or args.goal_distance <= 0 or args.timeout <= 0:
        print("--episodes, --goal-distance and --timeout must be positive", file=sys.stderr)
        return 2
    settings = RecordSettings(
        out=args.out,
        episodes=args.episodes,
        seed=args.seed,
        approaches=tuple(args.approaches),
        goal_distance_m=args.goal_distance,
        timeout_s=args.timeout,
    )

    def report(s: EpisodeSummary) -> None:
        print(
            f"{s.bag}: {'reached' if s.reached_goal else 'did not reach'} the goal, "
            f"{s.duration_s:.1f} s, nearest person {s.min_person_clearance_m:.2f} m"
        )

    summaries = record(settings, report)
    reached = sum(s.reached_goal for s in summaries)
    print(f"{len(summaries)} episode(s) in {args.out}; the expert reached the goal in {reached}")
    return 0
