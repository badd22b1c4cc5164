"""Building zenoh configurations the same way in the service, the runtime, the simulator and tests.

A lab passes a zenoh JSON5 file (client of a router, or peer); tests and the demo need an isolated
peer on loopback with scouting off, so that two test runs on one machine never hear each other.
This module imports zenoh but not torch, so the service may use it.
"""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import zenoh

from policy_runtime.protocol.local_only import check_local
from policy_runtime.protocol.zenoh_access import CONNECT_ATTEMPT_MS

RETRY_PAUSE_S = 0.25


def loopback_config(
    *, listen: Sequence[str] = (), connect: Sequence[str] = (), mode: str | None = None
) -> str:
    """JSON5 text of an isolated config: only the given endpoints, no multicast or gossip.

    A process that only connects is a *client* of the hub it connects to: a listening peer (or a
    router such as zenoh-bridge-ros2dds) routes between its clients, whereas two peers behind one
    hub do not hear each other without gossip. A client's connect attempt gives up after a second,
    so a caller can retry (see :func:`open_session`) instead of blocking forever.
    """
    if mode is None:
        mode = "client" if connect and not listen else "peer"
    config: dict[str, object] = {
        "mode": mode,
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
    }
    if listen:
        config["listen"] = {"endpoints": list(listen)}
    if connect:
        config["connect"] = {
            "endpoints": list(connect),
            "timeout_ms": {"client": CONNECT_ATTEMPT_MS},
            "exit_on_failure": {"client": True},
        }
    return json.dumps(config)


def load_config(
    path: str | Path | None = None,
    *,
    listen: Sequence[str] = (),
    connect: Sequence[str] = (),
) -> zenoh.Config:
    """A zenoh config from a file, with extra endpoints added on top; or a local-only one.

    Endpoints given here replace the file's ``listen``/``connect`` lists, so a command line flag
    such as ``--connect tcp/127.0.0.1:7447`` wins over the file. Without a file, the session is
    the isolated loopback config of :func:`loopback_config` and every endpoint must be local:
    zenoh's own defaults (peer mode, multicast scouting, listening on every interface, nobody
    authenticated) are never used, since they let anyone on the network drive the robot.
    """
    if path is None:
        check_local([*listen, *connect])
        return zenoh.Config.from_json5(loopback_config(listen=listen, connect=connect))
    config = zenoh.Config.from_file(str(path))
    if listen:
        config.insert_json5("listen/endpoints", json.dumps(list(listen)))
    if connect:
        config.insert_json5("connect/endpoints", json.dumps(list(connect)))
    return config


def open_session(
    make_config: Callable[[], zenoh.Config],
    *,
    wait_s: float | None = None,
    stop: threading.Event | None = None,
) -> zenoh.Session | None:
    """Open a session, retrying while the hub it connects to is not up yet.

    Returns None when ``stop`` is set or ``wait_s`` passes first; re-raises the last error when
    the time is up, so a mistyped endpoint still fails with zenoh's own message.
    """
    deadline = None if wait_s is None else time.monotonic() + wait_s
    while True:
        try:
            return zenoh.open(make_config())
        except zenoh.ZError:
            if deadline is not None and time.monotonic() >= deadline:
                raise
        if stop is not None and stop.wait(RETRY_PAUSE_S):
            return None
        if stop is None:
            time.sleep(RETRY_PAUSE_S)
