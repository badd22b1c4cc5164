"""``navstudy sim``: a simulated Jackal (walkway, people, LiDAR, camera, odometry) on zenoh.

It speaks the robot wire of ``--ros`` as a Jackal on it does (``velodyne_points``,
``image_raw/compressed``, ``odom`` out; ``cmd_vel`` in; all under ``--namespace`` if given): by
default the keys and CDR bytes of zenoh-bridge-ros2dds, with ``--ros ros1`` those of
zenoh-bridge-ros1, with ``--ros rmw_zenoh`` a ROS 2 node on rmw_zenoh in ``--ros-domain``; and
the study's simulator keys ``navstudy/<robot>/sim/scenario`` (load a scenario, reset the world)
and ``navstudy/<robot>/sim/metrics`` (ground truth of each trial, measured between the runtime's
``trial_started`` and ``trial_ended`` events). Stop it with Ctrl-C or SIGTERM.
"""

from __future__ import annotations

import argparse
import logging
import re
import signal
import sys
import threading

from policy_runtime.protocol import ROBOT_ID_PATTERN
from policy_runtime.protocol.local_only import (
    LOCAL_FLAG_HELP,
    LOCAL_LISTEN,
    ZenohConfigError,
    zenoh_source,
)
from policy_runtime.protocol.ros_keys import add_wire_arguments

POLL_S = 0.2


def _robot_id(value: str) -> str:
    if not re.fullmatch(ROBOT_ID_PATTERN, value):
        raise argparse.ArgumentTypeError(
            f"--robot: 1-64 letters, digits, '_' or '-' expected, got {value!r}"
        )
    return value


def _factor(value: str) -> float:
    try:
        factor = float(value)
    except ValueError:
        factor = 0.0
    if not 0.0 < factor <= 20.0:
        raise argparse.ArgumentTypeError(f"--realtime-factor: a number in (0, 20], got {value!r}")
    return factor


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--robot", required=True, type=_robot_id, help="robot id of the keys")
    parser.add_argument(
        "--zenoh-config",
        metavar="FILE",
        help="zenoh JSON5 config with the simulator's login (see 'navstudy zenoh credentials'); "
        "required unless --local",
    )
    parser.add_argument("--local", action="store_true", help=LOCAL_FLAG_HELP)
    parser.add_argument(
        "--listen", action="append", default=[], metavar="EP", help="zenoh endpoint to listen on"
    )
    parser.add_argument(
        "--connect",
        action="append",
        default=[],
        metavar="EP",
        help=f"zenoh endpoint to connect to (with --local: default {LOCAL_LISTEN})",
    )
    add_wire_arguments(parser)
    parser.add_argument(
        "--namespace",
        default="",
        help="bridge namespace (rmw_zenoh: ROS namespace) of the robot topics (e.g. bot1)",
    )
    parser.add_argument(
        "--seed",
        type=int,
        default=0,
        help="mixed into every scenario's seed, so that two simulators can differ reproducibly",
    )
    parser.add_argument(
        "--realtime-factor",
        type=_factor,
        default=1.0,
        help="simulated seconds per wall-clock second (default 1.0)",
    )


def run(args: argparse.Namespace) -> int:
    from zenoh import ZError

    from policy_runtime.protocol.zenoh_config import load_config, open_session
    from policy_runtime.sim.node import SimNode
    from policy_runtime.sim.simulation import Simulation
    from policy_runtime.wires import wire

    logging.basicConfig(level=logging.INFO, format="%(asctime)s sim %(levelname)s %(message)s")
    try:
        path, listen, connect = zenoh_source(
            args.zenoh_config, args.local, args.listen, args.connect, default_connect=[LOCAL_LISTEN]
        )
        load_config(path, listen=listen, connect=connect)  # refuse a bad file before waiting
    except (ZenohConfigError, OSError, ZError) as exc:
        print(f"navstudy sim: {exc}", file=sys.stderr)
        return 2
    stop = threading.Event()

    def request_stop(signum: int, _frame: object) -> None:
        logging.getLogger(__name__).info("signal %d: shutting down", signum)
        stop.set()

    previous = {sig: signal.signal(sig, request_stop) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        # The hub (the robot's router, or the demo's runtime) may come up after the simulator.
        session = open_session(
            lambda: load_config(path, listen=listen, connect=connect),
            stop=stop,
        )
        if session is None:
            return 0
        with session:
            node = SimNode(
                session,
                args.robot,
                Simulation(base_seed=args.seed),
                ros=wire(args.ros, namespace=args.namespace, domain=args.ros_domain),
                realtime_factor=args.realtime_factor,
            )
            node.start()
            print(
                f"sim {args.robot} ready: {', '.join(node.keys_of_topics().values())}", flush=True
            )
            try:
                while not stop.wait(POLL_S) and not node.stopped.is_set():
                    pass
            finally:
                node.close()
            return 1 if node.failure is not None else 0
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
