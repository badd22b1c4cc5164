"""Run the policy runtime node that drives one robot over zenoh.

The runtime subscribes to the robot's LiDAR, camera and odometry (as zenoh-bridge-ros2dds or the
simulator publish them), hosts the planners, and publishes cmd_vel at a fixed rate, a zero Twist
whenever it is not driving. It serves the study control plane under navstudy/<robot>/ and runs
until SIGINT or SIGTERM, when it sends a last zero Twist and closes its zenoh session.
"""

from __future__ import annotations

import argparse
import logging
import re
import signal
import sys
import threading

from policy_runtime.protocol import ROBOT_ID_PATTERN

log = logging.getLogger("navstudy.runtime")


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--robot", required=True, metavar="ID", help="robot id (navstudy/<ID>/...)")
    parser.add_argument(
        "--zenoh-config",
        metavar="FILE",
        help="zenoh JSON5 config (peer or client of a router); zenoh's defaults when omitted",
    )
    parser.add_argument(
        "--config", metavar="YAML", help="runtime config: topics, rates, safety, planners"
    )
    parser.add_argument(
        "--allow-untrained",
        action="store_true",
        help="give learned planners without a checkpoint a freshly initialised model (tests, "
        "demos); their acks say untrained: true",
    )
    parser.add_argument(
        "--listen", action="append", default=[], metavar="EP", help="zenoh endpoint to listen on"
    )
    parser.add_argument(
        "--connect", action="append", default=[], metavar="EP", help="zenoh endpoint to connect to"
    )
    parser.add_argument("--device", default="auto", help="torch device: auto, cpu, cuda[:K]")
    parser.add_argument("--log-level", default="INFO", choices=["DEBUG", "INFO", "WARNING"])


def run(args: argparse.Namespace) -> int:
    logging.basicConfig(level=args.log_level, format="%(asctime)s %(name)s %(message)s")
    if not re.match(ROBOT_ID_PATTERN, args.robot):
        print(f"--robot: {args.robot!r} must match {ROBOT_ID_PATTERN}", file=sys.stderr)
        return 2
    from policy_runtime.node.config import ConfigError, load_config

    try:
        config = load_config(args.config)
    except ConfigError as exc:
        print(f"navstudy runtime: {exc}", file=sys.stderr)
        return 2
    import zenoh

    from policy_runtime.model import select_device  # torch: only once the runtime really starts
    from policy_runtime.node.node import RuntimeNode
    from policy_runtime.protocol.zenoh_config import load_config as load_zenoh_config

    try:
        device = select_device(args.device)
        zenoh_config = load_zenoh_config(
            args.zenoh_config, listen=args.listen, connect=args.connect
        )
    except (ValueError, OSError, zenoh.ZError) as exc:
        print(f"navstudy runtime: {exc}", file=sys.stderr)
        return 2
    stop = threading.Event()
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda *_: stop.set())
    with RuntimeNode(
        args.robot, config, zenoh_config, allow_untrained=args.allow_untrained, device=str(device)
    ) as node:
        unavailable = [e.info() for e in node.planners.values() if e.refusal is not None]
        for info in unavailable:
            log.warning("planner %s unavailable: %s", info.name, info.reason)
        print(f"runtime {args.robot} ready: {', '.join(node.planners)}", flush=True)
        stop.wait()
        log.info("signal received: stopping")
    return 0
