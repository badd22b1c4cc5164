"""Run the policy runtime node that drives one robot over zenoh.

The runtime subscribes to the robot's LiDAR, camera and odometry on the robot wire of ``--ros``
(or of the config file's ``ros``: zenoh-bridge-ros2dds by default, rmw_zenoh or
zenoh-bridge-ros1), hosts the planners, and publishes cmd_vel at a fixed rate, a zero Twist
whenever it is not driving. It serves the study control plane under navstudy/<robot>/ and runs
until SIGINT or SIGTERM, when it sends a last zero Twist and closes its zenoh session.
"""

from __future__ import annotations

import argparse
import gc
import logging
import os
import re
import signal
import sys
import threading
from typing import TYPE_CHECKING

from policy_runtime.protocol import ROBOT_ID_PATTERN
from policy_runtime.protocol.local_only import LOCAL_FLAG_HELP, LOCAL_LISTEN, zenoh_source
from policy_runtime.protocol.ros_keys import add_wire_arguments

if TYPE_CHECKING:  # imported for real inside run(): --help must not load torch or zenoh
    import zenoh

    from policy_runtime.node.config import RuntimeConfig

log = logging.getLogger("navstudy.runtime")

SIGNAL_POLL_S = 0.2
"""How often the main thread wakes to run a signal handler that another thread received."""


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--robot", required=True, metavar="ID", help="robot id (navstudy/<ID>/...)")
    parser.add_argument(
        "--zenoh-config",
        metavar="FILE",
        help="zenoh JSON5 config with this runtime's login (see 'navstudy zenoh credentials'); "
        "required unless --local",
    )
    parser.add_argument("--local", action="store_true", help=LOCAL_FLAG_HELP)
    parser.add_argument(
        "--config", metavar="YAML", help="runtime config: topics, rates, safety, planners"
    )
    add_wire_arguments(parser, defaults=False)
    parser.add_argument(
        "--allow-untrained",
        action="store_true",
        help="give learned planners without a checkpoint a freshly initialized model (tests, "
        "demos); their acks say untrained: true",
    )
    parser.add_argument(
        "--listen",
        action="append",
        default=[],
        metavar="EP",
        help=f"zenoh endpoint to listen on (with --local: default {LOCAL_LISTEN})",
    )
    parser.add_argument(
        "--connect", action="append", default=[], metavar="EP", help="zenoh endpoint to connect to"
    )
    parser.add_argument("--device", default="auto", help="torch device: auto, cpu, cuda[:K]")
    parser.add_argument(
        "--torch-threads",
        type=int,
        default=max(1, (os.cpu_count() or 2) - 1),
        metavar="N",
        help="torch CPU threads of the encoder process (default: all cores but one, which the "
        "control loop and the sensor threads keep)",
    )
    parser.add_argument("--log-level", default="INFO", choices=["DEBUG", "INFO", "WARNING"])


class _StartError(Exception):
    """A command-line or configuration error: printed, exit status 2."""


def _prepare(args: argparse.Namespace) -> tuple[RuntimeConfig, zenoh.Config, str]:
    """Validated runtime config, zenoh config and torch device name, or _StartError."""
    if not re.fullmatch(ROBOT_ID_PATTERN, args.robot):
        raise _StartError(f"--robot: {args.robot!r} must match {ROBOT_ID_PATTERN}")
    if args.torch_threads < 1:
        raise _StartError("--torch-threads: must be at least 1")
    from policy_runtime.node.config import ConfigError, load_config, with_wire

    try:
        config = with_wire(load_config(args.config), args.ros, args.ros_domain)
    except ConfigError as exc:  # before torch is imported: a typo is reported at once
        raise _StartError(str(exc)) from exc
    import torch
    import zenoh

    from policy_runtime.model import select_device
    from policy_runtime.protocol.zenoh_config import load_config as load_zenoh_config

    # This process runs only the models' heads (a GRU step and an MLP, on the control tick);
    # one thread runs them without waking a pool. The encoders have their own process.
    torch.set_num_threads(1)
    try:
        device = select_device(args.device)
        path, listen, connect = zenoh_source(
            args.zenoh_config, args.local, args.listen, args.connect, default_listen=[LOCAL_LISTEN]
        )
        zenoh_config = load_zenoh_config(path, listen=listen, connect=connect)
    except (ValueError, OSError, zenoh.ZError) as exc:
        raise _StartError(str(exc)) from exc
    return config, zenoh_config, str(device)


def run(args: argparse.Namespace) -> int:
    logging.basicConfig(level=args.log_level, format="%(asctime)s %(name)s %(message)s")
    try:
        config, zenoh_config, device = _prepare(args)
    except _StartError as exc:
        print(f"navstudy runtime: {exc}", file=sys.stderr)
        return 2
    from policy_runtime.node.node import RuntimeNode
    from policy_runtime.protocol.zenoh_log import accepts_logins, start_refusal_log

    if accepts_logins(zenoh_config):
        start_refusal_log()

    # A thread waiting for the GIL waits up to the switch interval (5 ms by default) while a
    # sensor thread runs Python code; 1 ms keeps the control tick on time.
    sys.setswitchinterval(0.001)
    stop = threading.Event()
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda *_: stop.set())
    with RuntimeNode(
        args.robot,
        config,
        zenoh_config,
        allow_untrained=args.allow_untrained,
        device=device,
        torch_threads=args.torch_threads,
    ) as node:
        for entry in node.planners.values():
            if entry.refusal is not None:
                log.warning("%s", entry.refusal)
        # Everything loaded so far (torch, the models) lives as long as the process: moving it
        # out of the collector's reach keeps a full collection from walking it, which would
        # otherwise take longer than a control period.
        gc.collect()
        gc.freeze()
        print(f"runtime {args.robot} ready: {', '.join(node.planners)}", flush=True)
        # Not stop.wait() without a timeout: Linux may hand SIGTERM to any thread (zenoh's,
        # torch's), and then nothing wakes the main thread to run the handler: stops under load
        # hung for good that way (bench_runtime). Waking up now and then runs it.
        while not stop.wait(SIGNAL_POLL_S):
            pass
        log.info("signal received: stopping")
    return 0
