"""Record when each cmd_vel sample arrives, in a process that does nothing else.

The tick-jitter benchmark measures arrivals here rather than in the robot peer, whose own
threads (building and publishing a 28,800-point cloud, a camera frame and odometry) would delay
its receive callbacks and be counted as the runtime's jitter. The zenoh callback only reads the
monotonic clock, which is the same clock in every process on a Linux machine.

Usage: ``python bench/cmd_vel_listener.py ZENOH_CONFIG KEY COUNT`` (a client config: the observer's
login, or a local one): prints ``ready`` once subscribed,
then, after COUNT samples, one JSON list of their arrival times (``time.monotonic()`` seconds).
"""

from __future__ import annotations

import argparse
import json
import threading
import time

import zenoh


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("zenoh_config")
    parser.add_argument("key")
    parser.add_argument("count", type=int)
    args = parser.parse_args()
    arrivals: list[float] = []
    enough = threading.Event()

    def on_sample(_: zenoh.Sample) -> None:
        arrivals.append(time.monotonic())
        if len(arrivals) >= args.count:
            enough.set()

    with zenoh.open(zenoh.Config.from_file(args.zenoh_config)) as session:
        subscriber = session.declare_subscriber(args.key, on_sample)
        print("ready", flush=True)
        finished = enough.wait(timeout=args.count * 2.0 + 30.0)
        subscriber.undeclare()
    if not finished:
        raise SystemExit(f"only {len(arrivals)} of {args.count} samples arrived")
    print(json.dumps(arrivals[: args.count]), flush=True)


if __name__ == "__main__":
    main()
